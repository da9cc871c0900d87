#include "server/http/api.h"

#include <charconv>
#include <ctime>
#include <set>

#include "control/slip_controller.h"
#include "control/strategy.h"
#include "server/core/compare.h"
#include "server/core/metrics.h"
#include "server/core/sequence.h"
#include "server/http/util.h"

namespace matbench::http {

namespace {

using nlohmann::json;

ApiResponse json_response(int status, const json& j) {
  ApiResponse r;
  r.status = status;
  r.body = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

ApiResponse error(int status, std::string_view message, std::string_view field) {
  ApiResponse r;
  r.status = status;
  r.body = error_body(message, field);
  return r;
}

std::string iso_now() {
  std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::optional<std::int64_t> parse_int(std::string_view s) {
  std::int64_t v = 0;
  if (s.empty()) return std::nullopt;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || p != s.data() + s.size()) return std::nullopt;
  return v;
}

std::optional<double> parse_double(std::string_view s) {
  if (s.empty()) return std::nullopt;
  try {
    std::size_t n = 0;
    const double v = std::stod(std::string(s), &n);
    if (n != s.size() || !std::isfinite(v)) return std::nullopt;
    return v;
  } catch (...) {
    return std::nullopt;
  }
}

//! Parses a JSON request body that must be an object.
std::optional<json> parse_object(std::string_view body, ApiResponse& err) {
  json j = json::parse(body.begin(), body.end(), nullptr, false);
  if (j.is_discarded()) {
    err = error(400, "malformed JSON body", "body");
    return std::nullopt;
  }
  if (!j.is_object()) {
    err = error(400, "the body must be a JSON object", "body");
    return std::nullopt;
  }
  return j;
}

const std::set<std::string>& run_statuses() {
  static const std::set<std::string> s{db::kStatusQueued,  db::kStatusRunning,
                                       db::kStatusCompleted, db::kStatusAborted,
                                       db::kStatusFaulted, db::kStatusInterrupted};
  return s;
}

}  // namespace

json param_spec_json(const ParamSpec& s) {
  return {{"name", s.name}, {"unit", s.unit}, {"default", s.default_value},
          {"min", s.min},   {"max", s.max},   {"description", s.description}};
}

json run_to_json(const db::RunRecord& r, bool full) {
  json j = {{"id", r.id},
            {"strategy", r.strategy},
            {"status", r.status},
            {"reason", r.reason},
            {"pace", r.pace},
            {"seed", r.seed},
            {"created_at", r.created_at},
            {"ended_at", r.ended_at.empty() ? json(nullptr) : json(r.ended_at)},
            {"sample_count", r.sample_count},
            {"source", r.source},
            {"sequence_name", r.sequence.is_object() ? r.sequence.value("name", "") : std::string()},
            {"params", r.params},
            {"metrics", r.metrics},
            {"phases", r.metrics}};  // the name `matbench run --json` uses
  if (full) {
    j["sequence"] = r.sequence;
    j["rig"] = r.rig;
  }
  return j;
}

Api::Api(ApiContext ctx) : ctx_(std::move(ctx)), started_ns_(runtime::mono_ns()) {}

ApiResponse Api::handle(const ApiRequest& req) {
  std::string_view path, query;
  split_target(req.target, path, query);
  constexpr std::string_view kPrefix = "/api/v1";
  if (path.rfind(kPrefix, 0) != 0) return error(404, "unknown API path", "path");
  std::string_view p = path.substr(kPrefix.size());
  if (p.size() > 1 && p.back() == '/') p.remove_suffix(1);
  const std::string_view m = req.method;
  const auto method_not_allowed = [&] { return error(405, "method not allowed on this path", "method"); };
  try {
    if (p == "/health") {
      if (m != "GET") return method_not_allowed();
      return json_response(200, {{"ok", true}, {"version", ctx_.version}});
    }
    if (p == "/status") return m == "GET" ? status() : method_not_allowed();
    if (p == "/openapi.json") {
      if (m != "GET") return method_not_allowed();
      ApiResponse r;
      r.body = ctx_.openapi;
      return r;
    }
    if (p == "/strategies") return m == "GET" ? strategies() : method_not_allowed();
    if (p == "/sequences") return m == "GET" ? sequences() : method_not_allowed();
    if (p == "/sequences/validate") return m == "POST" ? validate_sequence(req.body) : method_not_allowed();
    if (p == "/estop") return m == "POST" ? estop() : method_not_allowed();
    if (p == "/runs") {
      if (m == "GET") return list_runs(query);
      if (m == "POST") return create_run(req.body);
      return method_not_allowed();
    }
    if (p == "/comparisons") return m == "POST" ? create_comparison(req.body) : method_not_allowed();
    const auto id_route = [&](std::string_view base, std::string_view& rest) -> std::optional<std::int64_t> {
      if (p.rfind(base, 0) != 0) return std::nullopt;
      std::string_view tail = p.substr(base.size());
      const std::size_t slash = tail.find('/');
      const std::string_view id_s = tail.substr(0, slash);
      rest = slash == std::string_view::npos ? std::string_view{} : tail.substr(slash);
      auto id = parse_int(id_s);
      if (!id || *id <= 0) return std::int64_t{-1};
      return id;
    };
    std::string_view rest;
    if (auto id = id_route("/runs/", rest)) {
      if (*id < 0) return error(400, "run id must be a positive integer", "id");
      if (rest.empty()) {
        if (m == "GET") return get_run(*id);
        if (m == "DELETE") return delete_run(*id);
        return method_not_allowed();
      }
      if (rest == "/abort") return m == "POST" ? abort_run(*id) : method_not_allowed();
      if (rest == "/samples") return m == "GET" ? samples(*id, query) : method_not_allowed();
      if (rest == "/can.log") {
        if (m != "GET") return method_not_allowed();
        const auto text = ctx_.can_log ? ctx_.can_log(*id) : std::nullopt;
        if (!text) return error(404, "no CAN traffic log for run " + std::to_string(*id), "id");
        ApiResponse r;
        r.body = *text;
        r.content_type = "text/plain; charset=utf-8";
        return r;
      }
      return error(404, "unknown API path", "path");
    }
    if (auto id = id_route("/comparisons/", rest)) {
      if (*id < 0) return error(400, "comparison id must be a positive integer", "id");
      if (!rest.empty()) return error(404, "unknown API path", "path");
      return m == "GET" ? get_comparison(*id) : method_not_allowed();
    }
    return error(404, "unknown API path", "path");
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  } catch (const json::exception& e) {
    return error(400, std::string("invalid JSON value: ") + e.what(), "body");
  } catch (const std::exception& e) {
    ApiResponse r = error(500, e.what(), "server");
    return r;
  }
}

ApiResponse Api::status() {
  json j = ctx_.runner->status_json();
  j["live"] = ctx_.live_status ? ctx_.live_status() : json::object();
  j["queues"]["ws_samples_dropped"] = j["live"].value("samples_dropped", 0);
  j["version"] = ctx_.version;
  j["uptime_s"] = static_cast<double>(runtime::mono_ns() - started_ns_) * 1e-9;
  return json_response(200, j);
}

ApiResponse Api::strategies() {
  json slip = json::array();
  for (const auto& s : control::SlipControlConfig::all_specs()) {
    json p = param_spec_json(s);
    p["group"] = "slip";
    slip.push_back(std::move(p));
  }
  json list = json::array();
  for (const auto& info : control::strategies()) {
    json params = json::array();
    for (const auto& s : info.params) {
      json p = param_spec_json(s);
      p["group"] = "strategy";
      params.push_back(std::move(p));
    }
    for (const auto& p : slip) params.push_back(p);
    list.push_back({{"id", info.id}, {"title", info.title}, {"params", std::move(params)}});
  }
  return json_response(200, {{"strategies", std::move(list)}, {"slip_params", std::move(slip)}});
}

ApiResponse Api::sequences() {
  json list = json::array();
  for (const auto& name : core::builtin_sequence_names())
    list.push_back(core::to_json(core::builtin_sequence(name)));
  return json_response(200, {{"sequences", std::move(list)}});
}

ApiResponse Api::validate_sequence(std::string_view body) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  // Either the sequence object itself or {"sequence": {...}}.
  const bool wrapped = j->contains("sequence") && (*j)["sequence"].is_object() && !j->contains("steps");
  try {
    const core::Sequence s = core::parse_sequence(wrapped ? (*j)["sequence"] : *j);
    return json_response(200, {{"ok", true}, {"sequence", core::to_json(s)}});
  } catch (const ParamError& e) {
    return error(400, e.what(), (wrapped ? "sequence." : "") + e.field());
  }
}

ApiResponse Api::create_run(std::string_view body) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  static const std::set<std::string> allowed{"strategy", "params", "sequence", "rig",
                                             "pace",     "seed",   "flc_rules"};
  for (const auto& [k, v] : j->items())
    if (!allowed.count(k)) return error(400, "unknown field '" + k + "'", k);
  runtime::Pace pace = runtime::Pace::realtime;
  if (j->contains("pace")) {
    const json& pj = (*j)["pace"];
    auto p = pj.is_string() ? runtime::parse_pace(pj.get<std::string>()) : std::nullopt;
    if (!p) return error(400, "pace must be \"realtime\" or \"fast\"", "pace");
    pace = *p;
  }
  if (pace == runtime::Pace::fast && !ctx_.runner->supports_fast())
    return error(400, "fast pace needs the simulated rig", "pace");
  if (j->contains("seed")) {
    const json& s = (*j)["seed"];
    if (!s.is_number_integer() || (s.is_number_integer() && !s.is_number_unsigned() && s.get<std::int64_t>() < 0))
      return error(400, "seed must be a non-negative integer", "seed");
  }
  if (j->contains("params") && !(*j)["params"].is_object())
    return error(400, "params must be an object of {name: number}", "params");
  if (j->contains("rig") && !(*j)["rig"].is_object())
    return error(400, "rig must be an object of {name: number}", "rig");
  if (j->contains("strategy") && !(*j)["strategy"].is_string())
    return error(400, "strategy must be a string", "strategy");
  if (j->contains("sequence") && !(*j)["sequence"].is_string() && !(*j)["sequence"].is_object())
    return error(400, "sequence must be a built-in name or an object", "sequence");

