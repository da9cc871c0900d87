#include "db/auth_store.h"

#include <argon2.h>
#include <sys/random.h>

#include <cstring>
#include <ctime>
#include <map>
#include <mutex>
#include <stdexcept>

#include "db/migrations.h"
#include "db/run_store.h"
#include "db/sqlite.h"

namespace matbench::db {

namespace {

// argon2id cost. Passwords: OWASP's minimum for argon2id (19 MiB, 2 passes): ~20-40 ms here.
// Tokens are 256 random bits (no dictionary to attack), so a light cost suffices; verified
// tokens are cached so that scripts polling every 50 ms do not pay it per request.
constexpr std::uint32_t kPwdT = 2, kPwdM = 19 * 1024, kTokT = 1, kTokM = 1024, kPar = 1;
constexpr std::size_t kSalt = 16, kHash = 32;

void random_bytes(unsigned char* p, std::size_t n) {
  while (n > 0) {
    const ssize_t r = getrandom(p, n, 0);
    if (r <= 0) throw std::runtime_error("auth: getrandom failed");
    p += r;
    n -= static_cast<std::size_t>(r);
  }
}

std::string hash_secret(const std::string& secret, std::uint32_t t, std::uint32_t m) {
  unsigned char salt[kSalt];
  random_bytes(salt, sizeof salt);
  const std::size_t len = argon2_encodedlen(t, m, kPar, kSalt, kHash, Argon2_id);
  std::string out(len, '\0');
  const int rc = argon2id_hash_encoded(t, m, kPar, secret.data(), secret.size(), salt, kSalt, kHash, out.data(), len);
  if (rc != ARGON2_OK) throw std::runtime_error(std::string("auth: argon2id failed: ") + argon2_error_message(rc));
  out.resize(std::strlen(out.c_str()));
  return out;
}

bool verify_secret(const std::string& encoded, const std::string& secret) {
  return argon2id_verify(encoded.c_str(), secret.data(), secret.size()) == ARGON2_OK;
}

void check_name(const std::string& name, const char* what) {
  if (name.empty() || name.size() > 64)
    throw std::invalid_argument(std::string(what) + " name must be 1 to 64 characters");
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.' || c == '@'))
      throw std::invalid_argument(std::string(what) + " name '" + name +
                                  "' may contain only letters, digits, '-', '.' and '@'");
}

void check_role(const std::string& role) {
  if (role_rank(role) < 0)
    throw std::invalid_argument("role '" + role + "' is not one of viewer, operator, admin");
}

}  // namespace

int role_rank(const std::string& role) {
  if (role == "viewer") return 0;
  if (role == "operator") return 1;
  if (role == "admin") return 2;
  return -1;
}

std::string random_hex32() {
  unsigned char b[32];
  random_bytes(b, sizeof b);
  static const char* hex = "0123456789abcdef";
  std::string s;
  for (unsigned char c : b) {
    s += hex[c >> 4];
    s += hex[c & 15];
  }
  return s;
}

struct AuthStore::Impl {
  explicit Impl(const std::string& path) : conn(path) {
    conn.exec("PRAGMA busy_timeout = 5000");
    if (path != ":memory:") conn.exec("PRAGMA journal_mode = WAL");
    migrate(conn);
  }
  mutable std::mutex mu;
  sqlite::Connection conn;
  mutable std::map<std::string, Identity> token_cache;  // verified token -> identity
};

AuthStore::AuthStore(const std::string& path) : impl_(std::make_unique<Impl>(path)) {}
AuthStore::~AuthStore() = default;

void AuthStore::add_user(const std::string& name, const std::string& role, const std::string& password) {
  check_name(name, "user");
  check_role(role);
  if (password.size() < 8) throw std::invalid_argument("the password must have at least 8 characters");
  const std::string h = hash_secret(password, kPwdT, kPwdM);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement exists(impl_->conn, "SELECT 1 FROM users WHERE name = ?");
  exists.bind(1, name);
  if (exists.step()) throw std::invalid_argument("user '" + name + "' exists already");
  sqlite::Statement st(impl_->conn, "INSERT INTO users (name, role, hash, created_at) VALUES (?, ?, ?, ?)");
  st.bind(1, name).bind(2, role).bind(3, h).bind(4, iso8601_now()).run();
}

void AuthStore::set_password(const std::string& name, const std::string& password) {
  if (password.size() < 8) throw std::invalid_argument("the password must have at least 8 characters");
  const std::string h = hash_secret(password, kPwdT, kPwdM);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "UPDATE users SET hash = ? WHERE name = ?");
  st.bind(1, h).bind(2, name).run();
  if (impl_->conn.changes() == 0) throw std::invalid_argument("no user '" + name + "'");
}

bool AuthStore::remove_user(const std::string& name) {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "DELETE FROM users WHERE name = ?");
  st.bind(1, name).run();
  return impl_->conn.changes() > 0;
}

std::vector<Identity> AuthStore::users() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT name, role, created_at FROM users ORDER BY name");
  std::vector<Identity> out;
  while (st.step()) out.push_back({st.get_text(0), st.get_text(1), st.get_text(2)});
  return out;
}

