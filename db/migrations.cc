#include "db/migrations.h"

#include <stdexcept>
#include <string>

namespace matbench::db {

namespace {

// v1. Runs keep their configuration as JSON text (params, sequence, rig, metrics): the server
// reads and writes them whole, and their shape belongs to core/, not to the store.
// Samples are stored in chunks: one row holds n consecutive samples as n x 16 little-endian
// float64 (sample-major, channel order of core::kChannels), with t_first/t_last for range
// queries. See run_store.cc for the measurement behind this choice.
constexpr const char* kV1 = R"sql(
CREATE TABLE runs (
  id           INTEGER PRIMARY KEY AUTOINCREMENT,
  strategy     TEXT    NOT NULL,
  params       TEXT    NOT NULL DEFAULT '{}',
  sequence     TEXT    NOT NULL DEFAULT '{}',
  rig          TEXT    NOT NULL DEFAULT '{}',
  pace         TEXT    NOT NULL DEFAULT 'fast',
  seed         INTEGER NOT NULL DEFAULT 1,
  status       TEXT    NOT NULL CHECK (status IN
                 ('queued','running','completed','aborted','faulted','interrupted')),
  reason       TEXT    NOT NULL DEFAULT '',
  created_at   TEXT    NOT NULL,
  ended_at     TEXT    NOT NULL DEFAULT '',
  metrics      TEXT    NOT NULL DEFAULT '[]',
  sample_count INTEGER NOT NULL DEFAULT 0,
  source       TEXT    NOT NULL DEFAULT 'server'
);
-- History pages are newest first (id DESC), optionally filtered by strategy and/or status.
CREATE INDEX runs_strategy_id ON runs (strategy, id);
CREATE INDEX runs_status_id ON runs (status, id);
CREATE INDEX runs_strategy_status_id ON runs (strategy, status, id);

CREATE TABLE events (
  id         INTEGER PRIMARY KEY,
  run_id     INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  t          REAL,
  type       TEXT    NOT NULL,
  data       TEXT    NOT NULL DEFAULT '{}',
  created_at TEXT    NOT NULL
);
CREATE INDEX events_run ON events (run_id, id);

CREATE TABLE samples (
  id       INTEGER PRIMARY KEY,
  run_id   INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  seq      INTEGER NOT NULL,
  t_first  REAL,
  t_last   REAL,
  n        INTEGER NOT NULL CHECK (n > 0),
  channels INTEGER NOT NULL CHECK (channels > 0),
  data     BLOB    NOT NULL CHECK (length(data) = n * channels * 8),
  UNIQUE (run_id, seq)
);

CREATE TABLE comparisons (
  id         INTEGER PRIMARY KEY AUTOINCREMENT,
  created_at TEXT NOT NULL,
  request    TEXT NOT NULL,
  result     TEXT NOT NULL
);
)sql";

// v2: access control (issue 9): users and script tokens (argon2id hashes, never the secret),
// the audit log of every state-changing request.
constexpr const char* kV2 = R"sql(
CREATE TABLE users (
  name       TEXT PRIMARY KEY,
  role       TEXT NOT NULL CHECK (role IN ('viewer', 'operator', 'admin')),
  hash       TEXT NOT NULL,
  created_at TEXT NOT NULL
);
CREATE TABLE tokens (
  name       TEXT PRIMARY KEY,
  role       TEXT NOT NULL CHECK (role IN ('viewer', 'operator', 'admin')),
  hash       TEXT NOT NULL,
  created_at TEXT NOT NULL
);
CREATE TABLE audit (
  id         INTEGER PRIMARY KEY AUTOINCREMENT,
  at         TEXT NOT NULL,
  principal  TEXT NOT NULL,
  role       TEXT NOT NULL,
  source     TEXT NOT NULL,
  method     TEXT NOT NULL,
  path       TEXT NOT NULL,
  summary    TEXT NOT NULL,
  status     INTEGER NOT NULL,
  run_id     INTEGER
);
CREATE INDEX audit_principal_id ON audit (principal, id);
)sql";

// v3 (issue 12). The test record (specimen, operator, notes, tags as a JSON array), the overall
// verdict of the sequence's criteria ('' when the sequence has none or the run has not ended),
// and the adhesion curves identified from a run, one per phase (the latest fit replaces the last).
constexpr const char* kV3 = R"sql(
ALTER TABLE runs ADD COLUMN verdict  TEXT NOT NULL DEFAULT ''
  CHECK (verdict IN ('', 'pass', 'fail', 'not_measured'));
