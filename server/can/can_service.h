#pragma once
// The CAN rig as `matbench serve --rig can:IFACE|can:unix:PATH` uses it: checks the bus once at
// start, makes a freshly configured CanRig per run (SDO start-up each time, so a drive left in
// fault or reset since the last run is configured again), validates a run against a CAN rig
// (set_adhesion refused) and publishes the link's state for GET /status.
#include <nlohmann/json.hpp>

#include <memory>
#include <optional>
#include <string>

#include "server/can/can_rig.h"
#include "server/core/run.h"

namespace matbench::can {

class CanRigService {
 public:
  //! `spec` is the --rig value ("can:..."), `rig_config` a file or "". Loads the configuration
  //! and connects to the bus once (throws std::runtime_error / ParamError naming the problem).
  CanRigService(const std::string& spec, const std::string& rig_config);
  //! A connected CanRig. The first call (the runner's idle rig) does not throw: when start-up
  //! fails it returns an unconnected rig and prints why; later calls throw (the run fails to
  //! start with the node, object and abort code as its reason).
  std::unique_ptr<core::Rig> make();
  //! The run's controller geometry (radii, gear ratios, rated torques), period and feedback-age
  //! limit from the rig configuration: the link's freshness limit is feedback_timeout_periods,
  //! enforced per drive by the master, and the supervisor's must not be tighter.
  //! With a log directory, the run's traffic is recorded as DIR/run-<id>.can.log.
  void prepare(core::RunConfig& cfg, std::int64_t run_id);
  //! Record each run's traffic in `dir` (created).
  void set_log_dir(const std::string& dir);
  //! The file of a run's traffic log, or nullopt when it has none (read it as a stream: a
  //! long realtime run's log is large).
  std::optional<std::string> traffic_log_file(std::int64_t run_id) const;
  //! Builds a Run on an offline CAN rig: throws ParamError like the run would (set_adhesion).
  void probe(const core::RunConfig& cfg) const;
  nlohmann::json link_status() const { return board_->json(); }
  const RigLinkConfig& config() const { return cfg_; }

 private:
  std::string bus_;  // without "can:"
  RigLinkConfig cfg_;
  std::shared_ptr<LinkBoard> board_;
  bool first_ = true;
  std::string log_dir_;
  std::int64_t next_run_ = 0;
};

}  // namespace matbench::can
