#include "control/strategies/sg.h"

#include <algorithm>
#include <cmath>

#include "control/strategies/memory_params.h"

namespace matbench::control {

const ParamTable<SteepestGradient::Config>& SteepestGradient::Config::table() {
  using C = Config;
  static const ParamTable<C> t(join_rows<C>({
      ParamRows<C>{
        {{"alpha", "(m/s)^2", 0.02, 0.0, 10.0,
          "adaptation constant: on the dry curve's 0.7 /(m/s) slope at 0.15 m/s it steps 0.014 m/s "
          "per update, on the flat far side (-0.15) 0.003 m/s (sweep)"},
         &C::alpha},
        {{"update_s", "s", 0.05, 0.002, 2.0,
          "difference interval; 50 ms lets the slip loop (~15 ms) settle after each step, so the "
          "differences see the curve, not the transient (sweep)"},
         &C::update_s},
        {{"tau_slip_s", "s", 0.02, 0.0, 1.0,
          "slip low-pass; 20 ms averages the 0.01 m/s encoder quantisation, equal to the mu filter "
          "so both differences have the same lag"},
         &C::tau_slip_s},
        {{"tau_mu_s", "s", 0.02, 0.0, 1.0,
          "mu^ low-pass; 20 ms, the same lag as the slip filter"},
         &C::tau_mu_s},
        {{"eps_dv", "m/s", 0.004, 0.0, 1.0,
          "slip differences below this are noise (filtered quantisation ~0.002 m/s): guard path; "
          "0 = no guard (paper): only an exactly zero difference skips the update"},
         &C::eps_dv},
        {{"probe_mps", "m/s", 0.01, 0.0, 0.5,
          "change detection: floor of the guard-path probing step (turned round at v_min/v_max: "
          "bound detection); above eps_dv so the next difference is measurable; 0 with "
          "probe_rel = 0 = hold (paper)"},
         &C::probe_mps},
        {{"step_max", "m/s", 0.05, 0.0, 1.0,
          "clamp of one update's step; bounds the paper's large corrections on steep curves; "
          "0 = no clamp (paper)"},
         &C::step_max},
        {{"v_min", "m/s", 0.05, 0.0, 3.0, "lowest slip command; keeps the slip loop engaged"},
         &C::v_min},
        {{"v_max", "m/s", 1.5, 0.0, 3.0,
          "highest slip command; 1.5x the constant-slip set point, bounds the flat-curve drift"},
         &C::v_max},
        {{"v_start", "m/s", 0.15, 0.0, 3.0,
          "slip command at engagement: just above the 0.1 m/s detection, on the stable side"},
         &C::v_start},
        {{"track_band", "m/s", 0.1, 0.0, 3.0,
          "eq. (8) uses the measured slip within this of the last command (10x the PI's tracking "
          "error), so a transient excursion after an adhesion drop is not adopted as the command"},
         &C::track_band},
        {{"alpha_rel", "-", 0.1, 0.0, 10.0,
          "gain relative to the operating point: alpha = max(alpha, alpha_rel s^2 / mu^), i.e. a step "
          "of at least alpha_rel s (K s / mu^), larger where the curve is flat and mu^ low; 0 (default) "
          "= the constant alpha; 0.1 with the best-point memory: battery misses 194 -> 152 and "
          "recovery median 1.39 -> 1.23 s (seeds 1-5), but torque ripple paper-dry-wet wet 9 -> 14 %, "
          "wsp-very-low 118 -> 231 % (0.2: 148 misses, 1.60 s, 18 %, 253 %; docs/strategies.md)"},
         &C::alpha_rel},
        {{"step_rel", "-", 0.6, 0.0, 10.0,
          "clamp of one step relative to the slip, |step| <= step_rel s (and step_max): on a 0.05 "
          "m/s peak 0.03 m/s instead of 0.05; 0.6 rather than 0.3 because a slip that collapsed "
          "after a change must climb back fast (battery recovery 1.74 vs 2.23 s); 0 = step_max only"},
         &C::step_rel},
        {{"probe_rel", "-", 0.02, 0.0, 1.0,
          "change detection: guard-path probe relative to the slip, max(probe_mps, probe_rel s), so "
          "it grows above 0.5 m/s of slip; 0.05 halved the battery's misses below the peak but "
          "tripled the torque ripple on the low-adhesion braking curves (wsp-change very_low 94.7 %) "
          "(sweep, docs/strategies.md)"},
         &C::probe_rel},
        {{"probe_lead", "-", 0.002, 0.0, 1.0,
          "change detection, stiff curves: a guarded probe whose slip is still behind the last "
          "command while mu^_f moved with the probe by more than this per update (rose probing up, "
          "fell probing down) builds on that command (within "
          "track_band of the slip), not on the measured slip, so the PI's error and the torque's "
          "rate grow until the slip moves (slope x F_N x r up to ~90 N*m/(m/s), 10x kp: the "
          "measured base climbed 0.03 m/s per second, battery-2-28 at 79 %); at the peak mu^_f "
          "does not rise. 0.002, ~1.3x the mu^_f noise: battery seeds 1-5 phases < 0.97 55 -> 28, "
          "6-10 45 -> 32, 11-15 61 -> 44 (without the mu^_f condition: 33, 32); 0 = off (paper)"},
         &C::probe_lead},
        {{"gain_grow", "-", 1.5, 1.0, 10.0,
          "momentum: while consecutive valid steps keep their sign (far from the peak) the "
          "multiplier of alpha K grows by this factor per update, back to 1 on a sign change (the "
          "peak crossed); with gain_max 4 the battery's median recovery fell 2.07 -> 1.98 s and the "
          "dry search 0.86 -> 0.52 s; 2/8 recovered in 1.46 s but slowed paper-sim P3 by 58 %; "
          "1 = off (paper)"},
         &C::gain_grow},
        {{"gain_max", "-", 4.0, 1.0, 100.0,
          "ceiling of the momentum multiplier; the step stays within the clamp min(step_max, "
          "step_rel s) whatever the multiplier"},
         &C::gain_max},
        {{"base_mode", "-", 0.0, 0.0, 2.0,
          "base of eq. (8): 0 = the filtered slip v_slip,f(k) within track_band of the last command "
          "(default: no adopted excursion, no filter lag); 1 = v_slip,f(k-1), the paper's "
          "v_slip(k-1) (the filtered signal eq. (10) differentiates); 2 = the raw measured slip at "
          "update k-1"},
         &C::base_mode},
        {{"drop_rel", "-", 0.05, 0.0, 0.9,
          "change detection, best-point memory: mu^_f this fraction below the best since the last "
          "change sends the command back to the best point's slip once (a sharp peak crossed, or "
          "a drop of the curve: the search restarts where the peak was); 5 %, 10x the mu^ noise; "
          "0 = off (paper)"},
         &C::drop_rel},
        {{"forget_s", "s", 0.5, 0.0, 10.0,
          "mu^_f below the best by drop_rel for this long means the curve dropped: the memory restarts "
          "from the present point; 10 updates, longer than the slip loop's recovery from a crossing"},
         &C::forget_s},
      },
      memory_restart_rows<C>(),
      ParamRows<C>{
        {{"verify", "-", 0.0, 0.0, 1.0, kVerifyDoc}, &C::verify},
        {{"verify_tol", "-", 0.003, 0.0, 0.5,
          "change detection, verification: how much lower mu^_f may be at the best point's slip than "
          "where SG was before the go-back is undone; 0.003, about two noise widths at mu 0.35 "
          "(drop_rel's 5 % is 10x the mu^ noise)"},
         &C::verify_tol},
        {{"verify_restart", "-", 0.0, 0.0, 1.0, kVerifyRestartDoc}, &C::verify_restart},
        {{"scan_rise", "-", 0.1, 0.0, 1.0,
          "change detection, scan after a rise: mu^_f this fraction above the best of two updates "
          "before, once the best point has settled, is a rise of the curve: the command scans down "
          "in slip (the new peak may lie at much less slip behind a flat tail, where the gradient "
          "is zero) and goes back to the best point seen; 10 %: battery seeds 1-5 phases < 0.97 "
          "148 -> 143, recovery medians after a rise 1.00/1.07 -> 0.77/0.84 s (traction/braking), "
          "paper sequences unchanged (0.2: 147); 0 = off (paper: drop_rel 0 turns the whole memory off)"},
         &C::scan_rise},
      },
      scan_step_rows<C>(),
      ceiling_rows<C>(5.0, 0.5),
      ceiling_drop_rows<C>(),
  }));
  return t;
}

SteepestGradient::SteepestGradient(const Config& cfg) : cfg_(cfg) {
  Config::table().validate(cfg_);
  if (cfg_.v_min >= cfg_.v_max) {
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) +
                                  " must be below v_max = " + format_number(cfg_.v_max) + " m/s");
  }
  if (cfg_.v_start < cfg_.v_min || cfg_.v_start > cfg_.v_max) {
    throw ParamError("v_start", "v_start = " + format_number(cfg_.v_start) + " must lie in [v_min, v_max] = [" +
                                    format_number(cfg_.v_min) + ", " + format_number(cfg_.v_max) + "] m/s");
  }
  slip_f_.set_tau(cfg_.tau_slip_s);
  mu_f_.set_tau(cfg_.tau_mu_s);
  reset();
}

