#include "server/core/json_brief.h"
#include "server/http/api.h"

#include <charconv>
#include <ctime>
#include <set>
#include <cstdio>

#include <sqlite3.h>
#include <sys/statvfs.h>

#include <filesystem>

#include "control/slip_controller.h"
#include "control/strategy.h"
#include "server/core/compare.h"
#include "server/core/metrics.h"
#include "server/core/sequence.h"
#include "server/http/util.h"
#include "db/buckets.h"
#include "db/comparison_recorder.h"
#include "db/sqlite.h"
#include "server/analysis/test_record.h"

namespace matbench::http {

namespace {
//! Gives back one slot of a bounded kind of work (comparisons, fits, reports, logins) when the
//! work is over, however it ends.
struct SlotRelease {
  std::atomic<int>& n;
  ~SlotRelease() { n.fetch_sub(1); }
};

using nlohmann::json;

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

constexpr int kMaxJsonDepth = 32;  // deepest nesting a request body may have
struct TooDeep {};

}  // namespace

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

std::optional<std::int64_t> parse_int(std::string_view s) {
  std::int64_t v = 0;
  if (s.empty()) return std::nullopt;
  auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  if (ec != std::errc{} || p != s.data() + s.size()) return std::nullopt;
  return v;
}

// Deeper bodies are refused while parsing, before anything could recurse over them.
std::optional<json> parse_object(std::string_view body, ApiResponse& err) {
  json j;
  try {
    j = json::parse(
        body.begin(), body.end(),
        [](int depth, json::parse_event_t, json&) {
          if (depth > kMaxJsonDepth) throw TooDeep{};
          return true;
        },
        false);
  } catch (const TooDeep&) {
    err = error(400, "the JSON body is nested deeper than " + std::to_string(kMaxJsonDepth) + " levels", "body");
    return std::nullopt;
  }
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

namespace {

//! A store failure as a response: 507 when the disk or database is full, else 500; never the
//! SQL text (it stays in the server's log).
ApiResponse store_error(const db::sqlite::SqliteError& e) {
  std::fprintf(stderr, "matbench serve: run store: %s\n", e.what());
  const int primary = e.code() & 0xff;
  if (primary == SQLITE_FULL || primary == SQLITE_IOERR)
    return error(507, "the run store cannot write: the disk or the database is full", "store");
  return error(500, "the run store failed (sqlite code " + std::to_string(e.code()) + ")", "store");
}

const std::set<std::string>& run_statuses() {
  static const std::set<std::string> s{db::kStatusQueued,  db::kStatusRunning,
                                       db::kStatusCompleted, db::kStatusAborted,
                                       db::kStatusFaulted, db::kStatusInterrupted};
  return s;
}

//! GET /runs/{id}/samples?points=N[&from=&to=]: min/max buckets for the console's plots,
//! computed on a worker thread (a 75 s run is read twice, a few ms each).
ApiResponse sample_buckets_response(db::RunStore* store, std::int64_t id, const db::SampleRange& range,
                                    int points) {
  db::BucketQuery q;
  q.points = points;
  if (range.from > -1e299) q.from = range.from;
  if (range.to < 1e299) q.to = range.to;
  ApiResponse r;
  r.deferred = [store, id, q] {
    try {
      return json_response(200, db::sample_buckets(*store, id, q));
    } catch (const db::RunNotFound&) {
      return error(404, "no run " + std::to_string(id), "id");
    } catch (const std::invalid_argument& e) {
      return error(400, e.what(), "points");
    } catch (const std::exception& e) {
      return error(500, e.what(), "server");
    }
  };
  return r;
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
            {"phases", r.metrics},  // the name `matbench run --json` uses
            {"verdict", r.verdict.empty() ? json(nullptr) : json(r.verdict)},
            {"specimen", r.specimen},
            {"operator", r.operator_name},
            {"notes", r.notes},
            {"tags", r.tags},
            {"keep", r.keep}};
  if (full) {
    j["sequence"] = r.sequence;
    j["rig"] = r.rig;
  }
  return j;
}

Api::Api(ApiContext ctx)
    : ctx_(std::move(ctx)), access_(AccessOptions{ctx_.auth, ctx_.session_idle_s, ctx_.secure_cookies}),
      started_ns_(runtime::mono_ns()) {}

ApiResponse Api::handle(const ApiRequest& req) {
  std::string_view path, query;
  split_target(req.target, path, query);
  constexpr std::string_view kPrefix = "/api/v1";
  if (path.rfind(kPrefix, 0) != 0) return error(404, "unknown API path", "path");
  std::string_view p = path.substr(kPrefix.size());
  if (p.size() > 1 && p.back() == '/') p.remove_suffix(1);
  const std::string_view m = req.method;
  const Principal who = access_.identify(req.authorization, req.cookie);
  std::int64_t run_id = 0;
  ApiResponse r;
  if (auto refused = check_access(p, m, req, who)) r = std::move(*refused);
  else r = route(req, p, query, who, run_id);
  // The audit log: every state-changing request, allowed or not (a password never: the body
  // of /login is not summarised).
  if (m != "GET" && m != "HEAD" && m != "OPTIONS" && ctx_.auth) {
    db::AuditRecord a;
    a.principal = who.name;
    a.role = who.role.empty() ? "-" : who.role;
    a.source = req.source;
    a.method = std::string(m);
    a.path = std::string(path.substr(0, 200));
    a.summary = p == "/login" ? "(credentials)" : std::string(req.body.substr(0, 200));
    a.status = r.status;
    a.run_id = run_id;
    if (!a.run_id && r.status == 201 && p == "/runs") {
      const json j = json::parse(r.body, nullptr, false);
      if (j.is_object() && j.contains("id") && j["id"].is_number_integer()) a.run_id = j["id"].get<std::int64_t>();
    }
    try {
      ctx_.auth->audit(a);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "matbench serve: audit log: %s\n", e.what());
    }
  }
  return r;
}

std::optional<ApiResponse> Api::check_access(std::string_view p, std::string_view m, const ApiRequest& req,
                                             const Principal& who) {
  // Public: liveness, the API description, logging in.
  if (p == "/health" || p == "/openapi.json" || p == "/login" || p == "/logout" || p == "/whoami") return std::nullopt;
  // E-STOP: every authenticated user, and always from loopback without credentials.
  if (p == "/estop") {
    if (who.authenticated() || req.loopback) return std::nullopt;
    return error(401, "E-STOP needs a login or a loopback connection", "Authorization");
  }
  if (!who.authenticated())
    return error(401, "authentication required: log in (POST /api/v1/login) or send Authorization: Bearer TOKEN",
                 "Authorization");
  const bool read = m == "GET" || m == "HEAD" || p == "/sequences/validate";
  const char* need = "viewer";
  if (p == "/audit") need = "admin";
  else if (!read && m == "DELETE") need = "admin";
  else if (!read) need = "operator";
  if (db::role_rank(who.role) < db::role_rank(need))
    return error(403, std::string("this needs the ") + need + " role; " + who.name + " is " + who.role, "role");
  // Command authority: only the holder starts, aborts and resets the rig.
  const bool commands_rig = m == "POST" && (p == "/runs" || p == "/reset" ||
                                            (p.rfind("/runs/", 0) == 0 && p.size() > 6 &&
                                             p.substr(p.size() - 6) == "/abort"));
  if (commands_rig) {
    std::string why;
    bool took = false;
    if (!access_.may_command(who, why, took)) return error(409, why, "control");
    if (took && ctx_.publish) {
      json ev = access_.control_json();
      ev["type"] = "event";
      ev["event"] = "control";
      ev["previous"] = nullptr;
      ctx_.publish(ev);
    }
  }
  return std::nullopt;
}

void Api::note_command(std::int64_t run, const char* action, const Principal& who) {
  if (run <= 0) return;
  try {
    ctx_.store->add_event(run, 0, "command", {{"action", action}, {"by", who.name}, {"role", who.role}, {"via", who.kind}});
  } catch (const std::exception&) {  // the run may be gone; the audit log has it anyway
  }
}

ApiResponse Api::login(std::string_view body) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  if (!access_.enabled()) return error(400, "authentication is off on this server (matbench serve --auth on)", "auth");
  if (!j->contains("user") || !(*j)["user"].is_string()) return error(400, "user must be a string", "user");
  if (!j->contains("password") || !(*j)["password"].is_string()) return error(400, "password must be a string", "password");
  // A password check costs ~20-40 ms of argon2id on an I/O thread: one at a time, so that a
  // flood of logins can never hold every I/O thread while an E-STOP waits.
  const SlotRelease slot{*logging_in_};
  if (logging_in_->fetch_add(1) >= 1) return error(503, "another login is being checked: retry in a moment", "login");
  auto s = access_.login((*j)["user"].get<std::string>(), (*j)["password"].get<std::string>());
  if (!s) return error(401, "wrong user name or password", "password");
  ApiResponse r = json_response(200, {{"ok", true}, {"user", s->second.name}, {"role", s->second.role}});
  r.headers.emplace_back("Set-Cookie", access_.session_cookie(s->first));
  return r;
}

