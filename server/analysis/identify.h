#pragma once
// Adhesion-curve identification: fits one of the plant's adhesion families to measured
// (v_slip, mu_hat) points of a run's phase. Pure code (no I/O); the CLI and REST feed it points
// read from the run store or a CSV.
//
//  - double_exponential  mu(w) = c (e^{-a w} - e^{-b w}): a, b, c fitted, b > a > 0
//  - polach              mu0, A, B, kA, kS fitted with Kv held at Config::polach_Kv: in Polach's
//                        formula Kv only appears in the products kA*Kv and kS*Kv, so it cannot be
//                        told apart from kA and kS and fitting it too would leave a flat direction
//  - table               binned medians of mu over slip (lower median, so a noise-free point set
//                        gives knots on the curve) interpolated by the plant's PCHIP
//
// The analytic fits minimise sum rho(r_i^2), r_i = mu_model(|v_i|) - sign(v_i) mu_i, with a Cauchy
// loss rho of scale Config::loss_scale (points far off the curve, the transients of a search,
// weigh like log instead of a square), parameter bounds, Ceres' Levenberg-Marquardt, several
// starts. Confidence intervals: covariance s^2 (J^T J)^{-1} from the Jacobian of the plain
// residuals at the optimum, s^2 = SSR / (n - p), +-1.96 sigma; the peak's by the delta method.
// Samples 1 ms apart are correlated, so these intervals are optimistic (they treat every point
// as an independent measurement): read them as the fit's conditioning, not as a guarantee.
// Where the fit needed the weak prior (the data leave parameters undetermined) the Jacobian's
// interval describes the prior, not the data: v_peak's interval is then the plateau, the slips
// where the fitted curve lies within 2 mu_resolution of its peak (any curve within mu_resolution
// of the fitted one could peak there). An interval reaching further than peak_slip_tolerance
// from v_peak is a warning: the curve is too flat on top for these points to place its peak.
#include <cstddef>
#include <stdexcept>
#include <string>
#include <span>
#include <vector>

#include "control/params.h"
#include "plant/adhesion.h"

namespace matbench::analysis {

//! One measured point of the mu-slip plane.
struct SlipPoint {
  double v_slip = 0;  //!< [m/s] slip velocity (either sign: the curve is odd)
  double mu = 0;      //!< [-] adhesion estimate mu_hat
};

enum class ModelFamily { double_exponential, polach, table };

//! "double_exponential" | "polach" | "table"; throws ParamError(field) for anything else.
ModelFamily parse_model_family(const std::string& name, const std::string& field = "model");
const char* model_family_name(ModelFamily f);

//! Thrown when the points cannot give a curve (too few, no slip activity, no convergence):
//! the message says what was found and what is needed.
class IdentifyError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct IdentifyConfig {
  ModelFamily model = ModelFamily::double_exponential;  //!< family to fit
  std::size_t min_points = 50;   //!< [-] fewer usable points is an error
  double min_slip_span = 0.03;   //!< [m/s] points must span at least this much slip (else "no slip activity")
  double loss_scale = 0.01;      //!< [-] Cauchy loss scale on the mu residual
  double polach_Kv = 55.0;       //!< [s/m] Polach's lumped Kv, held fixed (see above)
  int table_bins = 16;           //!< [-] slip bins of a table fit (2..200)
  std::size_t table_min_per_bin = 5;  //!< [-] a bin with fewer points is skipped
  double falling_margin = 0.02;  //!< [m/s] data must reach this far past the peak slip ...
  double falling_fraction = 0.02;  //!< [-] ... with at least this fraction of the points, else a warning
  std::size_t max_points = 6000;  //!< [-] above this, points are thinned evenly before the fit
  double max_condition = 1e-10;  //!< [-] smallest/largest eigenvalue of J^T J below this: ill-posed ...
  double prior_weight = 1e-3;    //!< [-] ... then refit with this weak prior (times sqrt(n)); 0 = never
  //! [-] the smallest mu difference the points resolve: the systematic error of observer-matched
  //! points (within 1.5e-4 of the true curve on the simulated paper-dry-wet FLC run), rounded up
  double mu_resolution = 2.5e-4;
  //! [m/s] a v_peak interval reaching further than this from v_peak gives a "peak slip not
  //! determined" warning (the issue's 0.03 m/s)
  double peak_slip_tolerance = 0.03;

  //! Throws ParamError naming the field, value and limit.
  void validate() const;
};

//! One fitted parameter with its 95 % confidence interval.
struct ParamEstimate {
  std::string name;
  double value = 0;
  double std_error = 0;  //!< [same unit as value] NaN when the Jacobian is rank deficient
  double lo = 0, hi = 0;  //!< value -+ 1.96 std_error
};

struct IdentifyResult {
  plant::AdhesionSpec model;       //!< the curve, as sequences take it
  double mu_peak = 0;              //!< [-] its peak on v >= 0
  double v_peak = 0;               //!< [m/s] slip of the peak
  double rms = 0;                  //!< [-] RMS of the plain residuals over the used points
  double slip_lo = 0, slip_hi = 0; //!< [m/s] covered |v_slip| range
  std::size_t points = 0;          //!< used points (after dropping non-finite ones, before thinning)
  std::vector<ParamEstimate> params;  //!< fitted parameters (table: knots' mu) with CIs
  ParamEstimate mu_peak_ci, v_peak_ci;  //!< delta-method intervals of the peak
  std::vector<std::string> warnings;    //!< e.g. the falling side never visited
};

//! Fits cfg.model to the points. Non-finite points are dropped. Throws IdentifyError when they
//! cannot define a curve, ParamError for a bad cfg.
IdentifyResult identify(std::span<const SlipPoint> points, const IdentifyConfig& cfg);

}  // namespace matbench::analysis
