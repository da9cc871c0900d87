#include "server/core/run.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "control/filters.h"
#include "server/core/sim_rig.h"

namespace matbench::core {

const char* run_state_name(RunState s) {
  const auto i = static_cast<std::size_t>(s);
  return i < kRunStateNames.size() ? kRunStateNames[i] : "unknown";
}

const char* alarm_name(Alarm a) {
  switch (a) {
    case Alarm::none: return "none";
    case Alarm::abort_requested: return "abort_requested";
    case Alarm::estop: return "estop";
    case Alarm::stale_feedback: return "stale_feedback";
    case Alarm::non_finite: return "non_finite";
    case Alarm::overspeed: return "overspeed";
    case Alarm::overslip: return "overslip";
    case Alarm::overtorque: return "overtorque";
    case Alarm::drive_fault: return "drive_fault";
    case Alarm::arming_timeout: return "arming_timeout";
    case Alarm::recording_failed: return "recording_failed";
    case Alarm::torque_tracking: return "torque_tracking";
    case Alarm::encoder_implausible: return "encoder_implausible";
    case Alarm::slip_watchdog: return "slip_watchdog";
  }
  return "unknown";
}

const ParamTable<SafetyConfig>& SafetyConfig::table() {
  using C = SafetyConfig;
  static const ParamTable<C> t({
      {{"max_wheel_speed_rad_s", "rad/s", 130, 1, 500,
        "wheel motor overspeed trip, about 2x the rated 604.8 rpm (63 rad/s)"},
       &C::max_wheel_speed_rad_s},
      {{"max_slip_mps", "m/s", 3.0, 0.1, 10, "slip-velocity trip: 3x the largest set point in use"},
       &C::max_slip_mps},
      {{"max_torque_Nm", "N*m", 28.1, 0.1, 100, "torque command trip: wheel motor rated torque"},
       &C::max_torque_Nm},
      {{"max_feedback_age_s", "s", 0.005, 0.0005, 1, "feedback older than 5 periods is stale: fault"},
       &C::max_feedback_age_s},
      {{"stop_ramp_Nm_per_s", "N*m/s", 20, 0.1, 1000, "torque ramp-down on stop or abort: 0.5 s from 10 N*m"},
       &C::stop_ramp_Nm_per_s},
      {{"arming_timeout_s", "s", 15, 0.1, 600, "the roller must reach its speed within this"},
       &C::arming_timeout_s},
      {{"tail_record_s", "s", 0.5, 0, 5,
        "after an e-stop, abort or fault, recording goes on this long at zero torque, so the "
        "torque decay and the wheel's re-adhesion are in the record"},
       &C::tail_record_s},
      {{"max_speed_step_rad_s", "rad/s", 50, 1, 1000,
        "a speed reading may change by at most this in one period: the wheel cannot accelerate faster than "
        "(rated torque + the largest adhesion torque) / J_W, about 25 rad/s per ms; 2x that. On the random "
        "battery (5 seeds, 6000 runs) no reading stepped by 10 rad/s; 1000 turns the check off"},
       &C::max_speed_step_rad_s},
      {{"torque_tracking_Nm", "N*m", 1.0, 0.05, 30,
        "drive torque estimate off the command by more than this (plus torque_tracking_frac of it)..."},
       &C::torque_tracking_Nm},
      {{"torque_tracking_frac", "1", 0.2, 0, 1, "...plus this fraction of the command..."}, &C::torque_tracking_frac},
      {{"torque_tracking_s", "s", 0.05, 0.002, 1,
        "...for this long: the drive does not follow its command (saturated, lost phase). 50 periods; on the "
        "random battery (5 seeds, 6000 runs) not even 0.02 s tripped"},
       &C::torque_tracking_s},
      {{"slip_watchdog_mps", "m/s", 1.5, 0.05, 10,
        "slip watchdog (WSP safety timer) limit: 1.5x the constant-slip set point, 2x the highest "
        "peak slip the rig shows (0.8 m/s), so tracking never stays above it"},
       &C::slip_watchdog_mps},
      {{"slip_watchdog_s", "s", 2.0, 0.01, 600,
        "slip watchdog time: |slip| above the limit for longer than this cuts the torque (run "
        "faulted, slip_watchdog); 2 s is twice the longest recovery a MAT strategy may take"},
       &C::slip_watchdog_s},
      {{"drive_slip_band_mps", "m/s", 2.0, 0, 10,
        "the wheel drive's torque-mode speed band, sent with every torque command: the roller's "
        "surface speed +- this; beyond it the drive's own speed loop takes over within ~2 ms, "
        "where the host sees a runaway ~5 ms late (10 ms encoder window). Between the watchdog's "
        "1.5 m/s (which still times a held slip) and the 3 m/s trip; 0 = no band"},
       &C::drive_slip_band_mps},
      {{"drive_speed_limit_rad_s", "rad/s", 120, 1, 500,
        "the band never reaches beyond this wheel motor speed: 10 rad/s under the overspeed trip, "
        "the limiter's overshoot after a sudden loss of adhesion at full torque"},
       &C::drive_speed_limit_rad_s},
      {{"drive_runaway_mps", "m/s", 0.05, 0, 2,
        "runaway edge of the drive's band: while slip control is engaged, the band's side in the "
        "slip's direction comes in to (1 + drive_runaway_rel) |v*_slip| + |T''|/g + this, g the "
        "drive's speed-limit gain at the wheel surface (rig speed_limit_gain_Nms_per_rad), so the "
        "drive never limits the torque command near the reference but catches a runaway past a "
        "sharp peak within ~2 ms instead of at roller + drive_slip_band_mps (battery seeds 1-5: "
        "slip-bound violations 120 -> 42 runs, phases < 0.97 262 -> 246; README \"Safety\"); 0 = off"},
       &C::drive_runaway_mps},
      {{"drive_runaway_rel", "-", 1.0, 0, 10,
        "runaway edge: the share of |v*_slip| it lies beyond the reference (1: twice the reference "
        "plus the torque's headroom; 0.5 and 2 measured, README \"Safety\")"},
       &C::drive_runaway_rel},
  });
  return t;
}

struct Run::Impl {
  Impl(const RunConfig& cfg, Rig& r, bool validate_only)
      : rig(r),
        slip(make_slip_config(cfg), control::make_strategy(cfg.strategy, cfg.params, cfg.seed,
                                                            cfg.extras)),
        phases(cfg.sequence.phases()),
        metrics(phases),
        dry(std::make_shared<const plant::AdhesionCurve>(cfg.sequence.dry)),
        wet(std::make_shared<const plant::AdhesionCurve>(cfg.sequence.wet)) {
    // Every curve the sequence will switch to, built now (validation, table knots, peak search)
    // so that the period only hands a pointer to the rig.
    step_curves.resize(cfg.sequence.steps.size());
    for (std::size_t i = 0; i < cfg.sequence.steps.size(); ++i)
      if (const auto* a = std::get_if<SetAdhesion>(&cfg.sequence.steps[i].action))
        step_curves[i] = std::make_shared<const plant::AdhesionCurve>(a->model);
    // Room for every recorded period: the sequence plus the longest stop ramp, at the shortest
    // period the real-time runner passes (0.5 x nominal).
    const double stop_s = cfg.rig.T_rated_W / cfg.safety.stop_ramp_Nm_per_s + 1.0;
    if (!validate_only) metrics.reserve(static_cast<std::size_t>((cfg.sequence.duration_s + stop_s) / (0.5 * cfg.period_s)) + 16);
  }

