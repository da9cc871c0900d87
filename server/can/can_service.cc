#include "server/can/can_service.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <iostream>

#include "server/can/unix_bus.h"

namespace matbench::can {

namespace {
std::string log_path(const std::string& dir, std::int64_t id) { return dir + "/run-" + std::to_string(id) + ".can.log"; }
}  // namespace

CanRigService::CanRigService(const std::string& spec, const std::string& rig_config)
    : bus_(spec.rfind("can:", 0) == 0 ? spec.substr(4) : spec),
      cfg_(rig_config.empty() ? RigLinkConfig{} : load_rig_link_config(rig_config)) {
  if (bus_.empty()) throw std::runtime_error("--rig can: needs an interface or unix:PATH");
  if (cfg_.bus.empty()) cfg_.bus = bus_;
  board_ = std::make_shared<LinkBoard>(cfg_, bus_);
  open_transport(bus_);  // reachable now (throws with the errno text otherwise)
}

std::unique_ptr<core::Rig> CanRigService::make() {
  auto rig = std::make_unique<CanRig>(cfg_, open_transport(bus_));
  rig->set_board(board_);
  if (!log_dir_.empty() && next_run_ > 0) rig->set_traffic_log(log_path(log_dir_, next_run_));
  const bool first = first_;
  first_ = false;
  try {
    rig->connect(5.0);
  } catch (const std::exception& e) {
    if (!first) throw;
    std::cerr << "matbench serve: CAN rig not configured yet: " << e.what() << "\n";
  }
  return rig;
}

void CanRigService::set_log_dir(const std::string& dir) {
  std::filesystem::create_directories(dir);
  log_dir_ = dir;
}

std::optional<std::string> CanRigService::traffic_log_file(std::int64_t run_id) const {
  if (log_dir_.empty()) return std::nullopt;
  std::string path = log_path(log_dir_, run_id);
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return std::nullopt;
  return path;
}

void CanRigService::prepare(core::RunConfig& cfg, std::int64_t run_id) {
  next_run_ = run_id;
  apply_geometry(cfg_, cfg.rig);
  cfg.period_s = cfg_.period_s;
  cfg.safety.max_feedback_age_s =
      std::max(cfg.safety.max_feedback_age_s, (cfg_.feedback_timeout_periods + 1) * cfg_.period_s);
}

void CanRigService::probe(const core::RunConfig& cfg) const {
  auto [a, b] = socketpair_bus();
  CanRig rig(cfg_, std::move(a));
  core::Run run(cfg, rig);
}

}  // namespace matbench::can
