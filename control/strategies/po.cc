#include "control/strategies/po.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "control/strategies/memory_params.h"

namespace matbench::control {

const ParamTable<PerturbObserve::Config>& PerturbObserve::Config::table() {
  using C = Config;
  static const ParamTable<C> t(join_rows<C>({
      ParamRows<C>{
        {{"delta_a", "m/s^2", 0.5, 0.01, 20.0,
          "acceleration perturbation: the ceiling of the slip-relative da (the constant da when "
          "delta_a_rel = 0); 0.5 m/s^2 moves the PI error 0.025 m/s per 0.05 s period, about 0.2 N*m "
          "of torque, well above the 0.02 N*m estimate noise (sweep)"},
         &C::delta_a},
        {{"tau_accel_s", "s", 2.0, 0.0, 60.0,
          "low-pass making in.a_wheel the vehicle's acceleration: 40x the perturbation period, "
          "so the wheel's own +-da ramps average out"},
         &C::tau_accel_s},
        {{"accel_max", "m/s^2", 0.1, 0.0, 10.0,
          "clamp of the current acceleration a_W, below delta_a_min so that a_0 always slows the "
          "wheel: a_W is the wheel's own acceleration filtered, and the former 1 m/s^2 let a slow "
          "runaway feed itself (battery seed 1 faults 15 -> 5); the rig's roller holds its speed"},
         &C::accel_max},
        {{"period_s", "s", 0.05, 0.005, 5.0,
          "perturbation period; 0.05 s spans three slip-loop time constants (~15 ms) so the "
          "torque response is observed before the next decision; with the relative step 0.05 "
          "rather than 0.1 (battery seeds 1-5 misses 284 -> 256, recovery median 1.06 -> 0.95 s; "
          "paper-sim P2 search 0.37 -> 0.24 s over 20 seeds)"},
         &C::period_s},
        {{"threshold_Nm", "N*m", 0.08, 0.0, 10.0,
          "change detection: torque drop that means 'past the peak' (either side, so a curve that "
          "moved is found again); 4x the estimate noise std after the filter, "
          "about 0.005 of mu at F_N = 450 N (sweep)"},
         &C::threshold_Nm},
        {{"tau_torque_s", "s", 0.005, 0.0, 1.0,
          "low-pass on the torque estimate before the max search; 5 ms removes sample noise yet "
          "is faster than the slip loop"},
         &C::tau_torque_s},
        {{"lead_max", "m/s", 0.2, 0.001, 2.0,
          "bound on v*_W - v_W (P&O has no roller speed): keeps the PI integrator from winding up "
          "while torque-limited; above lead_idle"},
         &C::lead_max},
        {{"lag_max", "m/s", 2.0, 0.001, 5.0,
          "bound on v_W - v*_W: wide, so the PI can pull back a wheel accelerating past the peak "
          "(kp*2 = 16 N*m at once: battery 5 seeds faults 31 -> 17 and slip violations 64 -> 47 "
          "against 1.0; no effect on normal tracking); bounded so the integrator cannot wind far"},
         &C::lag_max},
        {{"lead_idle", "m/s", 0.15, 0.0, 2.0,
          "lead of v*_W over v_W before engagement: ki*0.15 = 6 N*m/s > the 5 N*m/s torque ramp, so "
          "the PI integrator keeps up with T* and engages without a torque dip"},
         &C::lead_idle},
        {{"stall_slip_mps", "m/s", 0.03, 0.0, 1.0,
          "change detection (stall): a_0 that has brought the slip below this reverses to a_1, since "
          "no peak lies there; 3x the encoder resolution, below every peak the rig shows (0.05 m/s)"},
         &C::stall_slip_mps},
        {{"delta_a_rel", "1/s", 2.0, 0.0, 100.0,
          "slip-relative step: da = delta_a_rel |v_slip| (|v_slip| over one period), within "
          "[delta_a_min, delta_a], so one period moves the slip by delta_a_rel*period = 10 % of itself "
          "on every curve, sharp low-slip peaks and flat high-slip ones alike; 0 = the constant da of "
          "the paper (battery sweep, docs/strategies.md)"},
         &C::delta_a_rel},
        {{"delta_a_min", "m/s^2", 0.2, 0.0, 20.0,
          "floor of the slip-relative da: 0.2 m/s^2 moves the slip 0.02 m/s per period, two encoder "
          "speed steps, so a decision still sees a torque change (battery recovery median 1.03 s at "
          "0.1, 0.86 s at 0.2)"},
         &C::delta_a_min},
        {{"bounds", "-", 1.0, 0.0, 1.0,
          "1 = v*_W kept within [v_W - lag_max, v_W + lead_max] and the stall detection on (added "
          "to the paper: no integrator wind-up, no zero-slip stall); 0 = off, the paper's open "
          "integration of a_0/a_1"},
         &C::bounds},
        {{"drop_rel", "-", 0.05, 0.0, 0.9,
          "change detection, best-point memory: the filtered torque estimate this fraction below the "
          "best since the last change sends v*_W back to v_R + the best point's slip once (past a "
          "sharp low-slip peak P&O settled on the flat tail): battery seeds 1-5 misses 252 -> 171; "
          "5 % as SG (3 %: 195, 10 %: 197 at forget_s 0.5); 0 = off (paper)"},
         &C::drop_rel},
        {{"forget_s", "s", 0.15, 0.0, 10.0,
          "the torque below the best by drop_rel for this long means the curve dropped: the memory "
          "restarts from the present point; 3 perturbation periods (battery seeds 1-5 misses: 0.1 s "
          "244, 0.15 s 171, 0.2 s 188, 0.25 s 176, 0.5 s 193)"},
         &C::forget_s},
      },
      memory_restart_rows<C>(0.35),
      ParamRows<C>{
        {{"back_min_rel", "-", 0.4, 0.0, 1.0,
          "change detection, best-point memory: a go-back whose target lies within this fraction of "
          "the best point's slip from the present command is left to the search, whose steps cover it "
          "in a few periods, since the jump's transient reverses the search (with restart_drop 0.35, "
          "battery seeds 1-5: braking/down recovery median 1.12 -> 0.74 s, slip violations 11 -> 8 "
          "before the scan after a rise was on; paper-sim P2 / P3 0.34 / 0.36 -> 0.23 / 0.25 s); "
          "0 = every go-back is made"},
         &C::back_min_rel},
        {{"verify", "-", 0.0, 0.0, 1.0, kVerifyDoc}, &C::verify},
        {{"verify_restart", "-", 0.0, 0.0, 1.0, kVerifyRestartDoc}, &C::verify_restart},
        {{"scan_rise", "-", 0.1, 0.0, 1.0,
          "change detection, scan after a rise (as SG and FLC, on the filtered torque): the torque "
          "this fraction above the settled best scans down in slip, for a new peak at much less slip "
          "behind a flat tail; 0 = off (on since session 14, with back_min_rel: battery phases < 0.97 "
          "69 / 65 / 64 -> 65 / 61 / 65 and slip-bound violations 8 / 8 / 6 -> 3 / 6 / 5 on seeds "
          "1-5 / 6-10 / 11-15, recovery medians after a rise 0.58 / 0.61 -> 0.75 / 0.75 s, "
          "traction / braking; paper and wsp sequences unchanged; docs/strategies.md)"},
         &C::scan_rise},
      },
      scan_step_rows<C>(),
      ParamRows<C>{
        {{"scan_v_min", "m/s", 0.05, 0.0, 3.0,
          "scan after a rise: lowest slip the scan commands (P&O has no v_min of its own); 0.05 m/s, "
          "the lowest peak the rig shows"},
         &C::scan_v_min},
      },
      ceiling_rows<C>(5.0, 0.25),
      ceiling_drop_rows<C>(),
  }));
  return t;
}

PerturbObserve::PerturbObserve(const Config& cfg) : cfg_(cfg) {
  Config::table().validate(cfg_);
  accel_f_.set_tau(cfg_.tau_accel_s);
  slip_f_.set_tau(cfg_.period_s);
  if (cfg_.lead_idle > cfg_.lead_max) {
    throw ParamError("lead_idle", "lead_idle = " + format_number(cfg_.lead_idle) +
                                      " must not exceed lead_max = " + format_number(cfg_.lead_max) +
                                      " m/s");
  }
}

void PerturbObserve::reset() {
  st_ = Status{};
  v_ref_ = 0;
  engaged_ = false;
  primed_ = false;
  accel_f_.reset();
  slip_f_.reset();
  memory_cadence_.reset();
  ceiling_ = RunawayCeiling{};
}

double PerturbObserve::current_delta_a() const {
  if (cfg_.delta_a_rel <= 0) return cfg_.delta_a;
  return std::clamp(cfg_.delta_a_rel * slip_f_.value(), std::min(cfg_.delta_a_min, cfg_.delta_a), cfg_.delta_a);
}

void PerturbObserve::restart_period() {
  st_.counter_s = 0;
  st_.torque_max = st_.torque_now;
}

StrategyOutput PerturbObserve::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_w = finite_or(in.v_wheel, 0.0);
  // A wheel acceleration beyond what the vehicle can do (|a| > accel_max) is a slip transient,
  // not the train: hold the estimate instead of letting it pull a_W for seconds (a dry->wet drop
  // otherwise left a_W clamped at +accel_max and a_0 still accelerating: overspeed).
  const double a_in = std::isfinite(in.a_wheel) && std::abs(in.a_wheel) <= cfg_.accel_max ? in.a_wheel
                                                                                          : accel_f_.value();
  const double a_w = std::clamp(accel_f_.step(a_in, dt), -cfg_.accel_max, cfg_.accel_max);
  const double v_r = finite_or(in.v_roller, v_w);  // plotting only
  const double t_est = finite_or(in.torque_est, st_.torque_now);
  slip_f_.step(std::abs(finite_or(in.v_slip, slip_f_.value())), dt);

