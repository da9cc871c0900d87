#include "db/sqlite.h"

#include <utility>

namespace matbench::db::sqlite {

namespace {
std::string describe(sqlite3* db, int rc, std::string_view context) {
  std::string m = "sqlite: ";
  m += db ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
  m += " (code ";
  m += std::to_string(rc);
  m += ") in: ";
  m += context;
  return m;
}
}  // namespace

Connection::Connection(const std::string& path) {
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    std::string m = describe(db_, rc, "open " + path);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw SqliteError(rc, m);
  }
  sqlite3_extended_result_codes(db_, 1);
  // A concurrent writer (another process on the same file) waits instead of failing at once.
  sqlite3_busy_timeout(db_, 5000);
}

Connection::~Connection() { sqlite3_close_v2(db_); }

void Connection::exec(const std::string& sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
  if (rc != SQLITE_OK) {
    std::string m = "sqlite: ";
    m += err ? err : sqlite3_errstr(rc);
    m += " (code " + std::to_string(rc) + ") in: " + sql;
    sqlite3_free(err);
    throw SqliteError(rc, m);
  }
}

void Connection::fail(int rc, std::string_view context) const {
  throw SqliteError(rc, describe(db_, rc, context));
}

Statement::Statement(const Connection& c, std::string_view sql) : conn_(&c) {
  const int rc = sqlite3_prepare_v2(c.handle(), sql.data(), static_cast<int>(sql.size()), &st_,
                                    nullptr);
  if (rc != SQLITE_OK) c.fail(rc, sql);
}

Statement::~Statement() { sqlite3_finalize(st_); }

Statement::Statement(Statement&& o) noexcept
    : conn_(o.conn_), st_(std::exchange(o.st_, nullptr)) {}

Statement& Statement::operator=(Statement&& o) noexcept {
  if (this != &o) {
    sqlite3_finalize(st_);
    conn_ = o.conn_;
    st_ = std::exchange(o.st_, nullptr);
  }
  return *this;
}

void Statement::check_bind(int rc, int i) {
  if (rc != SQLITE_OK)
    conn_->fail(rc, "bind parameter " + std::to_string(i) + " of: " + sqlite3_sql(st_));
}

Statement& Statement::bind(int i, std::int64_t v) {
  check_bind(sqlite3_bind_int64(st_, i, v), i);
  return *this;
}
Statement& Statement::bind(int i, double v) {
  check_bind(sqlite3_bind_double(st_, i, v), i);
  return *this;
}
Statement& Statement::bind(int i, std::string_view v) {
  check_bind(sqlite3_bind_text64(st_, i, v.data(), v.size(), SQLITE_TRANSIENT, SQLITE_UTF8), i);
  return *this;
}
Statement& Statement::bind_blob(int i, std::span<const unsigned char> v) {
  // Zero-length blobs still need a non-null pointer to bind as a blob rather than NULL.
  static const unsigned char empty = 0;
  check_bind(sqlite3_bind_blob64(st_, i, v.empty() ? &empty : v.data(), v.size(),
                                 SQLITE_TRANSIENT),
             i);
  return *this;
}
Statement& Statement::bind_null(int i) {
  check_bind(sqlite3_bind_null(st_, i), i);
  return *this;
}

bool Statement::step() {
  const int rc = sqlite3_step(st_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  conn_->fail(rc, sqlite3_sql(st_));
}

void Statement::run() {
  if (step()) throw SqliteError(SQLITE_MISUSE, std::string("statement returned rows: ") +
                                                   sqlite3_sql(st_));
}

void Statement::reset() {
  sqlite3_reset(st_);
  sqlite3_clear_bindings(st_);
}

bool Statement::is_null(int col) const { return sqlite3_column_type(st_, col) == SQLITE_NULL; }
std::int64_t Statement::get_int(int col) const { return sqlite3_column_int64(st_, col); }
double Statement::get_double(int col) const { return sqlite3_column_double(st_, col); }
std::string Statement::get_text(int col) const {
  const auto* p = sqlite3_column_text(st_, col);
  const int n = sqlite3_column_bytes(st_, col);
  return p ? std::string(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n))
           : std::string();
}
std::span<const unsigned char> Statement::get_blob(int col) const {
  const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(st_, col));
  const int n = sqlite3_column_bytes(st_, col);
  return p ? std::span<const unsigned char>(p, static_cast<std::size_t>(n))
           : std::span<const unsigned char>();
}

Transaction::Transaction(Connection& c) : c_(c) { c_.exec("BEGIN IMMEDIATE"); }

Transaction::~Transaction() {
  if (!done_) {
    // Rollback cannot be reported from a destructor; SQLite already rolled back if the
    // failure that brought us here was fatal to the transaction.
    sqlite3_exec(c_.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

void Transaction::commit() {
  c_.exec("COMMIT");
  done_ = true;
}

}  // namespace matbench::db::sqlite
