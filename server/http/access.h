#pragma once
// Access control of the REST API and the live stream (issue 9): who is asking (a user's browser
// session, a script's token, or nobody), what their role allows, who holds command authority
// over the rig, and the audit log. Free of Beast, like api.h.
//
// Roles: viewer (read and watch) < operator (run, abort, reset, compare) < admin (delete runs,
// read the audit log; users and tokens are managed with `matbench user|token`). E-STOP is
// accepted from every authenticated user and, always, from loopback without credentials: a
// login never stands between an operator and the stop. With authentication off (allowed only
// on a loopback bind) every request acts as the local admin.
#include <nlohmann/json.hpp>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "db/auth_store.h"

namespace matbench::http {

struct Principal {
  std::string name = "-";      //!< user or token name; "local" with authentication off
  std::string role;            //!< "" when not authenticated
  std::string kind = "none";   //!< "user" (session), "token", "local" (auth off), "none"
  bool authenticated() const { return !role.empty(); }
};

struct AccessOptions {
  db::AuthStore* store = nullptr;  //!< nullptr: authentication off
  int session_idle_s = 1800;       //!< [s] a browser session ends after this long unused
  bool secure_cookies = false;     //!< under TLS
};

class Access {
 public:
  explicit Access(AccessOptions o) : o_(o) {}
  bool enabled() const { return o_.store != nullptr; }

  //! From the Authorization header ("Bearer mbt_...") or the session cookie.
  Principal identify(std::string_view authorization, std::string_view cookie);

  //! POST /login: a session id and the user, or nullopt for a wrong name or password.
  std::optional<std::pair<std::string, db::Identity>> login(const std::string& user, const std::string& password);
  void logout(std::string_view cookie);
  std::string session_cookie(const std::string& id) const;
  std::string expired_cookie() const;

  //! Command authority over the rig (OpenC3 COSMOS style): one holder at a time.
  struct Holder {
    std::string name, role, since;
  };
  std::optional<Holder> holder() const;
  //! Takes control (over from another holder too: explicitly). Returns the previous holder.
  std::optional<Holder> take(const Principal& p);
  //! Releases control; false when `p` does not hold it (an admin may release anyone's).
  bool release(const Principal& p);
  //! Whether `p` may command the rig now; takes control implicitly when nobody holds it.
  //! On refusal `why` says who holds it.
  bool may_command(const Principal& p, std::string& why, bool& took);
  nlohmann::json control_json() const;

 private:
  struct Session {
    db::Identity who;
    std::chrono::steady_clock::time_point last;
  };
  static std::string cookie_value(std::string_view cookie, std::string_view name);
  AccessOptions o_;
  mutable std::mutex m_;
  std::map<std::string, Session> sessions_;  // guarded by m_
  std::optional<Holder> holder_;             // guarded by m_
};

}  // namespace matbench::http
