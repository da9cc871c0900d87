#pragma once
// The REST API of `matbench serve` (/api/v1, JSON), free of Beast so that it compiles fast and
// can be driven directly: a request in, a response out. Responses that need the socket (sample
// exports, streamed in chunks) or that take long (comparisons) are returned as jobs the HTTP
// layer runs off the I/O threads. Every 4xx body is {"error": message, "field": name}.
#include <nlohmann/json.hpp>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "db/auth_store.h"
#include "db/run_store.h"
#include "server/http/access.h"
#include "server/core/run.h"
#include "server/runtime/runner.h"

namespace matbench::http {

struct ApiRequest {
  std::string_view method;  //!< "GET", "POST", ...
  std::string_view target;  //!< path and query as received
  std::string_view body;
  std::string_view authorization;  //!< Authorization header ("" when none)
  std::string_view cookie;         //!< Cookie header
  std::string source = "-";        //!< client address, for the audit log
  bool loopback = true;            //!< the client connected over loopback (E-STOP without login)
};

//! GET /runs/{id}/samples (and /can.log): what to stream.
struct ExportJob {
  std::string format;  //!< "csv" | "json" | "mat" | "file" (the text file `file`, chunked)
  std::int64_t id = 0;
  db::SampleRange range;
  std::string file;                                       //!< format "file": its path
  std::string content_type = "text/plain; charset=utf-8"; //!< format "file"
};

struct ApiResponse {
  int status = 200;
  std::string body;
  std::string content_type = "application/json";
  std::vector<std::pair<std::string, std::string>> headers;
  std::optional<ExportJob> export_job;     //!< stream these samples instead of `body`
  std::function<ApiResponse()> deferred;   //!< run on a worker thread; send its result
};

//! Limits on what one request may ask of the server (`matbench serve --max-...`).
struct Quotas {
  double max_run_s = 3600;              //!< [s] longest sequence a REST run may have
  double max_compare_s = 20000;         //!< [s] strategies x seeds x sequence duration of a comparison
  int max_comparisons = 2;              //!< comparisons queued or running at once
  double max_db_mb = 20000;             //!< [MB] the run store may not grow past this
  double bytes_per_sample = 140;        //!< [B] stored size of one 1 ms sample (measured ~130)
  double free_margin_mb = 64;           //!< [MB] left free on the disk after a run's estimate
  int max_identify = 2;                 //!< identifications (curve fits) queued or running at once
  int max_reports = 2;                  //!< HTML reports (every sample read and drawn) built at once
};

struct ApiContext {
  db::RunStore* store = nullptr;
  runtime::Runner* runner = nullptr;
  //! Builds a throwaway Run on a fresh simulated rig to validate cfg fully (may be empty).
  std::function<void(const core::RunConfig&)> probe;
  //! {"clients": N, "samples_dropped": N, ...} of the live stream (may be empty).
  std::function<nlohmann::json()> live_status;
  //! The file of a run's CAN traffic log (candump -L text), streamed as it is read; nullopt
  //! when it has none; empty = no CAN rig.
  std::function<std::optional<std::string>(std::int64_t)> can_log_file;
  std::string version = "0.1.0";
  std::string openapi;  //!< the OpenAPI document served at /api/v1/openapi.json
  std::string db_path;  //!< the run store's file (":memory:" or "" skips the disk checks)
  Quotas quotas;
  db::AuthStore* auth = nullptr;  //!< users, tokens, audit; nullptr = authentication off
  int session_idle_s = 1800;      //!< [s] browser session idle timeout
  bool secure_cookies = false;    //!< session cookies carry Secure (served over TLS)
  //! Sends an event to every live client (e.g. who holds control); may be empty.
  std::function<void(const nlohmann::json&)> publish;
};

class Api {
 public:
  explicit Api(ApiContext ctx);
  //! Any path under /api/v1; unknown paths are 404 with field "path". Checks who asks and
  //! what their role allows, and writes every state-changing request to the audit log.
  ApiResponse handle(const ApiRequest& req);
  //! Who sends these credentials (the WebSocket upgrade asks before it accepts).
  Principal identify(std::string_view authorization, std::string_view cookie) {
    return access_.identify(authorization, cookie);
  }
  bool auth_enabled() const { return access_.enabled(); }
  static bool is_api_path(std::string_view path) { return path.rfind("/api/", 0) == 0 || path == "/api"; }

