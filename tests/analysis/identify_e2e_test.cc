// The self-test of identification on the simulated rig: a run on a known curve, identified from
// its own samples (mu_hat from the observer, slip from the encoders, default sensor noise),
// recovers the curve's peak within 0.01 in mu and 0.03 m/s in slip.
#include <gtest/gtest.h>

#include "server/analysis/run_identify.h"
#include "server/core/run.h"

namespace matbench::analysis {
namespace {

using nlohmann::json;

struct Recorded {
  std::vector<core::Sample> samples;
  std::vector<PhaseWindow> phases;
  PointFilter filter;  // from the run's effective parameters and rig, as a stored run's
  core::RunResult result;
};

Recorded record(const std::string& strategy, const core::Sequence& seq) {
  core::RunConfig cfg = core::run_config_from_json({{"strategy", strategy}, {"sequence", core::to_json(seq)}});
  Recorded r;
  r.samples.reserve(80000);
  r.result = core::run_simulated(cfg, [&](const core::Sample& s) { r.samples.push_back(s); });
  r.phases = phase_windows(core::to_json(seq), r.samples);
  const json eff = core::to_json(cfg);
  r.filter = point_filter_of(eff["params"], eff["rig"]);
  return r;
}

// v_peak_tol_wet: see the Polach test.
void expect_peaks(const Recorded& rec, ModelFamily f, const core::Sequence& seq, double v_peak_tol_wet = 0.03) {
  IdentifyConfig cfg;
  cfg.model = f;
  const auto res = identify_phases(rec.samples, rec.phases, "", cfg, rec.filter);
  ASSERT_EQ(res.size(), 3u);
  const plant::AdhesionCurve dry(seq.dry), wet(seq.wet);
  for (const auto& [i, curve] : {std::pair{0, &dry}, std::pair{1, &wet}}) {
    const auto& p = res[static_cast<std::size_t>(i)];
    ASSERT_TRUE(p.result) << p.error;
    EXPECT_NEAR(p.result->mu_peak, curve->peak().mu, 0.01) << p.phase;
    EXPECT_NEAR(p.result->v_peak, curve->peak().v_slip, i == 1 ? v_peak_tol_wet : 0.03) << p.phase;
    // Over the slip range the phase covered, the identified curve lies on the true one.
    const plant::AdhesionCurve fitted(p.result->model);
    for (double v = p.result->slip_lo; v <= p.result->slip_hi; v += 0.005)
      EXPECT_NEAR(fitted.mu(v), curve->mu(v), 0.005) << p.phase << " at " << v << " m/s";
    EXPECT_EQ(p.result->model.index(), seq.dry.index());
    EXPECT_LT(p.result->rms, 0.05) << p.phase;
  }
  // The wet phase starts when its search settled (the wetting transient lies between curves).
  EXPECT_GT(res[1].t_from, 40.0);
  EXPECT_LT(res[1].t_from, 55.0);
  EXPECT_EQ(res[0].t_from, -1e300);
  EXPECT_EQ(res[2].phase, "coast");
}

// The FLC's probe dithers the slip around the peak; the points are the observer-matched pairs
// of fit_points (with the raw (v_slip, mu_hat) pairs the dither's observer error tilted the wet
// top and the fitted wet peak slip came out at 0.26 m/s against 0.35).
TEST(IdentifyOnTheSimulatedRig, FlcDryWetRunRecoversBothDoubleExponentialPeaks) {
  const core::Sequence seq = core::builtin_sequence("paper-dry-wet");
  const Recorded rec = record("flc", seq);
  ASSERT_EQ(rec.result.state, core::RunState::completed);
  expect_peaks(rec, ModelFamily::double_exponential, seq);
}

TEST(IdentifyOnTheSimulatedRig, FlcDryWetRunOnPolachCurvesRecoversBothPolachPeaks) {
  // The published wet Polach set is flat on top: mu(0.40 m/s) = 0.27048 against its peak
  // 0.27071 at 0.454 m/s, a difference of 0.0002, a tenth of mu_hat's noise and below its
  // bias from the observer. FLC holds 0.40..0.45 m/s there, so the data fix the peak's mu
  // (tested within 0.01) and the curve over its range (within 0.005), but not where on that
  // plateau the maximum lies: its peak slip is tested within 0.08 m/s, not 0.03 (the issue's
  // figure holds for the dry Polach set and both double-exponential curves).
  core::Sequence seq = core::builtin_sequence("paper-dry-wet");
  seq.dry = plant::profiles::polach_dry();
  seq.wet = plant::profiles::polach_wet();
  const Recorded rec = record("flc", seq);
  ASSERT_EQ(rec.result.state, core::RunState::completed);
  expect_peaks(rec, ModelFamily::polach, seq, 0.08);
}

}  // namespace
}  // namespace matbench::analysis
