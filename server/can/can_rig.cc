#include "server/can/can_rig.h"

#include "server/can/eds.h"

#include <time.h>

#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <thread>

namespace matbench::can {

namespace {
TimeNs monotonic_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<TimeNs>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}
constexpr double kRpmToRadS = 2 * M_PI / 60;
}  // namespace

void apply_geometry(const RigLinkConfig& cfg, plant::RigConfig& rig) {
  rig.r_W = cfg.wheel.radius_m;
  rig.Rg_W = cfg.wheel.gear_ratio;
  rig.T_rated_W = cfg.wheel.rated_torque_Nm;
  rig.r_R = cfg.roller.radius_m;
  rig.Rg_R = cfg.roller.gear_ratio;
  rig.T_rated_R = cfg.roller.rated_torque_Nm;
}

CanRig::CanRig(const RigLinkConfig& cfg, std::unique_ptr<Transport> transport, Clock clock)
    : master_(cfg), transport_(std::move(transport)), clock_(std::move(clock)), roller_gear_(cfg.roller.gear_ratio) {
  // Only what the master consumes: NMT-free ids it listens to, and every error class.
  const can_filter filters[] = {
      {0x080, 0x780},  // EMCY 0x081..0x0FF (and SYNC, ignored)
      {0x180, 0x780},  // TPDO1
      {0x280, 0x780},  // TPDO2
      {0x580, 0x780},  // SDO responses
      {0x700, 0x780},  // heartbeats
  };
  transport_->set_filters(filters, CAN_ERR_MASK);
}

TimeNs CanRig::now() const { return clock_ ? clock_() : monotonic_ns(); }

void CanRig::drain(TimeNs t) {
  Frame f;
  std::int64_t rx_ns = 0;
  while (transport_->receive(f, rx_ns)) {
    if (log_) log_->add(f);
    master_.on_frame(f, t);
  }
  master_.on_time(t);
  if (!transport_->link_up()) master_.link_lost(master_.cycles());
}

void CanRig::flush() {
  Frame f;
  while (master_.pop_tx(f)) {
    if (log_) log_->add(f);
    transport_->send(f);  // dropped frames are counted by the transport
  }
}

void CanRig::connect(double timeout_s, const std::function<void()>& pump) {
  // Before the first SDO: every object the master will use exists in the drives' EDS files.
  const RigLinkConfig& c = master_.config();
  if (!c.wheel.eds.empty())
    check_eds_file(c.wheel.eds, c.wheel.profile, "CAN start-up: wheel (node " + std::to_string(c.wheel.node) + ")",
                   c.wheel.max_motor_speed_rpm != 0, c.wheel.speed_band_object,
                   writes_pdos(c.wheel.pdo_mapping), c.wheel.pdo_mapping != PdoMapping::off);
  if (!c.roller.eds.empty())
    check_eds_file(c.roller.eds, c.roller.profile, "CAN start-up: roller (node " + std::to_string(c.roller.node) + ")", false,
                   0, writes_pdos(c.roller.pdo_mapping), c.roller.pdo_mapping != PdoMapping::off);
  const TimeNs t0 = now();
  master_.start(t0);
  flush();
  while (master_.phase() == Master::Phase::configuring) {
    if (pump) pump();
    else std::this_thread::sleep_for(std::chrono::microseconds(500));
    const TimeNs t = now();
    drain(t);
    flush();
    if (!transport_->link_up()) throw std::runtime_error("CAN start-up: the bus closed (" + transport_->name() + ")");
    if (static_cast<double>(t - t0) * 1e-9 > timeout_s) {
      char limit[32];
      std::snprintf(limit, sizeof limit, "%g", timeout_s);
      const std::string at = master_.pending();
      throw std::runtime_error("CAN start-up did not finish within " + std::string(limit) + " s" +
                               (at.empty() ? std::string() : "; waiting for " + at));
    }
  }
  if (board_) publish();  // GET /status and the live `link` event show the configured nodes before a run
  if (master_.phase() == Master::Phase::failed) throw std::runtime_error("CAN start-up: " + master_.error());
  rate_t0_ = now();
}

