#include "plant/adhesion.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "control/params.h"

namespace matbench::plant {
namespace {

using matbench::format_number;

[[noreturn]] void fail(const std::string& msg) { throw std::invalid_argument(msg); }

void require_finite(const char* family, const char* name, double v) {
  if (!std::isfinite(v)) {
    fail(std::string(family) + ": " + name + " = " + format_number(v) + " is not a finite number");
  }
}

void require_above(const char* family, const char* name, double v, double limit) {
  require_finite(family, name, v);
  if (!(v > limit)) {
    fail(std::string(family) + ": " + name + " = " + format_number(v) +
         " must be greater than " + format_number(limit));
  }
}

void require_in(const char* family, const char* name, double v, double lo, double hi) {
  require_finite(family, name, v);
  if (v < lo || v > hi) {
    fail(std::string(family) + ": " + name + " = " + format_number(v) + " is outside [" +
         format_number(lo) + ", " + format_number(hi) + "]");
  }
}

// mu and d mu/dw on w = |v| >= 0 for each family. The caller applies the odd symmetry:
// mu(v) = sign(v) mu(|v|), d mu/dv (v) = d mu/dw (|v|) (the derivative of an odd function is even).

std::pair<double, double> de_eval(const DoubleExponentialParams& p, double w) {
  const double ea = std::exp(-p.a * w);
  // exp(-b w) < 1e-17 beyond b w = 40: skip it, it cannot change a double sum with ea.
  const double eb = p.b * w < 40.0 ? std::exp(-p.b * w) : 0.0;
  return {p.c * (ea - eb), p.c * (p.b * eb - p.a * ea)};
}

std::pair<double, double> polach_eval(const PolachParams& p, double w) {
  constexpr double k2pi = 2.0 / std::numbers::pi;
  const double eB = std::exp(-p.B * w);
  const double mu_f = p.mu0 * ((1.0 - p.A) * eB + p.A);
  const double dmu_f = -p.mu0 * (1.0 - p.A) * p.B * eB;
  const double eps = p.Kv * w / mu_f;
  const double deps = p.Kv * (mu_f - w * dmu_f) / (mu_f * mu_f);
  const double ka_e = p.kA * eps;
  const double ks_e = p.kS * eps;
  const double den = 1.0 + ka_e * ka_e;
  const double g = ka_e / den + std::atan(ks_e);
  const double dg = p.kA * (1.0 - ka_e * ka_e) / (den * den) + p.kS / (1.0 + ks_e * ks_e);
  return {k2pi * mu_f * g, k2pi * (dmu_f * g + mu_f * dg * deps)};
}

// Golden-section search for the maximum of f on [lo, hi] (f unimodal there).
template <class F>
Peak golden_max(F&& f, double lo, double hi) {
  constexpr double kInvPhi = 0.6180339887498949;
  double x1 = hi - kInvPhi * (hi - lo);
  double x2 = lo + kInvPhi * (hi - lo);
  double f1 = f(x1), f2 = f(x2);
  for (int i = 0; i < 60 && hi - lo > 1e-10; ++i) {
    if (f1 < f2) {
      lo = x1;
      x1 = x2;
      f1 = f2;
      x2 = lo + kInvPhi * (hi - lo);
      f2 = f(x2);
    } else {
      hi = x2;
      x2 = x1;
      f2 = f1;
      x1 = hi - kInvPhi * (hi - lo);
      f1 = f(x1);
    }
  }
  const double x = 0.5 * (lo + hi);
  return {x, f(x)};
}

// Dense scan of f on a grid g(0..n), then golden-section refinement in the two cells around the
// best sample. The scan guards against a golden search locking onto a shoulder; the refinement
// gives the precision the scan alone would need 1e6 points for.
template <class F, class Grid>
Peak scan_peak(F&& f, Grid&& g, int n) {
  int best = 0;
  double best_mu = f(g(0));
  for (int i = 1; i <= n; ++i) {
    const double m = f(g(i));
    if (m > best_mu) {
      best_mu = m;
      best = i;
    }
  }
  const double lo = g(std::max(0, best - 1));
  const double hi = g(std::min(n, best + 1));
  Peak p = golden_max(f, lo, hi);
  if (p.mu < best_mu) p = {g(best), best_mu};  // refinement can only help
  return p;
}

// Log-spaced scan over [vmin, vmax]: adhesion peaks lie anywhere from mm/s (steep dry Polach) to
// m/s, and a geometric grid resolves both with a few hundred points (a sequence may build a
// curve while the loop runs, so the construction must stay in the tens of microseconds).
template <class F>
Peak scan_peak_log(F&& f, double vmin, double vmax, int n) {
  const double ratio = std::pow(vmax / vmin, 1.0 / n);
  return scan_peak(f, [=](int i) { return vmin * std::pow(ratio, i); }, n);
}

}  // namespace

void validate(const AdhesionSpec& spec) {
  if (const auto* de = std::get_if<DoubleExponentialParams>(&spec)) {
    constexpr const char* f = "double_exponential";
    require_above(f, "a", de->a, 0.0);
    require_finite(f, "b", de->b);
    if (!(de->b > de->a)) {
      fail(std::string(f) + ": b = " + format_number(de->b) + " must be greater than a = " +
           format_number(de->a));
    }
    require_above(f, "c", de->c, 0.0);
    // c bounds the curve from above (mu < c), so this keeps mu physically plausible.
    require_in(f, "c", de->c, 0.0, 5.0);
  } else if (const auto* po = std::get_if<PolachParams>(&spec)) {
    constexpr const char* f = "polach";
    require_above(f, "mu0", po->mu0, 0.0);
    require_in(f, "mu0", po->mu0, 0.0, 2.0);
    // A > 0 keeps mu_f = mu0 ((1 - A) e^{-B w} + A) away from 0, so eps = Kv w / mu_f stays
    // finite at any slip; a real contact keeps some friction at large slip anyway.
    require_in(f, "A", po->A, 1e-3, 1.0);
    require_in(f, "B", po->B, 0.0, 100.0);
    require_in(f, "kA", po->kA, 0.0, 100.0);
    require_in(f, "kS", po->kS, 0.0, 100.0);
    if (!(po->kA + po->kS > 0.0)) {
      fail("polach: kA + kS = " + format_number(po->kA + po->kS) +
           " must be greater than 0 (the curve would be identically zero)");
    }
    require_above(f, "Kv", po->Kv, 0.0);
    require_in(f, "Kv", po->Kv, 0.0, 1e6);
  } else {
    const auto& t = std::get<TableParams>(spec);
    const auto& pts = t.points;
    if (pts.size() < 2) {
      fail("table: needs at least 2 points, got " + std::to_string(pts.size()));
    }
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const std::string vi = "v[" + std::to_string(i) + "]";
      const std::string mi = "mu[" + std::to_string(i) + "]";
      require_finite("table", vi.c_str(), pts[i].first);
      require_finite("table", mi.c_str(), pts[i].second);
      if (pts[i].first < 0.0) {
        fail("table: " + vi + " = " + format_number(pts[i].first) + " must be >= 0");
      }
      require_in("table", mi.c_str(), pts[i].second, 0.0, 2.0);
      if (i > 0 && !(pts[i].first > pts[i - 1].first)) {
        fail("table: " + vi + " = " + format_number(pts[i].first) + " must be greater than v[" +
             std::to_string(i - 1) + "] = " + format_number(pts[i - 1].first) +
             " (v must be strictly increasing)");
      }
    }
    if (pts[0].first == 0.0 && pts[0].second != 0.0) {
      fail("table: mu[0] = " + format_number(pts[0].second) +
           " at v = 0 must be 0 (the curve is odd in slip)");
    }
  }
}