  // Torque filter runs always, so it is settled at engagement.
  if (!primed_ || cfg_.tau_torque_s <= 0) {
    st_.torque_now = t_est;
    primed_ = true;
  } else {
    st_.torque_now += (1.0 - std::exp(-dt / cfg_.tau_torque_s)) * (t_est - st_.torque_now);
  }

  if (!in.active) {
    engaged_ = false;
    st_.accelerating = true;
    v_ref_ = v_w + cfg_.lead_idle;
    ceiling_.untrack();
    restart_period();
    return {v_ref_ - v_r, v_ref_};
  }
  if (!engaged_) {  // first engaged period: start the search from the idle lead
    engaged_ = true;
    st_.accelerating = true;
    restart_period();
  }

  // Maximum Torque Search and Search Logic.
  st_.counter_s += dt;
  st_.torque_max = std::max(st_.torque_max, st_.torque_now);
  const double d_te = st_.torque_max - st_.torque_now;
  const bool bounded = cfg_.bounds > 0.5;
  const bool stalled = bounded && finite_or(in.v_slip, 1.0) < cfg_.stall_slip_mps;
  if (st_.counter_s >= cfg_.period_s && d_te > cfg_.threshold_Nm && !(stalled && st_.accelerating)) {
    // (A stalled wheel's torque is noise around zero: it says nothing about the peak.)
    st_.accelerating = !st_.accelerating;
    restart_period();
  } else if (!st_.accelerating && st_.counter_s >= cfg_.period_s && stalled) {
    st_.accelerating = true;  // stall: no peak at less slip than this
    restart_period();
  }

