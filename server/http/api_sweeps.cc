// REST endpoints of issue 11's sweeps, read-only: what `matbench sweep collect --db` stored
// (schema v4: a `sweeps` row per collect, a `sweep_results` row per job linked to its run).
// Sweeps are planned, run and collected by the CLI; the server only shows them.
#include "server/http/api.h"
#include "server/http/util.h"

namespace matbench::http {

using nlohmann::json;

ApiResponse Api::list_sweeps(std::string_view query) {
  auto q = parse_query(query);
  if (!q) return error(400, "malformed query string", "query");
  int limit = 50, offset = 0;
  for (const auto& [k, v] : *q) {
    if (k == "limit") {
      auto n = parse_int(v);
      if (!n || *n < 1 || *n > 1000) return error(400, "limit must be an integer in [1, 1000]", "limit");
      limit = static_cast<int>(*n);
    } else if (k == "offset") {
      auto n = parse_int(v);
      if (!n || *n < 0 || *n > 1000000000) return error(400, "offset must be a non-negative integer", "offset");
      offset = static_cast<int>(*n);
    } else {
      return error(400, "unknown query parameter '" + k + "' (known: limit, offset)", k);
    }
  }
  return json_response(200, {{"sweeps", ctx_.store->list_sweeps(limit, offset)},
                             {"total", ctx_.store->count_sweeps()},
                             {"limit", limit},
                             {"offset", offset}});
}

ApiResponse Api::get_sweep(std::int64_t id) {
  auto s = ctx_.store->get_sweep(id);
  if (!s) return error(404, "no sweep " + std::to_string(id), "id");
  return json_response(200, *s);
}

}  // namespace matbench::http