std::string family_name(const AdhesionSpec& spec) {
  switch (spec.index()) {
    case 0: return "double_exponential";
    case 1: return "polach";
    default: return "table";
  }
}

AdhesionCurve::AdhesionCurve() : AdhesionCurve(AdhesionSpec{profiles::dry()}) {}

AdhesionCurve::AdhesionCurve(AdhesionSpec spec) : spec_(std::move(spec)) {
  validate(spec_);
  if (const auto* de = std::get_if<DoubleExponentialParams>(&spec_)) {
    // d mu/dv = 0  <=>  a e^{-a v} = b e^{-b v}  <=>  v* = ln(b/a) / (b - a).
    const double v = std::log(de->b / de->a) / (de->b - de->a);
    peak_ = {v, mu(v)};
  } else if (std::holds_alternative<PolachParams>(spec_)) {
    // Polach peaks well below 10 m/s for any physical set (eps grows as Kv w / mu0); cells of
    // 5 % (240 over 1e-4..10 m/s) keep the golden bracket on the right hump.
    peak_ = scan_peak_log([this](double v) { return mu(v); }, 1e-4, 10.0, 240);
  } else {
    const auto& pts = std::get<TableParams>(spec_).points;
    // An implicit knot (0, 0) makes the curve pass through the origin, as odd symmetry demands.
    if (pts.front().first > 0.0) {
      tv_.push_back(0.0);
      tmu_.push_back(0.0);
    }
    for (const auto& [v, m] : pts) {
      tv_.push_back(v);
      tmu_.push_back(m);
    }
    const std::size_t n = tv_.size();
    // PCHIP slopes (Fritsch-Carlson monotone cubic; interior slopes by the weighted harmonic
    // mean of Fritsch & Butland, end slopes by the shape-preserving three-point formula, as in
    // SciPy's PchipInterpolator). The interpolant is monotone wherever the data are.
    std::vector<double> h(n - 1), d(n - 1);
    for (std::size_t k = 0; k + 1 < n; ++k) {
      h[k] = tv_[k + 1] - tv_[k];
      d[k] = (tmu_[k + 1] - tmu_[k]) / h[k];
    }
    tslope_.assign(n, 0.0);
    if (n == 2) {
      tslope_[0] = tslope_[1] = d[0];
    } else {
      for (std::size_t k = 1; k + 1 < n; ++k) {
        if (d[k - 1] * d[k] <= 0.0) {
          tslope_[k] = 0.0;  // local extremum or flat: a zero slope keeps it from overshooting
        } else {
          const double w1 = 2.0 * h[k] + h[k - 1];
          const double w2 = h[k] + 2.0 * h[k - 1];
          tslope_[k] = (w1 + w2) / (w1 / d[k - 1] + w2 / d[k]);
        }
      }
      auto end_slope = [](double h0, double h1, double d0, double d1) {
        double m = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
        if (m * d0 <= 0.0) {
          m = 0.0;
        } else if (d0 * d1 <= 0.0 && std::abs(m) > 3.0 * std::abs(d0)) {
          m = 3.0 * d0;
        }
        return m;
      };
      tslope_[0] = end_slope(h[0], h[1], d[0], d[1]);
      tslope_[n - 1] = end_slope(h[n - 2], h[n - 3], d[n - 2], d[n - 3]);
    }
    // A monotone piecewise interpolant takes its maximum at a knot, so the peak is exact.
    std::size_t best = 0;
    for (std::size_t k = 1; k < n; ++k)
      if (tmu_[k] > tmu_[best]) best = k;
    peak_ = {tv_[best], tmu_[best]};
  }
}