core::Feedback CanRig::read() {
  const TimeNs t = now();
  drain(t);
  master_.check_feedback();
  core::Feedback fb;
  const DriveFeedback& w = master_.wheel();
  const DriveFeedback& r = master_.roller();
  fb.fresh = w.count != last_wheel_count_;
  last_wheel_count_ = w.count;
  // Age in SYNC periods, the link's own measure (master.h): the SYNCs sent since the one the
  // last wheel TPDO answered. Wall time since it arrived would also count a stall of this loop
  // (or of the whole host), during which no SYNC asked the drives for anything: the first read
  // after it would be stale before the drives had a period to answer, and the run would fault
  // `stale_feedback` ahead of the master's named TPDO timeout (feedback_timeout_periods).
  fb.age_s = w.seen ? static_cast<double>(master_.cycles() - w.rx_cycle) * master_.config().period_s : 0.0;
  fb.wheel_enabled = w.state == cia402::State::operation_enabled;
  fb.roller_enabled = r.state == cia402::State::operation_enabled;
  fb.drive_fault = master_.faulted();
  fb.wheel_speed_rad_s = w.speed_rpm * kRpmToRadS;
  fb.roller_speed_rad_s = r.speed_rpm * kRpmToRadS;
  fb.wheel_torque_est_Nm = w.torque_Nm;
  // Statusword bit 11 (internal limit active): the drive holds 0x6080 max motor speed.
  fb.speed_limited = (w.statusword & cia402::sw::internal_limit_active) != 0;
  fb.mu_true = fb.mu_peak = fb.v_peak = fb.wetness = std::nan("");  // no ground truth on hardware
  // frames/s, once a second
  const std::uint64_t frames = transport_->stats().rx + transport_->stats().tx;
  if (t - rate_t0_ >= 1'000'000'000) {
    frames_per_s_ = static_cast<double>(frames - rate_frames0_) / (static_cast<double>(t - rate_t0_) * 1e-9);
    rate_t0_ = t;
    rate_frames0_ = frames;
  }
  if (board_ && (++reads_ % 100 == 0 || fb.drive_fault)) publish();
  return fb;
}

void CanRig::publish() {
  LinkBoard::Snapshot s;
  s.valid = true;
  s.phase = master_.phase();
  s.bus = master_.bus_state();
  const RigLinkConfig& c = master_.config();
  const TimeNs t = now();
  const std::uint8_t ids[3] = {c.wheel.node, c.roller.node, c.spray_node};
  for (int i = 0; i < 3; ++i) {
    s.nodes[i].id = ids[i];
    s.nodes[i].nmt = master_.nmt(ids[i]);
    s.nodes[i].heartbeat_timed_out = master_.heartbeat_timed_out(ids[i]);
    const TimeNs hb = master_.heartbeat_last_seen(ids[i]);
    s.nodes[i].heartbeat_age_ms = hb > 0 ? static_cast<double>(t - hb) * 1e-6 : -1;
  }
  const DriveFeedback* d[2] = {&master_.wheel(), &master_.roller()};
  for (int i = 0; i < 2; ++i) {
    s.nodes[i].cia402 = d[i]->state;
    s.nodes[i].tpdo_age_ms = d[i]->seen ? static_cast<double>(t - d[i]->rx_time) * 1e-6 : -1;
  }
  s.frames_per_s = frames_per_s_;
  s.cycles = master_.cycles();
  const TransportStats st = transport_->stats();
  s.tx = st.tx;
  s.rx = st.rx;
  s.tx_dropped = st.tx_dropped;
  s.error_frames = master_.error_frames();
  s.tx_errors = master_.tx_error_counter();
  s.rx_errors = master_.rx_error_counter();
  s.link_up = transport_->link_up();
  s.fault = master_.fault();
  if (const auto* e = master_.last_emcy()) {
    s.have_emcy = true;
    s.emcy = *e;
  }
  board_->publish(s);
}

void LinkBoard::publish(const Snapshot& s) {
  std::unique_lock lk(m_, std::try_to_lock);  // never wait in the loop: a busy reader skips one
  if (lk.owns_lock()) snap_ = s;
}

