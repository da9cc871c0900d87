#pragma once
// Users, script tokens and the audit log of `matbench serve` (same SQLite file as the runs).
// Passwords and tokens are stored as argon2id hashes (libargon2); a token's secret is shown
// once when it is made and never stored. Thread-safe (one connection behind a mutex).
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace matbench::db {

//! "viewer" < "operator" < "admin"; -1 for anything else.
int role_rank(const std::string& role);

struct Identity {
  std::string name;
  std::string role;
  std::string created_at;
};

struct AuditRecord {
  std::string principal;   //!< user or token name ("-" without authentication)
  std::string role;
  std::string source;      //!< client address
  std::string method, path;
  std::string summary;     //!< the body, cut to a short prefix
  int status = 0;          //!< HTTP status of the answer
  std::int64_t run_id = 0; //!< the run it concerned (0: none)
};

struct AuditFilter {
  std::string principal;   //!< "" = any
  std::int64_t after_id = 0;
  int limit = 100;
};

class AuthStore {
 public:
  //! Opens (creating and migrating) the database at `path` (":memory:" for tests).
  explicit AuthStore(const std::string& path);
  ~AuthStore();

  //! Throws std::invalid_argument naming the problem (bad name or role, short password, exists).
  void add_user(const std::string& name, const std::string& role, const std::string& password);
  void set_password(const std::string& name, const std::string& password);
  bool remove_user(const std::string& name);
  std::vector<Identity> users() const;
  std::size_t user_count() const;
  //! The user when name and password match.
  std::optional<Identity> check_password(const std::string& name, const std::string& password) const;

  //! A new token "mbt_<name>_<64 hex>" (returned once; stored hashed).
  std::string add_token(const std::string& name, const std::string& role);
  bool remove_token(const std::string& name);
  std::vector<Identity> tokens() const;
  //! The token's identity when it is valid (verified results are cached in memory).
  std::optional<Identity> check_token(const std::string& token) const;

  void audit(const AuditRecord& r);
  nlohmann::json audit_log(const AuditFilter& f) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

//! 32 random bytes from the kernel as 64 hex characters.
std::string random_hex32();

}  // namespace matbench::db
