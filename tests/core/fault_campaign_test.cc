// Fault campaign on the simulated rig (issue 9 item 7, VeriStand-style stimulus): a sequence
// step {"action":"fault","kind":...,"duration_s":...} injects each fault during a loaded run at
// constant slip; every kind must end the run `faulted` with its alarm, torque zero and the
// wheel drive disabled within a stated number of periods. The measured latencies are printed
// (the README's table comes from this test's output).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "server/core/run.h"
#include "server/core/sim_rig.h"

using namespace matbench;
using namespace matbench::core;

namespace {

struct Case {
  const char* kind;
  Alarm expected;
  int max_periods;  //!< detection budget [periods of 1 ms]
};

// Budgets: one period where the bad value is itself the evidence; the staleness limit (5 ms,
// tripping on the 6th period without a new frame) plus one period of margin for frames that
// stop or repeat; the tracking time (20 ms) plus the torque
// loop's lag for a drive that stops following.
const Case kCases[] = {
    {"drive_fault", Alarm::drive_fault, 1},
    {"torque_estimate_nan", Alarm::non_finite, 1},
    {"encoder_glitch", Alarm::encoder_implausible, 1},
    {"feedback_delay", Alarm::stale_feedback, 7},
    {"speed_freeze", Alarm::stale_feedback, 7},
    {"torque_saturation", Alarm::torque_tracking, 23},
};

RunConfig campaign(const char* kind) {
  const nlohmann::json seq = {
      {"name", std::string("fault-") + kind},
      {"duration_s", 6.0},
      {"normal_force_N", 450},
      {"roller_speed_rpm", 60},
      {"adhesion",
       {{"dry", {{"model", "double_exponential"}, {"a", 0.264}, {"b", 16.901}, {"c", 0.6511}}},
        {"wet", {{"model", "double_exponential"}, {"a", 1.083}, {"b", 5.951}, {"c", 0.4465}}}}},
      {"steps",
       {{{"at_s", 0.2}, {"action", "torque_ramp"}, {"target_Nm", 8}, {"rate_Nm_per_s", 20}, {"phase", "load"}},
        {{"at_s", 3.0}, {"action", "fault"}, {"kind", kind}, {"duration_s", 0.5}}}}};
  RunConfig c;
  c.sequence = parse_sequence(seq);
  // The plausibility checks are opt-in until tuned on the random battery: enabled here.
  c.safety.max_speed_step_rad_s = 30;
  c.safety.torque_tracking_s = 0.02;
  return c;
}

}  // namespace

TEST(FaultCampaign, EveryInjectedFaultEndsTheRunFaultedWithTorqueZeroWithinItsBudget) {
  std::printf("| fault | alarm | detected after (periods) | budget |\n|---|---|---|---|\n");
  for (const Case& k : kCases) {
    SCOPED_TRACE(k.kind);
    RunConfig cfg = campaign(k.kind);
    SimRig rig(cfg.rig, cfg.seed);
    core::Run run(cfg, rig);
    // Periods from the one whose step injects the fault (its sample has t = 3.000 s) to the
    // one that faults: 1 = detected at the first read that sees the fault.
    int periods = -1;
    for (int i = 0; i < 20000 && !run.finished(); ++i) {
      const Sample& s = run.step(1e-3);
      if (run.state() == RunState::faulted && periods < 0) periods = static_cast<int>(std::lround((s.t - 3.0) / 1e-3));
      // Torque stays on until the fault (the run is loaded when it strikes).
      if (run.state() == RunState::running && s.t > 1.0 && s.t < 2.999) ASSERT_GT(s.torque_cmd, 4.0);
    }
    ASSERT_TRUE(run.finished());
    EXPECT_EQ(run.state(), RunState::faulted);
    EXPECT_STREQ(alarm_name(run.alarm()), alarm_name(k.expected));
    EXPECT_EQ(run.last().torque_cmd, 0.0);
    EXPECT_LE(periods, k.max_periods);
    EXPECT_GE(periods, 1);
    std::printf("| %s | %s | %d | %d |\n", k.kind, alarm_name(run.alarm()), periods, k.max_periods);
  }
}

TEST(FaultCampaign, AFaultStepIsValidatedAndRefusedOnARigWithoutScenarios) {
  nlohmann::json seq = {{"name", "x"}, {"duration_s", 1.0}, {"normal_force_N", 450}, {"roller_speed_rpm", 60},
                        {"adhesion", campaign("drive_fault").sequence.steps.empty()
                                         ? nlohmann::json::object()
                                         : to_json(campaign("drive_fault").sequence)["adhesion"]},
                        {"steps", {{{"at_s", 0.1}, {"action", "fault"}, {"kind", "melt"}, {"duration_s", 0.1}}}}};
  try {
    parse_sequence(seq);
    FAIL() << "an unknown kind was accepted";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "steps[0].kind");
    EXPECT_NE(std::string(e.what()).find("speed_freeze"), std::string::npos) << e.what();
  }
  seq["steps"][0]["kind"] = "drive_fault";
  seq["steps"][0]["duration_s"] = 0;
  EXPECT_THROW(parse_sequence(seq), ParamError);
  seq["steps"][0]["duration_s"] = 0.1;
  const Sequence ok = parse_sequence(seq);
  EXPECT_EQ(to_json(ok)["steps"][0]["kind"], "drive_fault");
}

TEST(FaultCampaign, NoFaultMeansNoTripOverAWholePaperRunForEveryStrategy) {
  // The new plausibility checks (speed step, torque tracking, repeated frames) must not fire on
  // healthy runs: every strategy on both paper sequences completes.
  for (const char* seq : {"paper-dry-wet", "paper-sim"}) {
    for (const char* strategy : {"constant", "po", "sg", "flc", "pso"}) {
      SCOPED_TRACE(std::string(seq) + " " + strategy);
      RunConfig cfg;
      cfg.strategy = strategy;
      cfg.sequence = builtin_sequence(seq);
      const RunResult r = run_simulated(cfg);
      EXPECT_EQ(r.state, RunState::completed) << alarm_name(r.alarm);
    }
  }
}