ApiResponse Api::control(std::string_view m, std::string_view body, const Principal& who) {
  if (m == "GET") return json_response(200, access_.control_json());
  if (m != "POST") return error(405, "method not allowed on this path", "method");
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  const std::string action = j->contains("action") && (*j)["action"].is_string() ? (*j)["action"].get<std::string>() : "";
  std::optional<Access::Holder> prev;
  if (action == "take") {
    prev = access_.take(who);
  } else if (action == "release") {
    prev = access_.holder();
    if (!access_.release(who)) return error(409, "control is held by " + prev->name + ", not by " + who.name, "control");
  } else {
    return error(400, "action must be \"take\" or \"release\"", "action");
  }
  json ev = access_.control_json();
  if (ctx_.publish) {
    json live = ev;
    live["type"] = "event";
    live["event"] = "control";
    live["previous"] = prev ? json(prev->name) : json(nullptr);
    ctx_.publish(live);  // the holder taken over from is told at once
  }
  return json_response(200, ev);
}

ApiResponse Api::audit(std::string_view query) {
  auto q = parse_query(query);
  if (!q) return error(400, "malformed query string", "query");
  if (!ctx_.auth) return error(404, "no audit log: authentication is off on this server", "auth");
  db::AuditFilter f;
  for (const auto& [k, v] : *q) {
    if (k == "user") {
      f.principal = v;
    } else if (k == "after") {
      auto n = parse_int(v);
      if (!n || *n < 0) return error(400, "after must be a non-negative audit id", "after");
      f.after_id = *n;
    } else if (k == "limit") {
      auto n = parse_int(v);
      if (!n || *n < 1 || *n > 1000) return error(400, "limit must be an integer in [1, 1000]", "limit");
      f.limit = static_cast<int>(*n);
    } else {
      return error(400, "unknown query parameter '" + k + "' (known: user, after, limit)", k);
    }
  }
  return json_response(200, {{"audit", ctx_.auth->audit_log(f)}});
}

