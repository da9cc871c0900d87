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

  plant::RollerRig& plant() { return rig_; }

 private:
  plant::RollerRig rig_;
  plant::RigInputs in_;
  plant::RigSensors sensors_;
  bool fresh_ = false;
};

}  // namespace matbench::core