  // Signal adaptation: integrate a_0 or a_1, then the safety bound around the wheel speed.
  const double da = current_delta_a();
  double a_cmd = a_w + (st_.accelerating ? da : -da);
  // Stalled (no slip): climb at da whatever a_W reads, or a negative a_W estimate (e.g. a
  // braking transient) would hold the wheel at zero slip and zero torque.
  if (st_.accelerating && stalled) a_cmd = std::max(a_cmd, da);
  v_ref_ += a_cmd * dt;
  apply_memory(in.v_roller, dt);
  apply_ceiling(in.v_slip, in.v_roller, dt);
  if (bounded) v_ref_ = std::clamp(v_ref_, v_w - cfg_.lag_max, v_w + cfg_.lead_max);
  if (!std::isfinite(v_ref_)) v_ref_ = v_w;
  return {v_ref_ - v_r, v_ref_};
}

void PerturbObserve::apply_ceiling(double v_slip, double v_roller, double dt) {
  if (cfg_.ceiling_hold_s <= 0 || cfg_.drop_rel <= 0) return;  // with the memory only
  const double v_cmd = std::isfinite(v_roller) ? v_ref_ - v_roller : std::numeric_limits<double>::quiet_NaN();
  const double cap = ceiling_.step(v_slip, v_cmd, dt, cfg_.ceiling_hold_s, cfg_.ceiling_margin,
                                   cfg_.ceiling_jump_mps, cfg_.ceiling_jump_rel);
  ceiling_.track_level(st_.torque_now);
  if (std::isfinite(cap) && std::isfinite(v_roller)) v_ref_ = std::min(v_ref_, v_roller + cap);
}

