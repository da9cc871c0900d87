#pragma once
// Minimal RAII over libsqlite3, after SQLiteCpp: a Connection owns the handle, a Statement is
// prepared in its constructor and finalised in its destructor (movable, not copyable), and a
// Transaction rolls back in its destructor unless commit() was called. Every failure throws
// SqliteError carrying SQLite's message and the SQL it was running.
#include <sqlite3.h>

#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>

namespace matbench::db::sqlite {

class SqliteError : public std::runtime_error {
 public:
  SqliteError(int code, const std::string& what) : std::runtime_error(what), code_(code) {}
  int code() const { return code_; }

 private:
  int code_;
};

class Connection {
 public:
  //! Opens (creating) the database at `path` (":memory:" works). Throws SqliteError.
  explicit Connection(const std::string& path);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  //! Runs one or more statements without results. Throws SqliteError naming the SQL.
  void exec(const std::string& sql);
  sqlite3* handle() const { return db_; }
  std::int64_t last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }
  int changes() const { return sqlite3_changes(db_); }
  //! Throws SqliteError built from the connection's last error, with `context`.
  [[noreturn]] void fail(int rc, std::string_view context) const;

 private:
  sqlite3* db_ = nullptr;
};

class Statement {
 public:
  Statement(const Connection& c, std::string_view sql);
  ~Statement();
  Statement(Statement&& o) noexcept;
  Statement& operator=(Statement&& o) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Parameters are 1-based, as in SQLite.
  Statement& bind(int i, std::int64_t v);
  Statement& bind(int i, int v) { return bind(i, static_cast<std::int64_t>(v)); }
  Statement& bind(int i, double v);  //!< NaN is stored as NULL by SQLite
  Statement& bind(int i, std::string_view v);
  Statement& bind(int i, const char* v) { return bind(i, std::string_view(v)); }
  Statement& bind(int i, const std::string& v) { return bind(i, std::string_view(v)); }
  Statement& bind_blob(int i, std::span<const unsigned char> v);
  Statement& bind_null(int i);

  //! true when a row is available, false when done. Throws SqliteError on failure.
  bool step();
  //! Steps a statement that must not return rows.
  void run();
  void reset();  //!< resets and clears bindings, ready for the next execution

  bool is_null(int col) const;
  std::int64_t get_int(int col) const;
  double get_double(int col) const;
  std::string get_text(int col) const;
  //! Valid until the next step/reset.
  std::span<const unsigned char> get_blob(int col) const;

 private:
  void check_bind(int rc, int i);
  const Connection* conn_ = nullptr;
  sqlite3_stmt* st_ = nullptr;
};

//! BEGIN IMMEDIATE in the constructor (takes the write lock up front, so no deadlock upgrade);
//! ROLLBACK in the destructor unless commit() succeeded.
class Transaction {
 public:
  explicit Transaction(Connection& c);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit();

 private:
  Connection& c_;
  bool done_ = false;
};

}  // namespace matbench::db::sqlite