void SteepestGradient::reset() {
  st_ = Status{};
  ceiling_ = RunawayCeiling{};
  slip_f_.reset();
  mu_f_.reset();
  v_cmd_ = cfg_.v_start;
  prev_v_ = prev_mu_ = prev_raw_ = 0;
  cadence_.reset();
}

double SteepestGradient::slope_step(double slope, double v_slip_f, double mu_f) const {
  const double s = std::max(v_slip_f, cfg_.v_min);
  // Relative gain: alpha = max(alpha, alpha_rel s^2 / mu^), mu^ floored at 0.01.
  const double alpha =
      cfg_.alpha_rel > 0 ? std::max(cfg_.alpha, cfg_.alpha_rel * s * s / std::max(std::abs(mu_f), 0.01)) : cfg_.alpha;
  double limit = cfg_.step_max > 0 ? cfg_.step_max : INFINITY;
  if (cfg_.step_rel > 0) limit = std::min(limit, cfg_.step_rel * s);
  return std::clamp(alpha * slope, -limit, limit);
}

BestPoint::Verify SteepestGradient::verify() const {
  return {cfg_.verify > 0.5 ? cfg_.verify_tol : -1.0, cfg_.verify_restart > 0.5};
}

BestPoint::Scan SteepestGradient::scan() const {
  return {cfg_.scan_rise, cfg_.scan_rel, cfg_.scan_settle_s, cfg_.v_min};
}

