#include "db/retention.h"

#include <cmath>
#include <memory>
#include <stdexcept>
#include <utility>
#include <vector>

#include "db/migrations.h"
#include "db/sqlite.h"

namespace matbench::db {

PruneResult prune_runs(sqlite::Connection& c, const PruneOptions& o, std::mutex* mu) {
  if (!std::isfinite(o.older_than_days) || o.older_than_days < 0)
    throw std::invalid_argument("prune: older_than_days = " + std::to_string(o.older_than_days) +
                                " must be a number of days >= 0");
  const auto guard = [mu] { return mu ? std::unique_lock<std::mutex>(*mu) : std::unique_lock<std::mutex>(); };
  // The cutoff in the stored format (ISO 8601 UTC with milliseconds), so it compares as text.
  const std::string modifier = std::to_string(-o.older_than_days * 86400.0) + " seconds";
  std::string cutoff;
  {
    auto lk = guard();
    sqlite::Statement st(c, "SELECT strftime('%Y-%m-%dT%H:%M:%fZ', 'now', ?)");
    st.bind(1, modifier);
    st.step();
    cutoff = st.get_text(0);
  }
  // Kept, queued and running runs never match; tagged ones not with keep_tagged.
  const std::string cond = std::string(" created_at < ?1 AND keep = 0 AND status NOT IN ('") + kStatusQueued +
                           "', '" + kStatusRunning + "')" + (o.keep_tagged ? " AND tags = '[]'" : "");
  std::vector<std::pair<std::int64_t, std::int64_t>> candidates;
  {
    auto lk = guard();
    sqlite::Statement st(c, "SELECT id, sample_count FROM runs WHERE" + cond + " ORDER BY id");
    st.bind(1, cutoff);
    while (st.step()) candidates.emplace_back(st.get_int(0), st.get_int(1));
  }
  PruneResult res;
  for (const auto& [id, samples] : candidates) {
    if (!o.dry_run) {
      auto lk = guard();  // one run at a time: the recorder gets the lock in between
      sqlite::Statement st(c, "DELETE FROM runs WHERE id = ?2 AND" + cond);
      st.bind(1, cutoff).bind(2, id).run();  // samples, events, identifications cascade
      if (c.changes() == 0) continue;        // kept or restarted since the SELECT
    }
    res.runs.push_back(id);
    res.samples += samples;
  }
  return res;
}

void set_run_keep(sqlite::Connection& c, std::int64_t id, bool keep) {
  sqlite::Statement st(c, "UPDATE runs SET keep = ? WHERE id = ?");
  st.bind(1, static_cast<std::int64_t>(keep)).bind(2, id).run();
  if (c.changes() == 0) throw RunNotFound(id);
}

namespace {
std::unique_ptr<sqlite::Connection> open_for_retention(const std::string& path) {
  auto c = std::make_unique<sqlite::Connection>(path);
  c->exec("PRAGMA foreign_keys = ON");  // the cascades to samples, events, identifications
  migrate(*c);                           // an older store gains the keep column
  return c;
}
}  // namespace

PruneResult prune_store(const std::string& path, const PruneOptions& o) {
  auto c = open_for_retention(path);
  return prune_runs(*c, o, nullptr);
}

void set_keep_in_store(const std::string& path, std::int64_t id, bool keep) {
  auto c = open_for_retention(path);
  set_run_keep(*c, id, keep);
}

}  // namespace matbench::db
