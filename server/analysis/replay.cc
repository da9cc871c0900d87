#include "server/analysis/replay.h"

#include "control/strategy.h"
#include "server/core/sequence.h"

namespace matbench::analysis {

using nlohmann::json;

core::Sequence twin_sequence(const json& sequence, const json& identifications, std::vector<std::string>* notes) {
  core::Sequence seq = core::parse_sequence(sequence);
  const auto phases = seq.phases();
  bool dry_done = false, wet_done = false;
  std::vector<bool> step_done(seq.steps.size(), false);
  int replaced = 0;
  auto note = [&](const std::string& s) {
    if (notes) notes->push_back(s);
  };
  for (const auto& ph : phases) {
    if (!identifications.is_object() || !identifications.contains(ph.name)) continue;
    const json& id = identifications[ph.name];
    if (!id.is_object() || !id.contains("model")) continue;
    const plant::AdhesionSpec model = core::parse_adhesion(id["model"], "identifications." + ph.name + ".model");
    // A set_adhesion step at the phase's start names the curve this phase ran on.
    bool done = false;
    for (std::size_t i = 0; i < seq.steps.size() && !done; ++i) {
      auto* sa = std::get_if<core::SetAdhesion>(&seq.steps[i].action);
      if (!sa || seq.steps[i].at_s != ph.start_s) continue;
      done = true;
      if (step_done[i]) break;
      sa->model = model;
      step_done[i] = true;
      ++replaced;
      note("phase " + ph.name + ": set_adhesion at " + format_number(ph.start_s) + " s");
    }
    if (done) continue;
    bool spray = false;
    for (const auto& st : seq.steps)
      if (st.at_s < ph.end_s)
        if (const auto* sp = std::get_if<core::Spray>(&st.action)) spray = sp->on;
    bool& flag = spray ? wet_done : dry_done;
    if (flag) {
      note("phase " + ph.name + ": skipped (the " + std::string(spray ? "wet" : "dry") +
           " curve comes from an earlier phase)");
      continue;
    }
    (spray ? seq.wet : seq.dry) = model;
    flag = true;
    ++replaced;
    note("phase " + ph.name + ": " + (spray ? "wet" : "dry") + " curve");
  }
  if (replaced == 0)
    throw ParamError("identifications", "identifications: none of the run's phases has an identified curve "
                                        "(run 'matbench identify' first)");
  seq.name += " (identified)";
  return seq;
}

core::RunConfig replay_config(const db::RunRecord& rec, const core::Sequence& seq, const std::string& strategy) {
  json j = {{"strategy", strategy}, {"sequence", core::to_json(seq)}, {"seed", rec.seed}};
  if (strategy == rec.strategy) j["params"] = rec.params;
  json rig = json::object();
  if (rec.rig.is_object()) {
    if (rec.rig.contains("overrides")) {
      rig = rec.rig["overrides"];
    } else {
      // `run --db` stores every effective rig value: pass on those that differ from the
      // defaults (some, like normal_force_N, are the sequence's, not overrides).
      const plant::RigConfig defaults;
      for (const auto& [n, v] : plant::RigConfig::table().values(defaults))
        if (rec.rig.contains(n) && rec.rig[n].is_number() && rec.rig[n].get<double>() != v) rig[n] = rec.rig[n];
    }
  }
  j["rig"] = rig;
  return core::run_config_from_json(j);
}

namespace {
json pick(const json& p) {
  json o = json::object();
  for (const char* k : {"mu_hat", "search_time_s", "ripple_pp", "slip_mean"})
    o[k] = p.is_object() && p.contains(k) ? p[k] : json();
  return o;
}
}  // namespace

json replay(const RunData& run, const json& identifications, std::vector<std::string> strategies) {
  std::vector<std::string> notes;
  const core::Sequence seq = twin_sequence(run.record.sequence, identifications, &notes);
  if (strategies.empty()) strategies.push_back(run.record.strategy);
  json results = json::array();
  for (const auto& s : strategies) {
    if (!control::find_strategy(s)) throw ParamError("--strategy", "--strategy: unknown strategy '" + s + "'");
    const core::RunConfig cfg = replay_config(run.record, seq, s);
    const core::RunResult r = core::run_simulated(cfg);
    json phases = json::array();
    for (const auto& m : r.phases) {
      json rec;
      for (const auto& p : run.record.metrics)
        if (p.is_object() && p.value("name", "") == m.name) rec = p;
      phases.push_back({{"name", m.name}, {"recorded", pick(rec)}, {"simulated", pick(core::to_json(m))}});
    }
    results.push_back({{"strategy", s}, {"status", core::run_state_name(r.state)}, {"phases", phases}});
  }
  return {{"run_id", run.record.id}, {"sequence", core::to_json(seq)}, {"replaced", notes}, {"results", results}};
}

}  // namespace matbench::analysis
