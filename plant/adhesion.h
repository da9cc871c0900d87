#pragma once
// Adhesion (creep-force) models of the wheel-roller contact: mu = f(v_slip), v_slip in [m/s].
// Every model is odd-symmetric in slip: mu(-v) = -mu(v), mu(0) = 0.
//
// Families (../shared/guides/domain.md section 2):
//  - double exponential  mu(v) = c * (exp(-a v) - exp(-b v)),  b > a > 0,
//                        peak at v* = ln(b/a) / (b - a)
//  - Polach (Wear 258, 2005) with one lumped K_v for the rig:
//        mu_f(w) = mu0 * ((1 - A) exp(-B w) + A)
//        eps     = K_v * w / mu_f(w)
//        mu(w)   = mu_f(w) * (2/pi) * (kA eps / (1 + (kA eps)^2) + atan(kS eps))
//  - table: measured points (v, mu) for v >= 0, interpolated monotonically (PCHIP,
//           Fritsch-Carlson), held constant beyond the last point, mirrored for v < 0.
//           A first point with v > 0 gets an implicit knot (0, 0) before it; a point at v = 0
//           must have mu = 0. The peak of a table is its highest knot (PCHIP cannot overshoot).
//
// A model is built once (allocation there) and evaluated in the loop without allocating.
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace matbench::plant {

struct DoubleExponentialParams {
  double a = 0.2640;  //!< [s/m] slow decay rate, > 0
  double b = 16.901;  //!< [s/m] fast rise rate, > a
  double c = 0.6511;  //!< [-] scale
};

struct PolachParams {
  double mu0 = 0.55;  //!< [-] friction coefficient at zero slip
  double A = 0.40;    //!< [-] ratio of limit friction at infinite slip to mu0
  double B = 0.60;    //!< [s/m] exponential friction decrease rate
  double kA = 1.00;   //!< [-] reduction factor in the adhesion area
  double kS = 0.40;   //!< [-] reduction factor in the slip area
  double Kv = 55.0;   //!< [s/m] lumped gradient-of-tangential-stress constant of the rig
};

struct TableParams {
  std::vector<std::pair<double, double>> points;  //!< (v_slip [m/s] >= 0, mu [-]), v increasing
};

//! The data that defines an adhesion curve (what a sequence's `model` object holds).
using AdhesionSpec = std::variant<DoubleExponentialParams, PolachParams, TableParams>;

//! Throws std::invalid_argument naming the parameter and its limit when a spec is unusable
//! (b <= a, negative values, fewer than 2 table points, non-increasing v, mu outside [0, 2] ...).
void validate(const AdhesionSpec& spec);

//! Short family name: "double_exponential", "polach" or "table".
std::string family_name(const AdhesionSpec& spec);

//! Peak of a curve on v >= 0.
struct Peak {
  double v_slip = 0;  //!< [m/s] slip velocity of the maximum
  double mu = 0;      //!< [-] maximum adhesion coefficient
};

//! An evaluable adhesion curve. Cheap to copy for the analytic families.
class AdhesionCurve {
 public:
  AdhesionCurve();  //!< the domain's dry double-exponential curve
  explicit AdhesionCurve(AdhesionSpec spec);  //!< validates; throws std::invalid_argument

  //! mu(v) [-] for v [m/s] of either sign.
  double mu(double v_slip) const;
  //! mu and d mu / d v [s/m] at v, for the semi-implicit integrator.
  std::pair<double, double> mu_and_slope(double v_slip) const;
  //! The curve's maximum on v >= 0 (computed once at construction, numerically where needed).
  const Peak& peak() const { return peak_; }
  const AdhesionSpec& spec() const { return spec_; }

 private:
  AdhesionSpec spec_;
  std::vector<double> tv_, tmu_, tslope_;  // table knots and PCHIP slopes
  Peak peak_;
};

//! Peak of the blend (1 - s) * dry + s * wet on v >= 0, by dense scan plus golden-section
//! refinement (the blend of two unimodal curves need not have a closed form).
Peak blended_peak(const AdhesionCurve& dry, const AdhesionCurve& wet, double wetness);

//! The built-in profiles of domain.md section 2.
namespace profiles {
DoubleExponentialParams dry();  //!< a 0.2640, b 16.901, c 0.6511: peak 0.600 @ 0.25 m/s
DoubleExponentialParams wet();  //!< a 1.0830, b 5.951,  c 0.4465: peak 0.250 @ 0.35 m/s
DoubleExponentialParams p1();   //!< a 0.25, b 22.82, c 0.478: peak 0.450 @ 0.20 m/s
DoubleExponentialParams p2();   //!< a 0.40, b 11.63, c 0.409: peak 0.350 @ 0.30 m/s
DoubleExponentialParams p3();   //!< a 0.60, b 5.54,  c 0.367: peak 0.250 @ 0.45 m/s
PolachParams polach_dry();      //!< peak 0.491 @ 0.168 m/s
PolachParams polach_wet();      //!< peak 0.271 @ 0.454 m/s
}  // namespace profiles

}  // namespace matbench::plant
