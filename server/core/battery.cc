#include "server/core/battery.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <random>
#include <thread>

#include "plant/adhesion.h"

namespace matbench::core {
namespace {

using Rng = std::mt19937_64;

double uniform(Rng& g, double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(g); }
double log_uniform(Rng& g, double lo, double hi) { return std::exp(uniform(g, std::log(lo), std::log(hi))); }

// Double exponential with its peak mu_p at v_p. The falling side keeps q = mu(v_p + 1 m/s) / mu_p
// in [0.35, 0.9] (a ~ -ln q s/m; the dry curve keeps 0.83, wet 0.6): a curve whose adhesion
// vanishes at large slip (q ~ 0) is no rail, and on it nothing but the bearing friction acts on
// a skidding wheel, which then locks at zero torque (the first battery had such curves). Then
// b/a = r solves v_p = ln r / (a (r - 1)) (bisection; ln r / (r - 1) falls from 1 to 0), and c
// gives mu(v_p) = mu_p.
plant::DoubleExponentialParams double_exponential(Rng& g, double mu_p, double v_p) {
  const double q = uniform(g, 0.35, 0.9);
  plant::DoubleExponentialParams p;
  p.a = -std::log(q);
  const double target = p.a * v_p;  // < 1.05 * 0.8 < 1
  double lo = 1.0 + 1e-9, hi = 1e5;
  for (int i = 0; i < 200; ++i) {
    const double mid = std::sqrt(lo * hi);
    (std::log(mid) / (mid - 1.0) > target ? lo : hi) = mid;
  }
  p.b = lo * p.a;
  p.c = mu_p / (std::exp(-p.a * v_p) - std::exp(-p.b * v_p));
  return p;
}

// Polach with a random shape, mu0 and K_v iterated until the peak is (mu_p, v_p) within 1 %
// (mu scales about like mu0, the peak slip about like mu0 / K_v); a shape that does not get
// there (no interior peak) is drawn again.
plant::PolachParams polach(Rng& g, double mu_p, double v_p) {
  for (int attempt = 0; attempt < 200; ++attempt) {
    plant::PolachParams p;
    p.A = uniform(g, 0.2, 0.6);
    p.B = uniform(g, 0.15, 1.0);
    p.kA = uniform(g, 0.2, 1.0);
    p.kS = uniform(g, 0.02, 0.4);
    p.mu0 = mu_p / 0.9;
    p.Kv = 55.0 * (0.17 / v_p) * (p.mu0 / 0.55);
    bool ok = false;
    for (int it = 0; it < 40; ++it) {
      const plant::Peak pk = plant::AdhesionCurve(p).peak();
      if (!(pk.mu > 0) || !(pk.v_slip > 0)) break;
      const double em = mu_p / pk.mu, ev = pk.v_slip / v_p;
      if (std::abs(em - 1) < 0.01 && std::abs(ev - 1) < 0.01) {
        ok = true;
        break;
      }
      p.mu0 = std::clamp(p.mu0 * em, 1e-3, 2.0);
      p.Kv = std::clamp(p.Kv * ev, 1e-2, 1e4);
    }
    // The scan of the model covers a finite slip range: a peak at its end is no peak.
    if (ok && plant::AdhesionCurve(p).mu(3.0 * v_p) < plant::AdhesionCurve(p).peak().mu) return p;
  }
  return {};  // unreachable in practice: the caller validates and falls back
}

// A table: rising through 0.45..0.9 of the peak, the peak at v_p, then a falling side that is
// a plateau (0.98 .. 0.9 of the peak) or steep (0.85 .. 0.5), at random.
plant::TableParams table(Rng& g, double mu_p, double v_p) {
  plant::TableParams t;
  const double rise1 = uniform(g, 0.4, 0.6), rise2 = uniform(g, 0.8, 0.93);
  const double f1 = uniform(g, 0.85, 0.985);
  const double f2 = f1 - uniform(g, 0.01, 0.15);
  const double f3 = f2 - uniform(g, 0.01, 0.12);
  t.points = {{0.25 * v_p, rise1 * mu_p}, {0.6 * v_p, rise2 * mu_p}, {v_p, mu_p},
              {1.8 * v_p, f1 * mu_p},     {3.0 * v_p, f2 * mu_p},    {5.0 * v_p, f3 * mu_p}};
  return t;
}

plant::AdhesionSpec curve(Rng& g, double mu_p, double v_p, int family) {
  switch (family) {
    case 0: return double_exponential(g, mu_p, v_p);
    case 1: return polach(g, mu_p, v_p);
    default: return table(g, mu_p, v_p);
  }
}

}  // namespace

std::vector<BatteryCase> make_battery(int count, std::uint64_t seed) {
  Rng g(seed * 0x9E3779B97F4A7C15ULL + 12345);
  std::vector<BatteryCase> out;
  out.reserve(static_cast<std::size_t>(std::max(count, 0)));
  constexpr double kMuLo = 0.05, kMuHi = 0.7, kVLo = 0.05, kVHi = 0.8;
  constexpr double kRW = 0.125, kRgW = 3.75;  // the default rig: torque per mu and newton
  for (int i = 0; i < count; ++i) {
    BatteryCase c;
    c.braking = i % 2 == 1;
    const double fn = uniform(g, 300, 900);
    const double rpm = uniform(g, 30, 120);
    const double v_r = 2 * M_PI * rpm / 60 * 0.25;
    const double v_hi = c.braking ? std::min(kVHi, 0.4 * v_r) : kVHi;
    const double mu_a = log_uniform(g, kMuLo, kMuHi);
    // Up or down at random, unless the range leaves room for one only.
    bool up = uniform(g, 0, 1) < 0.5;
    if (mu_a * 1.4 > kMuHi) up = false;
    if (mu_a * 0.7 < kMuLo) up = true;
    const double mu_b = up ? std::min(kMuHi, mu_a * uniform(g, 1.4, 4.0))
                           : std::max(kMuLo, mu_a * uniform(g, 0.25, 0.7));
    c.change_up = up;
    const double v_a = log_uniform(g, kVLo, v_hi), v_b = log_uniform(g, kVLo, v_hi);
    const int fam_a = static_cast<int>(g() % 3), fam_b = static_cast<int>(g() % 3);
    plant::AdhesionSpec a = curve(g, mu_a, v_a, fam_a), b = curve(g, mu_b, v_b, fam_b);
    c.family_before = plant::family_name(a);
    c.family_after = plant::family_name(b);
    const double mu_max = std::max(plant::AdhesionCurve(a).peak().mu, plant::AdhesionCurve(b).peak().mu);
    const double torque = std::min(27.0, 1.5 * mu_max * fn * kRW / kRgW) * (c.braking ? -1 : 1);
    nlohmann::json j = {
        {"name", "battery-" + std::to_string(seed) + "-" + std::to_string(i)},
        {"description", std::string(c.braking ? "braking" : "traction") + ", " + c.family_before + " -> " +
                            c.family_after + (up ? " (up)" : " (down)")},
        {"duration_s", 16.0},
        {"normal_force_N", fn},
        {"roller_speed_rpm", rpm},
        {"adhesion", {{"dry", adhesion_to_json(a)}, {"wet", adhesion_to_json(a)}}},
        {"steps",
         {{{"at_s", 0.5}, {"action", "torque_ramp"}, {"target_Nm", torque}, {"rate_Nm_per_s", 20.0},
           {"phase", "before"}},
          {{"at_s", c.t_change}, {"action", "set_adhesion"}, {"model", adhesion_to_json(b)}, {"phase", "after"}}}}};
    c.sequence = parse_sequence(j);
    out.push_back(std::move(c));
  }
  return out;
}

std::vector<BatteryResult> run_battery(const std::vector<BatteryCase>& cases,
                                       const std::vector<std::string>& strategies, int threads,
                                       std::uint64_t run_seed, const control::ParamValues& params,
                                       const control::ParamValues& safety,
                                       const std::function<void(std::size_t, std::size_t)>& on_progress) {
  SafetyConfig limits;
  for (const auto& [name, v] : safety)
    SafetyConfig::table().set(limits, name, v, "safety.");  // throws naming an unknown or out-of-range limit
  std::vector<BatteryResult> results;
  for (const auto& s : strategies)
    for (std::size_t i = 0; i < cases.size(); ++i) {
      BatteryResult r;
      r.strategy = s;
      r.case_index = i;
      results.push_back(r);
    }
  unsigned n = threads > 0 ? static_cast<unsigned>(threads) : std::max(1u, std::thread::hardware_concurrency());
  n = std::max(1u, std::min<unsigned>(n, static_cast<unsigned>(results.size())));
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::size_t done = 0;
  std::exception_ptr error;
  auto worker = [&] {
    for (std::size_t k = next++; k < results.size(); k = next++) {
      BatteryResult& r = results[k];
      const BatteryCase& c = cases[r.case_index];
      try {
        RunConfig cfg;
        cfg.strategy = r.strategy;
        cfg.sequence = c.sequence;
        cfg.seed = run_seed + r.case_index;
        cfg.safety = limits;
        cfg.params = control::params_for(r.strategy, params);
        double v_peak_after = 0, slip_max = 0;
        const double from = c.t_change + 1.0, to = c.sequence.duration_s;
        const RunResult rr = run_simulated(cfg, [&](const Sample& s) {
          if (s.t > c.t_change + 0.01 && s.t <= to && std::isfinite(s.v_peak)) v_peak_after = s.v_peak;
          if (s.t >= from && s.t <= to && std::isfinite(s.v_slip)) slip_max = std::max(slip_max, std::abs(s.v_slip));
        });
        r.state = rr.state;
        r.alarm = rr.alarm;
        r.phases = rr.phases;
        r.slip_max_after = slip_max;
        r.slip_limit = 3 * v_peak_after + 0.3;
      } catch (...) {
        std::lock_guard lk(mu);
        if (!error) error = std::current_exception();
      }
      std::lock_guard lk(mu);
      ++done;
      if (on_progress) on_progress(done, results.size());
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < n; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  return results;
}

double quantile(std::vector<double> x, double q) {
  if (x.empty()) return kNaN;
  std::sort(x.begin(), x.end());
  const double pos = q * static_cast<double>(x.size() - 1);
  const auto i = static_cast<std::size_t>(std::floor(pos));
  if (i + 1 >= x.size()) return x.back();
  const double f = pos - static_cast<double>(i);
  if (!std::isfinite(x[i + 1])) return f > 0 ? x[i + 1] : x[i];
  return x[i] + f * (x[i + 1] - x[i]);
}

std::vector<BatteryRow> summarize(const std::vector<BatteryCase>& cases,
                                  const std::vector<BatteryResult>& results) {
  std::vector<std::string> order;
  for (const auto& r : results)
    if (std::find(order.begin(), order.end(), r.strategy) == order.end()) order.push_back(r.strategy);
  static const char* kKinds[] = {"traction/before", "traction/up", "traction/down",
                                 "braking/before",  "braking/up",  "braking/down"};
  std::vector<BatteryRow> rows;
  for (const auto& s : order) {
    for (const char* kind : kKinds) {
      BatteryRow row;
      row.strategy = s;
      row.kind = kind;
      std::vector<double> util, track, rec;
      for (const auto& r : results) {
        if (r.strategy != s) continue;
        const BatteryCase& c = cases[r.case_index];
        const std::string side = c.braking ? "braking/" : "traction/";
        const bool before = side + "before" == kind;
        const bool after = side + (c.change_up ? "up" : "down") == kind;
        if (!before && !after) continue;
        const std::size_t idx = before ? 0 : 1;
        if (before && r.state != RunState::completed) ++row.faulted;
        if (after) {
          if (r.slip_max_after > r.slip_limit) ++row.slip_violations;
          const double ratio = r.slip_limit > 0 ? r.slip_max_after / r.slip_limit : kNaN;
          if (std::isfinite(ratio)) row.slip_ratio_max = std::isfinite(row.slip_ratio_max) ? std::max(row.slip_ratio_max, ratio) : ratio;
        }
        ++row.n;
        const PhaseMetrics* m = idx < r.phases.size() ? &r.phases[idx] : nullptr;
        const double u = m && std::isfinite(m->utilisation) ? m->utilisation : 0.0;  // missing = failed
        util.push_back(u);
        if (u < 0.97) ++row.below_target;
        if (m && std::isfinite(m->tracking)) track.push_back(m->tracking);
        if (after) {
          const double rs = m ? m->recovery_s : kNaN;
          if (!std::isfinite(rs)) ++row.unrecovered;
          rec.push_back(std::isfinite(rs) ? rs : INFINITY);
        }
      }
      row.util_min = util.empty() ? kNaN : *std::min_element(util.begin(), util.end());
      row.util_p10 = quantile(util, 0.1);
      row.util_median = quantile(util, 0.5);
      row.tracking_median = quantile(track, 0.5);
      row.recovery_median = quantile(rec, 0.5);
      row.recovery_p90 = quantile(rec, 0.9);
      rows.push_back(row);
    }
  }
  return rows;
}

}  // namespace matbench::core