ALTER TABLE runs ADD COLUMN specimen TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN operator TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN notes    TEXT NOT NULL DEFAULT '';
ALTER TABLE runs ADD COLUMN tags     TEXT NOT NULL DEFAULT '[]';
CREATE INDEX runs_verdict_id ON runs (verdict, id);

CREATE TABLE identifications (
  run_id     INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  phase      TEXT    NOT NULL,
  result     TEXT    NOT NULL,
  created_at TEXT    NOT NULL,
  PRIMARY KEY (run_id, phase)
);
)sql";

// v4 (issue 11, `matbench sweep collect --db`). A sweep and its results: each result that ran
// is an ordinary run (source 'sweep'), linked here with its job number; a job that could not
// run has no run (run_id NULL). Deleting a run keeps the link row with run_id NULL.
constexpr const char* kV4Sweeps = R"sql(
CREATE TABLE sweeps (
  id         INTEGER PRIMARY KEY AUTOINCREMENT,
  created_at TEXT    NOT NULL,
  dir        TEXT    NOT NULL,
  spec       TEXT    NOT NULL,
  jobs       INTEGER NOT NULL,
  results    INTEGER NOT NULL,
  missing    INTEGER NOT NULL
);
CREATE TABLE sweep_results (
  sweep_id INTEGER NOT NULL REFERENCES sweeps (id) ON DELETE CASCADE,
  job      INTEGER NOT NULL,
  run_id   INTEGER REFERENCES runs (id) ON DELETE SET NULL,
  status   TEXT    NOT NULL,
  PRIMARY KEY (sweep_id, job)
);
CREATE INDEX sweep_results_run ON sweep_results (run_id);
)sql";

// v5 (issue 9, retention): a run marked `keep` is never pruned (`matbench prune`).
constexpr const char* kV5Keep = R"sql(
ALTER TABLE runs ADD COLUMN keep INTEGER NOT NULL DEFAULT 0 CHECK (keep IN (0, 1));
CREATE INDEX runs_created_at ON runs (created_at);
)sql";

// v6 (issue 11, a running sweep in the browser): `matbench sweep run --db` writes its sweep row
// when it starts (status 'running') and updates the jobs done (`results`) and the ETA as jobs
// finish; collect completes the same row ('done', or 'interrupted' after SIGINT/SIGTERM). Rows
// of older builds were written by collect alone: 'done'.
constexpr const char* kV6SweepProgress = R"sql(
ALTER TABLE sweeps ADD COLUMN status TEXT NOT NULL DEFAULT 'done'
  CHECK (status IN ('running', 'done', 'interrupted'));
ALTER TABLE sweeps ADD COLUMN started_at TEXT;
ALTER TABLE sweeps ADD COLUMN updated_at TEXT;
ALTER TABLE sweeps ADD COLUMN eta_s REAL;
)sql";

constexpr Migration kMigrations[] = {
    {1, kV1},
    {2, kV2},
    {3, kV3},
    {4, kV4Sweeps},
    {5, kV5Keep},
    {6, kV6SweepProgress},
};

int user_version(sqlite::Connection& c) {
  sqlite::Statement st(c, "PRAGMA user_version");
  return st.step() ? static_cast<int>(st.get_int(0)) : 0;
}

}  // namespace

std::span<const Migration> migrations() { return kMigrations; }

int latest_schema_version() { return kMigrations[std::size(kMigrations) - 1].version; }

int migrate(sqlite::Connection& c) {
  int v = user_version(c);
  const int latest = latest_schema_version();
  if (v > latest)
    throw std::runtime_error("run store: database schema version " + std::to_string(v) +
                             " is newer than this build supports (" + std::to_string(latest) +
                             "); refusing to open it");
  if (v < 0)
    throw std::runtime_error("run store: invalid database schema version " + std::to_string(v));
  for (const Migration& m : kMigrations) {
    if (m.version <= v) continue;
    sqlite::Transaction tx(c);
    try {
      c.exec(m.sql);
    } catch (const std::exception& e) {
      throw std::runtime_error("run store: migration to schema version " +
                               std::to_string(m.version) + " failed: " + e.what());
    }
    // user_version is part of the database header, so it commits (or rolls back) with the step.
    c.exec("PRAGMA user_version = " + std::to_string(m.version));
    tx.commit();
    v = m.version;
  }
  return v;
}

}  // namespace matbench::db