ApiResponse Api::route(const ApiRequest& req, std::string_view p, std::string_view query, const Principal& who,
                       std::int64_t& run_id) {
  const std::string_view m = req.method;
  const std::string_view path = req.target.substr(0, req.target.find('?'));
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
    if (p == "/schema") return m == "GET" ? schema() : method_not_allowed();
    if (p == "/sequences") return m == "GET" ? sequences() : method_not_allowed();
    if (p == "/sequences/validate") return m == "POST" ? validate_sequence(req.body) : method_not_allowed();
    if (p == "/estop") {
      if (m != "POST") return method_not_allowed();
      ApiResponse r = estop();
      const json j = json::parse(r.body, nullptr, false);
      if (j.is_object() && j.value("run", json()).is_number_integer()) {
        run_id = j["run"].get<std::int64_t>();
        note_command(run_id, "estop", who);
      }
      return r;
    }
    if (p == "/reset") return m == "POST" ? reset() : method_not_allowed();
    if (p == "/login") return m == "POST" ? login(req.body) : method_not_allowed();
    if (p == "/logout") {
      if (m != "POST") return method_not_allowed();
      access_.logout(req.cookie);
      ApiResponse r = json_response(200, {{"ok", true}});
      r.headers.emplace_back("Set-Cookie", access_.expired_cookie());
      return r;
    }
    if (p == "/whoami") {
      if (m != "GET") return method_not_allowed();
      return json_response(200, {{"auth", access_.enabled()},
                                 {"user", who.authenticated() ? json(who.name) : json(nullptr)},
                                 {"role", who.authenticated() ? json(who.role) : json(nullptr)},
                                 {"via", who.kind}});
    }
    if (p == "/control") return control(m, req.body, who);
    if (p == "/audit") return m == "GET" ? audit(query) : method_not_allowed();
    if (p == "/runs") {
      if (m == "GET") return list_runs(query);
      if (m == "POST") {
        ApiResponse r = create_run(req.body);
        if (r.status == 201) {
          const json j = json::parse(r.body, nullptr, false);
          if (j.is_object() && j.value("id", json()).is_number_integer()) {
            run_id = j["id"].get<std::int64_t>();
            note_command(run_id, "start", who);
          }
        }
        return r;
      }
      return method_not_allowed();
    }
    if (p == "/comparisons") {
      if (m == "POST") return create_comparison(req.body);
      return m == "GET" ? list_comparisons(query) : method_not_allowed();
    }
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
      run_id = *id;
      if (rest.empty()) {
        if (m == "GET") return get_run(*id);
        if (m == "DELETE") return delete_run(*id);
        if (m == "PATCH") return patch_keep(*id, req.body, who);
        return method_not_allowed();
      }
      if (rest == "/abort") {
        if (m != "POST") return method_not_allowed();
        ApiResponse r = abort_run(*id);
        if (r.status == 202) note_command(*id, "abort", who);
        return r;
      }
      if (rest == "/samples") return m == "GET" ? samples(*id, query) : method_not_allowed();
      if (rest == "/identify")
        return m == "POST" ? bounded(identify_run(*id, req.body), identifying_, ctx_.quotas.max_identify,
                                     "identifying " + std::to_string(ctx_.quotas.max_identify) +
                                         " runs (matbench serve --max-identify)",
                                     "identify")
                           : method_not_allowed();
      if (rest == "/report")
        return m == "GET" ? bounded(run_report(*id), reporting_, ctx_.quotas.max_reports,
                                    "building " + std::to_string(ctx_.quotas.max_reports) +
                                        " reports (matbench serve --max-reports)",
                                    "report")
                          : method_not_allowed();
      if (rest == "/can.log") {
        if (m != "GET") return method_not_allowed();
        const auto file = ctx_.can_log_file ? ctx_.can_log_file(*id) : std::nullopt;
        if (!file) return error(404, "no CAN traffic log for run " + std::to_string(*id), "id");
        ApiResponse r;  // streamed from the file in chunks by the export pool (bounded memory)
        r.export_job = ExportJob{"file", *id, {}, *file};
        return r;
      }
      return error(404, "unknown API path", "path");
    }
    if (p == "/sweeps") return m == "GET" ? list_sweeps(query) : method_not_allowed();
    if (auto id = id_route("/sweeps/", rest)) {
      if (*id < 0) return error(400, "sweep id must be a positive integer", "id");
      if (!rest.empty()) return error(404, "unknown API path", "path");
      return m == "GET" ? get_sweep(*id) : method_not_allowed();
    }
    if (auto id = id_route("/comparisons/", rest)) {
      if (*id < 0) return error(400, "comparison id must be a positive integer", "id");
      if (!rest.empty()) return error(404, "unknown API path", "path");
      if (m == "DELETE") return delete_comparison(*id);
      return m == "GET" ? get_comparison(*id) : method_not_allowed();
    }
    return error(404, "unknown API path", "path");
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  } catch (const json::exception& e) {
    return error(400, std::string("invalid JSON value: ") + e.what(), "body");
  } catch (const db::sqlite::SqliteError& e) {
    return store_error(e);
  } catch (const std::exception& e) {
    // No internals in a response: the log has them.
    std::fprintf(stderr, "matbench serve: %.*s %.*s: %s\n", static_cast<int>(m.size()), m.data(),
                 static_cast<int>(path.size()), path.data(), e.what());
    return error(500, "internal server error", "server");
  }
}

