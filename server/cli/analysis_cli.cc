#include "server/cli/analysis_cli.h"

#include <boost/program_options.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <optional>

#include "db/run_store.h"
#include "server/analysis/replay.h"
#include "server/analysis/report.h"
#include "server/analysis/run_identify.h"
#include "server/cli/options.h"

namespace po = boost::program_options;
using nlohmann::json;

namespace matbench::cli {
namespace {

//! Opens an existing store (a missing file is an error: nothing to analyse in it).
std::unique_ptr<db::RunStore> open_store(const std::string& path) {
  if (!std::filesystem::exists(path))
    throw ParamError("--db", "--db: no run store at '" + path + "'");
  return std::make_unique<db::RunStore>(path, db::StoreOpen::shared);
}

//! The arguments of a command on one stored run: RUN_ID (positional) and --db.
void add_run_args(po::options_description& d) {
  d.add_options()("run", po::value<std::string>(), "RUN_ID")(
      "db", po::value<std::string>()->default_value("var/matbench.db"), "FILE: the run store");
}

//! Parses a command of add_run_args(); an exit code when it is done (help, bad options).
std::optional<int> parse_run_args(int argc, char** argv, const po::options_description& d, po::variables_map& vm,
                                  const char* cmd) {
  po::positional_options_description pos;
  pos.add("run", 1);
  if (const auto rc = parse_args(argc, argv, d, vm, cmd, pos)) return rc;
  if (!vm.count("run") || !is_run_id(vm["run"].as<std::string>()))
    return usage_error("give a RUN_ID (a positive integer)", cmd);
  return std::nullopt;
}

//! guarded() for a command on run `id` of the store at --db: a missing run is "no run ID in
//! 'DB'" (exit 1).
int with_run(const char* cmd, const po::variables_map& vm,
             const std::function<int(db::RunStore&, std::int64_t)>& body) {
  return guarded(cmd, [&] {
    const std::string path = vm["db"].as<std::string>();
    auto store = open_store(path);
    const std::int64_t id = vm.count("run") ? std::stoll(vm["run"].as<std::string>()) : 0;
    try {
      return body(*store, id);
    } catch (const db::RunNotFound& e) {
      std::cerr << "matbench " << cmd << ": no run " << e.id() << " in '" << path << "'\n";
      return 1;
    }
  });
}

std::string num(double v, const char* f = "%.4f") {
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

void print_identification(std::ostream& os, const json& j) {
  os << "phase " << j["phase"].get<std::string>() << ": ";
  if (j.contains("error")) {
    os << j["error"].get<std::string>() << "\n";
    return;
  }
  const json& m = j["model"];
  os << m["model"].get<std::string>();
  for (const auto& [k, v] : m.items())
    if (k != "model" && v.is_number()) os << " " << k << "=" << num(v.get<double>(), "%.5g");
  if (m.contains("points")) os << " (" << m["points"].size() << " knots)";
  os << "\n  peak mu " << num(j["mu_peak"].is_number() ? j["mu_peak"].get<double>() : NAN) << " at "
     << num(j["v_peak"].is_number() ? j["v_peak"].get<double>() : NAN, "%.3f") << " m/s";
  const json& c = j["confidence"];
  if (c["mu_peak"]["lo"].is_number())
    os << " (95 %: mu " << num(c["mu_peak"]["lo"].get<double>()) << ".." << num(c["mu_peak"]["hi"].get<double>())
       << ", v " << num(c["v_peak"]["lo"].get<double>(), "%.3f") << ".." << num(c["v_peak"]["hi"].get<double>(), "%.3f")
       << ")";
  os << "\n  rms " << num(j["rms"].get<double>()) << ", " << j["points"].get<std::size_t>() << " points over "
     << num(j["slip_range"][0].get<double>(), "%.3f") << ".." << num(j["slip_range"][1].get<double>(), "%.3f")
     << " m/s";
  if (j["t_from"].is_number()) os << ", from t = " << num(j["t_from"].get<double>(), "%.2f") << " s";
  os << "\n";
  for (const auto& w : j["warnings"]) os << "  warning: " << w.get<std::string>() << "\n";
}

}  // namespace

int identify_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench identify RUN_ID|CSV [options]\n"
      "Fits an adhesion curve to the (v_slip, mu_hat) points of a recorded run's phases (the\n"
      "running samples with the slip controller engaged), prints it as a sequence's `model`\n"
      "object with its peak, residual RMS, covered slip range and 95 % intervals, and stores it\n"
      "with the run. RUN_ID reads the run store (--db); CSV reads a file written by `run --csv`\n"
      "or GET /runs/{id}/samples?format=csv, whose phases are named by index (0, 1, ...).\n"
      "Exit: 0 identified, 1 not identifiable (the message says why), 2 bad options.\n\nOptions");
  d.add_options()("help,h", "show this help")("target", po::value<std::string>(), "RUN_ID or CSV file")(
      "db", po::value<std::string>()->default_value("var/matbench.db"), "FILE: the run store (with RUN_ID)")(
      "phase", po::value<std::string>(), "NAME: only this phase (name or index); default: every phase")(
      "model", po::value<std::string>()->default_value("double_exponential"),
      "double_exponential | polach | table")(
      "from", po::value<double>(), "S: leave out samples before S s of sequence time (CSV; a run's wetting phase "
                                   "starts when mu_hat is stationary)")(
      "json", po::bool_switch(), "print JSON: one object with --phase, else an array over the phases");
  po::positional_options_description pos;
  pos.add("target", 1);
  po::variables_map vm;
  if (const auto rc = parse_args(argc, argv, d, vm, "identify", pos)) return *rc;
  if (!vm.count("target")) return usage_error("give a RUN_ID or a CSV file", "identify");
  return guarded("identify", [&] {
    analysis::IdentifyConfig cfg;
    cfg.model = analysis::parse_model_family(vm["model"].as<std::string>(), "--model");
    const std::string only = vm.count("phase") ? vm["phase"].as<std::string>() : "";
    const std::string target = vm["target"].as<std::string>();
    json out;
    bool all_ok = true;
    if (is_run_id(target) && !std::filesystem::exists(target)) {
      if (vm.count("from")) return usage_error("--from applies to a CSV; a run's windows come from its sequence", "identify");
      const int rc = with_run("identify", vm, [&](db::RunStore& store, std::int64_t) {
        out = analysis::identify_stored_run(store, std::stoll(target), only, cfg, &all_ok);
        return 0;
      });
      if (rc) return rc;
    } else {
      std::ifstream f(target);
      if (!f) return usage_error("cannot read '" + target + "' (neither a run id nor a readable CSV file)", "identify");
      json params;
      const auto samples = analysis::read_csv_samples(f, &params);
      const double from = vm.count("from") ? vm["from"].as<double>() : -1e300;
      if (!std::isfinite(from)) return usage_error("--from must be a finite number of seconds", "identify");
      // The run's observer time constant from the CSV's metadata (the rig's speed window is not
      // in it: the default applies).
      const auto res = analysis::identify_phases(samples, analysis::csv_phases(samples, from), only, cfg,
                                                 analysis::point_filter_of(params, json()));
      out = json::array();
      for (const auto& p : res) {
        out.push_back(p.to_json());
        all_ok = all_ok && p.result.has_value();
      }
      if (!only.empty()) out = out.at(0);
    }
    const json list = out.is_array() ? out : json::array({out});
    bool any_ok = false;
    for (const auto& j : list) any_ok = any_ok || !j.contains("error");
    if (vm["json"].as<bool>()) {
      std::cout << out.dump(2) << "\n";
    } else {
      for (const auto& j : list) print_identification(std::cout, j);
    }
    if (list.empty()) {
      std::cerr << "matbench identify: the run has no metrics phases\n";
      return 1;
    }
    // With --phase that phase must be identified; over all phases at least one (a coasting
    // phase never is).
    if (!only.empty() ? !all_ok : !any_ok) {
      if (!vm["json"].as<bool>()) return 1;
      for (const auto& j : list)
        if (j.contains("error")) std::cerr << "matbench identify: " << j["error"].get<std::string>() << "\n";
      return 1;
    }
    return 0;
  });
}