nlohmann::json LinkBoard::json() const {
  Snapshot s;
  {
    std::lock_guard lk(m_);
    s = snap_;
  }
  using nlohmann::json;
  json out = {{"bus", bus_}, {"bitrate", cfg_.bitrate}, {"config", to_json(cfg_)}};
  if (!s.valid) {
    out["state"] = "not connected";
    return out;
  }
  static const char* phases[] = {"idle", "configuring", "running", "failed"};
  out["state"] = phases[static_cast<int>(s.phase)];
  out["bus_state"] = bus_state_name(s.bus);
  out["link_up"] = s.link_up;
  out["frames_per_s"] = s.frames_per_s;
  out["cycles"] = s.cycles;
  out["tx"] = s.tx;
  out["rx"] = s.rx;
  out["tx_dropped"] = s.tx_dropped;
  out["error_frames"] = s.error_frames;
  out["error_counters"] = {{"tx", s.tx_errors}, {"rx", s.rx_errors}};
  const char* names[] = {"wheel", "roller", "spray"};
  json nodes = json::array();
  for (int i = 0; i < 3; ++i) {
    json n = {{"name", names[i]}, {"node", s.nodes[i].id}, {"nmt", canopen::nmt_state_name(s.nodes[i].nmt)},
              {"heartbeat_timed_out", s.nodes[i].heartbeat_timed_out},
              {"heartbeat_age_ms", s.nodes[i].heartbeat_age_ms < 0 ? json(nullptr) : json(s.nodes[i].heartbeat_age_ms)}};
    if (i < 2) {
      n["cia402"] = cia402::state_name(s.nodes[i].cia402);
      n["tpdo_age_ms"] = s.nodes[i].tpdo_age_ms < 0 ? json(nullptr) : json(s.nodes[i].tpdo_age_ms);
    }
    nodes.push_back(n);
  }
  out["nodes"] = nodes;
  out["last_emcy"] = s.have_emcy ? json(s.emcy.describe() + " from node " + std::to_string(s.emcy.node)) : json(nullptr);
  out["fault"] = s.fault.kind == LinkFault::none
                     ? json(nullptr)
                     : json({{"reason", link_fault_name(s.fault.kind)}, {"node", s.fault.node},
                             {"text", describe_fault(s.fault, cfg_)}});
  return out;
}

void CanRig::write(const core::Command& cmd) {
  sp_.wheel_enable = cmd.wheel_enable;
  sp_.wheel_torque_Nm = cmd.wheel_enable && std::isfinite(cmd.wheel_torque_Nm) ? cmd.wheel_torque_Nm : 0.0;
  sp_.roller_enable = cmd.roller_enable;
  sp_.roller_motor_rpm = std::isfinite(cmd.roller_speed_rpm) ? cmd.roller_speed_rpm * roller_gear_ : 0.0;
  sp_.spray_on = cmd.spray_on;
  // The supervisor's speed band (motor side, rad/s) in rpm of the motor; the master sends it in
  // RPDO1 only with wheel.speed_band_object (infinite stays infinite: saturated there).
  sp_.wheel_speed_min_rpm = cmd.wheel_speed_min_rad_s / kRpmToRadS;
  sp_.wheel_speed_max_rpm = cmd.wheel_speed_max_rad_s / kRpmToRadS;
}

void CanRig::sync(double /*dt*/) {
  master_.cycle(sp_, now());
  flush();
}

void CanRig::safe_stop() {
  sp_.wheel_enable = false;
  sp_.wheel_torque_Nm = 0;
  sp_.spray_on = false;
  master_.send_safe_state();
  flush();
}

nlohmann::json CanRig::link_status() const {
  nlohmann::json j = master_.status(now());
  const TransportStats s = transport_->stats();
  j["interface"] = transport_->name();
  j["link_up"] = transport_->link_up();
  j["frames_per_s"] = frames_per_s_;
  j["tx"] = s.tx;
  j["rx"] = s.rx;
  j["tx_dropped"] = s.tx_dropped;
  j["config"] = to_json(master_.config());
  return j;
}

}  // namespace matbench::can
