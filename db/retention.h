#pragma once
// Retention of the run store (issue 9): what `matbench prune` deletes and the keep mark. Shared
// by RunStore and the CLI, which opens the store without RunStore's crash recovery: a live
// server's running run must stay `running`, not be marked interrupted (and then pruned).
#include <cstdint>
#include <mutex>
#include <string>

#include "db/run_store.h"

namespace matbench::db {

namespace sqlite {
class Connection;
}

//! RunStore::prune on an open connection; `mu` (may be null) is held per statement.
PruneResult prune_runs(sqlite::Connection& c, const PruneOptions& o, std::mutex* mu);
//! RunStore::set_keep on an open connection (throws RunNotFound).
void set_run_keep(sqlite::Connection& c, std::int64_t id, bool keep);
//! The same on the existing store at `path`: migrated, never recovered.
PruneResult prune_store(const std::string& path, const PruneOptions& o);
void set_keep_in_store(const std::string& path, std::int64_t id, bool keep);

}  // namespace matbench::db