ApiResponse Api::status() {
  json j = ctx_.runner->status_json();
  j["live"] = ctx_.live_status ? ctx_.live_status() : json::object();
  j["queues"]["ws_samples_dropped"] = j["live"].value("samples_dropped", 0);
  // Work on the worker pool, queued or running, against its quota (--max-comparisons,
  // --max-identify, --max-reports): what a request over it would be refused for.
  j["queues"]["comparisons"] = comparisons_->load();
  j["queues"]["identify"] = identifying_->load();
  j["queues"]["reports"] = reporting_->load();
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
    // Presets: "default" first (no values: the schema defaults), then "paper" where the paper has it.
    json presets = json::array();
    for (const auto& pr : info.presets) {
      json values = json::object();
      for (const auto& [n, v] : pr.values) values[n] = v;
      presets.push_back({{"name", pr.name}, {"description", pr.description}, {"values", std::move(values)}});
    }
    list.push_back({{"id", info.id}, {"title", info.title}, {"params", std::move(params)}, {"presets", std::move(presets)}});
  }
  return json_response(200, {{"strategies", std::move(list)}, {"slip_params", std::move(slip)}});
}

// The safety supervisor's limits and the simulated rig's parameters, as schemas (name, unit,
// default, min, max, description): the console draws its limit lines from them instead of
// copying the numbers. A run holds to the safety defaults; a stored run carries its rig.
ApiResponse Api::schema() {
  const auto specs = [](const std::vector<ParamSpec>& in) {
    json out = json::array();
    for (const auto& s : in) out.push_back(param_spec_json(s));
    return out;
  };
  return json_response(200, {{"safety", specs(core::SafetyConfig::table().specs())},
                             {"rig", specs(plant::RigConfig::table().specs())}});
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
  static const std::set<std::string> allowed{"strategy", "preset", "params", "sequence", "rig", "pace", "seed",
                                             "flc_rules", "v_slip_ref_table", "specimen", "operator", "notes", "tags"};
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

  db::RunRecord test_record;
  analysis::apply_test_record(*j, test_record);  // ParamError: 400 naming the field

  core::RunConfig cfg;
  try {
    cfg = core::run_config_from_json(*j);
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  } catch (const json::exception& e) {
    return error(400, std::string("invalid value: ") + e.what(), "body");
  }
  if (cfg.sequence.duration_s > ctx_.quotas.max_run_s)
    return error(400, "sequence.duration_s = " + format_number(cfg.sequence.duration_s) +
                          " s is above this server's limit of " + format_number(ctx_.quotas.max_run_s) +
                          " s per run (matbench serve --max-run-s)",
                 "sequence.duration_s");
  // The end of an earlier run that the store refused (disk full) is stored first, or nothing
  // new starts: a run must never be lost from the record silently.
  if (const std::int64_t unstored = ctx_.runner->retry_unstored())
    return error(507, "the end of run " + std::to_string(unstored) +
                          " is not stored yet (the disk or database is full): free space, then retry",
                 "store");
  if (auto full = check_storage(cfg.sequence.duration_s, cfg.period_s)) return *full;

  switch (ctx_.runner->claim()) {
    case runtime::ClaimResult::ok: break;
    case runtime::ClaimResult::interlocked: {
      const runtime::Interlock il = ctx_.runner->interlock();
      return error(409, "the rig is interlocked after " + (il.reason == "estop" ? std::string("an E-STOP") : "a fault (" + il.reason + ")") +
                            (il.run ? " in run " + std::to_string(il.run) : std::string()) +
                            ": POST /api/v1/reset clears it once the rig is safe",
                   "interlock");
    }
    case runtime::ClaimResult::shutting_down: return error(503, "the server is shutting down", "rig");
    case runtime::ClaimResult::busy: {
      const std::int64_t active = ctx_.runner->active_id();
      return error(409, active ? "run " + std::to_string(active) + " holds the rig" : "the rig is busy", "rig");
    }
  }
  // Validated in full (strategy, rig, sequence on this rig) only once the claim is ours, on a
  // throwaway Run that reserves nothing: a refused request builds nothing.
  try {
    if (ctx_.probe) ctx_.probe(cfg);
  } catch (const ParamError& e) {
    ctx_.runner->release_claim();
    return error(400, e.what(), e.field());
  } catch (...) {
    ctx_.runner->release_claim();
    throw;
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
    rec.created_at = db::iso8601_now();
    rec.source = "server";
    rec.specimen = test_record.specimen;
    rec.operator_name = test_record.operator_name;
    rec.notes = test_record.notes;
    rec.tags = test_record.tags;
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
    } else if (k == "verdict") {
      if (v != db::kVerdictPass && v != db::kVerdictFail && v != db::kVerdictNotMeasured)
        return error(400, "verdict must be one of pass, fail, not_measured", "verdict");
      f.verdict = v;
    } else if (k == "q") {
      f.text = v;  // substring of specimen, operator, notes or a tag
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
  j["identifications"] = ctx_.store->identifications(id);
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
  std::optional<int> points;  // ?points=N: min/max buckets for plotting (db/buckets.h)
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
    } else if (k == "points") {
      auto n = parse_int(v);
      if (!n || *n < 1 || *n > db::kMaxBucketPoints)
        return error(400, "points must be an integer in [1, " + std::to_string(db::kMaxBucketPoints) +
                              "] (got " + std::string(v) + ")", "points");
      points = static_cast<int>(*n);
    } else {
      return error(400, "unknown query parameter '" + k + "'", k);
    }
  }
  if (job.range.to < job.range.from) return error(400, "to must not be below from", "to");
  if (!ctx_.store->get_run(id)) return error(404, "no run " + std::to_string(id), "id");
  if (points) return sample_buckets_response(ctx_.store, id, job.range, *points);
  ApiResponse r;
  r.export_job = job;
  return r;
}

