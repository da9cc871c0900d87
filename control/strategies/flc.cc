#include "control/strategies/flc.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "control/strategies/memory_params.h"

namespace matbench::control {

FlcRuleBase FlcRuleBase::paper_default() {
  using enum FlcTerm;
  FlcRuleBase rb;
  rb.torque.breakpoints = {-15.0, -7.5, 0.0, 7.5, 15.0};  // x2 = 15 N*m, x1 = x2/2
  rb.slip.breakpoints = {-1.0, -0.5, 0.0, 0.5, 1.0};      // x2 = 1.0 m/s, x1 = x2/2
  rb.output.breakpoints = {-0.5, -0.25, 0.0, 0.25, 0.5};  // y2 = 0.5 m/s, y1 = y2/2
  // rules[dT][dv]. Same signs (climbing the stable side, or slipping back down it) -> more slip;
  // opposite signs (past the peak) -> less slip; a steep slope (|dT| big, |dv| small) asks for a
  // big step, a shallow one (near the peak) for a small step; dT or dv in Z -> Z (no slope
  // information, or at the peak).
  rb.rules = {{
      //  dv: NB  NS  Z  PS  PB
      {{PS, PB, Z, NB, NS}},  // dT NB
      {{PS, PS, Z, NS, NS}},  // dT NS
      {{Z, Z, Z, Z, Z}},      // dT Z
      {{NS, NS, Z, PS, PS}},  // dT PS
      {{NS, NB, Z, PB, PS}},  // dT PB
  }};
  return rb;
}

FlcRuleBase FlcRuleBase::matbench_default() {
  using enum FlcTerm;
  FlcRuleBase rb = paper_default();
  // dT in Z: more slip bought no torque (flat top, or past it) -> step back; less slip lost none
  // -> step up again. The FLC then oscillates about the peak by its own steps.
  rb.rules[static_cast<int>(Z)] = {{PS, PS, Z, NS, NS}};
  return rb;
}

namespace {
void validate_universe(const FlcUniverse& u, const std::string& name) {
  for (std::size_t i = 0; i < u.breakpoints.size(); ++i) {
    const std::string field = name + ".breakpoints[" + std::to_string(i) + "]";
    const double v = u.breakpoints[i];
    if (!std::isfinite(v)) throw ParamError(field, field + " = " + format_number(v) + " is not a finite number");
    if (i > 0 && !(v > u.breakpoints[i - 1])) {
      throw ParamError(field, field + " = " + format_number(v) + " must be greater than " + name +
                                  ".breakpoints[" + std::to_string(i - 1) +
                                  "] = " + format_number(u.breakpoints[i - 1]) +
                                  " (breakpoints must be strictly increasing)");
    }
  }
}
}  // namespace

void FlcRuleBase::validate() const {
  validate_universe(torque, "torque");
  validate_universe(slip, "slip");
  validate_universe(output, "output");
  for (std::size_t i = 0; i < 5; ++i)
    for (std::size_t j = 0; j < 5; ++j)
      if (static_cast<unsigned>(rules[i][j]) > 4) {
        const std::string field =
            "rules." + std::string(kFlcTermNames[i]) + "." + std::string(kFlcTermNames[j]);
        throw ParamError(field, field + " is not one of NB NS Z PS PB");
      }
}

double flc_membership(const FlcUniverse& u, FlcTerm t, double x) {
  const auto& b = u.breakpoints;
  const int i = static_cast<int>(t);
  if (!std::isfinite(x)) return 0.0;
  if (i == 0 && x <= b[0]) return 1.0;  // NB shoulder
  if (i == 4 && x >= b[4]) return 1.0;  // PB shoulder
  if (x == b[i]) return 1.0;
  if (x < b[i]) {
    if (i == 0) return 1.0;
    return x <= b[i - 1] ? 0.0 : (x - b[i - 1]) / (b[i] - b[i - 1]);
  }
  if (i == 4) return 1.0;
  return x >= b[i + 1] ? 0.0 : (b[i + 1] - x) / (b[i + 1] - b[i]);
}

std::array<double, 5> flc_fire(const FlcRuleBase& rb, double e_torque, double e_slip) {
  std::array<double, 5> mt{}, mv{}, alpha{};
  for (int k = 0; k < 5; ++k) {
    mt[k] = flc_membership(rb.torque, static_cast<FlcTerm>(k), e_torque);
    mv[k] = flc_membership(rb.slip, static_cast<FlcTerm>(k), e_slip);
  }
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j) {
      const double w = std::min(mt[i], mv[j]);  // AND = min
      auto& a = alpha[static_cast<int>(rb.rules[i][j])];
      a = std::max(a, w);  // aggregation = max
    }
  return alpha;
}