StrategyOutput SteepestGradient::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double vs = slip_f_.step(finite_or(in.v_slip, slip_f_.value()), dt);
  const double mu = mu_f_.step(finite_or(in.mu_hat, mu_f_.value()), dt);

  const SearchCadence::Tick tick = cadence_.step(in.active, dt, cfg_.update_s);
  if (tick.idle) {
    st_ = Status{};
    v_cmd_ = cfg_.v_start;
    ceiling_.untrack();
    return {v_cmd_, v_r + v_cmd_};
  }
  const double raw = finite_or(in.v_slip, vs);
  if (tick.first) {
    prev_v_ = vs;
    prev_mu_ = mu;
    prev_raw_ = raw;
    v_cmd_ = std::clamp(cfg_.v_start, cfg_.v_min, cfg_.v_max);
  }

  if (tick.update) {
    const double dv = vs - prev_v_;   // (10)
    const double dmu = mu - prev_mu_; // (9)
    double step = 0;
    if (std::abs(dv) < cfg_.eps_dv || dv == 0) {
      st_.guarded = true;
      const double s = std::max(vs, cfg_.v_min);
      step = std::max(cfg_.probe_mps, cfg_.probe_rel * s) * st_.direction;
    } else {
      st_.guarded = false;
      st_.slope = dmu / dv;  // (11)
      const double raw_step = slope_step(st_.slope, vs, mu);
      const int dir = raw_step > 0 ? 1 : raw_step < 0 ? -1 : st_.direction;
      st_.gain = dir == st_.direction ? std::min(st_.gain * cfg_.gain_grow, cfg_.gain_max) : 1.0;
      step = st_.gain == 1.0 ? raw_step : slope_step(st_.gain * st_.slope, vs, mu);
      st_.direction = dir;
    }
    if (!std::isfinite(step)) step = 0;
    st_.step = step;
    double base = std::clamp(vs, v_cmd_ - cfg_.track_band, v_cmd_ + cfg_.track_band);
    if (cfg_.base_mode > 1.5) base = prev_raw_;
    else if (cfg_.base_mode > 0.5) base = prev_v_;
    const bool lagging = st_.direction > 0 ? vs < v_cmd_ : vs > v_cmd_;  // the slip behind the command
    // probe_lead: the command builds on itself, within track_band of the slip, but only ever
    // further in the probe's direction than the base above (a gap over 2 track_band, e.g. after
    // a go-back below a runaway, must not pull the command towards the slip).
    if (cfg_.probe_lead > 0 && st_.guarded && lagging && dmu * st_.direction > cfg_.probe_lead)
      base = st_.direction > 0 ? std::max(base, std::min(v_cmd_, vs + cfg_.track_band))
                               : std::min(base, std::max(v_cmd_, vs - cfg_.track_band));
    v_cmd_ = std::clamp(base + step, cfg_.v_min, cfg_.v_max);  // (8)
    const int forgets = st_.best.forgets();
    const BestPoint::Action act = st_.best.update(vs, mu, cfg_.update_s, cfg_.drop_rel, cfg_.forget_s,
                                                  cfg_.restart_drop, verify(), v_cmd_, scan());
    release_ceiling_on_forget(ceiling_, cfg_, st_.best, forgets, mu);  // a drop in steps
    if (act != BestPoint::Action::none) {
      const double target = std::clamp(st_.best.target(act, vs, cfg_.restart_rel), cfg_.v_min, cfg_.v_max);
      if (act == BestPoint::Action::undo) st_.direction = target > v_cmd_ ? 1 : -1;  // away from the jump's target
      if (act == BestPoint::Action::restart) ceiling_.release();  // a large drop: the old curve's ceiling is gone
      v_cmd_ = target;
      st_.gain = 1;
    }
    // Bound detection: a command resting on a limit means the peak is inside the range (e.g. the
    // curve rose after an ice patch while SG sat at v_min): the probe turns round.
    if (v_cmd_ <= cfg_.v_min && step < 0) st_.direction = 1;
    if (v_cmd_ >= cfg_.v_max && step > 0) st_.direction = -1;
    prev_v_ = vs;
    prev_mu_ = mu;
    prev_raw_ = raw;
  }
  if (cfg_.ceiling_hold_s > 0 && cfg_.drop_rel > 0) {  // learned ceiling (runaway_ceiling.h), with the memory
    const double cap = ceiling_.step(in.v_slip, v_cmd_, dt, cfg_.ceiling_hold_s, cfg_.ceiling_margin,
                                     cfg_.ceiling_jump_mps, cfg_.ceiling_jump_rel);
    ceiling_.track_level(mu);
    v_cmd_ = std::max(std::min(v_cmd_, cap), cfg_.v_min);
  }
  return {v_cmd_, v_r + v_cmd_};
}

ParamValues SteepestGradient::Config::paper_preset() {
  // Eqs. 8-11 as the paper writes them: the base is v_slip(k-1), the step alpha K unclamped and
  // without momentum, no guard (only an exact 0/0 is skipped, then the command holds) and no
  // probe; the constant alpha and the command limits [v_min, v_max] stay.
  return {{"base_mode", 1.0}, {"step_max", 0.0}, {"step_rel", 0.0}, {"eps_dv", 0.0},
          {"probe_mps", 0.0}, {"probe_rel", 0.0}, {"alpha_rel", 0.0}, {"gain_grow", 1.0},
          {"drop_rel", 0.0}, {"probe_lead", 0.0}};
}

}  // namespace matbench::control