  static control::SlipControlConfig make_slip_config(const RunConfig& cfg) {
    control::SlipControlConfig c;
    for (const auto& [name, v] : cfg.params) c.set(name, v);
    // The controller's nominal copies of the rig geometry (from the configured rig, not the
    // plant's state) and the test's spring load.
    c.r_W = cfg.rig.r_W;
    c.Rg_W = cfg.rig.Rg_W;
    c.r_R = cfg.rig.r_R;
    c.Rg_R = cfg.rig.Rg_R;
    c.torque_limit_Nm = std::min(cfg.rig.T_rated_W, cfg.safety.max_torque_Nm);
    c.dob.r_W = cfg.rig.r_W;
    c.dob.Rg_W = cfg.rig.Rg_W;
    c.dob.normal_force_N = cfg.sequence.normal_force_N;
    c.validate();
    return c;
  }

  Rig& rig;
  control::SlipController slip;
  std::vector<Phase> phases;
  MetricsRecorder metrics;
  std::shared_ptr<const plant::AdhesionCurve> dry, wet;                // the sequence's curves
  std::vector<std::shared_ptr<const plant::AdhesionCurve>> step_curves;  // per set_adhesion step

  std::size_t next_step = 0;  // index of the next sequence step to apply
  int phase = -1;
  control::RateLimiter torque_ref;
  double torque_target = 0, torque_rate = 5;
  bool spray = false;
  double roller_rpm = 60;
  double arming_elapsed = 0, arming_settled = 0;
  double stale_time = 0;
  double tracking_time = 0;        // how long the drive's torque has been off its command
  double last_cmd_Nm = 0;          // the command written last period (the estimate lags it)
  double last_wheel = kNaN, last_roller = kNaN;  // last speed readings
  std::uint32_t last_frame = 0;
  double slip_over_s = 0;  // [s] time |slip| has been above the slip watchdog limit
  double activation_t = kNaN;
  std::int64_t t_ns = 0;  // sequence time [ns]
  bool abort_req = false, estop_req = false;
  Alarm fault_req = Alarm::none;  // request_fault(): ramp down, end faulted
  bool started = false;           // the sequence clock has run (the post-stop tail keeps it going)
  Command cmd;
};

Run::Run(const RunConfig& cfg, Rig& rig, bool validate_only) : cfg_(cfg) {
  if (!(cfg_.period_s >= 1e-4 && cfg_.period_s <= 0.1)) {
    throw ParamError("period_s", "period_s = " + format_number(cfg_.period_s) + " must be in [0.0001, 0.1] s");
  }
  cfg_.rig.validate();
  if (cfg_.rig.substep_s > cfg_.period_s) {
    throw ParamError("rig.substep_s", "rig.substep_s = " + format_number(cfg_.rig.substep_s) +
                                          " s must not exceed the control period " + format_number(cfg_.period_s) + " s");
  }
  SafetyConfig::table().validate(cfg_.safety, "safety.");
  if (!rig.supports_scenarios()) {
    for (std::size_t i = 0; i < cfg_.sequence.steps.size(); ++i)
      if (std::holds_alternative<SetAdhesion>(cfg_.sequence.steps[i].action) ||
          std::holds_alternative<InjectFault>(cfg_.sequence.steps[i].action))
        throw ParamError("sequence.steps[" + std::to_string(i) + "].action",
                         std::string(std::holds_alternative<SetAdhesion>(cfg_.sequence.steps[i].action)
                                         ? "set_adhesion"
                                         : "fault") +
                             " needs the simulated rig; this rig is '" + rig.kind() + "'");
  }
  try {
    impl_ = std::make_unique<Impl>(cfg_, rig, validate_only);
  } catch (const ParamError& e) {
    if (e.field() == "strategy") throw;
    std::string what = e.what();
    if (what.find("unknown parameter") != std::string::npos) {  // name the valid ones
      std::string known;
      if (const auto* info = control::find_strategy(cfg_.strategy))
        for (const auto& p : info->params) known += (known.empty() ? "" : ", ") + std::string(p.name);
      known += "; slip block: ";
      bool first = true;
      for (const auto& t : {control::SlipControlConfig::table().specs(), control::DisturbanceObserverConfig::table().specs()})
        for (const auto& p : t) known += (std::exchange(first, false) ? "" : ", ") + std::string(p.name);
      what += " (known: " + known + "; see 'matbench strategies " + cfg_.strategy + "')";
    }
    throw ParamError("params." + e.field(), what.rfind(e.field(), 0) == 0
                                                ? "params." + what
                                                : "params." + e.field() + ": " + what);
  }
  impl_->roller_rpm = cfg_.sequence.roller_speed_rpm;
}

Run::~Run() = default;

void Run::request_abort() { impl_->abort_req = true; }
void Run::request_estop() { impl_->estop_req = true; }
void Run::request_fault(Alarm why) {
  if (impl_->fault_req == Alarm::none) impl_->fault_req = why;
}

const std::string& Run::phase() const {
  static const std::string none;
  return impl_->phase >= 0 ? impl_->phases[static_cast<std::size_t>(impl_->phase)].name : none;
}

double Run::slip_activation_time() const { return impl_->activation_t; }

std::vector<PhaseMetrics> Run::metrics() const { return impl_->metrics.compute(impl_->activation_t); }

namespace {
// The wheel drive's speed band for this period (SafetyConfig::drive_slip_band_mps): the measured
// roller surface speed +- the band, as wheel motor speed, within +-drive_speed_limit_rad_s.
// While slip control is engaged (co.active) the side in the slip's direction (co.direction)
// comes in to the runaway edge: (1 + drive_runaway_rel) |v*_slip| + drive_runaway_mps plus the
// headroom |T''| / g the drive's proportional speed limit (torque <= g x distance below the
// edge) needs to pass the commanded torque T'' untouched at up to that distance.
void set_speed_band(Command& c, const control::SlipControlOutput& co, const SafetyConfig& s,
                    const plant::RigConfig& rig) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  c.wheel_speed_min_rad_s = -kInf;
  c.wheel_speed_max_rad_s = kInf;
  if (!(s.drive_slip_band_mps > 0) || !std::isfinite(co.v_roller)) return;
  const double to_motor = rig.Rg_W / rig.r_W;  // [rad/s per m/s]
  const double lim = s.drive_speed_limit_rad_s;
  double above = s.drive_slip_band_mps, below = s.drive_slip_band_mps;  // [m/s] of slip
  const double g = rig.speed_limit_gain_Nms_per_rad * to_motor;      // [N*m per m/s of slip]
  const double ref = co.direction * co.v_slip_ref;                     // [m/s], >= 0 in the slip's direction
  if (s.drive_runaway_mps > 0 && co.active && g > 0 && std::isfinite(ref) && std::isfinite(c.wheel_torque_Nm)) {
    const double edge = (1 + s.drive_runaway_rel) * std::max(ref, 0.0) + std::abs(c.wheel_torque_Nm) / g +
                        s.drive_runaway_mps;
    double& side = co.direction > 0 ? above : below;  // the slip's side of the band
    side = std::min(side, edge);
  }
  c.wheel_speed_max_rad_s = std::clamp((co.v_roller + above) * to_motor, -lim, lim);
  c.wheel_speed_min_rad_s = std::clamp((co.v_roller - below) * to_motor, -lim, lim);
}
}  // namespace

