#pragma once
// The REST API of `matbench serve` (/api/v1, JSON), free of Beast so that it compiles fast and
// can be driven directly: a request in, a response out. Responses that need the socket (sample
// exports, streamed in chunks) or that take long (comparisons) are returned as jobs the HTTP
// layer runs off the I/O threads. Every 4xx body is {"error": message, "field": name}.
#include <nlohmann/json.hpp>

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "db/run_store.h"
#include "server/core/run.h"
#include "server/runtime/runner.h"

namespace matbench::http {

struct ApiRequest {
  std::string_view method;  //!< "GET", "POST", ...
  std::string_view target;  //!< path and query as received
  std::string_view body;
};

//! GET /runs/{id}/samples: what to stream.
struct ExportJob {
  std::string format;  //!< "csv" | "json" | "mat"
  std::int64_t id = 0;
  db::SampleRange range;
};

struct ApiResponse {
  int status = 200;
  std::string body;
  std::string content_type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
  std::optional<ExportJob> export_job;     //!< stream these samples instead of `body`
  std::function<ApiResponse()> deferred;   //!< run on a worker thread; send its result
};

struct ApiContext {
  db::RunStore* store = nullptr;
  runtime::Runner* runner = nullptr;
  //! Builds a throwaway Run on a fresh simulated rig to validate cfg fully (may be empty).
  std::function<void(const core::RunConfig&)> probe;
  //! {"clients": N, "samples_dropped": N, ...} of the live stream (may be empty).
  std::function<nlohmann::json()> live_status;
  //! A run's CAN traffic log (candump -L text) or nullopt; empty = no CAN rig.
  std::function<std::optional<std::string>(std::int64_t)> can_log;
  std::string version = "0.1.0";
  std::string openapi;  //!< the OpenAPI document served at /api/v1/openapi.json
};

class Api {
 public:
  explicit Api(ApiContext ctx);
  //! Any path under /api/v1; unknown paths are 404 with field "path".
  ApiResponse handle(const ApiRequest& req);
  static bool is_api_path(std::string_view path) { return path.rfind("/api/", 0) == 0 || path == "/api"; }

 private:
  ApiResponse status();
  ApiResponse strategies();
  ApiResponse sequences();
  ApiResponse validate_sequence(std::string_view body);
  ApiResponse create_run(std::string_view body);
  ApiResponse list_runs(std::string_view query);
  ApiResponse get_run(std::int64_t id);
  ApiResponse delete_run(std::int64_t id);
  ApiResponse abort_run(std::int64_t id);
  ApiResponse samples(std::int64_t id, std::string_view query);
  ApiResponse estop();
  ApiResponse create_comparison(std::string_view body);
  ApiResponse get_comparison(std::int64_t id);

  ApiContext ctx_;
  std::int64_t started_ns_;
};

//! A RunRecord as REST returns it (full: with params, sequence, rig, metrics).
nlohmann::json run_to_json(const db::RunRecord& r, bool full = true);
//! {name, unit, default, min, max, description}
nlohmann::json param_spec_json(const ParamSpec& s);

}  // namespace matbench::http
