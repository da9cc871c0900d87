// Query strings and static paths: percent decoding, parse_query, static_relative_path (no
// escape from the web root, whatever the encoding).
#include <string>
#include <string_view>

#include "server/http/util.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view s(reinterpret_cast<const char*>(data), size);
  (void)matbench::http::parse_query(s);
  std::string_view path, query;
  matbench::http::split_target(s, path, query);
  if (auto rel = matbench::http::static_relative_path(path)) {
    // The invariant the static file server relies on: no ".." segment survives.
    const std::string& r = *rel;
    if (r == ".." || r.rfind("../", 0) == 0 || r.find("/../") != std::string::npos ||
        (r.size() >= 3 && r.compare(r.size() - 3, 3, "/..") == 0))
      __builtin_trap();
  }
  return 0;
}
