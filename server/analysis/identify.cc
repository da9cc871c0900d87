#include "server/analysis/identify.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>

namespace matbench::analysis {
namespace {

constexpr double kZ95 = 1.959963984540054;  // two-sided 95 % normal quantile
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Obs {
  double w;   // |v_slip| [m/s]
  double mu;  // sign(v) * mu, the point folded onto v >= 0 (odd curve)
};

// ---- residual functors (autodiff) ------------------------------------------------------------

struct DoubleExpResidual {
  double w, mu;
  template <class T>
  bool operator()(const T* p, T* r) const {
    using std::exp;
    r[0] = p[2] * (exp(-p[0] * w) - exp(-p[1] * w)) - mu;
    return true;
  }
};

struct PolachResidual {
  double w, mu, Kv;
  template <class T>
  bool operator()(const T* p, T* r) const {
    using std::atan;
    using std::exp;
    // p = mu0, A, B, kA, kS (plant/adhesion.h's formula, Kv fixed).
    const T mu_f = p[0] * ((T(1.0) - p[1]) * exp(-p[2] * w) + p[1]);
    const T eps = Kv * w / mu_f;
    const T ka = p[3] * eps;
    const T ks = p[4] * eps;
    r[0] = mu_f * (2.0 / M_PI) * (ka / (T(1.0) + ka * ka) + atan(ks)) - mu;
    return true;
  }
};

// ---- helpers ----------------------------------------------------------------------------------

plant::AdhesionSpec spec_of(ModelFamily f, const std::vector<double>& p, double Kv) {
  if (f == ModelFamily::double_exponential) return plant::DoubleExponentialParams{p[0], p[1], p[2]};
  return plant::PolachParams{p[0], p[1], p[2], p[3], p[4], Kv};
}

std::vector<std::string> param_names(ModelFamily f) {
  if (f == ModelFamily::double_exponential) return {"a", "b", "c"};
  return {"mu0", "A", "B", "kA", "kS"};
}

struct Bounds {
  std::vector<double> lo, hi;
};

Bounds bounds_of(ModelFamily f) {
  // Wide enough for any physical contact, tight enough to keep exp() and the Polach ratio finite.
  if (f == ModelFamily::double_exponential) return {{1e-3, 1e-2, 1e-3}, {50.0, 1000.0, 5.0}};
  return {{1e-3, 1e-3, 0.0, 0.0, 0.0}, {2.0, 1.0, 100.0, 100.0, 100.0}};
}

// Lower median (element (n-1)/2 of the sorted values): of a noise-free monotone bin it is a
// sample of the curve itself, not an average of two.
double lower_median(std::vector<double> v) {
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>((v.size() - 1) / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

struct Fit {
  std::vector<double> p;
  double cost = std::numeric_limits<double>::infinity();
  bool usable = false;
};

// Weak Gaussian prior pulling each parameter towards the start, relative to its size: used only
// when the data alone leave directions flat (see identify()).
struct PriorResidual {
  std::vector<double> p0;
  double weight;
  template <class T>
  bool operator()(const T* p, T* r) const {
    for (std::size_t i = 0; i < p0.size(); ++i) r[i] = weight * (p[i] - p0[i]) / std::max(std::abs(p0[i]), 0.1);
    return true;
  }
};

Fit solve(ModelFamily f, const std::vector<Obs>& obs, std::vector<double> start, const IdentifyConfig& cfg,
          const Bounds& bd, double prior_weight = 0) {
  ceres::Problem::Options popt;
  popt.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(popt);
  ceres::CauchyLoss loss(cfg.loss_scale);
  for (std::size_t i = 0; i < start.size(); ++i) start[i] = std::clamp(start[i], bd.lo[i], bd.hi[i]);
  double* p = start.data();
  for (const Obs& o : obs) {
    ceres::CostFunction* cf = nullptr;
    if (f == ModelFamily::double_exponential)
      cf = new ceres::AutoDiffCostFunction<DoubleExpResidual, 1, 3>(new DoubleExpResidual{o.w, o.mu});
    else
      cf = new ceres::AutoDiffCostFunction<PolachResidual, 1, 5>(new PolachResidual{o.w, o.mu, cfg.polach_Kv});
    problem.AddResidualBlock(cf, &loss, p);
  }
  if (prior_weight > 0) {
    if (f == ModelFamily::double_exponential)
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PriorResidual, 3, 3>(new PriorResidual{start, prior_weight}),
                               nullptr, p);
    else
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PriorResidual, 5, 5>(new PriorResidual{start, prior_weight}),
                               nullptr, p);
  }
  for (std::size_t i = 0; i < start.size(); ++i) {
    problem.SetParameterLowerBound(p, static_cast<int>(i), bd.lo[i]);
    problem.SetParameterUpperBound(p, static_cast<int>(i), bd.hi[i]);
  }
  ceres::Solver::Options opt;
  opt.linear_solver_type = ceres::DENSE_QR;
  opt.max_num_iterations = 300;
  opt.function_tolerance = 1e-15;
  opt.gradient_tolerance = 1e-15;
  opt.parameter_tolerance = 1e-14;
  opt.logging_type = ceres::SILENT;
  opt.minimizer_progress_to_stdout = false;
  opt.num_threads = 1;
  ceres::Solver::Summary sum;
  ceres::Solve(opt, &problem, &sum);
  Fit r;
  r.p = start;
  r.cost = sum.final_cost;
  r.usable = sum.IsSolutionUsable() && std::all_of(start.begin(), start.end(), [](double x) { return std::isfinite(x); });
  if (f == ModelFamily::double_exponential) r.usable = r.usable && start[1] > start[0];
  if (r.usable) {
    try {
      plant::validate(spec_of(f, start, cfg.polach_Kv));
    } catch (const std::invalid_argument&) {
      r.usable = false;
    }
  }
  return r;
}

// Starts for the double exponential: a grid over (a, b/a) with c solved linearly (the model is
// linear in c), the best few refined by the robust solver.
std::vector<std::vector<double>> double_exp_starts(const std::vector<Obs>& obs) {
  struct Cand {
    double sse, a, b, c;
  };
  std::vector<Cand> cands;
  for (int i = 0; i < 14; ++i) {
    const double a = 0.02 * std::pow(250.0, i / 13.0);  // 0.02 .. 5 s/m
    for (int j = 0; j < 16; ++j) {
      const double b = a * 1.5 * std::pow(400.0, j / 15.0);  // b/a 1.5 .. 600
      double sgy = 0, sgg = 0;
      for (const Obs& o : obs) {
        const double g = std::exp(-a * o.w) - std::exp(-b * o.w);
        sgy += g * o.mu;
        sgg += g * g;
      }
      if (!(sgg > 0)) continue;
      const double c = std::clamp(sgy / sgg, 1e-3, 5.0);
      double sse = 0;
      for (const Obs& o : obs) {
        const double e = c * (std::exp(-a * o.w) - std::exp(-b * o.w)) - o.mu;
        sse += std::min(e * e, 0.01);  // capped, so outliers cannot pick the start
      }
      cands.push_back({sse, a, b, c});
    }
  }
  std::sort(cands.begin(), cands.end(), [](const Cand& x, const Cand& y) { return x.sse < y.sse; });
  std::vector<std::vector<double>> starts;
  for (std::size_t k = 0; k < std::min<std::size_t>(4, cands.size()); ++k)
    starts.push_back({cands[k].a, cands[k].b, cands[k].c});
  return starts;
}

// Starts for Polach: the published dry and wet sets (domain.md section 2) and a few shapes
// between them, scaled so mu0 matches the data's highest binned level.
std::vector<std::vector<double>> polach_starts(const std::vector<Obs>& obs) {
  double top = 0;
  for (const Obs& o : obs) top = std::max(top, o.mu);
  const std::array<std::array<double, 5>, 5> shapes{{{0.55, 0.40, 0.60, 1.00, 0.40},
                                                      {0.30, 0.40, 0.20, 0.30, 0.10},
                                                      {0.50, 0.30, 1.00, 0.50, 0.20},
                                                      {0.50, 0.60, 0.30, 2.00, 0.50},
                                                      {0.50, 0.20, 2.00, 0.20, 0.05}}};
  std::vector<std::vector<double>> starts;
  for (const auto& s : shapes) {
    const double scale = top > 0 ? 1.1 * top / (s[0] * 0.9) : 1.0;
    starts.push_back({s[0] * scale, s[1], s[2], s[3], s[4]});
  }
  return starts;
}

// Plain-residual Jacobian at p (n x k), by the same autodiff functors.
Eigen::MatrixXd jacobian(ModelFamily f, const std::vector<Obs>& obs, const std::vector<double>& p, double Kv) {
  const int k = static_cast<int>(p.size());
  Eigen::MatrixXd J(static_cast<Eigen::Index>(obs.size()), k);
  std::vector<double> row(static_cast<std::size_t>(k));
  const double* params[] = {p.data()};
  for (std::size_t i = 0; i < obs.size(); ++i) {
    double r = 0;
    double* jac[] = {row.data()};
    if (f == ModelFamily::double_exponential) {
      ceres::AutoDiffCostFunction<DoubleExpResidual, 1, 3> cf(new DoubleExpResidual{obs[i].w, obs[i].mu});
      cf.Evaluate(params, &r, jac);
    } else {
      ceres::AutoDiffCostFunction<PolachResidual, 1, 5> cf(new PolachResidual{obs[i].w, obs[i].mu, Kv});
      cf.Evaluate(params, &r, jac);
    }
    for (int c = 0; c < k; ++c) J(static_cast<Eigen::Index>(i), c) = row[static_cast<std::size_t>(c)];
  }
  return J;
}

ParamEstimate estimate(std::string name, double value, double se) {
  ParamEstimate e{std::move(name), value, se, kNaN, kNaN};
  if (std::isfinite(se)) {
    e.lo = value - kZ95 * se;
    e.hi = value + kZ95 * se;
  }
  return e;
}

void check_falling_side(IdentifyResult& res, const std::vector<Obs>& all, const IdentifyConfig& cfg) {
  std::size_t past = 0;
  for (const Obs& o : all) past += o.w > res.v_peak + cfg.falling_margin ? 1 : 0;
  const double frac = static_cast<double>(past) / static_cast<double>(all.size());
  if (frac < cfg.falling_fraction) {
    res.warnings.push_back("falling side not visited: " + std::to_string(past) + " of " +
                           std::to_string(all.size()) + " points lie beyond the peak slip " +
                           format_number(res.v_peak) + " m/s + " + format_number(cfg.falling_margin) +
                           " m/s (data reach " + format_number(res.slip_hi) +
                           " m/s), so the peak is an extrapolation");
  }
}

// [m/s] the slips either side of v_peak where the curve falls `depth` below its peak: a step scan
// outward (the curve need not be unimodal far out) refined by bisection in the crossing cell;
// 0 and 10 m/s (the scan range of plant/adhesion.cc's peak) bound it.
std::pair<double, double> plateau(const plant::AdhesionCurve& c, double depth) {
  const double v0 = c.peak().v_slip, level = c.peak().mu - depth, h = 1e-3;
  auto edge = [&](double dir, double limit) {
    double in = v0;
    for (double out = v0 + dir * h;; out += dir * h) {
      if (dir * (out - limit) >= 0) return limit;
      if (c.mu(out) < level) {
        for (int i = 0; i < 40; ++i) {
          const double mid = 0.5 * (in + out);
          (c.mu(mid) < level ? out : in) = mid;
        }
        return 0.5 * (in + out);
      }
      in = out;
    }
  };
  return {edge(-1.0, 0.0), edge(1.0, 10.0)};
}

void check_peak_interval(IdentifyResult& res, const IdentifyConfig& cfg, bool from_plateau) {
  const ParamEstimate& ci = res.v_peak_ci;
  const bool wide = !(std::isfinite(ci.lo) && std::isfinite(ci.hi)) || res.v_peak - ci.lo > cfg.peak_slip_tolerance ||
                    ci.hi - res.v_peak > cfg.peak_slip_tolerance;
  if (!wide) return;
  std::string w = "peak slip not determined to +-" + format_number(cfg.peak_slip_tolerance) + " m/s: ";
  w += std::isfinite(ci.lo) && std::isfinite(ci.hi)
           ? "its 95 % interval is " + format_number(ci.lo) + " to " + format_number(ci.hi) + " m/s"
           : std::string("it has no confidence interval");
  if (from_plateau)
    w += ", where the fitted curve lies within " + format_number(2 * cfg.mu_resolution) + " of its peak mu " +
         format_number(res.mu_peak) + " (the points resolve mu to " + format_number(cfg.mu_resolution) +
         "): the curve is too flat on top for these data to place its peak; the peak mu is determined";
  res.warnings.push_back(std::move(w));
}

IdentifyResult fit_table(const std::vector<Obs>& all, const IdentifyConfig& cfg) {
  double lo = std::numeric_limits<double>::infinity(), hi = 0;
  for (const Obs& o : all) {
    lo = std::min(lo, o.w);
    hi = std::max(hi, o.w);
  }
  const int nb = cfg.table_bins;
  const double width = (hi - lo) / nb;
  std::vector<std::vector<double>> bw(static_cast<std::size_t>(nb)), bm(static_cast<std::size_t>(nb));
  for (const Obs& o : all) {
    const int k = std::min(nb - 1, static_cast<int>((o.w - lo) / width));
    bw[static_cast<std::size_t>(k)].push_back(o.w);
    bm[static_cast<std::size_t>(k)].push_back(o.mu);
  }
  plant::TableParams t;
  IdentifyResult res;
  std::vector<double> knot_se;
  std::vector<std::pair<double, double>> knot_range;
  for (int k = 0; k < nb; ++k) {
    const auto& w = bw[static_cast<std::size_t>(k)];
    const auto& m = bm[static_cast<std::size_t>(k)];
    if (w.size() < cfg.table_min_per_bin) continue;
    const double vk = lower_median(w);
    const double mk = std::clamp(lower_median(m), 0.0, 2.0);
    if (!(vk > 0.0) || (!t.points.empty() && !(vk > t.points.back().first))) continue;
    // Standard error of a median: 1.2533 sigma / sqrt(n), sigma from the MAD (1.4826 MAD).
    std::vector<double> dev(m.size());
    for (std::size_t i = 0; i < m.size(); ++i) dev[i] = std::abs(m[i] - mk);
    const double sigma = 1.4826 * lower_median(dev);
    t.points.push_back({vk, mk});
    knot_se.push_back(1.2533 * sigma / std::sqrt(static_cast<double>(m.size())));
    knot_range.push_back({lo + k * width, lo + (k + 1) * width});
  }
  if (t.points.size() < 2) {
    throw IdentifyError("identify (table): only " + std::to_string(t.points.size()) + " of " +
                        std::to_string(nb) + " slip bins hold at least " + std::to_string(cfg.table_min_per_bin) +
                        " points; at least 2 are needed");
  }
  const plant::AdhesionCurve curve(t);
  res.model = t;
  res.mu_peak = curve.peak().mu;
  res.v_peak = curve.peak().v_slip;
  for (std::size_t i = 0; i < t.points.size(); ++i) {
    res.params.push_back(estimate("mu[" + std::to_string(i) + "]", t.points[i].second, knot_se[i]));
    if (t.points[i].first == res.v_peak) {
      res.mu_peak_ci = estimate("mu_peak", res.mu_peak, knot_se[i]);
      // The peak slip of a table is known to its bin.
      res.v_peak_ci = {"v_peak", res.v_peak, width / std::sqrt(12.0), knot_range[i].first, knot_range[i].second};
    }
  }
  return res;
}

}  // namespace

ModelFamily parse_model_family(const std::string& name, const std::string& field) {
  if (name == "double_exponential") return ModelFamily::double_exponential;
  if (name == "polach") return ModelFamily::polach;
  if (name == "table") return ModelFamily::table;
  throw ParamError(field, field + " = '" + name + "' is not one of double_exponential, polach, table");
}

const char* model_family_name(ModelFamily f) {
  switch (f) {
    case ModelFamily::double_exponential: return "double_exponential";
    case ModelFamily::polach: return "polach";
    default: return "table";
  }
}

void IdentifyConfig::validate() const {
  auto range = [](const char* field, double v, double lo, double hi, const char* unit) {
    if (!std::isfinite(v) || v < lo || v > hi)
      throw ParamError(field, std::string(field) + " = " + format_number(v) + " is outside [" + format_number(lo) +
                                  ", " + format_number(hi) + "] " + unit);
  };
  range("min_points", static_cast<double>(min_points), 10, 1e7, "points");
  range("min_slip_span", min_slip_span, 0.0, 10.0, "m/s");
  range("loss_scale", loss_scale, 1e-5, 1.0, "");
  range("polach_Kv", polach_Kv, 1e-3, 1e6, "s/m");
  range("table_bins", table_bins, 2, 200, "bins");
  range("table_min_per_bin", static_cast<double>(table_min_per_bin), 1, 1e6, "points");
  range("falling_margin", falling_margin, 0.0, 10.0, "m/s");
  range("falling_fraction", falling_fraction, 0.0, 1.0, "");
  range("max_points", static_cast<double>(max_points), 100, 1e7, "points");
  range("prior_weight", prior_weight, 0.0, 1.0, "");
  range("max_condition", max_condition, 1e-20, 1e-2, "");
  range("mu_resolution", mu_resolution, 0.0, 0.1, "");
  range("peak_slip_tolerance", peak_slip_tolerance, 0.0, 10.0, "m/s");
}

IdentifyResult identify(std::span<const SlipPoint> points, const IdentifyConfig& cfg) {
  cfg.validate();
  std::vector<Obs> all;
  all.reserve(points.size());
  for (const SlipPoint& p : points) {
    if (!std::isfinite(p.v_slip) || !std::isfinite(p.mu)) continue;
    all.push_back({std::abs(p.v_slip), p.v_slip < 0 ? -p.mu : p.mu});
  }
  if (all.size() < cfg.min_points) {
    throw IdentifyError("identify: " + std::to_string(all.size()) + " usable (finite) points, at least " +
                        std::to_string(cfg.min_points) + " are needed");
  }
  double lo = std::numeric_limits<double>::infinity(), hi = 0, mu_max = -1;
  for (const Obs& o : all) {
    lo = std::min(lo, o.w);
    hi = std::max(hi, o.w);
    mu_max = std::max(mu_max, o.mu);
  }
  if (hi - lo < cfg.min_slip_span) {
    throw IdentifyError("identify: no slip activity: |v_slip| only spans [" + format_number(lo) + ", " +
                        format_number(hi) + "] m/s, at least " + format_number(cfg.min_slip_span) +
                        " m/s of slip range is needed (did the wheel slip in this phase?)");
  }
  if (!(mu_max > 0)) {
    throw IdentifyError("identify: no positive adhesion among the points (highest mu " + format_number(mu_max) +
                        "): nothing to fit");
  }

  IdentifyResult res;
  if (cfg.model == ModelFamily::table) {
    res = fit_table(all, cfg);
  } else {
    // Thin evenly: the fit's cost is linear in the points, and 1 ms samples are highly
    // correlated, so a few thousand carry the information of tens of thousands.
    std::vector<Obs> used;
    const std::size_t stride = (all.size() + cfg.max_points - 1) / cfg.max_points;
    for (std::size_t i = 0; i < all.size(); i += stride) used.push_back(all[i]);
    const Bounds bd = bounds_of(cfg.model);
    const auto starts =
        cfg.model == ModelFamily::double_exponential ? double_exp_starts(used) : polach_starts(used);
    Fit best;
    for (const auto& s : starts) {
      Fit f = solve(cfg.model, used, s, cfg, bd);
      if (f.usable && f.cost < best.cost) best = f;
    }
    // Data that cover only the top of a curve (a MAT strategy holding the peak) fix its level,
    // slope and curvature there, not all of Polach's five parameters: the Jacobian is then
    // (nearly) singular and the unregularised fit wanders along the flat directions, often to
    // a peak far outside the data. Refit with a weak prior towards each start (each parameter
    // pulled by prior_weight * relative change), so those directions stay at a physical shape
    // and the data decide the rest.
    bool regularised = false;
    if (best.usable && cfg.prior_weight > 0) {
      const Eigen::MatrixXd J0 = jacobian(cfg.model, used, best.p, cfg.polach_Kv);
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es0(J0.transpose() * J0);
      const double e0max = es0.eigenvalues().maxCoeff(), e0min = es0.eigenvalues().minCoeff();
      const plant::AdhesionCurve c0(spec_of(cfg.model, best.p, cfg.polach_Kv));
      const bool peak_outside = c0.peak().v_slip < lo || c0.peak().v_slip > 2.0 * hi;
      if (!(e0min > e0max * cfg.max_condition) || peak_outside) {
        Fit reg;
        for (const auto& s : starts) {
          Fit f = solve(cfg.model, used, s, cfg, bd, cfg.prior_weight * std::sqrt(static_cast<double>(used.size())));
          if (f.usable && f.cost < reg.cost) reg = f;
        }
        if (reg.usable) {
          best = reg;
          regularised = true;
        }
      }
    }
    if (!best.usable) {
      throw IdentifyError(std::string("identify (") + model_family_name(cfg.model) + "): the fit did not converge to a "
                          "valid curve from any of " + std::to_string(starts.size()) + " starts");
    }
    res.model = spec_of(cfg.model, best.p, cfg.polach_Kv);
    const plant::AdhesionCurve curve(res.model);
    res.mu_peak = curve.peak().mu;
    res.v_peak = curve.peak().v_slip;

    // Covariance from the Jacobian of the plain residuals.
    const Eigen::MatrixXd J = jacobian(cfg.model, used, best.p, cfg.polach_Kv);
    double ssr = 0;
    for (const Obs& o : used) {
      const double e = curve.mu(o.w) - o.mu;
      ssr += e * e;
    }
    const auto k = static_cast<Eigen::Index>(best.p.size());
    const double dof = static_cast<double>(used.size()) - static_cast<double>(k);
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(JtJ);
    const double emax = es.eigenvalues().maxCoeff(), emin = es.eigenvalues().minCoeff();
    Eigen::MatrixXd cov = Eigen::MatrixXd::Constant(k, k, kNaN);
    if (emax > 0 && emin > emax * 1e-14 && dof > 0) cov = JtJ.inverse() * (ssr / dof);
    const auto names = param_names(cfg.model);
    for (Eigen::Index i = 0; i < k; ++i)
      res.params.push_back(estimate(names[static_cast<std::size_t>(i)], best.p[static_cast<std::size_t>(i)],
                                    std::sqrt(cov(i, i))));
    if (regularised)
      res.warnings.push_back("the data leave some parameters undetermined (they cover " + format_number(lo) + " to " +
                             format_number(hi) + " m/s only): those were held near a published shape by a weak prior");
    if (!std::isfinite(cov(0, 0))) res.warnings.push_back("the Jacobian is rank deficient: no confidence intervals");

    // Delta method for the peak: gradient of (mu*, v*) by central differences.
    Eigen::VectorXd gm(k), gv(k);
    bool grad_ok = true;
    for (Eigen::Index i = 0; i < k; ++i) {
      std::vector<double> pp = best.p, pm = best.p;
      const double h = 1e-6 * std::max(std::abs(best.p[static_cast<std::size_t>(i)]), 1e-3);
      pp[static_cast<std::size_t>(i)] += h;
      pm[static_cast<std::size_t>(i)] -= h;
      try {
        const plant::AdhesionCurve cp(spec_of(cfg.model, pp, cfg.polach_Kv));
        const plant::AdhesionCurve cm(spec_of(cfg.model, pm, cfg.polach_Kv));
        gm(i) = (cp.peak().mu - cm.peak().mu) / (2 * h);
        gv(i) = (cp.peak().v_slip - cm.peak().v_slip) / (2 * h);
      } catch (const std::invalid_argument&) {
        grad_ok = false;  // at a bound: the perturbed curve is not valid
      }
    }
    const double sm = grad_ok ? std::sqrt(gm.dot(cov * gm)) : kNaN;
    const double sv = grad_ok ? std::sqrt(gv.dot(cov * gv)) : kNaN;
    res.mu_peak_ci = estimate("mu_peak", res.mu_peak, sm);
    res.v_peak_ci = estimate("v_peak", res.v_peak, sv);
    const bool from_plateau = regularised || !std::isfinite(sv);
    if (from_plateau) {
      const auto [vlo, vhi] = plateau(curve, 2 * cfg.mu_resolution);
      res.v_peak_ci = {"v_peak", res.v_peak, kNaN, vlo, vhi};
    }
    check_peak_interval(res, cfg, from_plateau);
  }

  const plant::AdhesionCurve curve(res.model);
  double ss = 0;
  for (const Obs& o : all) {
    const double e = curve.mu(o.w) - o.mu;
    ss += e * e;
  }
  res.rms = std::sqrt(ss / static_cast<double>(all.size()));
  res.slip_lo = lo;
  res.slip_hi = hi;
  res.points = all.size();
  check_falling_side(res, all, cfg);
  return res;
}

}  // namespace matbench::analysis
