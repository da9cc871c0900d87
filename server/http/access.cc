#include "server/http/access.h"

#include <ctime>

#include "db/run_store.h"

namespace matbench::http {

namespace {
constexpr std::string_view kCookie = "matbench_session";
}  // namespace

std::string Access::cookie_value(std::string_view cookie, std::string_view name) {
  while (!cookie.empty()) {
    const std::size_t semi = cookie.find(';');
    std::string_view part = cookie.substr(0, semi);
    cookie = semi == std::string_view::npos ? std::string_view{} : cookie.substr(semi + 1);
    while (!part.empty() && part.front() == ' ') part.remove_prefix(1);
    const std::size_t eq = part.find('=');
    if (eq != std::string_view::npos && part.substr(0, eq) == name) return std::string(part.substr(eq + 1));
  }
  return "";
}

Principal Access::identify(std::string_view authorization, std::string_view cookie) {
  Principal p;
  if (!enabled()) {
    p.name = "local";
    p.role = "admin";
    p.kind = "local";
    return p;
  }
  if (authorization.rfind("Bearer ", 0) == 0) {
    if (auto id = o_.store->check_token(std::string(authorization.substr(7)))) {
      p.name = id->name;
      p.role = id->role;
      p.kind = "token";
    }
    return p;
  }
  const std::string sid = cookie_value(cookie, kCookie);
  if (sid.empty()) return p;
  std::lock_guard lk(m_);
  auto it = sessions_.find(sid);
  if (it == sessions_.end()) return p;
  const auto now = std::chrono::steady_clock::now();
  if (now - it->second.last > std::chrono::seconds(o_.session_idle_s)) {
    sessions_.erase(it);
    return p;
  }
  it->second.last = now;
  p.name = it->second.who.name;
  p.role = it->second.who.role;
  p.kind = "user";
  return p;
}

std::optional<std::pair<std::string, db::Identity>> Access::login(const std::string& user, const std::string& password) {
  if (!enabled()) return std::nullopt;
  auto id = o_.store->check_password(user, password);
  if (!id) return std::nullopt;
  const std::string sid = db::random_hex32();
  std::lock_guard lk(m_);
  // Forget idle sessions now and then: the map stays bounded by the active users.
  const auto now = std::chrono::steady_clock::now();
  for (auto it = sessions_.begin(); it != sessions_.end();)
    it = now - it->second.last > std::chrono::seconds(o_.session_idle_s) ? sessions_.erase(it) : std::next(it);
  if (sessions_.size() >= 10000) sessions_.erase(sessions_.begin());
  sessions_[sid] = Session{*id, now};
  return std::make_pair(sid, *id);
}

void Access::logout(std::string_view cookie) {
  const std::string sid = cookie_value(cookie, kCookie);
  std::lock_guard lk(m_);
  sessions_.erase(sid);
}

std::string Access::session_cookie(const std::string& id) const {
  return std::string(kCookie) + "=" + id + "; Path=/; HttpOnly; SameSite=Strict; Max-Age=" +
         std::to_string(o_.session_idle_s) + (o_.secure_cookies ? "; Secure" : "");
}

std::string Access::expired_cookie() const {
  return std::string(kCookie) + "=; Path=/; HttpOnly; SameSite=Strict; Max-Age=0" + (o_.secure_cookies ? "; Secure" : "");
}

std::optional<Access::Holder> Access::holder() const {
  std::lock_guard lk(m_);
  return holder_;
}

std::optional<Access::Holder> Access::take(const Principal& p) {
  std::lock_guard lk(m_);
  auto prev = holder_;
  holder_ = Holder{p.name, p.role, db::iso8601_now()};
  return prev;
}

bool Access::release(const Principal& p) {
  std::lock_guard lk(m_);
  if (!holder_) return true;
  if (holder_->name != p.name && p.role != "admin") return false;
  holder_.reset();
  return true;
}

bool Access::may_command(const Principal& p, std::string& why, bool& took) {
  took = false;
  if (!enabled()) return true;  // one local user: nothing to arbitrate
  std::lock_guard lk(m_);
  if (!holder_) {
    holder_ = Holder{p.name, p.role, db::iso8601_now()};
    took = true;
    return true;
  }
  if (holder_->name == p.name) return true;
  why = "control of the rig is held by " + holder_->name + " since " + holder_->since +
        ": POST /api/v1/control {\"action\":\"take\"} to take it over";
  return false;
}

nlohmann::json Access::control_json() const {
  std::lock_guard lk(m_);
  return {{"enforced", enabled()},
          {"holder", holder_ ? nlohmann::json(holder_->name) : nlohmann::json(nullptr)},
          {"role", holder_ ? nlohmann::json(holder_->role) : nlohmann::json(nullptr)},
          {"since", holder_ ? nlohmann::json(holder_->since) : nlohmann::json(nullptr)}};
}

}  // namespace matbench::http