  core::RunConfig cfg;
  try {
    cfg = core::run_config_from_json(*j);
    if (ctx_.probe) ctx_.probe(cfg);
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  } catch (const json::exception& e) {
    return error(400, std::string("invalid value: ") + e.what(), "body");
  }

  if (!ctx_.runner->try_claim()) {
    const std::int64_t active = ctx_.runner->active_id();
    return error(409, active ? "run " + std::to_string(active) + " holds the rig" : "the rig is busy",
                 "rig");
  }
  std::int64_t id = 0;
  try {
    db::RunRecord rec;
    const json eff = core::to_json(cfg);
    rec.strategy = cfg.strategy;
    rec.params = eff.contains("params") ? eff["params"] : json::object();
    rec.sequence = core::to_json(cfg.sequence);
    rec.rig = {{"kind", ctx_.runner->rig_kind()},
               {"overrides", j->contains("rig") ? (*j)["rig"] : json::object()}};
    rec.pace = runtime::pace_name(pace);
    rec.seed = cfg.seed;
    rec.status = db::kStatusQueued;
    rec.created_at = iso_now();
    rec.source = "server";
    id = ctx_.store->create_run(rec);
  } catch (...) {
    ctx_.runner->release_claim();
    throw;
  }
  ctx_.runner->submit(id, std::move(cfg), pace);
  ApiResponse r = json_response(201, {{"id", id}, {"status", db::kStatusQueued}, {"pace", runtime::pace_name(pace)}});
  r.headers.emplace_back("Location", "/api/v1/runs/" + std::to_string(id));
  return r;
}