BestPoint::Verify PerturbObserve::verify() const {
  // The torque drop that reverses S_m is also the drop that says a go-back went the wrong way.
  return {cfg_.verify > 0.5 ? cfg_.threshold_Nm : -1.0, cfg_.verify_restart > 0.5};
}

BestPoint::Scan PerturbObserve::scan() const {
  return {cfg_.scan_rise, cfg_.scan_rel, cfg_.scan_settle_s, cfg_.scan_v_min};
}

void PerturbObserve::apply_memory(double v_roller, double dt) {
  if (cfg_.drop_rel <= 0 || !memory_cadence_.step(true, dt, cfg_.period_s).update) return;
  const double vs = slip_f_.value();
  const double v_cmd = std::isfinite(v_roller) ? v_ref_ - v_roller : vs;  // the search's slip command
  const int forgets = st_.best.forgets();
  const BestPoint::Action act = st_.best.update(vs, st_.torque_now, cfg_.period_s, cfg_.drop_rel, cfg_.forget_s,
                                                cfg_.restart_drop, verify(), v_cmd, scan(), cfg_.back_min_rel);
  release_ceiling_on_forget(ceiling_, cfg_, st_.best, forgets, st_.torque_now);  // a drop in steps
  if (act == BestPoint::Action::none || !std::isfinite(v_roller)) return;
  const double target = st_.best.target(act, vs, cfg_.restart_rel);
  v_ref_ = v_roller + target;
  if (act == BestPoint::Action::restart) {
    st_.accelerating = true;
    ceiling_.release();  // a large drop of the curve: the ceiling learned on the old one is gone
  }
  if (act == BestPoint::Action::scan) st_.accelerating = false;  // on down between the scan's steps
  if (act == BestPoint::Action::undo) st_.accelerating = target > v_cmd;  // away from the jump's target
  restart_period();
}

ParamValues PerturbObserve::Config::paper_preset() {
  // The paper's eqs. 6-7 and its Fig. "PO" without what matbench added: a_W is the observer's
  // wheel acceleration as it comes (no 2 s low-pass, no clamp or outlier hold within the schema's
  // 10 m/s^2), a constant da, and no lead/lag bound or stall detection.
  return {{"tau_accel_s", 0.0}, {"accel_max", 10.0}, {"delta_a_rel", 0.0}, {"bounds", 0.0}, {"drop_rel", 0.0}};
}

}  // namespace matbench::control
