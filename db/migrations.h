#pragma once
// Schema as code: an ordered list of forward migrations, each a SQL script that takes the
// database from version-1 to version. The version lives in `PRAGMA user_version`; an empty file
// has version 0. A database newer than kSchemaVersion is refused, never modified.
#include <span>

#include "db/sqlite.h"

namespace matbench::db {

struct Migration {
  int version;      //!< user_version after this step
  const char* sql;  //!< statements run in one transaction with the version bump
};

//! Every migration, in ascending version order.
std::span<const Migration> migrations();

//! Latest schema version this build knows.
int latest_schema_version();

//! Reads user_version and applies the missing steps, each in its own transaction.
//! Throws std::runtime_error when the file is newer than this build ("schema version 7 is newer
//! than this build supports (1)"); nothing is changed in that case. Returns the final version.
int migrate(sqlite::Connection& c);

}  // namespace matbench::db