std::pair<double, double> AdhesionCurve::mu_and_slope(double v_slip) const {
  const double w = std::abs(v_slip);
  const double sign = v_slip < 0.0 ? -1.0 : 1.0;
  std::pair<double, double> r;
  switch (spec_.index()) {
    case 0: r = de_eval(*std::get_if<DoubleExponentialParams>(&spec_), w); break;
    case 1: r = polach_eval(*std::get_if<PolachParams>(&spec_), w); break;
    default: {
      const std::size_t n = tv_.size();
      if (w >= tv_[n - 1]) {
        r = {tmu_[n - 1], 0.0};  // held constant beyond the last measured point
      } else {
        // Interval k with tv_[k] <= w < tv_[k+1].
        const std::size_t k =
            static_cast<std::size_t>(std::upper_bound(tv_.begin(), tv_.end(), w) - tv_.begin()) - 1;
        const double hk = tv_[k + 1] - tv_[k];
        const double t = (w - tv_[k]) / hk;
        const double t2 = t * t, t3 = t2 * t;
        const double h00 = 2 * t3 - 3 * t2 + 1, h10 = t3 - 2 * t2 + t;
        const double h01 = -2 * t3 + 3 * t2, h11 = t3 - t2;
        const double y0 = tmu_[k], y1 = tmu_[k + 1], m0 = tslope_[k], m1 = tslope_[k + 1];
        const double y = h00 * y0 + h10 * hk * m0 + h01 * y1 + h11 * hk * m1;
        // d/dt of the Hermite basis, divided by hk for d/dw.
        const double dy = ((6 * t2 - 6 * t) * y0 + (3 * t2 - 4 * t + 1) * hk * m0 +
                           (-6 * t2 + 6 * t) * y1 + (3 * t2 - 2 * t) * hk * m1) /
                          hk;
        r = {y, dy};
      }
    }
  }
  return {sign * r.first, r.second};
}

