// matbench prune --older-than DAYS [--keep-tagged] [--dry-run] [--json] [--db FILE]
// matbench keep RUN_ID [--off] [--db FILE]
#include "server/cli/prune_cli.h"

#include <nlohmann/json.hpp>

#include <charconv>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>

#include "db/retention.h"

namespace matbench::cli {

namespace {

constexpr const char* kPruneUsage =
    "usage: matbench prune --older-than DAYS [--keep-tagged] [--dry-run] [--json] [--db FILE]\n"
    "  Deletes the runs created more than DAYS days ago (fractions allowed, 0 = every ended run)\n"
    "  with their samples, events and identifications. Never a run marked keep (matbench keep),\n"
    "  never a queued or running one. Safe while `matbench serve` uses the store.\n"
    "  --keep-tagged  keep runs that have a tag as well\n"
    "  --dry-run      list what would be deleted, delete nothing\n"
    "  --json         print {\"runs\": [ids], \"samples\": N, \"dry_run\": bool}\n"
    "  --db FILE      the run store (default var/matbench.db)\n"
    "Exits 0 (also when nothing was old enough), 1 on a store error, 2 on bad options.\n";

constexpr const char* kKeepUsage =
    "usage: matbench keep RUN_ID [--off] [--db FILE]\n"
    "  Marks a run keep: `matbench prune` never deletes it (REST: PATCH /api/v1/runs/{id} {\"keep\": true}).\n"
    "  --off      clears the mark\n"
    "  --db FILE  the run store (default var/matbench.db)\n";

int bad(const char* cmd, const std::string& msg, const char* usage) {
  std::cerr << "matbench " << cmd << ": " << msg << "\n" << usage;
  return 2;
}

//! An existing store (prune and keep never create one).
std::optional<std::string> existing_db(const std::string& path, const char* cmd) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    std::cerr << "matbench " << cmd << ": no run store at " << path << " (--db FILE)\n";
    return std::nullopt;
  }
  return path;
}

}  // namespace

int prune_main(int argc, char** argv) {
  std::optional<double> days;
  db::PruneOptions o;
  bool json = false;
  std::string db_path = "var/matbench.db";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kPruneUsage;
      return 0;
    }
    if (a == "--keep-tagged") o.keep_tagged = true;
    else if (a == "--dry-run") o.dry_run = true;
    else if (a == "--json") json = true;
    else if (a == "--db" || a == "--older-than") {
      if (i + 1 >= argc) return bad("prune", a + " needs a value", kPruneUsage);
      const std::string v = argv[++i];
      if (a == "--db") {
        db_path = v;
        continue;
      }
      double d = 0;
      const auto [p, ec] = std::from_chars(v.data(), v.data() + v.size(), d);
      if (ec != std::errc{} || p != v.data() + v.size() || !std::isfinite(d) || d < 0 || d > 1e6)
        return bad("prune", "--older-than " + v + " is not a number of days in [0, 1000000]", kPruneUsage);
      days = d;
    } else {
      return bad("prune", "unknown option '" + a + "'", kPruneUsage);
    }
  }
  // No default age: deleting recorded tests must be asked for explicitly.
  if (!days) return bad("prune", "--older-than DAYS is required", kPruneUsage);
  o.older_than_days = *days;
  if (!existing_db(db_path, "prune")) return 1;
  try {
    // Not RunStore: its crash recovery would mark a live server's running run interrupted.
    const db::PruneResult r = db::prune_store(db_path, o);
    if (json) {
      std::cout << nlohmann::json{{"runs", r.runs}, {"samples", r.samples}, {"dry_run", o.dry_run}}.dump() << "\n";
    } else {
      std::cout << (o.dry_run ? "would delete " : "deleted ") << r.runs.size() << " run(s), " << r.samples
                << " samples";
      for (std::size_t k = 0; k < r.runs.size(); ++k) std::cout << (k ? ", " : ": ") << r.runs[k];
      std::cout << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "matbench prune: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

int keep_main(int argc, char** argv) {
  std::optional<std::int64_t> id;
  bool off = false;
  std::string db_path = "var/matbench.db";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kKeepUsage;
      return 0;
    }
    if (a == "--off") off = true;
    else if (a == "--db") {
      if (i + 1 >= argc) return bad("keep", "--db needs a value", kKeepUsage);
      db_path = argv[++i];
    } else if (a.rfind("--", 0) == 0) {
      return bad("keep", "unknown option '" + a + "'", kKeepUsage);
    } else if (id) {
      return bad("keep", "unexpected argument '" + a + "'", kKeepUsage);
    } else {
      std::int64_t v = 0;
      const auto [p, ec] = std::from_chars(a.data(), a.data() + a.size(), v);
      if (ec != std::errc{} || p != a.data() + a.size() || v <= 0)
        return bad("keep", "RUN_ID '" + a + "' is not a positive integer", kKeepUsage);
      id = v;
    }
  }
  if (!id) return bad("keep", "RUN_ID is required", kKeepUsage);
  if (!existing_db(db_path, "keep")) return 1;
  try {
    db::set_keep_in_store(db_path, *id, !off);
    std::cout << "run " << *id << (off ? " may be pruned\n" : " is kept\n");
  } catch (const db::RunNotFound&) {
    std::cerr << "matbench keep: no run " << *id << " in " << db_path << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "matbench keep: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace matbench::cli