int replay_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench replay RUN_ID [--strategy S]... [options]\n"
      "Runs the recorded run's sequence on the simulated rig with each phase's identified curve\n"
      "(matbench identify; identified now when none is stored) instead of the configured one,\n"
      "and prints recorded against simulated steady mu, search time, ripple and slip per phase.\n"
      "Default strategy: the recorded one with its parameters; others run at their defaults.\n"
      "To compare strategies on the identified curves: matbench compare --from-run RUN_ID.\n\nOptions");
  add_run_args(d);
  d.add_options()("help,h", "show this help")(
      "strategy", po::value<std::vector<std::string>>()->composing(), "S: strategy to replay (repeatable)")(
      "json", po::bool_switch(), "print JSON");
  po::variables_map vm;
  if (const auto rc = parse_run_args(argc, argv, d, vm, "replay")) return *rc;
  return with_run("replay", vm, [&](db::RunStore& st, std::int64_t id) {
    auto* store = &st;
    json ids;
    analysis::RunData data;
    data = analysis::load_run(*store, id);
    ids = store->identifications(id);
    if (ids.empty()) {
      analysis::identify_stored_run(*store, id, "", {});
      ids = store->identifications(id);
    }
    std::vector<std::string> strategies;
    if (vm.count("strategy")) strategies = vm["strategy"].as<std::vector<std::string>>();
    const json out = analysis::replay(data, ids, strategies);
    if (vm["json"].as<bool>()) {
      std::cout << out.dump(2) << "\n";
    } else {
      std::cout << "run " << id << " replayed on its identified curves (" << data.record.sequence.value("name", "")
                << "):\n";
      for (const auto& n : out["replaced"]) std::cout << "  " << n.get<std::string>() << "\n";
      auto cell = [](const json& v, const char* f) { return v.is_number() ? num(v.get<double>(), f) : std::string("-"); };
      for (const auto& r : out["results"]) {
        std::cout << "\n" << r["strategy"].get<std::string>() << " (" << r["status"].get<std::string>() << ")\n";
        char line[200];
        std::snprintf(line, sizeof line, "%-8s %17s %17s %17s %17s\n", "phase", "mu_hat rec/sim", "search_s rec/sim",
                      "ripplepp rec/sim", "slip rec/sim");
        std::cout << line;
        for (const auto& p : r["phases"]) {
          const json& a = p["recorded"];
          const json& b = p["simulated"];
          std::snprintf(line, sizeof line, "%-8s %8s %8s %8s %8s %8s %8s %8s %8s\n", p["name"].get<std::string>().c_str(),
                        cell(a["mu_hat"], "%.3f").c_str(), cell(b["mu_hat"], "%.3f").c_str(),
                        cell(a["search_time_s"], "%.2f").c_str(), cell(b["search_time_s"], "%.2f").c_str(),
                        cell(a["ripple_pp"], "%.3f").c_str(), cell(b["ripple_pp"], "%.3f").c_str(),
                        cell(a["slip_mean"], "%.3f").c_str(), cell(b["slip_mean"], "%.3f").c_str());
          std::cout << line;
        }
      }
    }
    bool ok = true;
    for (const auto& r : out["results"]) ok = ok && r["status"] == "completed";
    return ok ? 0 : 3;
  });
}