std::size_t AuthStore::user_count() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT COUNT(*) FROM users");
  return st.step() ? static_cast<std::size_t>(st.get_int(0)) : 0;
}

std::optional<Identity> AuthStore::check_password(const std::string& name, const std::string& password) const {
  std::string hash;
  Identity id;
  {
    std::lock_guard lk(impl_->mu);
    sqlite::Statement st(impl_->conn, "SELECT name, role, created_at, hash FROM users WHERE name = ?");
    st.bind(1, name);
    if (!st.step()) {
      // The same cost as a known user's check (one verify), so that timing tells no names.
      static const std::string dummy = hash_secret("timing", kPwdT, kPwdM);
      (void)verify_secret(dummy, password);
      return std::nullopt;
    }
    id = {st.get_text(0), st.get_text(1), st.get_text(2)};
    hash = st.get_text(3);
  }
  if (!verify_secret(hash, password)) return std::nullopt;
  return id;
}

std::string AuthStore::add_token(const std::string& name, const std::string& role) {
  check_name(name, "token");
  check_role(role);
  const std::string secret = "mbt_" + name + "_" + random_hex32();
  const std::string h = hash_secret(secret, kTokT, kTokM);
  std::lock_guard lk(impl_->mu);
  sqlite::Statement exists(impl_->conn, "SELECT 1 FROM tokens WHERE name = ?");
  exists.bind(1, name);
  if (exists.step()) throw std::invalid_argument("token '" + name + "' exists already");
  sqlite::Statement st(impl_->conn, "INSERT INTO tokens (name, role, hash, created_at) VALUES (?, ?, ?, ?)");
  st.bind(1, name).bind(2, role).bind(3, h).bind(4, iso8601_now()).run();
  return secret;
}

bool AuthStore::remove_token(const std::string& name) {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "DELETE FROM tokens WHERE name = ?");
  st.bind(1, name).run();
  const bool removed = impl_->conn.changes() > 0;
  for (auto it = impl_->token_cache.begin(); it != impl_->token_cache.end();)
    it = it->second.name == name ? impl_->token_cache.erase(it) : std::next(it);
  return removed;
}

std::vector<Identity> AuthStore::tokens() const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn, "SELECT name, role, created_at FROM tokens ORDER BY name");
  std::vector<Identity> out;
  while (st.step()) out.push_back({st.get_text(0), st.get_text(1), st.get_text(2)});
  return out;
}

std::optional<Identity> AuthStore::check_token(const std::string& token) const {
  // "mbt_<name>_<64 hex>": the name selects the one hash to verify.
  if (token.size() < 4 + 1 + 1 + 64 || token.rfind("mbt_", 0) != 0 || token.size() > 200) return std::nullopt;
  const std::string name = token.substr(4, token.size() - 4 - 65);
  if (token[token.size() - 65] != '_') return std::nullopt;
  std::lock_guard lk(impl_->mu);
  if (auto it = impl_->token_cache.find(token); it != impl_->token_cache.end()) return it->second;
  sqlite::Statement st(impl_->conn, "SELECT name, role, created_at, hash FROM tokens WHERE name = ?");
  st.bind(1, name);
  if (!st.step()) return std::nullopt;
  Identity id{st.get_text(0), st.get_text(1), st.get_text(2)};
  if (!verify_secret(st.get_text(3), token)) return std::nullopt;
  if (impl_->token_cache.size() > 1000) impl_->token_cache.clear();
  impl_->token_cache[token] = id;
  return id;
}

void AuthStore::audit(const AuditRecord& r) {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn,
                       "INSERT INTO audit (at, principal, role, source, method, path, summary, status, run_id) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)");
  st.bind(1, iso8601_now()).bind(2, r.principal).bind(3, r.role).bind(4, r.source).bind(5, r.method)
      .bind(6, r.path).bind(7, r.summary).bind(8, r.status);
  if (r.run_id) st.bind(9, r.run_id);
  st.run();
}

nlohmann::json AuthStore::audit_log(const AuditFilter& f) const {
  std::lock_guard lk(impl_->mu);
  sqlite::Statement st(impl_->conn,
                       "SELECT id, at, principal, role, source, method, path, summary, status, run_id FROM audit "
                       "WHERE id > ? AND (? = '' OR principal = ?) ORDER BY id DESC LIMIT ?");
  st.bind(1, f.after_id).bind(2, f.principal).bind(3, f.principal).bind(4, f.limit);
  nlohmann::json out = nlohmann::json::array();
  while (st.step())
    out.push_back({{"id", st.get_int(0)}, {"at", st.get_text(1)}, {"user", st.get_text(2)},
                   {"role", st.get_text(3)}, {"source", st.get_text(4)}, {"method", st.get_text(5)},
                   {"path", st.get_text(6)}, {"summary", st.get_text(7)}, {"status", st.get_int(8)},
                   {"run", st.is_null(9) ? nlohmann::json(nullptr) : nlohmann::json(st.get_int(9))}});
  return out;
}

}  // namespace matbench::db