ApiResponse Api::estop() {
  const std::int64_t id = ctx_.runner->estop();
  return json_response(200, {{"ok", true}, {"run", id ? json(id) : json(nullptr)},
                             {"interlock", ctx_.runner->interlock_json()}});
}

ApiResponse Api::reset() {
  const std::string why = ctx_.runner->reset();
  if (!why.empty()) return error(409, "the interlock stays latched: " + why, "interlock");
  return json_response(200, {{"ok", true}, {"interlock", ctx_.runner->interlock_json()}});
}

std::optional<ApiResponse> Api::check_storage(double duration_s, double period_s) {
  if (ctx_.db_path.empty() || ctx_.db_path == ":memory:") return std::nullopt;
  namespace fs = std::filesystem;
  const double need = duration_s / std::max(period_s, 1e-4) * ctx_.quotas.bytes_per_sample;
  std::error_code ec;
  double db_bytes = 0;
  for (const char* suffix : {"", "-wal"}) {
    const auto n = fs::file_size(ctx_.db_path + suffix, ec);
    if (!ec) db_bytes += static_cast<double>(n);
  }
  const double mb = 1024.0 * 1024.0;
  if (db_bytes + need > ctx_.quotas.max_db_mb * mb)
    return error(507, "the run store would grow to " + format_number(std::round((db_bytes + need) / mb)) +
                          " MB, above this server's limit of " + format_number(ctx_.quotas.max_db_mb) +
                          " MB (matbench serve --max-db-mb; delete or prune runs)",
                 "store");
  struct statvfs vfs {};
  fs::path dir = fs::path(ctx_.db_path).parent_path();
  if (dir.empty()) dir = ".";
  if (::statvfs(dir.c_str(), &vfs) == 0) {
    const double free_b = static_cast<double>(vfs.f_bavail) * static_cast<double>(vfs.f_frsize);
    if (free_b < need + ctx_.quotas.free_margin_mb * mb)
      return error(507, "not enough disk space for this run: it needs about " +
                            format_number(std::ceil(need / mb)) + " MB plus a " +
                            format_number(ctx_.quotas.free_margin_mb) + " MB margin, " +
                            format_number(std::floor(free_b / mb)) + " MB are free",
                   "store");
  }
  return std::nullopt;
}

