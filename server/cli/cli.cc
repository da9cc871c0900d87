#include "server/cli/cli.h"

#include <boost/program_options.hpp>

#include <algorithm>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

#include "control/strategy.h"
#include "db/comparison_recorder.h"
#include "db/run_store.h"
#include "server/analysis/replay.h"
#include "server/analysis/test_record.h"
#include "server/core/compare.h"
#include "server/core/criteria.h"
#include "server/cli/can_cli.h"
#include "server/cli/options.h"
#include "server/cli/progress.h"
#include "server/cli/table.h"
#include "server/core/run.h"

namespace po = boost::program_options;
using nlohmann::json;

namespace matbench::cli {
namespace {

//! "name=value" -> (name, value); throws ParamError naming the option.
std::pair<std::string, double> parse_set(const std::string& s) {
  const auto eq = s.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ParamError("--set", "--set '" + s + "': expected name=value");
  const std::string name = s.substr(0, eq), val = s.substr(eq + 1);
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(val, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != val.size() || val.empty())
    throw ParamError("params." + name, "--set " + name + ": '" + val + "' is not a number");
  return {name, v};
}

json read_json_file(const std::string& path, const std::string& what) {
  std::ifstream f(path);
  if (!f) throw ParamError(what, what + ": cannot read '" + path + "'");
  try {
    return json::parse(f);
  } catch (const json::parse_error& e) {
    throw ParamError(what, what + " '" + path + "': " + e.what());
  }
}

//! The options `run` and `compare` share.
void add_common(po::options_description& d) {
  d.add_options()("help,h", "show this help")(
      "db", po::value<std::string>(), "FILE: also store the run(s) in this SQLite history (shared with 'serve')")(
      "preset", po::value<std::string>(),
      "default | paper: the strategy's parameter preset (paper: the algorithm as literally as the paper "
      "gives it; see 'matbench strategies ID'); --set applies on top")(
      "set", po::value<std::vector<std::string>>()->composing(),
      "name=value: override a strategy or slip-block parameter (repeatable; see the schema)")(
      "sequence", po::value<std::string>()->default_value("paper-dry-wet"),
      "paper-dry-wet | paper-sim | wsp-low | wsp-very-low | wsp-change | FILE (sequence JSON)")(
      "rig", po::value<std::string>(), "FILE: JSON object of simulated-rig overrides, e.g. {\"J_W\":0.0021}; "
      "run only: can:IFACE | can:unix:PATH drives the CAN rig at realtime pace")(
      "rig-config", po::value<std::string>(), "FILE: CAN rig configuration JSON (with --rig can:...)")(
      "seed", po::value<long long>()->default_value(1), "random seed (sensor noise, PSO)")(
      "flc-rules", po::value<std::string>(),
      "FILE: FLC rule base and membership breakpoints (JSON; default control/strategies/flc_default.json)")(
      "v-slip-ref-table", po::value<std::string>(),
      "FILE: constant slip against train speed, JSON {\"train_speed_mps\": [...], \"v_slip_ref_mps\": [...]} "
      "(replaces v_slip_ref; docs/strategies.md)")(
      "json", po::bool_switch(), "print one JSON object instead of the table");
}

core::RunConfig build_config(const po::variables_map& vm, const std::string& strategy) {
  json j = {{"strategy", strategy}, {"seed", vm["seed"].as<long long>()}};
  if (vm["seed"].as<long long>() < 0) throw ParamError("--seed", "--seed must be >= 0");
  json params = json::object();
  if (vm.count("set"))
    for (const auto& s : vm["set"].as<std::vector<std::string>>()) {
      const auto [n, v] = parse_set(s);
      params[n] = v;
    }
  j["params"] = params;
  if (vm.count("preset")) j["preset"] = vm["preset"].as<std::string>();
  const std::string seq = vm["sequence"].as<std::string>();
  bool builtin = false;
  for (const auto& n : core::builtin_sequence_names()) builtin = builtin || n == seq;
  if (builtin) {
    j["sequence"] = seq;
  } else {
    // Validate a file's sequence with file-relative field names.
    j["sequence"] = core::to_json(core::load_sequence(seq));
  }
  if (vm.count("rig") && !is_can_rig(vm["rig"].as<std::string>()))
    j["rig"] = read_json_file(vm["rig"].as<std::string>(), "--rig");
  if (vm.count("flc-rules")) j["flc_rules"] = read_json_file(vm["flc-rules"].as<std::string>(), "--flc-rules");
  if (vm.count("v-slip-ref-table"))
    j["v_slip_ref_table"] = read_json_file(vm["v-slip-ref-table"].as<std::string>(), "--v-slip-ref-table");
  return core::run_config_from_json(j);
}

std::string fmt(double v, const char* f = "%.3f") {
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

//! One row per phase (the shared vocabulary of server/cli/table.h).
void print_table(std::ostream& os, const nlohmann::json& phases) {
  std::vector<TableRow> rows;
  for (const auto& p : phases) rows.push_back({p.value("name", ""), p, ""});
  print_metrics_table(os, "phase", rows);
}

json phases_json(const std::vector<core::PhaseMetrics>& phases) {
  json a = json::array();
  for (const auto& m : phases) a.push_back(core::to_json(m));
  return a;
}

//! A history record of a headless run, as the server would store it.
db::RunRecord record_of(const core::RunConfig& cfg, const std::string& source) {
  db::RunRecord r;
  const json j = core::to_json(cfg);
  r.strategy = cfg.strategy;
  r.params = j["params"];
  r.sequence = j["sequence"];
  r.rig = j["rig"];
  r.pace = "fast";
  r.seed = cfg.seed;
  r.status = db::kStatusRunning;
  r.source = source;
  return r;
}

std::string final_status(core::RunState s) {
  switch (s) {
    case core::RunState::completed: return db::kStatusCompleted;
    case core::RunState::aborted: return db::kStatusAborted;
    default: return db::kStatusFaulted;
  }
}

//! The CSV comment block of a CLI run (not stored: no run id).
core::CsvMeta csv_meta_of(const core::RunConfig& c) {
  core::CsvMeta m;
  m.strategy = c.strategy;
  m.sequence = c.sequence.name;
  m.seed = c.seed;
  m.params = core::to_json(c)["params"].dump();
  for (const auto& p : c.sequence.phases()) m.phases.push_back(p.name);
  return m;
}

}  // namespace

int run_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench run --strategy ID [options]\n"
      "Runs one test sequence on the simulated rig as fast as the CPU allows and prints its\n"
      "metrics per phase, and the verdicts of the sequence's criteria.\n"
      "Exit: 0 completed (verdict pass, not_measured or none), 1 error, 2 bad options,\n"
      "3 not completed (aborted/faulted), 4 completed with verdict fail.\n\nOptions");
  std::string ids;  // from the registry, so a new strategy cannot be missing from the help
  for (const auto& s : control::strategies()) ids += (ids.empty() ? "" : " | ") + s.id;
  d.add_options()("strategy", po::value<std::string>()->default_value("constant"),
                  ("slip-velocity mode: " + ids).c_str())(
      "csv", po::value<std::string>(), "FILE: write every control-period sample as CSV ('-': stdout, the table "
      "then goes to stderr; '#' metadata lines first, see docs/data.md)")(
      "specimen", po::value<std::string>(), "ID: wheel/roller pair under test (test record)")(
      "operator", po::value<std::string>(), "NAME: who runs the test (test record)")(
      "notes", po::value<std::string>(), "TEXT: notes on the test (editable later: PATCH /api/v1/runs/{id})")(
      "tag", po::value<std::vector<std::string>>()->composing(), "TAG: a searchable tag (repeatable)");
  add_common(d);
  po::variables_map vm;
  if (const auto rc = parse_args(argc, argv, d, vm, "run", {},
                                 "\nParameters (--set name=value) of each strategy: GET /api/v1/strategies or "
                                 "docs/strategies.md.\n"))
    return *rc;
  try {
    core::RunConfig cfg = build_config(vm, vm["strategy"].as<std::string>());
    db::RunRecord test_record;
    {
      json tr = json::object();
      for (const char* k : {"specimen", "operator", "notes"})
        if (vm.count(k)) tr[k] = vm[k].as<std::string>();
      if (vm.count("tag")) tr["tags"] = vm["tag"].as<std::vector<std::string>>();
      try {
        analysis::apply_test_record(tr, test_record);
      } catch (const ParamError& e) {
        throw ParamError(e.field(), (e.field().rfind("tags", 0) == 0 ? std::string("--tag: ") : std::string("--")) + e.what());
      }
    }
    std::ofstream csv_file;
    std::ostream* csv = nullptr;  // --csv - : stdout (the metrics table then goes to stderr)
    std::string buf;
    const bool csv_stdout = vm.count("csv") && vm["csv"].as<std::string>() == "-";
    if (csv_stdout) {
      csv = &std::cout;
    } else if (vm.count("csv")) {
      csv_file.open(vm["csv"].as<std::string>());
      if (!csv_file) return usage_error("--csv: cannot write '" + vm["csv"].as<std::string>() + "'", "run");
      csv = &csv_file;
    }
    std::unique_ptr<db::RunStore> store;
    std::int64_t run_id = 0;
    std::vector<core::Sample> pending;
    if (vm.count("db")) {
      const std::filesystem::path p = vm["db"].as<std::string>();
      if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
      store = std::make_unique<db::RunStore>(p.string(), db::StoreOpen::shared);
      db::RunRecord rec = record_of(cfg, "cli");
      rec.specimen = test_record.specimen;
      rec.operator_name = test_record.operator_name;
      rec.notes = test_record.notes;
      rec.tags = test_record.tags;
      run_id = store->create_run(rec);
      pending.reserve(4096);
    }
    if (csv) {
      core::CsvMeta meta = csv_meta_of(cfg);
      if (store) meta.run_id = std::to_string(run_id);
      *csv << core::csv_metadata(meta) << core::csv_header();
    }
    const std::string can_rig = vm.count("rig") && is_can_rig(vm["rig"].as<std::string>()) ? vm["rig"].as<std::string>() : "";
    const auto run_on = [&](const std::function<void(const core::Sample&)>& cb) {
      return can_rig.empty() ? core::run_simulated(cfg, cb)
                             : run_on_can(cfg, can_rig, vm.count("rig-config") ? vm["rig-config"].as<std::string>() : "", cb);
    };
    const auto result = run_on([&](const core::Sample& s) {
      if (store) {
        pending.push_back(s);
        if (pending.size() == pending.capacity()) {
          store->append_samples(run_id, pending);
          pending.clear();
        }
      }
      if (!csv) return;
      core::append_csv_row(buf, s);
      if (buf.size() > (1 << 16)) {
        *csv << buf;
        buf.clear();
      }
    });
    if (csv) *csv << buf << std::flush;
    const bool completed = result.state == core::RunState::completed;
    json phases = phases_json(result.phases);
    const std::string verdict = core::apply_criteria(cfg.sequence, phases, completed);
    if (store) {
      store->append_samples(run_id, pending);
      store->finish_run(run_id, final_status(result.state),
                        result.alarm == core::Alarm::none ? "" : core::alarm_name(result.alarm), phases, verdict);
    }
    if (vm["json"].as<bool>()) {
      json out = {{"strategy", cfg.strategy},
                  {"preset", cfg.preset},
                  {"sequence", cfg.sequence.name},
                  {"seed", cfg.seed},
                  {"status", core::run_state_name(result.state)},
                  {"alarm", core::alarm_name(result.alarm)},
                  {"samples", result.samples},
                  {"phases", phases},
                  {"verdict", verdict.empty() ? json(nullptr) : json(verdict)},
                  {"specimen", test_record.specimen},
                  {"operator", test_record.operator_name},
                  {"notes", test_record.notes},
                  {"tags", test_record.tags}};
      // The names GET /runs/{id} uses for the same things, so one script can read both.
      out["reason"] = result.alarm == core::Alarm::none ? "" : core::alarm_name(result.alarm);
      out["sample_count"] = result.samples;
      out["metrics"] = out["phases"];
      if (store) out["run_id"] = run_id;
      (csv_stdout ? std::cerr : std::cout) << out.dump(2) << "\n";
    } else {
      std::ostream& os = csv_stdout ? std::cerr : std::cout;
      os << "strategy " << cfg.strategy << " (preset " << cfg.preset << "), sequence " << cfg.sequence.name << ", seed " << cfg.seed
         << ": " << core::run_state_name(result.state);
      if (result.alarm != core::Alarm::none) os << " (" << core::alarm_name(result.alarm) << ")";
      os << ", " << result.samples << " samples\n";
      print_table(os, phases);
      if (!verdict.empty()) {
        os << "verdict " << verdict << "\n";
        for (const auto& p : phases)
          for (const auto& c : p.value("criteria", json::array()))
            os << "  " << p["name"].get<std::string>() << " " << c["metric"].get<std::string>()
                      << (c.contains("min") ? " >= " + fmt(c["min"].get<double>(), "%g") : "")
                      << (c.contains("max") ? " <= " + fmt(c["max"].get<double>(), "%g") : "") << ": "
                      << (c["value"].is_number() ? fmt(c["value"].get<double>(), "%.4g") : "-") << " "
                      << c["verdict"].get<std::string>() << "\n";
      }
    }
    // 3: the run did not complete; 4: it completed and a criterion failed (kExitVerdictFail).
    if (!completed) return 3;
    return verdict == db::kVerdictFail ? 4 : 0;
  } catch (const ParamError& e) {
    return usage_error(e.what(), "run");
  } catch (const std::exception& e) {
    std::cerr << "matbench run: " << e.what() << "\n";
    return 1;
  }
}

