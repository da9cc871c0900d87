#pragma once
// Adapter: the simulated roller rig (plant::RollerRig) behind the Rig interface. It owns the
// plant, keeps the last command, and integrates the physics when the loop calls sync(dt).
#include <cstdint>

#include "plant/rig.h"
#include "server/core/rig_interface.h"

namespace matbench::core {

class SimRig final : public Rig {
 public:
  SimRig(const plant::RigConfig& cfg, std::uint64_t seed);
  std::string kind() const override { return "sim"; }
  Feedback read() override;
  void write(const Command& cmd) override;
  void sync(double dt) override;
  void safe_stop() override;
  bool set_adhesion(bool wet_curve, std::shared_ptr<const plant::AdhesionCurve> curve) override;
  bool set_normal_force(double newtons) override;
  bool supports_scenarios() const override { return true; }
  bool inject_fault(FaultKind kind, double duration_s) override;

  plant::RollerRig& plant() { return rig_; }

 private:
  plant::RollerRig rig_;
  plant::RigInputs in_;
  plant::RigSensors sensors_;
  bool fresh_ = false;
  std::uint32_t frame_ = 0;
  // The injected fault in force (remaining_s > 0) and what a frozen frame keeps.
  FaultKind fault_ = FaultKind::drive_fault;
  double fault_remaining_s_ = 0, fault_elapsed_s_ = 0;
  Feedback frozen_{};
  bool frozen_valid_ = false;
};

}  // namespace matbench::core
