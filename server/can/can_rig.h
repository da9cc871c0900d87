#pragma once
// Adapter: the bench's drives over CAN behind core::Rig, so core::Run is the same loop as on the
// simulated rig. It owns the transport and the I/O-free CANopen master (master.h):
//   read():  drains the frames received since the last period into the master (TPDOs,
//            heartbeats, EMCY, error frames) and converts units (rpm -> rad/s, per-mille -> N*m)
//   write(): keeps the command (roller rpm -> roller motor rpm by the gear ratio; the wheel's
//            speed band rad/s -> rpm of the motor, sent with wheel.speed_band_object)
//   sync():  the master's cycle: RPDOs then SYNC, sent at once (a full queue drops and counts)
// Any link fault (master.h) reads as drive_fault, so the Run's safety supervisor faults the run
// with torque zero; the master meanwhile sends only the safe state. No scenarios: a sequence
// with set_adhesion is refused by the Run, naming the step.
#include <nlohmann/json.hpp>

#include <functional>
#include <mutex>
#include <memory>
#include <string>

#include "server/can/master.h"
#include "server/can/traffic_log.h"
#include "server/can/transport.h"
#include "plant/rig.h"
#include "server/core/rig_interface.h"

namespace matbench::can {

//! What GET /status shows of the link, shared between the loop thread (writes a plain
//! snapshot, try_lock: never waits) and HTTP threads (read it as JSON).
class LinkBoard {
 public:
  struct Node {
    std::uint8_t id = 0;
    canopen::NmtState nmt = canopen::NmtState::unknown;
    cia402::State cia402 = cia402::State::unknown;
    bool heartbeat_timed_out = false;
    double tpdo_age_ms = -1;       //!< < 0: none received
    double heartbeat_age_ms = -1;  //!< [ms] since its last heartbeat (or its watch began); < 0: none
  };
  struct Snapshot {
    bool valid = false;
    Master::Phase phase = Master::Phase::idle;
    BusState bus = BusState::active;
    Node nodes[3];
    double frames_per_s = 0;
    std::uint64_t cycles = 0, tx = 0, rx = 0, tx_dropped = 0;
    std::uint64_t error_frames = 0;
    std::uint8_t tx_errors = 0, rx_errors = 0;  //!< controller error counters (last error frame)
    bool link_up = true;
    FaultInfo fault;
    bool have_emcy = false;
    canopen::Emcy emcy;
  };
  explicit LinkBoard(RigLinkConfig cfg, std::string bus) : cfg_(std::move(cfg)), bus_(std::move(bus)) {}
  void publish(const Snapshot& s);
  nlohmann::json json() const;

 private:
  RigLinkConfig cfg_;
  std::string bus_;
  mutable std::mutex m_;
  Snapshot snap_;
};

class CanRig final : public core::Rig {
 public:
  //! Monotonic time [ns]; empty = CLOCK_MONOTONIC.
  using Clock = std::function<TimeNs()>;
  CanRig(const RigLinkConfig& cfg, std::unique_ptr<Transport> transport, Clock clock = {});

  //! Start-up configuration (SDO) and NMT start; blocks up to timeout_s, calling `pump` (may be
  //! empty: an in-process emulator's turn) and sleeping ~1 ms between polls when no pump is
  //! given. Throws std::runtime_error with the node, object and abort code on failure.
  void connect(double timeout_s, const std::function<void()>& pump = {});

  std::string kind() const override { return "can"; }
  core::Feedback read() override;
  void write(const core::Command& cmd) override;
  void sync(double dt) override;
  void safe_stop() override;
  bool set_adhesion(bool, std::shared_ptr<const plant::AdhesionCurve>) override { return false; }
  bool set_normal_force(double) override { return false; }
  bool supports_scenarios() const override { return false; }

  const Master& master() const { return master_; }
  Transport& transport() { return *transport_; }
  //! "wheel (node 1): EMCY 0x2310 ..." or "".
  std::string fault_detail() const override { return master_.fault_text(); }
  //! Master status plus transport counters and frames/s.
  nlohmann::json link_status() const;
  //! Record every frame sent and received from now on in `candump -L` format at `path`.
  void set_traffic_log(const std::string& path) { log_ = std::make_unique<TrafficLog>(path, transport_->name()); }
  //! Publish the link's state to `board` every 100 periods (and on a fault).
  void set_board(std::shared_ptr<LinkBoard> board) { board_ = std::move(board); }

 private:
  TimeNs now() const;
  void flush();
  void drain(TimeNs t);

  Master master_;
  std::unique_ptr<Transport> transport_;
  Clock clock_;
  Setpoints sp_;
  std::uint64_t last_wheel_count_ = 0;
  double roller_gear_;
  // frames/s over the last second
  TimeNs rate_t0_ = 0;
  std::uint64_t rate_frames0_ = 0;
  double frames_per_s_ = 0;
  std::shared_ptr<LinkBoard> board_;
  std::unique_ptr<TrafficLog> log_;
  std::uint64_t reads_ = 0;
  void publish();
};

//! The run's controller geometry from the rig configuration (radii, gear ratios, rated torque).
void apply_geometry(const RigLinkConfig& cfg, plant::RigConfig& rig);

}  // namespace matbench::can