double AdhesionCurve::mu(double v_slip) const { return mu_and_slope(v_slip).first; }

Peak blended_peak(const AdhesionCurve& dry, const AdhesionCurve& wet, double wetness) {
  const double s = std::clamp(std::isfinite(wetness) ? wetness : 0.0, 0.0, 1.0);
  if (s == 0.0) return dry.peak();
  if (s == 1.0) return wet.peak();
  auto f = [&](double v) { return (1.0 - s) * dry.mu(v) + s * wet.mu(v); };
  const double vd = dry.peak().v_slip, vw = wet.peak().v_slip;
  if (std::holds_alternative<DoubleExponentialParams>(dry.spec()) &&
      std::holds_alternative<DoubleExponentialParams>(wet.spec())) {
    // Both unimodal: below both peaks both slopes are > 0 and above both < 0, so the blend's
    // peak lies between theirs. 16 cells there plus golden section: ~60 evaluations, cheap
    // enough for truth() to refresh it as the contact wets.
    const double lo = std::min(vd, vw), hi = std::max(vd, vw);
    return scan_peak(f, [=](int i) { return lo + (hi - lo) * i / 16.0; }, 16);
  }
  // Polach sets and measured tables need not be unimodal: scan everything up to twice the
  // larger peak (and past the last knot of a table, where it is held constant).
  double vmax = std::max({2.0 * vd, 2.0 * vw, 0.05});
  for (const AdhesionCurve* c : {&dry, &wet}) {
    if (const auto* t = std::get_if<TableParams>(&c->spec())) {
      vmax = std::max(vmax, t->points.back().first);
    }
  }
  return scan_peak_log(f, 1e-4, vmax, 160);
}

namespace profiles {
DoubleExponentialParams dry() { return {0.2640, 16.901, 0.6511}; }
DoubleExponentialParams wet() { return {1.0830, 5.951, 0.4465}; }
DoubleExponentialParams p1() { return {0.25, 22.82, 0.478}; }
DoubleExponentialParams p2() { return {0.40, 11.63, 0.409}; }
DoubleExponentialParams p3() { return {0.60, 5.54, 0.367}; }
PolachParams polach_dry() { return {0.55, 0.40, 0.60, 1.00, 0.40, 55.0}; }
PolachParams polach_wet() { return {0.30, 0.40, 0.20, 0.30, 0.10, 55.0}; }
}  // namespace profiles

}  // namespace matbench::plant