namespace {

//! --strategies "a,b,LABEL=ID": the compared entries (labels default to the ids).
std::vector<core::CompareEntry> parse_entries(const std::string& list) {
  if (list.empty()) throw ParamError("--strategies", "--strategies: empty list");
  std::vector<core::CompareEntry> out;
  std::stringstream ss(list);
  for (std::string tok; std::getline(ss, tok, ',');) {
    const auto eq = tok.find('=');
    core::CompareEntry e;
    e.label = eq == std::string::npos ? tok : tok.substr(0, eq);
    e.strategy = eq == std::string::npos ? tok : tok.substr(eq + 1);
    if (!control::find_strategy(e.strategy)) {
      std::string known;
      for (const auto& x : control::strategies()) known += (known.empty() ? "" : ", ") + x.id;
      throw ParamError("--strategies", "--strategies: unknown strategy '" + e.strategy + "' (known: " + known + ")");
    }
    if (e.label.empty()) throw ParamError("--strategies", "--strategies: empty label in '" + tok + "'");
    out.push_back(std::move(e));
  }
  return out;
}

//! --set [LABEL.|ID.]name=value: onto the entries it names, else shared (base.params).
void apply_set(core::CompareRequest& req, const std::string& arg) {
  auto [name, v] = parse_set(arg);
  const auto dot = name.find('.');
  if (dot != std::string::npos) {
    const std::string who = name.substr(0, dot), n = name.substr(dot + 1);
    if (req.entries.empty()) req.entries = core::entries_of(req);
    bool label = false, used = false;
    for (const auto& e : req.entries) label = label || e.label == who;
    for (auto& e : req.entries)
      if (label ? e.label == who : e.strategy == who) {
        e.params.emplace_back(n, v);
        used = true;
      }
    if (!used)
      throw ParamError("--set", "--set " + name + ": '" + who + "' is neither a compared label nor strategy id");
    return;
  }
  req.base.params.emplace_back(name, v);
}

//! Stored runs by id for compare_stored().
std::vector<core::StoredRun> stored_runs(db::RunStore& store, const std::string& list) {
  std::vector<core::StoredRun> out;
  std::stringstream ss(list);
  for (std::string tok; std::getline(ss, tok, ',');) {
    if (!is_run_id(tok)) throw ParamError("--runs", "--runs: '" + tok + "' is not a run id");
    const auto r = store.get_run(std::stoll(tok));
    if (!r) throw ParamError("--runs", "--runs: no run " + tok + " in the store");
    out.push_back({r->id, r->strategy, r->status, r->sequence.value("name", ""), r->seed, r->params, r->metrics});
  }
  return out;
}

//! The request a stored comparison records: entries with their own parameters, shared ones,
//! sequence, seeds.
json request_json(const core::CompareRequest& req) {
  json entries = json::array();
  for (const auto& e : core::entries_of(req)) {
    json p = json::object();
    for (const auto& [n, v] : e.params) p[n] = v;
    entries.push_back({{"label", e.label}, {"strategy", e.strategy}, {"params", p}});
  }
  json shared = json::object();
  for (const auto& [n, v] : req.base.params) shared[n] = v;
  return {{"strategies", entries}, {"params", shared}, {"sequence", req.base.sequence.name},
          {"seeds", req.seeds}, {"seed", req.base.seed}, {"preset", req.preset}, {"source", "cli"}};
}

}  // namespace