double flc_centroid(const FlcUniverse& out, const std::array<double, 5>& alpha) {
  // On segment [b_i, b_{i+1}] only term i (falling 1 -> 0) and term i+1 (rising 0 -> 1) are
  // nonzero. With s in [0, 1]: f(s) = max(min(a_i, 1 - s), min(a_{i+1}, s)). f is linear between
  // the kinks s = 1 - a_i, s = a_{i+1}, s = 1/2, s = a_i, s = 1 - a_{i+1}, so the integrals of f
  // and y*f are exact sums of trapezoids.
  const auto& b = out.breakpoints;
  double area = 0, moment = 0;
  for (int i = 0; i < 4; ++i) {
    const double a0 = std::clamp(alpha[i], 0.0, 1.0), a1 = std::clamp(alpha[i + 1], 0.0, 1.0);
    if (a0 <= 0 && a1 <= 0) continue;
    std::array<double, 7> s = {0.0, 1.0, 1.0 - a0, a1, 0.5, a0, 1.0 - a1};
    std::sort(s.begin(), s.end());
    auto f = [&](double u) { return std::max(std::min(a0, 1.0 - u), std::min(a1, u)); };
    const double y0 = b[i], w = b[i + 1] - b[i];
    for (std::size_t k = 0; k + 1 < s.size(); ++k) {
      const double sa = s[k], sb = s[k + 1];
      if (sb <= sa) continue;
      const double ya = y0 + w * sa, yb = y0 + w * sb, fa = f(sa), fb = f(sb), h = yb - ya;
      area += h * (fa + fb) / 2;
      moment += h / 6 * (ya * (2 * fa + fb) + yb * (fa + 2 * fb));
    }
  }
  return area > 0 ? moment / area : 0.0;
}

double flc_infer(const FlcRuleBase& rb, double e_torque, double e_slip) {
  return flc_centroid(rb.output, flc_fire(rb, e_torque, e_slip));
}

bool flc_in_dead_zone(const std::array<double, 5>& alpha) {
  const double z = alpha[static_cast<int>(FlcTerm::Z)];
  for (int k = 0; k < 5; ++k)
    if (k != static_cast<int>(FlcTerm::Z) && alpha[k] > z) return false;
  return true;
}