ApiResponse Api::list_runs(std::string_view query) {
  auto q = parse_query(query);
  if (!q) return error(400, "malformed query string", "query");
  db::RunFilter f;
  for (const auto& [k, v] : *q) {
    if (k == "limit") {
      auto n = parse_int(v);
      if (!n || *n < 1 || *n > 1000) return error(400, "limit must be an integer in [1, 1000]", "limit");
      f.limit = static_cast<int>(*n);
    } else if (k == "offset") {
      auto n = parse_int(v);
      if (!n || *n < 0 || *n > 1000000000) return error(400, "offset must be a non-negative integer", "offset");
      f.offset = static_cast<int>(*n);
    } else if (k == "strategy") {
      f.strategy = v;
    } else if (k == "status") {
      if (!run_statuses().count(v))
        return error(400, "status must be one of queued, running, completed, aborted, faulted, interrupted",
                     "status");
      f.status = v;
    } else {
      return error(400, "unknown query parameter '" + k + "'", k);
    }
  }
  json runs = json::array();
  for (const auto& r : ctx_.store->list_runs(f)) runs.push_back(run_to_json(r, false));
  return json_response(200, {{"runs", std::move(runs)}, {"total", ctx_.store->count_runs(f)},
                             {"limit", f.limit}, {"offset", f.offset}});
}

ApiResponse Api::get_run(std::int64_t id) {
  auto r = ctx_.store->get_run(id);
  if (!r) return error(404, "no run " + std::to_string(id), "id");
  json j = run_to_json(*r, true);
  j["events"] = ctx_.store->events(id);
  if (ctx_.runner->active_id() == id) {
    const json st = ctx_.runner->status_json();
    j["live"] = st["run"];
  }
  return json_response(200, j);
}