ApiResponse Api::create_comparison(std::string_view body) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  static const std::set<std::string> allowed{"strategies", "preset",    "sequence",         "seeds", "seed",
                                             "params",     "rig",       "flc_rules",        "runs",  "store_runs",
                                             "v_slip_ref_table"};
  for (const auto& [k, v] : j->items())
    if (!allowed.count(k)) return error(400, "unknown field '" + k + "'", k);
  if (j->contains("runs")) return compare_stored_runs(*j);
  bool store_runs = true;  // every run with its samples; false: a summary-only comparison
  if (j->contains("store_runs")) {
    if (!(*j)["store_runs"].is_boolean()) return error(400, "store_runs must be true or false", "store_runs");
    store_runs = (*j)["store_runs"].get<bool>();
  }
  core::CompareRequest req;
  try {
    req = core::compare_request_from_json(*j);
  } catch (const ParamError& e) {
    return error(400, e.what(), e.field());
  }
  // Keep one core for the control loop and the server.
  if (req.threads <= 0 || req.threads > 2) req.threads = 2;
  const std::size_t n_entries = core::entries_of(req).size();
  const double sim_s = static_cast<double>(n_entries) * static_cast<double>(req.seeds) *
                       req.base.sequence.duration_s;
  if (sim_s > ctx_.quotas.max_compare_s)
    return error(400, "this comparison simulates " + format_number(sim_s) +
                          " s (strategies x seeds x sequence duration), above this server's limit of " +
                          format_number(ctx_.quotas.max_compare_s) + " s (matbench serve --max-compare-s)",
                 "seeds");
  // A comparison that stores its runs' samples needs the disk space of all of them.
  if (store_runs)
    if (auto full = check_storage(sim_s, req.base.period_s)) return *full;
  ApiResponse r;
  r.status = 201;
  db::RunStore* store = ctx_.store;
  json request = *j;
  r.deferred = [store, req, request, store_runs, n_entries]() {
    try {
      // Every run goes into the history with its samples (source "comparison").
      db::ComparisonRecorder recorder(store_runs ? store : nullptr, n_entries);
      json result = core::compare(req, recorder.hooks());
      recorder.annotate(result);
      const std::int64_t id = store->create_comparison(request, result);
      ApiResponse ok = json_response(201, {{"id", id}, {"result", result}});
      ok.headers.emplace_back("Location", "/api/v1/comparisons/" + std::to_string(id));
      return ok;
    } catch (const ParamError& e) {
      return error(400, e.what(), e.field());
    } catch (const db::sqlite::SqliteError& e) {
      return store_error(e);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "matbench serve: comparison: %s\n", e.what());
      return error(500, "the comparison failed", "server");
    }
  };
  // At most max_comparisons queued or running; the rest are refused, not queued.
  return bounded(std::move(r), comparisons_, ctx_.quotas.max_comparisons,
                 "running " + std::to_string(ctx_.quotas.max_comparisons) + " comparisons", "comparisons");
}