 private:
  ApiResponse status();
  ApiResponse strategies();
  ApiResponse schema();  //!< GET /schema: safety limits and rig parameters
  ApiResponse sequences();
  ApiResponse validate_sequence(std::string_view body);
  ApiResponse create_run(std::string_view body);
  ApiResponse list_runs(std::string_view query);
  ApiResponse get_run(std::int64_t id);
  ApiResponse delete_run(std::int64_t id);
  ApiResponse abort_run(std::int64_t id);
  ApiResponse samples(std::int64_t id, std::string_view query);
  ApiResponse estop();
  ApiResponse reset();
  ApiResponse route(const ApiRequest& req, std::string_view p, std::string_view query, const Principal& who,
                    std::int64_t& run_id);
  std::optional<ApiResponse> check_access(std::string_view p, std::string_view m, const ApiRequest& req,
                                          const Principal& who);
  ApiResponse login(std::string_view body);
  ApiResponse control(std::string_view m, std::string_view body, const Principal& who);
  ApiResponse audit(std::string_view query);
  void note_command(std::int64_t run, const char* action, const Principal& who);
  //! 507 when a run of `duration_s` at `period_s` would not fit on the disk or in the quota.
  std::optional<ApiResponse> check_storage(double duration_s, double period_s);
  ApiResponse create_comparison(std::string_view body);
  ApiResponse get_comparison(std::int64_t id);
  ApiResponse list_comparisons(std::string_view query);
  ApiResponse delete_comparison(std::int64_t id);
  ApiResponse compare_stored_runs(const nlohmann::json& body);
  // Issue 12 (api_analysis.cc): identification, test record, report.
  ApiResponse identify_run(std::int64_t id, std::string_view body);
  ApiResponse patch_run(std::int64_t id, std::string_view body);
  ApiResponse run_report(std::int64_t id);
  // Issue 11 (api_sweeps.cc): the stored sweeps, read-only.
  ApiResponse list_sweeps(std::string_view query);
  ApiResponse get_sweep(std::int64_t id);

  ApiContext ctx_;
  Access access_;
  std::int64_t started_ns_;
  //! PATCH /runs/{id}: {"keep": bool} here, the other fields (notes) in patch_run.
  ApiResponse patch_keep(std::int64_t id, std::string_view body, const Principal& who);
  //! Holds one of `max` slots of `slots` until r's deferred work has run; 503 naming `field`
  //! and `what` (e.g. "identifying 2 runs (matbench serve --max-identify)") when none is free.
  static ApiResponse bounded(ApiResponse r, const std::shared_ptr<std::atomic<int>>& slots, int max,
                             const std::string& what, const char* field);

  std::shared_ptr<std::atomic<int>> comparisons_ = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<int>> identifying_ = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<int>> reporting_ = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<int>> logging_in_ = std::make_shared<std::atomic<int>>(0);
};

// Shared by the API's translation units (api.cc, api_analysis.cc, api_sweeps.cc).
//! A JSON response (invalid UTF-8 replaced, never thrown on).
ApiResponse json_response(int status, const nlohmann::json& j);
//! A 4xx/5xx response: {"error": message, "field": field}.
ApiResponse error(int status, std::string_view message, std::string_view field);
//! A whole decimal integer, or nullopt.
std::optional<std::int64_t> parse_int(std::string_view s);
//! A request body that must be a JSON object at most 32 levels deep; nullopt with `err` (400
//! naming "body") otherwise.
std::optional<nlohmann::json> parse_object(std::string_view body, ApiResponse& err);

//! A RunRecord as REST returns it (full: with params, sequence, rig, metrics).
nlohmann::json run_to_json(const db::RunRecord& r, bool full = true);
//! {name, unit, default, min, max, description}
nlohmann::json param_spec_json(const ParamSpec& s);

}  // namespace matbench::http
