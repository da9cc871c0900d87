#include "server/http/util.h"

namespace matbench::http {

namespace {
int hexval(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}
}  // namespace

std::optional<std::string> percent_decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    char c = s[i];
    if (c == '%') {
      if (i + 2 >= s.size()) return std::nullopt;
      const int h = hexval(s[i + 1]), l = hexval(s[i + 2]);
      if (h < 0 || l < 0) return std::nullopt;
      c = static_cast<char>(h * 16 + l);
      i += 2;
    } else if (c == '+' && plus_is_space) {
      c = ' ';
    }
    if (c == '\0') return std::nullopt;
    out += c;
  }
  return out;
}

std::optional<std::map<std::string, std::string>> parse_query(std::string_view q) {
  std::map<std::string, std::string> out;
  while (!q.empty()) {
    const std::size_t amp = q.find('&');
    const std::string_view part = q.substr(0, amp);
    q = amp == std::string_view::npos ? std::string_view{} : q.substr(amp + 1);
    if (part.empty()) continue;
    const std::size_t eq = part.find('=');
    auto k = percent_decode(part.substr(0, eq), true);
    auto v = percent_decode(eq == std::string_view::npos ? std::string_view{} : part.substr(eq + 1), true);
    if (!k || !v) return std::nullopt;
    out[*k] = *v;
  }
  return out;
}

void split_target(std::string_view target, std::string_view& path, std::string_view& query) {
  const std::size_t q = target.find('?');
  path = target.substr(0, q);
  query = q == std::string_view::npos ? std::string_view{} : target.substr(q + 1);
}

std::optional<std::string> static_relative_path(std::string_view raw_path) {
  if (raw_path.empty() || raw_path[0] != '/') return std::nullopt;
  // Reject on the raw form too: "/..", "/%2e%2e" and "/.%2e" all end up as a ".." segment
  // once decoded, which the segment check below catches.
  auto decoded = percent_decode(raw_path);
  if (!decoded) return std::nullopt;
  const std::string& p = *decoded;
  if (p.find('\\') != std::string::npos) return std::nullopt;
  std::string rel;
  std::size_t i = 1;
  while (i <= p.size()) {
    std::size_t j = p.find('/', i);
    if (j == std::string::npos) j = p.size();
    const std::string_view seg(p.data() + i, j - i);
    if (seg == ".." || seg == ".") return std::nullopt;
    if (!seg.empty()) {
      if (!rel.empty()) rel += '/';
      rel.append(seg);
    }
    i = j + 1;
  }
  if (rel.empty() || p.back() == '/') rel += rel.empty() ? "index.html" : "/index.html";
  return rel;
}

std::string error_body(std::string_view message, std::string_view field) {
  // A message may quote what the client sent (a name, a value): a short prefix at most.
  constexpr std::size_t kMaxMessage = 400, kMaxField = 120;
  const auto cut = [](std::string_view s, std::size_t n) {
    return s.size() <= n ? std::string(s) : std::string(s.substr(0, n)) + "...";
  };
  return nlohmann::json{{"error", cut(message, kMaxMessage)}, {"field", cut(field, kMaxField)}}.dump(
      -1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string_view mime_type(std::string_view path) {
  const auto ext = [&](std::string_view e) {
    return path.size() >= e.size() && path.substr(path.size() - e.size()) == e;
  };
  if (ext(".html") || ext(".htm")) return "text/html; charset=utf-8";
  if (ext(".js") || ext(".mjs")) return "text/javascript; charset=utf-8";
  if (ext(".css")) return "text/css; charset=utf-8";
  if (ext(".json")) return "application/json";
  if (ext(".svg")) return "image/svg+xml";
  if (ext(".png")) return "image/png";
  if (ext(".ico")) return "image/vnd.microsoft.icon";
  if (ext(".woff2")) return "font/woff2";
  if (ext(".map")) return "application/json";
  if (ext(".txt")) return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

}  // namespace matbench::http
