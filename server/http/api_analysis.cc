// REST endpoints of issue 12 (identification, test record), kept out of api.cc so that the
// router there only gains one line per path.
#include <set>

#include "server/analysis/run_identify.h"
#include "server/analysis/test_record.h"
#include "server/http/api.h"
#include "server/http/util.h"

namespace matbench::http {

using nlohmann::json;

namespace {
ApiResponse json_reply(int status, const json& j) {
  ApiResponse r;
  r.status = status;
  r.body = j.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}
ApiResponse error_reply(int status, std::string_view message, std::string_view field) {
  ApiResponse r;
  r.status = status;
  r.body = error_body(message, field);
  return r;
}
}  // namespace

ApiResponse Api::identify_run(std::int64_t id, std::string_view body) {
  json j = json::object();
  if (!body.empty()) {
    j = json::parse(body.begin(), body.end(), nullptr, false);
    if (j.is_discarded()) return error_reply(400, "malformed JSON body", "body");
    if (!j.is_object()) return error_reply(400, "the body must be a JSON object", "body");
  }
  static const std::set<std::string> allowed{"phase", "model"};
  for (const auto& [k, v] : j.items())
    if (!allowed.count(k)) return error_reply(400, "unknown field '" + k + "'", k);
  std::string only;
  if (j.contains("phase")) {
    if (!j["phase"].is_string() || j["phase"].get<std::string>().empty())
      return error_reply(400, "phase must be a non-empty string (a phase name)", "phase");
    only = j["phase"].get<std::string>();
  }
  analysis::IdentifyConfig cfg;
  if (j.contains("model")) {
    if (!j["model"].is_string()) return error_reply(400, "model must be a string", "model");
    cfg.model = analysis::parse_model_family(j["model"].get<std::string>(), "model");  // ParamError -> 400
  }
  const auto r = ctx_.store->get_run(id);
  if (!r) return error_reply(404, "no run " + std::to_string(id), "id");
  // The status turns final after the recorder closed (every sample stored), so it is the test.
  if (r->status == db::kStatusQueued || r->status == db::kStatusRunning)
    return error_reply(409, "run " + std::to_string(id) + " is active: identify it when it has ended", "id");
  if (!only.empty()) {
    // Unknown phase: 400 now, before the samples are read.
    bool found = false;
    std::string list;
    if (r->sequence.is_object() && r->sequence.contains("steps")) {
      const auto phases = core::parse_sequence(r->sequence).phases();
      for (std::size_t i = 0; i < phases.size(); ++i) {
        found = found || phases[i].name == only || std::to_string(i) == only;
        list += (list.empty() ? "" : ", ") + phases[i].name;
      }
    }
    if (!found) return error_reply(400, "phase = '" + only + "' is not a phase of run " + std::to_string(id) +
                                            " (" + (list.empty() ? std::string("it has none") : list) + ")",
                                   "phase");
  }
  ApiResponse resp;
  db::RunStore* store = ctx_.store;
  // A fit takes up to a second: off the I/O threads.
  resp.deferred = [store, id, only, cfg]() {
    try {
      bool all_ok = true;
      json out = analysis::identify_stored_run(*store, id, only, cfg, &all_ok);
      const json list = out.is_array() ? out : json::array({out});
      bool any_ok = false;
      std::string first_error;
      for (const auto& x : list) {
        if (!x.contains("error")) any_ok = true;
        else if (first_error.empty()) first_error = x["error"].get<std::string>();
      }
      if (!only.empty() ? !all_ok : !any_ok)
        return error_reply(422, first_error.empty() ? "the run has no metrics phases" : first_error, "phase");
      return json_reply(200, out);
    } catch (const db::RunNotFound&) {
      return error_reply(404, "no run " + std::to_string(id), "id");
    } catch (const ParamError& e) {
      return error_reply(400, e.what(), e.field());
    } catch (const std::exception& e) {
      return error_reply(500, e.what(), "server");
    }
  };
  return resp;
}

ApiResponse Api::patch_run(std::int64_t id, std::string_view body) {
  json j = json::parse(body.begin(), body.end(), nullptr, false);
  if (j.is_discarded()) return error_reply(400, "malformed JSON body", "body");
  if (!j.is_object()) return error_reply(400, "the body must be a JSON object", "body");
  for (const auto& [k, v] : j.items())
    if (k != "notes")
      return error_reply(400, "field '" + k + "' cannot be changed after the start (only notes can)", k);
  if (!j.contains("notes")) return error_reply(400, "notes is required", "notes");
  const std::string notes = analysis::checked_notes(j["notes"]);  // ParamError -> 400
  if (!ctx_.store->get_run(id)) return error_reply(404, "no run " + std::to_string(id), "id");
  ctx_.store->update_notes(id, notes);  // and a notes_edited event {old, new}
  auto r = ctx_.store->get_run(id);
  json out = run_to_json(*r, true);
  out["events"] = ctx_.store->events(id);
  return json_reply(200, out);
}

}  // namespace matbench::http