const Sample& Run::step(double dt, StepEvents* events) {
  Impl& m = *impl_;
  StepEvents ev;
  const RunState before = state_;
  const int phase_before = m.phase;
  if (!(dt > 0) || !std::isfinite(dt)) dt = cfg_.period_s;

  // 1. read feedback
  const Feedback fb = m.rig.read();

  if (state_ == RunState::idle) {
    // Arm: test conditions onto the rig, roller speed loop on, wheel drive enabled at zero torque.
    if (m.rig.supports_scenarios()) {
      m.rig.set_normal_force(cfg_.sequence.normal_force_N);
      m.rig.set_adhesion(false, m.dry);
      m.rig.set_adhesion(true, m.wet);
    }
    m.slip.reset();
    state_ = RunState::arming;
  }

  // 2. sequence
  if (state_ == RunState::arming) {
    m.arming_elapsed += dt;
    const double target = m.roller_rpm * 2 * M_PI / 60 * cfg_.rig.Rg_R;  // motor rad/s
    // A period without fresh feedback holds the settle timer (a late frame is not the roller
    // leaving its speed; stale feedback is the supervisor's to judge); a fresh off-speed one
    // restarts it.
    const bool at_speed = std::abs(fb.roller_speed_rad_s - target) <= 0.02 * std::max(target, 1.0);
    if (fb.fresh) m.arming_settled = at_speed ? m.arming_settled + dt : 0;
    if (m.arming_settled >= 0.5) {
      state_ = RunState::running;
      t_ = 0;
      m.t_ns = 0;
    } else if (m.arming_elapsed > cfg_.safety.arming_timeout_s) {
      state_ = RunState::faulted;
      alarm_ = Alarm::arming_timeout;
    }
  }
  if (state_ == RunState::running) {
    const auto& steps = cfg_.sequence.steps;
    while (m.next_step < steps.size() && steps[m.next_step].at_s <= t_ + 1e-9) {
      const Step& st = steps[m.next_step];
      std::visit(
          [&](const auto& a) {
            using T = std::decay_t<decltype(a)>;
            if constexpr (std::is_same_v<T, TorqueRamp>) {
              m.torque_target = a.target_Nm;
              m.torque_rate = a.rate_Nm_per_s;
            } else if constexpr (std::is_same_v<T, Spray>) {
              m.spray = a.on;
            } else if constexpr (std::is_same_v<T, SetAdhesion>) {
              m.rig.set_adhesion(a.wet, m.step_curves[m.next_step]);
            } else if constexpr (std::is_same_v<T, RollerSpeed>) {
              m.roller_rpm = a.rpm;
            } else {
              m.rig.inject_fault(a.kind, a.duration_s);
            }
          },
          st.action);
      if (!st.phase.empty()) ++m.phase;
      ++m.next_step;
    }
    if (m.fault_req != Alarm::none) {
      state_ = RunState::stopping;
      alarm_ = m.fault_req;
    } else if (m.abort_req) {
      state_ = RunState::stopping;
      alarm_ = Alarm::abort_requested;
    } else if (t_ >= cfg_.sequence.duration_s - 1e-9) {
      state_ = RunState::stopping;
    }
  }
  if (state_ == RunState::arming && m.fault_req != Alarm::none) {
    state_ = RunState::faulted;
    alarm_ = m.fault_req;
  } else if (state_ == RunState::arming && m.abort_req) {
    state_ = RunState::aborted;
    alarm_ = Alarm::abort_requested;
  } else if (state_ == RunState::stopping && m.fault_req != Alarm::none && alarm_ == Alarm::none) {
    alarm_ = m.fault_req;  // a fault while already stopping at the end of the sequence
  }
  if (state_ == RunState::stopping) {
    m.torque_target = 0;
    m.torque_rate = cfg_.safety.stop_ramp_Nm_per_s;
  }
  if (m.estop_req && !is_final(state_)) {
    state_ = RunState::aborted;
    alarm_ = Alarm::estop;
  }
  const double t_ref = m.torque_ref.step(state_ == RunState::running || state_ == RunState::stopping
                                             ? m.torque_target
                                             : 0.0,
                                         m.torque_rate, dt);

  // 3. slip control and strategy
  control::SlipControlInput ci;
  ci.dt = dt;
  ci.torque_ref = t_ref;
  ci.wheel_speed_rad_s = fb.wheel_speed_rad_s;
  ci.roller_speed_rad_s = fb.roller_speed_rad_s;
  ci.torque_est = fb.wheel_torque_est_Nm;
  const control::SlipControlOutput co = m.slip.step(ci);
  if (co.active && state_ == RunState::running && !std::isfinite(m.activation_t)) m.activation_t = t_;

  // 4. safety supervisor
  if (!is_final(state_)) {
    // A report whose counter did not advance is the old one again (a frozen drive frame).
    const bool repeated = fb.frame != 0 && fb.frame == m.last_frame;
    m.last_frame = fb.frame;
    m.stale_time = fb.fresh && !repeated ? 0 : m.stale_time + dt;
    // The drive follows its torque command within its loop's lag; persistently off it is a
    // fault (saturated or failing drive). Checked against last period's command (the estimate
    // lags) while the drive is commanded.
    const bool driven = state_ == RunState::running || state_ == RunState::stopping;
    const double off = std::abs(fb.wheel_torque_est_Nm - m.last_cmd_Nm);
    // While the drive's speed band limits it, the torque is off its command by design.
    m.tracking_time = driven && !fb.speed_limited && std::isfinite(off) &&
                              off > cfg_.safety.torque_tracking_Nm + cfg_.safety.torque_tracking_frac * std::abs(m.last_cmd_Nm)
                          ? m.tracking_time + dt
                          : 0;
    // Speed readings jumping further in one period than the wheel can accelerate (checked while
    // the sequence drives the rig; arming spins the roller up from rest).
    const bool jump = driven && (std::isfinite(m.last_wheel) &&
                       std::abs(fb.wheel_speed_rad_s - m.last_wheel) > cfg_.safety.max_speed_step_rad_s ||
                       (std::isfinite(m.last_roller) &&
                        std::abs(fb.roller_speed_rad_s - m.last_roller) > cfg_.safety.max_speed_step_rad_s));
    if (fb.fresh && !repeated) {
      m.last_wheel = fb.wheel_speed_rad_s;
      m.last_roller = fb.roller_speed_rad_s;
    }
    Alarm a = Alarm::none;
    if (fb.drive_fault)
      a = Alarm::drive_fault;
    else if (m.stale_time > cfg_.safety.max_feedback_age_s || fb.age_s > cfg_.safety.max_feedback_age_s)
      a = Alarm::stale_feedback;
    else if (!std::isfinite(fb.wheel_speed_rad_s) || !std::isfinite(fb.roller_speed_rad_s) ||
             !std::isfinite(fb.wheel_torque_est_Nm) || !std::isfinite(co.torque_cmd))
      a = Alarm::non_finite;
    else if (std::abs(fb.wheel_speed_rad_s) > cfg_.safety.max_wheel_speed_rad_s)
      a = Alarm::overspeed;
    else if (state_ != RunState::arming && std::abs(co.v_slip) > cfg_.safety.max_slip_mps)
      a = Alarm::overslip;
    else if (std::abs(co.torque_cmd) > cfg_.safety.max_torque_Nm + 1e-9)
      a = Alarm::overtorque;
    else if (jump && fb.fresh && !repeated)
      a = Alarm::encoder_implausible;
    else if (m.tracking_time > cfg_.safety.torque_tracking_s)
      a = Alarm::torque_tracking;
    // Slip watchdog (WSP safety timer): a slip held above the limit is not a transient.
    m.slip_over_s = state_ != RunState::arming && std::abs(co.v_slip) > cfg_.safety.slip_watchdog_mps
                        ? m.slip_over_s + dt
                        : 0.0;
    if (a == Alarm::none && m.slip_over_s > cfg_.safety.slip_watchdog_s) a = Alarm::slip_watchdog;
    if (a != Alarm::none) {
      state_ = RunState::faulted;
      alarm_ = a;
    }
  }

  // 5. write command
  Command& c = m.cmd;
  const bool live = state_ == RunState::arming || state_ == RunState::running || state_ == RunState::stopping;
  c.wheel_enable = live;
  c.wheel_torque_Nm = live && std::isfinite(co.torque_cmd) ? co.torque_cmd : 0.0;
  c.roller_enable = true;
  c.roller_speed_rpm = live ? m.roller_rpm : 0.0;
  c.spray_on = live && m.spray;
  set_speed_band(c, co, cfg_.safety, cfg_.rig);
  if (state_ == RunState::stopping && std::abs(t_ref) < 1e-9 && std::abs(c.wheel_torque_Nm) < 1e-9) {
    // Torque is down: disable the wheel drive and finish.
    state_ = alarm_ == Alarm::none              ? RunState::completed
             : alarm_ == Alarm::abort_requested ? RunState::aborted
                                                : RunState::faulted;
    c.wheel_enable = false;
    c.roller_speed_rpm = 0;
    c.spray_on = false;
  }
  if (is_final(state_)) {
    m.rig.safe_stop();
    c.wheel_enable = false;
    c.wheel_torque_Nm = 0;
  }
  m.rig.write(c);
  m.last_cmd_Nm = c.wheel_torque_Nm;

  // 6. publish
  Sample& s = last_;
  s.t = t_;
  s.state = static_cast<double>(state_);
  s.phase = m.phase;
  s.torque_ref = t_ref;
  s.torque_cmd = c.wheel_torque_Nm;
  s.torque_est = fb.wheel_torque_est_Nm;
  s.v_wheel = co.v_wheel;
  s.v_roller = co.v_roller;
  s.v_slip_ref = co.v_slip_ref;
  s.v_slip = co.v_slip;
  s.mu_hat = co.mu_hat;
  s.mu_true = fb.mu_true;
  s.mu_peak = fb.mu_peak;
  s.v_peak = fb.v_peak;
  s.wetness = fb.wetness;
  s.slip_active = co.active ? 1.0 : 0.0;
  if (before == RunState::running || before == RunState::stopping) m.metrics.push(s, m.slip.strategy().counters());

  // The period elapses on the rig (the simulation integrates; hardware gets its SYNC).
  m.rig.sync(dt);
  if (state_ == RunState::running) m.started = true;
  // After the end (the post-stop tail a runner may record: the torque decay after an e-stop
  // or fault) the clock keeps going too, so those samples have their own times.
  if (before == RunState::running || before == RunState::stopping || state_ == RunState::running ||
      (m.started && is_final(state_))) {
    // Sequence time in whole nanoseconds: summing doubles drifted (10 s read 9.9999999999999)
    // and exact-time queries (?from=10&to=10, phase starts) missed their sample.
    m.t_ns += std::llround(dt * 1e9);
    t_ = static_cast<double>(m.t_ns) * 1e-9;
  }

  ev.state_changed = state_ != before;
  ev.phase_changed = m.phase != phase_before;
  ev.alarm = ev.state_changed && (state_ == RunState::faulted || state_ == RunState::aborted) ? alarm_ : Alarm::none;
  if (events) *events = ev;
  return s;
}

