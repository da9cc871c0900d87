// The self-test of identification on the simulated rig: a run on a known curve, identified from
// its own samples (mu_hat from the observer, slip from the encoders, default sensor noise),
// recovers the curve's peak within 0.01 in mu and 0.03 m/s in slip; where the curve is too flat
// on top for the run's data to place its peak, the identifier says so instead.
#include <gtest/gtest.h>

#include <string>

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

Recorded record(json run) {
  const core::RunConfig cfg = core::run_config_from_json(run);
  Recorded r;
  r.samples.reserve(80000);
  r.result = core::run_simulated(cfg, [&](const core::Sample& s) { r.samples.push_back(s); });
  r.phases = phase_windows(run["sequence"], r.samples);
  const json eff = core::to_json(cfg);
  r.filter = point_filter_of(eff["params"], eff["rig"]);
  return r;
}

std::vector<PhaseIdentification> identified(const Recorded& rec, ModelFamily f) {
  IdentifyConfig cfg;
  cfg.model = f;
  return identify_phases(rec.samples, rec.phases, "", cfg, rec.filter);
}

std::string peak_slip_warning(const IdentifyResult& r) {
  for (const auto& w : r.warnings)
    if (w.find("peak slip not determined") != std::string::npos) return w;
  return "";
}

// The phase's peak mu within 0.01 and, with `peak_slip`, its peak slip within 0.03 m/s and no
// warning that it is undetermined; the identified curve lies on the true one (within 0.005) over
// the slip range the phase covered.
void expect_identified(const PhaseIdentification& p, const plant::AdhesionCurve& truth, bool peak_slip) {
  ASSERT_TRUE(p.result) << p.error;
  const IdentifyResult& r = *p.result;
  EXPECT_NEAR(r.mu_peak, truth.peak().mu, 0.01) << p.phase;
  if (peak_slip) {
    EXPECT_NEAR(r.v_peak, truth.peak().v_slip, 0.03) << p.phase;
    EXPECT_EQ(peak_slip_warning(r), "") << p.phase;
  }
  const plant::AdhesionCurve fitted(r.model);
  for (double v = r.slip_lo; v <= r.slip_hi; v += 0.005)
    EXPECT_NEAR(fitted.mu(v), truth.mu(v), 0.005) << p.phase << " at " << v << " m/s";
  EXPECT_LT(r.rms, 0.05) << p.phase;
}

// The FLC's probe dithers the slip around the peak; the points are the observer-matched pairs
// of fit_points (with the raw (v_slip, mu_hat) pairs the dither's observer error tilted the wet
// top and the fitted wet peak slip came out at 0.26 m/s against 0.35).
TEST(IdentifyOnTheSimulatedRig, FlcDryWetRunRecoversBothDoubleExponentialPeaks) {
  const core::Sequence seq = core::builtin_sequence("paper-dry-wet");
  const Recorded rec = record({{"strategy", "flc"}, {"sequence", core::to_json(seq)}});
  ASSERT_EQ(rec.result.state, core::RunState::completed);
  const auto res = identified(rec, ModelFamily::double_exponential);
  ASSERT_EQ(res.size(), 3u);
  expect_identified(res[0], plant::AdhesionCurve(seq.dry), true);
  expect_identified(res[1], plant::AdhesionCurve(seq.wet), true);
  for (const auto& p : res) EXPECT_EQ(p.result->model.index(), seq.dry.index());
  // The wet phase starts when its search settled (the wetting transient lies between curves).
  EXPECT_GT(res[1].t_from, 40.0);
  EXPECT_LT(res[1].t_from, 55.0);
  EXPECT_EQ(res[0].t_from, -1e300);
  EXPECT_EQ(res[2].phase, "coast");
}