int report_main(int argc, char** argv) {
  po::options_description d(
      "Usage: matbench report RUN_ID [options]\n"
      "Writes the test report of a stored run: one self-contained HTML file (inline SVG, no\n"
      "scripts, no network) with the record, configuration, sequence, verdicts, metrics per\n"
      "phase, the four time panels, mu-slip with the identified curves (matbench identify),\n"
      "and the events and alarms.\n\nOptions");
  add_run_args(d);
  d.add_options()("help,h", "show this help")(
      "html", po::value<std::string>(), "FILE: write here (default: report-RUN_ID.html)");
  po::variables_map vm;
  if (const auto rc = parse_run_args(argc, argv, d, vm, "report")) return *rc;
  return with_run("report", vm, [&](db::RunStore& st, std::int64_t id) {
    auto* store = &st;
    analysis::RunData data;
    data = analysis::load_run(*store, id);
    const std::string html = analysis::html_report(data, store->identifications(id), store->events(id));
    const std::string out = vm.count("html") ? vm["html"].as<std::string>() : "report-" + std::to_string(id) + ".html";
    std::ofstream f(out, std::ios::binary);
    if (!f) return usage_error("--html: cannot write '" + out + "'", "report");
    f << html;
    f.close();
    if (!f) {
      std::cerr << "matbench report: writing '" << out << "' failed\n";
      return 1;
    }
    std::cout << out << "\n";
    return 0;
  });
}

}  // namespace matbench::cli