const ParamTable<FuzzyMat::Config>& FuzzyMat::Config::table() {
  using C = Config;
  static const ParamTable<C> t(join_rows<C>({
      ParamRows<C>{
        {{"update_s", "s", 0.05, 0.002, 2.0,
          "increment interval; 50 ms lets the slip loop (~15 ms) settle after each step (sweep)"},
         &C::update_s},
        {{"tau_s", "s", 0.01, 0.0, 1.0,
          "low-pass on torque estimate and slip; 10 ms averages encoder quantisation and torque "
          "noise, short against update_s"},
         &C::tau_s},
        {{"k_torque", "-", 300.0, 0.0, 1e4,
          "torque-increment gain: a 0.025 N*m step (mu 0.0017 at 450 N) reaches the paper's x1 = "
          "7.5 N*m, fine enough that the top of a flat curve still shows its slope; 300 rather than "
          "200 with the best-point memory: battery misses 208 -> 189 (seeds 1-5), wsp-very-low "
          "97.5 -> 99.4 %, paper-dry-wet wet search +0.7 %; 400: 182 but wet +2.7 % (the paper preset keeps 30)"},
         &C::k_torque},
        {{"k_slip", "-", 120.0, 0.0, 1e4,
          "slip-increment gain: a 4 mm/s step reaches the paper's x1 = 0.5 m/s, so the FLC's own "
          "steps leave the zero term and it dithers about the peak by inference (sweep; paper preset 25)"},
         &C::k_slip},
        {{"out_gain", "-", 0.05, 0.0, 10.0,
          "output gain: PB (centroid 0.42 m/s) becomes 21 mm/s per update, NS 12 mm/s: the dither "
          "about the peak (sweep; paper preset 0.1)"},
         &C::out_gain},
        {{"probe_mps", "m/s", 0.005, 0.0, 0.5,
          "change detection: dead-zone step, taken only where Z is the strongest-fired output term "
          "(nothing moved enough to show a slope), so a still slip stays observable; turned round at "
          "v_min/v_max (bound detection); 0 = pure FLC"},
         &C::probe_mps},
        {{"rule_table", "-", 1.0, 0.0, 1.0,
          "built-in rule table: 0 the paper's as inferred (dT in Z -> Z), 1 matbench's (dT in Z "
          "answers a slip increment with a step back, so the FLC dithers about the peak by itself); "
          "not used with flc_rules"},
         &C::rule_table},
        {{"v_min", "m/s", 0.05, 0.0, 3.0, "lowest slip command; keeps the slip loop engaged"},
         &C::v_min},
        {{"v_max", "m/s", 1.5, 0.0, 3.0, "highest slip command; 1.5x the constant-slip set point"},
         &C::v_max},
        {{"v_start", "m/s", 0.15, 0.0, 3.0,
          "slip command at engagement: just above the 0.1 m/s detection, on the stable side"},
         &C::v_start},
        {{"drop_rel", "-", 0.1, 0.0, 0.9,
          "change detection, best-point memory: the filtered torque estimate this fraction below the "
          "best since the last change sends the command back to the best point's slip once (a peak "
          "crossed, or a drop of the curve: the search restarts where the peak was); 10 %: at 5 % the "
          "torque noise of wsp-very-low (mu 0.03) triggered it, 94.4 % there; 0 = off (paper)"},
         &C::drop_rel},
        {{"forget_s", "s", 0.25, 0.0, 10.0,
          "the torque below the best by drop_rel for this long means the curve dropped: the memory "
          "restarts from the present point; 5 updates: 0.5 s held paper-sim P3 at the old peak's "
          "slip (search 0.97 s vs 0.80), 1 s raised the battery's recovery median 0.79 -> 1.09 s"},
         &C::forget_s},
      },
      memory_restart_rows<C>(),
      ParamRows<C>{
        {{"verify", "-", 0.0, 0.0, 1.0, kVerifyDoc}, &C::verify},
        {{"verify_tol", "N*m", 0.08, 0.0, 10.0,
          "change detection, verification: how much lower the filtered torque estimate may be at the "
          "best point's slip than where the FLC was before the go-back is undone; 0.08 N*m, P&O's "
          "threshold_Nm"},
         &C::verify_tol},
        {{"verify_restart", "-", 0.0, 0.0, 1.0, kVerifyRestartDoc}, &C::verify_restart},
        {{"scan_rise", "-", 0.2, 0.0, 1.0,
          "change detection, scan after a rise: the filtered torque estimate this fraction above "
          "the best of two updates before, once the best point has settled, is a rise of the curve: "
          "the command scans down in slip (the new peak may lie at much less slip behind a flat "
          "tail, where the gradient is zero) and goes back to the best point seen; 20 %: battery "
          "seeds 1-5 phases < 0.97 175 -> 158, recovery medians after a rise 0.72/0.69 -> 0.77/0.73 s "
          "(traction/braking), paper sequences unchanged (0.1: 158, 0.78/0.82 s); 0 = off (paper: "
          "drop_rel 0 turns the whole memory off)"},
         &C::scan_rise},
      },
      scan_step_rows<C>(),
      ceiling_rows<C>(5.0, 0.25),
      ceiling_drop_rows<C>(),
  }));
  return t;
}

namespace {
const FuzzyMat::Config& checked(const FuzzyMat::Config& cfg) {
  FuzzyMat::Config::table().validate(cfg);
  if (cfg.rule_table != 0 && cfg.rule_table != 1)
    throw ParamError("rule_table", "rule_table = " + format_number(cfg.rule_table) +
                                       " must be 0 (the paper's rules) or 1 (matbench's)");
  return cfg;
}
}  // namespace

FuzzyMat::FuzzyMat(const Config& cfg)
    : FuzzyMat(cfg, checked(cfg).rule_table == 0 ? FlcRuleBase::paper_default() : FlcRuleBase::matbench_default()) {}

FuzzyMat::FuzzyMat(const Config& cfg, const FlcRuleBase& rules) : cfg_(checked(cfg)), rules_(rules) {
  rules_.validate();
  if (cfg_.v_min >= cfg_.v_max) {
    throw ParamError("v_min", "v_min = " + format_number(cfg_.v_min) +
                                  " must be below v_max = " + format_number(cfg_.v_max) + " m/s");
  }
  if (cfg_.v_start < cfg_.v_min || cfg_.v_start > cfg_.v_max) {
    throw ParamError("v_start", "v_start = " + format_number(cfg_.v_start) + " must lie in [v_min, v_max] = [" +
                                    format_number(cfg_.v_min) + ", " + format_number(cfg_.v_max) + "] m/s");
  }
  torque_f_.set_tau(cfg_.tau_s);
  slip_f_.set_tau(cfg_.tau_s);
  reset();
}

void FuzzyMat::reset() {
  st_ = Status{};
  ceiling_ = RunawayCeiling{};
  torque_f_.reset();
  slip_f_.reset();
  v_cmd_ = cfg_.v_start;
  prev_t_ = prev_v_ = 0;
  cadence_.reset();
}