ApiResponse Api::compare_stored_runs(const json& j) {
  for (const auto& [k, v] : j.items())
    if (k != "runs") return error(400, "runs compares stored runs: '" + k + "' does not apply (give runs alone)", k);
  const json& ids = j["runs"];
  if (!ids.is_array()) return error(400, "runs must be an array of run ids", "runs");
  std::vector<core::StoredRun> runs;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const std::string f = "runs[" + std::to_string(i) + "]";
    if (!ids[i].is_number_integer() || ids[i].get<std::int64_t>() < 1)
      return error(400, f + " must be a positive integer run id", f);
    const auto rec = ctx_.store->get_run(ids[i].get<std::int64_t>());
    if (!rec) return error(400, f + ": no run " + std::to_string(ids[i].get<std::int64_t>()), f);
    runs.push_back({rec->id, rec->strategy, rec->status, rec->sequence.value("name", ""), rec->seed, rec->params,
                    rec->metrics});
  }
  json result = core::compare_stored(runs);  // ParamError -> 400 naming runs[i]
  const std::int64_t id = ctx_.store->create_comparison(j, result);
  ApiResponse ok = json_response(201, {{"id", id}, {"result", result}});
  ok.headers.emplace_back("Location", "/api/v1/comparisons/" + std::to_string(id));
  return ok;
}

//! A stored comparison as REST gives it: the result document with its record.
static json comparison_json(const json& c) {
  json out = c.contains("result") && c["result"].is_object() ? c["result"] : json::object();
  out["id"] = c["id"];
  out["created_at"] = c["created_at"];
  out["request"] = c.value("request", json::object());
  return out;
}

