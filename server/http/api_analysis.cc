// REST endpoints of issue 12 (identification, test record, report), kept out of api.cc so that
// the router there only gains one line per path.
#include <cstdio>
#include <set>

#include "server/analysis/report.h"
#include "server/analysis/run_identify.h"
#include "server/analysis/test_record.h"
#include "server/http/api.h"
#include "server/http/util.h"

namespace matbench::http {

using nlohmann::json;

ApiResponse Api::identify_run(std::int64_t id, std::string_view body) {
  json j = json::object();
  if (!body.empty()) {
    ApiResponse err;
    auto parsed = parse_object(body, err);
    if (!parsed) return err;
    j = std::move(*parsed);
  }
  static const std::set<std::string> allowed{"phase", "model"};
  for (const auto& [k, v] : j.items())
    if (!allowed.count(k)) return error(400, "unknown field '" + k + "'", k);
  std::string only;
  if (j.contains("phase")) {
    if (!j["phase"].is_string() || j["phase"].get<std::string>().empty())
      return error(400, "phase must be a non-empty string (a phase name)", "phase");
    only = j["phase"].get<std::string>();
  }
  analysis::IdentifyConfig cfg;
  if (j.contains("model")) {
    if (!j["model"].is_string()) return error(400, "model must be a string", "model");
    cfg.model = analysis::parse_model_family(j["model"].get<std::string>(), "model");  // ParamError -> 400
  }
  const auto r = ctx_.store->get_run(id);
  if (!r) return error(404, "no run " + std::to_string(id), "id");
  // The status turns final after the recorder closed (every sample stored), so it is the test.
  if (r->status == db::kStatusQueued || r->status == db::kStatusRunning)
    return error(409, "run " + std::to_string(id) + " is active: identify it when it has ended", "id");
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
    if (!found) return error(400, "phase = '" + only + "' is not a phase of run " + std::to_string(id) +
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
        return error(422, first_error.empty() ? "the run has no metrics phases" : first_error, "phase");
      return json_response(200, out);
    } catch (const db::RunNotFound&) {
      return error(404, "no run " + std::to_string(id), "id");
    } catch (const ParamError& e) {
      return error(400, e.what(), e.field());
    } catch (const std::exception& e) {
      return error(500, e.what(), "server");
    }
  };
  return resp;
}

ApiResponse Api::patch_run(std::int64_t id, std::string_view body) {
  ApiResponse err;
  auto parsed = parse_object(body, err);
  if (!parsed) return err;
  const json& j = *parsed;
  for (const auto& [k, v] : j.items())
    if (k != "notes")
      return error(400, "field '" + k + "' cannot be changed after the start (only notes can)", k);
  if (!j.contains("notes")) return error(400, "notes is required", "notes");
  const std::string notes = analysis::checked_notes(j.at("notes"));  // ParamError -> 400
  if (!ctx_.store->get_run(id)) return error(404, "no run " + std::to_string(id), "id");
  ctx_.store->update_notes(id, notes);  // and a notes_edited event {old, new}
  auto r = ctx_.store->get_run(id);
  json out = run_to_json(*r, true);
  out["events"] = ctx_.store->events(id);
  return json_response(200, out);
}

ApiResponse Api::run_report(std::int64_t id) {
  const auto r = ctx_.store->get_run(id);
  if (!r) return error(404, "no run " + std::to_string(id), "id");
  if (r->status == db::kStatusQueued || r->status == db::kStatusRunning)
    return error(409, "run " + std::to_string(id) + " is active: its report exists when it has ended", "id");
  ApiResponse resp;
  db::RunStore* store = ctx_.store;
  // Reads every sample (a 75 s run: 75,001) and draws the panels: off the I/O threads.
  resp.deferred = [store, id]() {
    try {
      const analysis::RunData data = analysis::load_run(*store, id);
      ApiResponse out;
      out.body = analysis::html_report(data, store->identifications(id), store->events(id));
      out.content_type = "text/html; charset=utf-8";
      out.headers.emplace_back("Content-Disposition", "inline; filename=\"report-" + std::to_string(id) + ".html\"");
      // The report is self-contained: nothing to fetch, nothing to run.
      out.headers.emplace_back("Content-Security-Policy",
                               "default-src 'none'; style-src 'unsafe-inline'; img-src data:; sandbox");
      return out;
    } catch (const db::RunNotFound&) {
      return error(404, "no run " + std::to_string(id), "id");
    } catch (const std::exception& e) {
      std::fprintf(stderr, "matbench serve: report of run %lld: %s\n", static_cast<long long>(id), e.what());
      return error(500, "the report of run " + std::to_string(id) + " failed", "server");
    }
  };
  return resp;
}

}  // namespace matbench::http