BestPoint::Verify FuzzyMat::verify() const {
  return {cfg_.verify > 0.5 ? cfg_.verify_tol : -1.0, cfg_.verify_restart > 0.5};
}

BestPoint::Scan FuzzyMat::scan() const {
  return {cfg_.scan_rise, cfg_.scan_rel, cfg_.scan_settle_s, cfg_.v_min};
}

StrategyOutput FuzzyMat::step(const StrategyInput& in) {
  const double dt = usable_dt(in);
  const double v_r = roller_or_wheel(in);
  const double tq = torque_f_.step(finite_or(in.torque_est, torque_f_.value()), dt);
  const double vs = slip_f_.step(finite_or(in.v_slip, slip_f_.value()), dt);

  const SearchCadence::Tick tick = cadence_.step(in.active, dt, cfg_.update_s);
  if (tick.idle) {
    st_ = Status{};
    v_cmd_ = cfg_.v_start;
    ceiling_.untrack();
    return {v_cmd_, v_r + v_cmd_};
  }
  if (tick.first) {
    prev_t_ = tq;
    prev_v_ = vs;
    v_cmd_ = cfg_.v_start;
  }

  if (tick.update) {
    st_.e_torque = cfg_.k_torque * (tq - prev_t_);
    st_.e_slip = cfg_.k_slip * (vs - prev_v_);
    const std::array<double, 5> alpha = flc_fire(rules_, st_.e_torque, st_.e_slip);
    double d = cfg_.out_gain * flc_centroid(rules_.output, alpha);
    if (!std::isfinite(d)) d = 0;
    // Any fired non-Z conclusion sets the direction; in the dead zone (Z strongest) the probe
    // sets the step, elsewhere the inference does.
    if (d > 0) st_.direction = 1;
    if (d < 0) st_.direction = -1;
    st_.probe = cfg_.probe_mps > 0 && flc_in_dead_zone(alpha);
    if (st_.probe) d = cfg_.probe_mps * st_.direction;
    ++counts_.updates;
    if (st_.probe) ++counts_.probe_updates;
    st_.output = d;
    v_cmd_ = std::clamp(v_cmd_ + d, cfg_.v_min, cfg_.v_max);
    const int forgets = st_.best.forgets();
    const BestPoint::Action act = st_.best.update(vs, tq, cfg_.update_s, cfg_.drop_rel, cfg_.forget_s,
                                                  cfg_.restart_drop, verify(), v_cmd_, scan());
    release_ceiling_on_forget(ceiling_, cfg_, st_.best, forgets, tq);  // a drop in steps
    if (act != BestPoint::Action::none) {
      const double target = std::clamp(st_.best.target(act, vs, cfg_.restart_rel), cfg_.v_min, cfg_.v_max);
      if (act == BestPoint::Action::undo) st_.direction = target > v_cmd_ ? 1 : -1;  // away from the jump's target
      if (act == BestPoint::Action::restart) ceiling_.release();  // a large drop: the old curve's ceiling is gone
      v_cmd_ = target;
    }
    // Bound detection (as SG): a command resting on a limit turns the probe round.
    if (v_cmd_ <= cfg_.v_min && d < 0) st_.direction = 1;
    if (v_cmd_ >= cfg_.v_max && d > 0) st_.direction = -1;
    prev_t_ = tq;
    prev_v_ = vs;
  }
  if (cfg_.ceiling_hold_s > 0 && cfg_.drop_rel > 0) {  // learned ceiling (runaway_ceiling.h), with the memory
    const double cap = ceiling_.step(in.v_slip, v_cmd_, dt, cfg_.ceiling_hold_s, cfg_.ceiling_margin,
                                     cfg_.ceiling_jump_mps, cfg_.ceiling_jump_rel);
    ceiling_.track_level(tq);
    v_cmd_ = std::max(std::min(v_cmd_, cap), cfg_.v_min);
  }
  return {v_cmd_, v_r + v_cmd_};
}

// The pure FLC of section IV-A: the paper's rule table as inferred, no dead-zone probe, and the
// scaling gains that put the increments this rig typically makes in 50 ms (0.25 N*m, 0.02 m/s)
// at the paper's x1 (the membership breakpoints are the paper's x1/x2/y1/y2 in every preset).
// With our finer default gains even the paper's table reaches P3's peak (docs/strategies.md).
ParamValues FuzzyMat::Config::paper_preset() {
  return {{"probe_mps", 0.0}, {"rule_table", 0.0}, {"k_torque", 30.0}, {"k_slip", 25.0}, {"out_gain", 0.1}, {"drop_rel", 0.0}};
}

}  // namespace matbench::control