TEST(IdentifyOnTheSimulatedRig, FlcDryWetRunOnPolachCurvesRecoversTheDryPeakAndReportsTheFlatWetTop) {
  // The published wet Polach set is flat on top: mu(v* -+ 0.03 m/s) lies 6.6e-5 / 5.8e-5 below
  // its peak 0.27071 at 0.454 m/s (the wet double exponential's: 7e-4, the dry Polach's: 1.1e-3
  // and 7.5e-4), below the 2.5e-4 that the observer-matched points resolve (their bias on this
  // run: up to 1.5e-4; their noise 9e-4 rms). FLC holds 0.31..0.55 m/s there: the data fix the
  // peak's mu and the curve over that range, not where on the plateau the maximum lies. The
  // identifier reports that, with an interval that holds the true peak slip.
  core::Sequence seq = core::builtin_sequence("paper-dry-wet");
  seq.dry = plant::profiles::polach_dry();
  seq.wet = plant::profiles::polach_wet();
  const plant::AdhesionCurve dry(seq.dry), wet(seq.wet);
  const IdentifyConfig defaults;
  for (double dv : {-0.03, 0.03}) {
    EXPECT_LT(wet.peak().mu - wet.mu(wet.peak().v_slip + dv), defaults.mu_resolution);
    EXPECT_GT(dry.peak().mu - dry.mu(dry.peak().v_slip + dv), 2 * defaults.mu_resolution);
  }
  const Recorded rec = record({{"strategy", "flc"}, {"sequence", core::to_json(seq)}});
  ASSERT_EQ(rec.result.state, core::RunState::completed);
  const auto res = identified(rec, ModelFamily::polach);
  ASSERT_EQ(res.size(), 3u);
  expect_identified(res[0], dry, true);
  expect_identified(res[1], wet, false);
  ASSERT_TRUE(res[1].result);
  const IdentifyResult& r = *res[1].result;
  EXPECT_NE(peak_slip_warning(r), "") << "v_peak " << r.v_peak;
  EXPECT_LT(r.v_peak_ci.lo, wet.peak().v_slip);
  EXPECT_GT(r.v_peak_ci.hi, wet.peak().v_slip);
}

// A slip sweep, as a bench engineer measures a creep curve: the constant-slip strategy with its
// slip set point scheduled against train speed (0.05 m/s at 1.0 m/s, 0.25 at 1.3, 0.85 at 2.0)
// and the roller stepped 2 rpm a second from 42 to 76 rpm, so the slip steps from 0.08 to
// 0.84 m/s, both sides of either peak; once on the dry Polach set, once on the wet one (an
// instant set_adhesion, no wetting transient).
json polach_sweep_run() {
  const json dry = core::adhesion_to_json(plant::profiles::polach_dry());
  const json wet = core::adhesion_to_json(plant::profiles::polach_wet());
  json steps = json::array();
  steps.push_back({{"at_s", 1.0}, {"action", "torque_ramp"}, {"target_Nm", 10.0}, {"rate_Nm_per_s", 5.0}, {"phase", "dry"}});
  double t = 4.0;
  auto sweep = [&] {
    for (int rpm = 42; rpm <= 76; rpm += 2, t += 1.0) steps.push_back({{"at_s", t}, {"action", "roller_speed"}, {"rpm", rpm}});
  };
  sweep();
  steps.push_back({{"at_s", t + 1}, {"action", "roller_speed"}, {"rpm", 40}});
  steps.push_back({{"at_s", t + 1}, {"action", "set_adhesion"}, {"model", wet}, {"phase", "wet"}});
  t += 3;
  sweep();
  steps.push_back({{"at_s", t + 1}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 20.0}, {"phase", "coast"}});
  const json seq = {{"name", "polach-sweep"},     {"duration_s", t + 3},
                    {"normal_force_N", 450},      {"roller_speed_rpm", 40},
                    {"adhesion", {{"dry", dry}, {"wet", wet}}}, {"steps", steps}};
  return {{"strategy", "constant"},
          {"sequence", seq},
          {"v_slip_ref_table", {{"train_speed_mps", {1.0, 1.3, 2.0}}, {"v_slip_ref_mps", {0.05, 0.25, 0.85}}}}};
}

TEST(IdentifyOnTheSimulatedRig, ConstantSlipSweepRecoversBothPolachPeaks) {
  const Recorded rec = record(polach_sweep_run());
  ASSERT_EQ(rec.result.state, core::RunState::completed);
  const auto res = identified(rec, ModelFamily::polach);
  ASSERT_EQ(res.size(), 3u);
  const plant::AdhesionCurve dry(plant::profiles::polach_dry()), wet(plant::profiles::polach_wet());
  expect_identified(res[0], dry, true);
  expect_identified(res[1], wet, true);
  for (const auto& [i, curve] : {std::pair{0, &dry}, std::pair{1, &wet}}) {
    const IdentifyResult& r = *res[static_cast<std::size_t>(i)].result;
    EXPECT_TRUE(r.warnings.empty()) << r.warnings.front();
    EXPECT_LT(r.slip_lo, curve->peak().v_slip - 0.05);  // well on both sides of the peak
    EXPECT_GT(r.slip_hi, curve->peak().v_slip + 0.3);
  }
}

}  // namespace
}  // namespace matbench::analysis