RunResult run_simulated(const RunConfig& cfg, const std::function<void(const Sample&)>& on_sample) {
  SimRig rig(cfg.rig, cfg.seed);
  Run run(cfg, rig);
  RunResult r{};
  // Bounded: the sequence plus arming and stopping can never take longer than this.
  const double limit_s = cfg.sequence.duration_s + cfg.safety.arming_timeout_s + 60.0;
  const auto max_steps = static_cast<std::size_t>(limit_s / cfg.period_s);
  for (std::size_t k = 0; k < max_steps && !run.finished(); ++k) {
    const Sample& s = run.step(cfg.period_s);
    if (static_cast<RunState>(static_cast<int>(s.state)) == RunState::arming) continue;
    ++r.samples;
    if (on_sample) on_sample(s);
  }
  r.state = run.state();
  r.alarm = run.alarm();
  r.phases = run.metrics();
  // The post-stop tail: what the rig did after a run that did not complete (drive disabled).
  if (run.finished() && r.state != RunState::completed &&
      run.t() > 0) {
    const auto tail = static_cast<std::size_t>(cfg.safety.tail_record_s / cfg.period_s + 0.5);
    for (std::size_t k = 0; k < tail; ++k) {
      const Sample& s = run.step(cfg.period_s);
      ++r.samples;
      if (on_sample) on_sample(s);
    }
  }
  return r;
}

}  // namespace matbench::core