ApiResponse Api::patch_keep(std::int64_t id, std::string_view body, const Principal& who) {
  ApiResponse err;
  auto j = parse_object(body, err);
  if (!j) return err;
  if (!j->contains("keep")) return patch_run(id, body);  // notes (api_analysis.cc)
  const json k = (*j)["keep"];
  if (!k.is_boolean()) return error(400, "keep must be true or false (got " + core::brief_json(k) + ")", "keep");
  // Marking protects a run, clearing exposes it to `matbench prune`: like a delete, admin only.
  if (!k.get<bool>() && db::role_rank(who.role) < db::role_rank("admin"))
    return error(403, "clearing keep needs the admin role; " + who.name + " is " + who.role, "role");
  if (!ctx_.store->get_run(id)) return error(404, "no run " + std::to_string(id), "id");
  j->erase("keep");
  if (!j->empty()) {
    ApiResponse rest = patch_run(id, j->dump());  // validated before keep changes
    if (rest.status != 200) return rest;
  }
  ctx_.store->set_keep(id, k.get<bool>());
  json out = run_to_json(*ctx_.store->get_run(id), true);
  out["events"] = ctx_.store->events(id);
  return json_response(200, out);
}

ApiResponse Api::bounded(ApiResponse r, const std::shared_ptr<std::atomic<int>>& slots, int max,
                         const std::string& what, const char* field) {
  if (!r.deferred) return r;  // refused before the work: no slot needed
  // Work on a worker (a comparison simulates for minutes, a fit runs Ceres for up to 18 s, a
  // report reads and draws every sample): refused, not queued, past the limit.
  if (slots->fetch_add(1) >= max) {
    slots->fetch_sub(1);
    return error(503, "the server is already " + what + ": retry when one has finished", field);
  }
  auto work = std::move(r.deferred);
  r.deferred = [slots, work = std::move(work)] {
    const SlotRelease slot{*slots};
    return work();
  };
  return r;
}

ApiResponse Api::get_comparison(std::int64_t id) {
  auto c = ctx_.store->get_comparison(id);
  if (!c) return error(404, "no comparison " + std::to_string(id), "id");
  // The stored result is the `matbench compare --json` document, with its request and time.
  return json_response(200, comparison_json(*c));
}

ApiResponse Api::list_comparisons(std::string_view query) {
  auto q = parse_query(query);
  if (!q) return error(400, "malformed query string", "query");
  int limit = 50, offset = 0;
  for (const auto& [k, v] : *q) {
    auto n = parse_int(v);
    if (k == "limit") {
      if (!n || *n < 1 || *n > 1000) return error(400, "limit must be an integer in [1, 1000]", "limit");
      limit = static_cast<int>(*n);
    } else if (k == "offset") {
      if (!n || *n < 0 || *n > 1000000000) return error(400, "offset must be a non-negative integer", "offset");
      offset = static_cast<int>(*n);
    } else {
      return error(400, "unknown query parameter '" + k + "' (known: limit, offset)", k);
    }
  }
  // The list carries each comparison's record and labels, not its tables.
  json list = json::array();
  for (const auto& c : ctx_.store->list_comparisons(limit, offset)) {
    const json& res = c["result"];
    json item = {{"id", c["id"]}, {"created_at", c["created_at"]}, {"request", c["request"]},
                 {"kind", res.value("kind", "strategies")}, {"sequence", res.value("sequence", json(nullptr))},
                 {"labels", json::array()}, {"run_ids", json::array()}};
    for (const auto& r : res.value("results", json::array())) {
      item["labels"].push_back(r.value("label", r.value("strategy", "")));
      if (r.contains("run_id")) item["run_ids"].push_back(r["run_id"]);
      for (const auto& x : r.value("run_ids", json::array())) item["run_ids"].push_back(x);
    }
    list.push_back(std::move(item));
  }
  return json_response(200, {{"comparisons", std::move(list)}, {"total", ctx_.store->count_comparisons()},
                             {"limit", limit}, {"offset", offset}});
}

ApiResponse Api::delete_comparison(std::int64_t id) {
  if (!ctx_.store->delete_comparison(id)) return error(404, "no comparison " + std::to_string(id), "id");
  return json_response(200, {{"deleted", id}});
}

}  // namespace matbench::http
