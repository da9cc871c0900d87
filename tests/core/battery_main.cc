// `battery`: every strategy over the seeded random battery (server/core/battery.h), printing the
// distribution per strategy and kind of phase as a Markdown table (or JSON lines with --json).
//   battery [--count N] [--seed S] [--seeds K (S..S+K-1, one distribution)] [--strategies a,b,...] [--threads K] [--worst K] [--violations] [--json | --runs]
//           [--set name=value]... (strategy parameters)  [--safety name=value]... (supervisor limits, e.g. max_speed_step_rad_s)
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "control/slip_controller.h"
#include "control/strategy.h"
#include "server/cli/progress.h"
#include "server/core/battery.h"

using namespace matbench;
using namespace matbench::core;

namespace {
std::string fmt(double v, const char* f = "%.3f") {
  if (std::isinf(v)) return "never";
  if (!std::isfinite(v)) return "-";
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}
}  // namespace

int main(int argc, char** argv) {
  int count = 200, threads = 0, worst = 0, seeds = 1;
  bool violations = false;  // list every run whose slip after the change broke the bound
  std::uint64_t seed = 1;
  bool json = false, quiet = false;  // quiet: no progress line on stderr
  bool runs = false;                 // one JSON line per run and phase instead of the summary
  std::string dump;  // print case N's (or the case named battery-S-N) sequence as JSON and exit
  std::vector<std::string> strategies;
  control::ParamValues params, safety;
  for (int i = 1; i < argc; ++i) try {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "battery: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--count") count = std::stoi(next());
    else if (a == "--seed") seed = std::stoull(next());
    else if (a == "--threads") threads = std::stoi(next());
    else if (a == "--seeds") seeds = std::stoi(next());
    else if (a == "--worst") worst = std::stoi(next());
    else if (a == "--json") json = true;
    else if (a == "--runs") runs = true;
    else if (a == "--violations") violations = true;
    else if (a == "--quiet") quiet = true;
    else if (a == "--dump") dump = next();
    else if (a == "--set" || a == "--safety") {
      const std::string kv = next();
      const auto eq = kv.find('=');
      if (eq == std::string::npos) {
        std::fprintf(stderr, "battery: %s needs name=value\n", a.c_str());
        return 2;
      }
      (a == "--set" ? params : safety).emplace_back(kv.substr(0, eq), std::stod(kv.substr(eq + 1)));
    }
    else if (a == "--strategies") {
      std::string s = next();
      for (std::size_t p = 0; p <= s.size();) {
        const std::size_t q = std::min(s.find(',', p), s.size());
        if (q > p) strategies.push_back(s.substr(p, q - p));
        p = q + 1;
      }
    } else {
      std::fprintf(stderr, "usage: battery [--count N] [--seed S] [--seeds K] [--strategies a,b] [--threads K] [--worst K] [--violations] [--runs] [--set name=value]... [--safety name=value]... [--dump CASE (index or battery-S-N)] [--json] [--quiet]\n");
      return a == "--help" ? 0 : 2;
    }
  } catch (const std::logic_error&) {  // std::stoi / stod: not a number, or out of range
    std::fprintf(stderr, "battery: %s %s: not a number in range\n", argv[i - 1], argv[i]);
    return 2;
  }
  if (runs && (json || worst > 0 || violations)) {  // --runs replaces the summary and its listings
    std::fprintf(stderr, "battery: --runs lists every run; it does not combine with --json, --worst or --violations\n");
    return 2;
  }
  if (strategies.empty())
    for (const auto& s : control::strategies()) strategies.push_back(s.id);
  // A --set name no battery strategy has would be silently ignored by run_battery (it applies
  // each name where the schema has it): refuse it instead.
  for (const auto& [name, v] : params) {
    bool known = false;
    try {
      known = control::SlipControlConfig{}.set(name, v);  // the slip block's parameters
    } catch (const std::exception& e) {
      std::fprintf(stderr, "battery: --set %s: %s\n", name.c_str(), e.what());
      return 2;
    }
    for (const auto& id : strategies)
      if (const auto* info = control::find_strategy(id))
        for (const auto& spec : info->params) known = known || spec.name == name;
    if (!known) {
      std::fprintf(stderr, "battery: --set %s: no strategy of this battery has that parameter\n", name.c_str());
      return 2;
    }
  }
  // The sensor-noise seed of each run (run_battery's run_seed 1 + the case's index over all the
  // cases of this call): what `matbench run --seed` needs to repeat that run exactly.
  constexpr std::uint64_t kRunSeed = 1;
  const auto run_seed = [](const BatteryResult& r) {
    return static_cast<unsigned long long>(kRunSeed + r.case_index);
  };
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<BatteryCase> cases;
  for (int k = 0; k < seeds; ++k)
    for (auto& c : make_battery(count, seed + static_cast<std::uint64_t>(k))) cases.push_back(std::move(c));
  if (!dump.empty()) {  // by index into the cases, or by the sequence name the tables print
    const BatteryCase* c = nullptr;
    for (const auto& k : cases)
      if (k.sequence.name == dump) c = &k;
    if (!c && dump.find_first_not_of("0123456789") == std::string::npos && std::stoull(dump) < cases.size())
      c = &cases[std::stoull(dump)];
    if (!c) {
      std::fprintf(stderr, "battery: --dump %s: no such case (0..%zu or a name such as %s)\n", dump.c_str(),
                   cases.size() - 1, cases.empty() ? "battery-1-0" : cases.front().sequence.name.c_str());
      return 2;
    }
    std::printf("%s\n", to_json(c->sequence).dump(1).c_str());
    return 0;
  }
  // Progress with an ETA on stderr (stdout carries the table or JSON): server/cli/progress.h.
  matbench::cli::Progress progress("battery", "runs", cases.size() * strategies.size(), quiet);
  std::vector<BatteryResult> results;
  try {
    results = run_battery(cases, strategies, threads, kRunSeed, params, safety,
                          [&](std::size_t done, std::size_t) { progress.update(done); });
  } catch (const std::exception& e) {
    std::fprintf(stderr, "battery: %s\n", e.what());
    return 2;
  }
  progress.finish();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (runs) {  // every run's phases, for analysis beyond the summary (e.g. the recovery distribution)
    for (const auto& r : results) {
      const auto& c = cases[r.case_index];
      for (const auto& m : r.phases) {
        nlohmann::json j = {{"case", c.sequence.name}, {"strategy", r.strategy},
                            {"kind", std::string(c.braking ? "braking/" : "traction/") +
                                         (m.name == "before" ? "before" : c.change_up ? "up" : "down")},
                            {"family", m.name == "before" ? c.family_before : c.family_after},
                            {"state", run_state_name(r.state)}, {"alarm", alarm_name(r.alarm)},
                            {"F_N", c.sequence.normal_force_N}, {"roller_rpm", c.sequence.roller_speed_rpm},
                            {"run_seed", run_seed(r)}};
        j.update(to_json(m));  // the fields of `matbench run --json` (NaN as null)
        std::printf("%s\n", j.dump().c_str());
      }
    }
    return 0;
  }
  const auto rows = summarize(cases, results);
  if (json) {
    for (const auto& r : rows)
      std::printf("{\"seed\":%llu,\"strategy\":\"%s\",\"kind\":\"%s\",\"n\":%d,\"util_min\":%.4f,\"util_p10\":%.4f,"
                  "\"util_median\":%.4f,\"tracking_median\":%.4f,\"recovery_median\":%s,\"recovery_p90\":%s,"
                  "\"unrecovered\":%d,\"below_target\":%d,\"faulted\":%d,\"slip_violations\":%d}\n",
                  static_cast<unsigned long long>(seed), r.strategy.c_str(), r.kind.c_str(), r.n, r.util_min,
                  r.util_p10, r.util_median, r.tracking_median,
                  std::isfinite(r.recovery_median) ? fmt(r.recovery_median).c_str() : "null",
                  std::isfinite(r.recovery_p90) ? fmt(r.recovery_p90).c_str() : "null", r.unrecovered,
                  r.below_target, r.faulted, r.slip_violations);
    return 0;
  }
  std::printf("battery: %d sequences x %d seed(s) from %llu, %zu runs in %.1f s wall\n\n", count, seeds,
              static_cast<unsigned long long>(seed), results.size(), wall);
  std::printf("| strategy | phase | n | util min | p10 | median | tracking median | recovery median | p90 | <0.97 | faulted | slip > limit | max slip/limit |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : rows) {
    const bool change = r.kind.find("before") == std::string::npos;
    std::printf("| %s | %s | %d | %s | %s | %s | %s | %s | %s | %d | %s | %s | %s |\n", r.strategy.c_str(),
                r.kind.c_str(), r.n, fmt(r.util_min).c_str(), fmt(r.util_p10).c_str(), fmt(r.util_median).c_str(),
                fmt(r.tracking_median).c_str(), change ? fmt(r.recovery_median, "%.2f").c_str() : "",
                change ? fmt(r.recovery_p90, "%.2f").c_str() : "", r.below_target,
                change ? "" : std::to_string(r.faulted).c_str(), change ? std::to_string(r.slip_violations).c_str() : "",
                change ? fmt(r.slip_ratio_max, "%.2f").c_str() : "");
  }
  if (worst > 0) {
    std::vector<std::pair<double, std::size_t>> w;  // (utilisation, result index) per phase
    for (std::size_t k = 0; k < results.size(); ++k)
      for (std::size_t p = 0; p < results[k].phases.size(); ++p)
        w.emplace_back(std::isfinite(results[k].phases[p].utilisation) ? results[k].phases[p].utilisation : 0.0,
                       k * 2 + p);
    std::sort(w.begin(), w.end());
    std::printf("\nworst phases:\n");
    for (int i = 0; i < worst && i < static_cast<int>(w.size()); ++i) {
      const auto& r = results[w[i].second / 2];
      const auto& c = cases[r.case_index];
      const auto& m = r.phases[w[i].second % 2];
      std::printf("  %-8s case %3zu %-6s %s util %.3f mu_peak %.3f slip %.3f (peak %.3f) F_N %.0f rpm %.0f %s %s run seed %llu\n",
                  r.strategy.c_str(), r.case_index, m.name.c_str(), c.sequence.name.c_str(), w[i].first, m.mu_peak,
                  m.slip_mean, m.slip_peak, c.sequence.normal_force_N, c.sequence.roller_speed_rpm,
                  run_state_name(r.state), alarm_name(r.alarm), run_seed(r));
    }
  }
  if (violations) {  // every run over the slip bound 3 v_peak + 0.3, by name for --dump
    std::printf("\nslip-bound violations (max |v_slip| from 1 s after the change > 3 v_peak + 0.3):\n");
    for (const auto& r : results) {
      if (!(r.slip_max_after > r.slip_limit)) continue;
      const auto& c = cases[r.case_index];
      const PhaseMetrics* m = r.phases.size() > 1 ? &r.phases[1] : nullptr;
      std::printf("  %-8s %-14s %s/%s max slip %.3f limit %.3f (%.2f) mu_peak %.3f peak slip %.3f util %.3f %s run seed %llu\n",
                  r.strategy.c_str(), c.sequence.name.c_str(), c.braking ? "braking" : "traction",
                  c.change_up ? "up" : "down", r.slip_max_after, r.slip_limit, r.slip_max_after / r.slip_limit,
                  m ? m->mu_peak : kNaN, m ? m->slip_peak : kNaN, m ? m->utilisation : kNaN, run_state_name(r.state), run_seed(r));
    }
  }
  return 0;
}