int compare_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench compare [options]\n"
      "Runs every strategy on the same sequence on the simulated rig, in parallel over the\n"
      "cores, and prints one side-by-side table per phase (one row per strategy, units under\n"
      "the column names; utilisation, tracking and ripple in percent there, fractions in --json\n"
      "and --csv). With --runs: the stored runs side by side instead. With --preset paper and no\n"
      "--strategies it compares the paper's five (es is not in the paper and has no paper preset).\n\nOptions");
  d.add_options()("strategies", po::value<std::string>(),
                  "a,b,LABEL=ID,...: strategy ids (default: all); LABEL=ID compares a strategy under a label, "
                  "e.g. sg,fast=sg --set fast.alpha=0.05")(
      "seeds", po::value<int>()->default_value(1),
      "K: repeat over seeds seed..seed+K-1 (K <= 1000, as over REST), report mean and spread")(
      "threads", po::value<int>()->default_value(0), "worker threads (0 = one per core)")(
      "csv", po::value<std::string>(), "FILE: write the summary table as CSV ('-': stdout)")(
      "csv-dir", po::value<std::string>(), "DIR: write each strategy's samples (first seed) as DIR/<label>.csv")(
      "runs", po::value<std::string>(), "ID,ID,...: compare these stored runs (--db) phase by phase instead")(
      "quiet", po::bool_switch(), "no progress line on stderr")(
      "from-run", po::value<std::string>(),
      "RUN_ID: the sequence, rig and seed of this stored run (--db) with its identified curves (matbench replay)");
  add_common(d);
  po::variables_map vm;
  if (const auto rc = parse_args(argc, argv, d, vm, "compare", {},
                                 "\n--set name=value applies to every compared strategy that has the parameter;\n"
                                 "--set ID.name=value or LABEL.name=value to that one only.\n"))
    return *rc;
  if (vm.count("rig") && is_can_rig(vm["rig"].as<std::string>()))
    return usage_error("--rig " + vm["rig"].as<std::string>() + ": compare runs on the simulated rig only", "compare");
  return guarded("compare", [&]() -> int {
    const bool to_stdout = vm.count("csv") && vm["csv"].as<std::string>() == "-";
    std::ostream& out_os = to_stdout ? std::cerr : std::cout;
    const auto write_csv = [&](const json& out) {
      if (!vm.count("csv")) return true;
      if (to_stdout) {
        write_comparison_csv(std::cout, out);
        return true;
      }
      std::ofstream f(vm["csv"].as<std::string>());
      if (!f) return false;
      write_comparison_csv(f, out);
      return static_cast<bool>(f);
    };
    if (vm.count("runs")) {
      if (!vm.count("db")) return usage_error("--runs needs --db FILE (the store that holds the runs)", "compare");
      for (const char* k : {"strategies", "from-run", "csv-dir", "set"})
        if (vm.count(k)) return usage_error(std::string("--runs and --") + k + " exclude each other", "compare");
      db::RunStore store(vm["db"].as<std::string>(), db::StoreOpen::shared);
      json out = core::compare_stored(stored_runs(store, vm["runs"].as<std::string>()));
      json req = {{"runs", json::array()}, {"source", "cli"}};
      for (const auto& r : out["results"]) req["runs"].push_back(r["run_id"]);
      out["id"] = store.create_comparison(req, out);
      if (!write_csv(out)) return usage_error("--csv: cannot write '" + vm["csv"].as<std::string>() + "'", "compare");
      if (vm["json"].as<bool>()) {
        out_os << out.dump(2) << "\n";
        return 0;
      }
      out_os << "stored runs";
      for (const auto& r : out["results"])
        out_os << " " << r["run_id"].get<std::int64_t>() << " (" << r["strategy"].get<std::string>() << ", "
               << r["sequence"].get<std::string>() << ", seed " << r["seed"].get<std::uint64_t>() << ")";
      out_os << "; comparison " << out["id"].get<std::int64_t>() << "\n";
      print_comparison(out_os, out);
      return 0;
    }
    core::CompareRequest req;
    // --set may name any compared strategy's parameters: validated per strategy by compare().
    po::variables_map base_vm = vm;
    base_vm.erase("set");
    base_vm.erase("preset");  // applied per compared strategy (core::config_for)
    base_vm.erase("flc-rules");         // these two apply to one strategy's runs each:
    base_vm.erase("v-slip-ref-table");  // parsed below, kept out of the base's validation
    req.base = build_config(base_vm, "constant");
    req.base.params.clear();
    if (vm.count("flc-rules"))
      req.base.extras.flc_rules =
          core::parse_flc_rules_field(read_json_file(vm["flc-rules"].as<std::string>(), "--flc-rules"));
    if (vm.count("v-slip-ref-table"))
      req.base.extras.v_slip_ref_table = core::parse_v_slip_ref_table_field(
          read_json_file(vm["v-slip-ref-table"].as<std::string>(), "--v-slip-ref-table"));
    if (vm.count("from-run")) {
      // The recorded run on its identified curves (identified now when none is stored).
      if (!vm.count("db")) return usage_error("--from-run needs --db FILE (the store that holds the run)", "compare");
      if (!vm["sequence"].defaulted()) return usage_error("--from-run and --sequence exclude each other", "compare");
      const std::string rid = vm["from-run"].as<std::string>();
      if (!is_run_id(rid)) return usage_error("--from-run: '" + rid + "' is not a run id", "compare");
      db::RunStore src(vm["db"].as<std::string>());
      const std::int64_t id = std::stoll(rid);
      if (!src.get_run(id)) {
        std::cerr << "matbench compare: no run " << id << " in '" << vm["db"].as<std::string>() << "'\n";
        return 1;
      }
      if (src.identifications(id).empty()) analysis::identify_stored_run(src, id, "", {});
      const analysis::RunData data = analysis::load_run(src, id);
      const core::Sequence twin = analysis::twin_sequence(data.record.sequence, src.identifications(id));
      core::RunConfig from = analysis::replay_config(data.record, twin, "constant");
      if (!vm["seed"].defaulted()) from.seed = req.base.seed;
      from.extras = req.base.extras;
      req.base = from;
    }
    if (vm.count("strategies")) req.entries = parse_entries(vm["strategies"].as<std::string>());
    if (vm.count("preset")) {
      // Validated like REST's "preset" (an unknown name is refused naming the field).
      req.preset = vm["preset"].as<std::string>();
      core::check_preset_name(req.preset);
    }
    if (vm.count("set"))
      for (const auto& s : vm["set"].as<std::vector<std::string>>()) apply_set(req, s);
    req.seeds = vm["seeds"].as<int>();
    req.threads = vm["threads"].as<int>();
    if (req.seeds < 1 || req.seeds > core::kMaxCompareSeeds)
      return usage_error("--seeds must be in [1, " + std::to_string(core::kMaxCompareSeeds) + "]", "compare");
    const auto entries = core::entries_of(req);
    if (vm.count("flc-rules") && std::none_of(entries.begin(), entries.end(),
                                              [](const core::CompareEntry& e) { return e.strategy == "flc"; }))
      return usage_error("--flc-rules: given, but flc is not among --strategies", "compare");
    if (vm.count("v-slip-ref-table") && std::none_of(entries.begin(), entries.end(),
                                                     [](const core::CompareEntry& e) { return e.strategy == "constant"; }))
      return usage_error("--v-slip-ref-table: given, but constant is not among --strategies", "compare");
    std::unique_ptr<db::RunStore> store;
    if (vm.count("db")) {
      const std::filesystem::path p = vm["db"].as<std::string>();
      if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
      store = std::make_unique<db::RunStore>(p.string(), db::StoreOpen::shared);
    }
    // With --db every run goes into the history with its samples, and the comparison with its
    // request and the ids of the runs it made.
    db::ComparisonRecorder recorder(store.get(), entries.size());
    Progress progress("compare", "runs", entries.size() * static_cast<std::size_t>(req.seeds), vm["quiet"].as<bool>());
    json out = core::compare(req, recorder.hooks([&](std::size_t done, std::size_t) { progress.update(done); }));
    progress.finish();
    if (store) {
      recorder.annotate(out);
      out["id"] = store->create_comparison(request_json(req), out);
    }
    if (!write_csv(out)) return usage_error("--csv: cannot write '" + vm["csv"].as<std::string>() + "'", "compare");
    if (vm.count("csv-dir")) {
      const std::filesystem::path dir = vm["csv-dir"].as<std::string>();
      std::filesystem::create_directories(dir);
      for (const auto& r : out["results"]) {
        const core::RunConfig c = core::config_for(req, r["label"].get<std::string>(), req.base.seed);
        std::ofstream f(dir / (r["label"].get<std::string>() + ".csv"));
        if (!f) return usage_error("--csv-dir: cannot write in '" + dir.string() + "'", "compare");
        f << core::csv_metadata(csv_meta_of(c)) << core::csv_header();
        std::string buf;
        core::run_simulated(c, [&](const core::Sample& s) { core::append_csv_row(buf, s); });
        f << buf;
      }
    }
    bool all_completed = true;
    for (const auto& r : out["results"]) all_completed = all_completed && r["status"] == "completed";
    if (vm["json"].as<bool>()) {
      out_os << out.dump(2) << "\n";
      return all_completed ? 0 : 3;
    }
    out_os << "sequence " << out["sequence"].get<std::string>() << ", preset " << req.preset << ", " << req.seeds << " seed(s) from "
           << req.base.seed << (req.seeds > 1 ? "; each phase: mean over seeds, then +- its std" : "");
    if (store) out_os << "; comparison " << out["id"].get<std::int64_t>() << " in " << vm["db"].as<std::string>();
    out_os << "\n";
    for (const auto& r : out["results"]) {
      out_os << r["label"].get<std::string>() << " (" << r["strategy"].get<std::string>()
             << "): " << r["status"].get<std::string>();
      for (std::size_t k = 0; k < r["statuses"].size(); ++k)
        if (r["statuses"][k] != "completed")
          out_os << " (seed " << req.base.seed + k << ": " << r["statuses"][k].get<std::string>() << ", "
                 << r["alarms"][k].get<std::string>() << ")";
      out_os << "\n";
    }
    print_comparison(out_os, out);
    return all_completed ? 0 : 3;
  });
}

int sequences_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench sequences [NAME|FILE]\n"
      "Lists the built-in sequences, or prints one (or a validated FILE) as JSON, the format\n"
      "--sequence FILE takes: copy it, edit it, run it.\n\nOptions");
  d.add_options()("help,h", "show this help")("name", po::value<std::string>(), "built-in name or FILE");
  po::positional_options_description pos;
  pos.add("name", 1);
  po::variables_map vm;
  if (const auto rc = parse_args(argc, argv, d, vm, "sequences", pos)) return *rc;
  try {
    if (!vm.count("name")) {
      for (const auto& n : core::builtin_sequence_names()) {
        const auto s = core::builtin_sequence(n);
        std::cout << n << "\t" << s.duration_s << " s, phases";
        for (const auto& p : s.phases()) std::cout << " " << p.name << "@" << p.start_s;
        std::cout << "\n";
      }
      return 0;
    }
    std::cout << core::to_json(core::load_sequence(vm["name"].as<std::string>())).dump(2) << "\n";
    return 0;
  } catch (const ParamError& e) {
    return usage_error(e.what(), "sequences");
  }
}

}  // namespace matbench::cli