ApiResponse Api::delete_run(std::int64_t id) {
  if (ctx_.runner->active_id() == id) return error(409, "run " + std::to_string(id) + " is active", "id");
  auto r = ctx_.store->get_run(id);
  if (!r) return error(404, "no run " + std::to_string(id), "id");
  if (r->status == db::kStatusQueued || r->status == db::kStatusRunning)
    return error(409, "run " + std::to_string(id) + " is active", "id");
  if (!ctx_.store->delete_run(id)) return error(404, "no run " + std::to_string(id), "id");
  return json_response(200, {{"deleted", id}});
}

ApiResponse Api::abort_run(std::int64_t id) {
  if (ctx_.runner->abort(id)) return json_response(202, {{"ok", true}, {"id", id}});
  auto r = ctx_.store->get_run(id);
  if (!r) return error(404, "no run " + std::to_string(id), "id");
  return error(409, "run " + std::to_string(id) + " is not active (status " + r->status + ")", "id");
}

ApiResponse Api::samples(std::int64_t id, std::string_view query) {
  auto q = parse_query(query);
  if (!q) return error(400, "malformed query string", "query");
  ExportJob job;
  job.id = id;
  job.format = "csv";
  for (const auto& [k, v] : *q) {
    if (k == "format") {
      if (v != "csv" && v != "json" && v != "mat") return error(400, "format must be csv, json or mat", "format");
      job.format = v;
    } else if (k == "from") {
      auto d = parse_double(v);
      if (!d) return error(400, "from must be a number of seconds", "from");
      job.range.from = *d;
    } else if (k == "to") {
      auto d = parse_double(v);
      if (!d) return error(400, "to must be a number of seconds", "to");
      job.range.to = *d;
    } else if (k == "every") {
      auto n = parse_int(v);
      if (!n || *n < 1 || *n > 1000000) return error(400, "every must be an integer in [1, 1000000]", "every");
      job.range.every = static_cast<int>(*n);
    } else {
      return error(400, "unknown query parameter '" + k + "'", k);
    }
  }
  if (job.range.to < job.range.from) return error(400, "to must not be below from", "to");
  if (!ctx_.store->get_run(id)) return error(404, "no run " + std::to_string(id), "id");
  ApiResponse r;
  r.export_job = job;
  return r;
}

ApiResponse Api::estop() {
  const std::int64_t id = ctx_.runner->estop();
  return json_response(200, {{"ok", true}, {"run", id ? json(id) : json(nullptr)}});
}

ApiResponse Api::create_comparison(std::string_view body) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  static const std::set<std::string> allowed{"strategies", "sequence", "seeds", "seed",
                                             "params",     "rig",      "flc_rules"};
  for (const auto& [k, v] : j->items())
    if (!allowed.count(k)) return error(400, "unknown field '" + k + "'", k);
  if (j->contains("seeds")) {
    const json& s = (*j)["seeds"];
    if (!s.is_number_integer() || s.get<std::int64_t>() < 1 || s.get<std::int64_t>() > 20)
      return error(400, "seeds must be an integer in [1, 20]", "seeds");
  }
  if (j->contains("strategies")) {
    const json& s = (*j)["strategies"];
    if (!s.is_array() || s.empty()) return error(400, "strategies must be a non-empty array of ids", "strategies");
    for (std::size_t i = 0; i < s.size(); ++i) {
      if (!s[i].is_string() || !control::find_strategy(s[i].get<std::string>()))
        return error(400, "unknown strategy " + s[i].dump(), "strategies[" + std::to_string(i) + "]");
    }
  }
  core::CompareRequest req;
  try {
    req = core::compare_request_from_json(*j);
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  }
  // Keep one core for the control loop and the server.
  if (req.threads <= 0 || req.threads > 2) req.threads = 2;
  ApiResponse r;
  r.status = 201;
  db::RunStore* store = ctx_.store;
  json request = *j;
  r.deferred = [store, req, request]() {
    try {
      json result = core::compare(req);
      const std::int64_t id = store->create_comparison(request, result);
      ApiResponse ok = json_response(201, {{"id", id}, {"result", result}});
      ok.headers.emplace_back("Location", "/api/v1/comparisons/" + std::to_string(id));
      return ok;
    } catch (const ParamError& e) {
      return error(400, e.what(), e.field());
    } catch (const std::exception& e) {
      return error(500, e.what(), "server");
    }
  };
  return r;
}

ApiResponse Api::get_comparison(std::int64_t id) {
  auto c = ctx_.store->get_comparison(id);
  if (!c) return error(404, "no comparison " + std::to_string(id), "id");
  // The stored result is the `matbench compare --json` document.
  if (c->is_object() && c->contains("result") && c->contains("request")) return json_response(200, (*c)["result"]);
  return json_response(200, *c);
}

}  // namespace matbench::http
