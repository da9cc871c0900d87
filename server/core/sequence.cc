#include "server/core/json_brief.h"
#include "server/core/sequence.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "control/params.h"
#include "server/core/sequence_schema.h"

namespace matbench::core {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& field, const std::string& msg) {
  throw ParamError(field, field + ": " + msg + " (see " + std::string(kSequenceDocs) + ")");
}

const json& need(const json& j, const std::string& key, const std::string& path) {
  if (!j.is_object()) fail(path.empty() ? "sequence" : path, "must be a JSON object");
  auto it = j.find(key);
  if (it == j.end()) fail(path.empty() ? key : path + "." + key, "is required");
  return *it;
}

std::string join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

//! A number field checked against [min, max].
double number(const json& j, const std::string& key, const std::string& path, double min,
              double max, std::string_view unit, std::optional<double> def = std::nullopt) {
  const std::string field = join(path, key);
  if (!j.contains(key)) {
    if (def) return *def;
    fail(field, "is required");
  }
  const json& v = j.at(key);
  if (!v.is_number()) fail(field, "must be a number, got " + brief_json(v));
  const double x = v.get<double>();
  try {
    check_param(ParamSpec{field, unit, 0, min, max, ""}, x);
  } catch (const ParamError& e) {
    throw ParamError(e.field(), std::string(e.what()) + " (see " + std::string(kSequenceDocs) + ")");
  }
  return x;
}

//! A number field checked against its kSequenceFields spec (limits and unit from the one table).
double field(const json& j, std::string_view owner, const char* key, const std::string& path,
             std::optional<double> max_override = std::nullopt) {
  const ParamSpec* sp = sequence_field(owner, key);
  if (!sp) fail(join(path, key), "has no schema entry (internal)");
  return number(j, key, path, sp->min, max_override ? *max_override : sp->max, sp->unit);
}

//! Every missing required and every unknown field of a model object, in one message.
void check_model_fields(const json& j, const std::string& path, std::initializer_list<const char*> keys) {
  std::string missing, unknown;
  for (const char* k : keys)
    if (!j.contains(k)) missing += (missing.empty() ? "" : ", ") + std::string(k);
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = it.key() == "model";
    for (const char* k : keys) ok = ok || it.key() == k;
    if (!ok) unknown += (unknown.empty() ? "" : ", ") + it.key();
  }
  if (missing.empty() && unknown.empty()) return;
  std::string expected;
  for (const char* k : keys) expected += (expected.empty() ? "" : ", ") + std::string(k);
  std::string msg = "model '" + j["model"].get<std::string>() + "'";
  if (!missing.empty()) msg += " is missing " + missing;
  if (!unknown.empty()) msg += std::string(missing.empty() ? "" : ";") + " has unknown field(s) " + unknown;
  fail(path, msg + " (expects " + expected + ")");
}

void reject_unknown(const json& j, const std::string& path, std::initializer_list<const char*> keys) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool ok = false;
    for (const char* k : keys) ok = ok || it.key() == k;
    if (!ok) fail(join(path, it.key()), "unknown field");
  }
}

}  // namespace

plant::AdhesionSpec parse_adhesion(const json& j, const std::string& path) {
  if (!j.is_object()) fail(path, "must be an adhesion model object");
  const json& m = need(j, "model", path);
  if (!m.is_string()) fail(join(path, "model"), "must be a string");
  const std::string model = m.get<std::string>();
  plant::AdhesionSpec spec;
  if (model == "double_exponential") {
    check_model_fields(j, path, {"a", "b", "c"});
    plant::DoubleExponentialParams p;
    p.a = field(j, model, "a", path);
    p.b = field(j, model, "b", path);
    p.c = field(j, model, "c", path);
    if (!(p.b > p.a)) {
      fail(join(path, "b"), "b = " + format_number(p.b) + " must be greater than a = " + format_number(p.a));
    }
    spec = p;
  } else if (model == "polach") {
    check_model_fields(j, path, {"mu0", "A", "B", "kA", "kS", "Kv"});
    plant::PolachParams p;
    p.mu0 = field(j, model, "mu0", path);
    p.A = field(j, model, "A", path);
    p.B = field(j, model, "B", path);
    p.kA = field(j, model, "kA", path);
    p.kS = field(j, model, "kS", path);
    p.Kv = field(j, model, "Kv", path);
    spec = p;
  } else if (model == "table") {
    check_model_fields(j, path, {"points"});
    const json& pts = need(j, "points", path);
    const std::string pf = join(path, "points");
    if (!pts.is_array() || pts.size() < 2) fail(pf, "must be an array of at least 2 [v, mu] pairs");
    plant::TableParams p;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const std::string f = pf + "[" + std::to_string(i) + "]";
      const json& q = pts[i];
      if (!q.is_array() || q.size() != 2 || !q[0].is_number() || !q[1].is_number())
        fail(f, "must be a [v_slip, mu] pair of numbers");
      const double v = q[0].get<double>(), mu = q[1].get<double>();
      check_param(ParamSpec{f + "[0]", "m/s", 0, 0, 100, ""}, v);
      check_param(ParamSpec{f + "[1]", "-", 0, 0, 2, ""}, mu);
      if (i > 0 && !(v > p.points.back().first))
        fail(f + "[0]", "v_slip = " + format_number(v) + " must be greater than the previous point's " +
                            format_number(p.points.back().first));
      p.points.emplace_back(v, mu);
    }
    spec = p;
  } else {
    fail(join(path, "model"), "unknown model '" + model + "' (known: double_exponential, polach, table)");
  }
  try {
    plant::validate(spec);
  } catch (const ParamError&) {
    throw;
  } catch (const std::invalid_argument& e) {
    fail(path, e.what());
  }
  return spec;
}

json adhesion_to_json(const plant::AdhesionSpec& spec) {
  return std::visit(
      [](const auto& p) -> json {
        using T = std::decay_t<decltype(p)>;
        if constexpr (std::is_same_v<T, plant::DoubleExponentialParams>) {
          return {{"model", "double_exponential"}, {"a", p.a}, {"b", p.b}, {"c", p.c}};
        } else if constexpr (std::is_same_v<T, plant::PolachParams>) {
          return {{"model", "polach"}, {"mu0", p.mu0}, {"A", p.A}, {"B", p.B},
                  {"kA", p.kA},        {"kS", p.kS},   {"Kv", p.Kv}};
        } else {
          json pts = json::array();
          for (const auto& [v, mu] : p.points) pts.push_back({v, mu});
          return {{"model", "table"}, {"points", pts}};
        }
      },
      spec);
}

Sequence parse_sequence(const json& j) {
  if (!j.is_object()) fail("sequence", "must be a JSON object");
  reject_unknown(j, "", {"name", "duration_s", "normal_force_N", "roller_speed_rpm", "adhesion", "steps",
                         "description"});
  Sequence s;
  const json& name = need(j, "name", "");
  if (!name.is_string() || name.get<std::string>().empty()) fail("name", "must be a non-empty string");
  s.name = name.get<std::string>();
  s.duration_s = field(j, "sequence", "duration_s", "");
  s.normal_force_N = field(j, "sequence", "normal_force_N", "");
  s.roller_speed_rpm = field(j, "sequence", "roller_speed_rpm", "");
  const json& adh = need(j, "adhesion", "");
  if (!adh.is_object()) fail("adhesion", "must be an object with \"dry\" and \"wet\" models");
  reject_unknown(adh, "adhesion", {"dry", "wet"});
  s.dry = parse_adhesion(need(adh, "dry", "adhesion"), "adhesion.dry");
  s.wet = parse_adhesion(need(adh, "wet", "adhesion"), "adhesion.wet");

  const json& steps = need(j, "steps", "");
  if (!steps.is_array()) fail("steps", "must be an array");
  for (std::size_t i = 0; i < steps.size(); ++i) {
    const std::string path = "steps[" + std::to_string(i) + "]";
    const json& st = steps[i];
    if (!st.is_object()) fail(path, "must be an object");
    Step step;
    step.at_s = field(st, "step", "at_s", path, s.duration_s);
    if (!s.steps.empty() && step.at_s < s.steps.back().at_s)
      fail(path + ".at_s", "at_s = " + format_number(step.at_s) + " is before the previous step's at_s = " +
                               format_number(s.steps.back().at_s) + ": steps must be in time order");
    if (st.contains("phase")) {
      if (!st["phase"].is_string() || st["phase"].get<std::string>().empty())
        fail(path + ".phase", "must be a non-empty string");
      step.phase = st["phase"].get<std::string>();
    }
    const json& act = need(st, "action", path);
    if (!act.is_string()) fail(path + ".action", "must be a string");
    const std::string a = act.get<std::string>();
    if (a == "torque_ramp") {
      reject_unknown(st, path, {"at_s", "action", "phase", "target_Nm", "rate_Nm_per_s"});
      TorqueRamp r;
      r.target_Nm = field(st, a, "target_Nm", path);
      r.rate_Nm_per_s = field(st, a, "rate_Nm_per_s", path);
      step.action = r;
    } else if (a == "spray") {
      reject_unknown(st, path, {"at_s", "action", "phase", "on"});
      const json& on = need(st, "on", path);
      if (!on.is_boolean()) fail(path + ".on", "must be true or false");
      step.action = Spray{on.get<bool>()};
    } else if (a == "set_adhesion") {
      reject_unknown(st, path, {"at_s", "action", "phase", "model", "target"});
      SetAdhesion sa;
      sa.model = parse_adhesion(need(st, "model", path), path + ".model");
      if (st.contains("target")) {
        const json& t = st["target"];
        if (!t.is_string() || (t != "dry" && t != "wet")) fail(path + ".target", "must be \"dry\" or \"wet\"");
        sa.wet = t == "wet";
      }
      step.action = sa;
    } else if (a == "roller_speed") {
      reject_unknown(st, path, {"at_s", "action", "phase", "rpm"});
      step.action = RollerSpeed{field(st, a, "rpm", path)};
    } else {
      fail(path + ".action", "unknown action '" + a + "' (known: torque_ramp, spray, set_adhesion, roller_speed)");
    }
    s.steps.push_back(std::move(step));
  }
  // Phase names must be unique so metrics can be addressed by name.
  std::vector<std::string> seen;
  for (std::size_t i = 0; i < s.steps.size(); ++i) {
    const auto& p = s.steps[i].phase;
    if (p.empty()) continue;
    if (std::find(seen.begin(), seen.end(), p) != seen.end())
      fail("steps", "phase '" + p + "' starts twice");
    seen.push_back(p);
  }
  return s;
}

json to_json(const Sequence& s) {
  json steps = json::array();
  for (const auto& st : s.steps) {
    json o = {{"at_s", st.at_s}};
    std::visit(
        [&](const auto& a) {
          using T = std::decay_t<decltype(a)>;
          if constexpr (std::is_same_v<T, TorqueRamp>) {
            o["action"] = "torque_ramp";
            o["target_Nm"] = a.target_Nm;
            o["rate_Nm_per_s"] = a.rate_Nm_per_s;
          } else if constexpr (std::is_same_v<T, Spray>) {
            o["action"] = "spray";
            o["on"] = a.on;
          } else if constexpr (std::is_same_v<T, SetAdhesion>) {
            o["action"] = "set_adhesion";
            o["model"] = adhesion_to_json(a.model);
            o["target"] = a.wet ? "wet" : "dry";
          } else {
            o["action"] = "roller_speed";
            o["rpm"] = a.rpm;
          }
        },
        st.action);
    if (!st.phase.empty()) o["phase"] = st.phase;
    steps.push_back(o);
  }
  return {{"name", s.name},
          {"duration_s", s.duration_s},
          {"normal_force_N", s.normal_force_N},
          {"roller_speed_rpm", s.roller_speed_rpm},
          {"adhesion", {{"dry", adhesion_to_json(s.dry)}, {"wet", adhesion_to_json(s.wet)}}},
          {"steps", steps}};
}

std::vector<Phase> Sequence::phases() const {
  std::vector<Phase> out;
  for (const auto& st : steps) {
    if (st.phase.empty()) continue;
    if (!out.empty()) out.back().end_s = st.at_s;
    out.push_back({st.phase, st.at_s, duration_s});
  }
  return out;
}

namespace {

json de(const plant::DoubleExponentialParams& p) { return adhesion_to_json(p); }

// domain.md section 3. F_N = 450 N (decision: at Table 1's 843 N the paper's 10 N*m command
// never exceeds the dry peak). The torque goes to zero at 20 N*m/s: "set to zero".
json paper_dry_wet() {
  return {{"name", "paper-dry-wet"},
          {"description", "paper section V-B: dry from 5 s, spray at 35 s, torque off at 65 s"},
          {"duration_s", 75.0},
          {"normal_force_N", 450.0},
          {"roller_speed_rpm", 60.0},
          {"adhesion", {{"dry", de(plant::profiles::dry())}, {"wet", de(plant::profiles::wet())}}},
          {"steps",
           {{{"at_s", 5.0}, {"action", "torque_ramp"}, {"target_Nm", 10.0}, {"rate_Nm_per_s", 5.0},
             {"phase", "dry"}},
            {{"at_s", 35.0}, {"action", "spray"}, {"on", true}, {"phase", "wet"}},
            {{"at_s", 65.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 20.0},
             {"phase", "coast"}}}}};
}

// domain.md section 3: the paper's simulation, P1 -> P2 at 7 s -> P3 at 11 s (instant changes).
json paper_sim() {
  return {{"name", "paper-sim"},
          {"description", "paper section III simulation: profiles P1, P2 at 7 s, P3 at 11 s"},
          {"duration_s", 22.0},
          {"normal_force_N", 450.0},
          {"roller_speed_rpm", 60.0},
          {"adhesion", {{"dry", de(plant::profiles::p1())}, {"wet", de(plant::profiles::wet())}}},
          {"steps",
           {{{"at_s", 1.0}, {"action", "torque_ramp"}, {"target_Nm", 10.0}, {"rate_Nm_per_s", 5.0},
             {"phase", "P1"}},
            {{"at_s", 7.0}, {"action", "set_adhesion"}, {"model", de(plant::profiles::p2())},
             {"phase", "P2"}},
            {{"at_s", 11.0}, {"action", "set_adhesion"}, {"model", de(plant::profiles::p3())},
             {"phase", "P3"}},
            {{"at_s", 20.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 20.0},
             {"phase", "coast"}}}}};
}

}  // namespace

const std::vector<std::string>& builtin_sequence_names() {
  static const std::vector<std::string> n = {"paper-dry-wet", "paper-sim"};
  return n;
}

Sequence builtin_sequence(std::string_view name) {
  if (name == "paper-dry-wet") return parse_sequence(paper_dry_wet());
  if (name == "paper-sim") return parse_sequence(paper_sim());
  throw ParamError("sequence", "sequence: unknown built-in '" + std::string(name) +
                                   "' (known: paper-dry-wet, paper-sim, or a JSON file)");
}

Sequence load_sequence(std::string_view name_or_path) {
  for (const auto& n : builtin_sequence_names())
    if (n == name_or_path) return builtin_sequence(name_or_path);
  std::ifstream f{std::string(name_or_path)};
  if (!f) {
    throw ParamError("sequence", "sequence: '" + std::string(name_or_path) +
                                     "' is neither a built-in (paper-dry-wet, paper-sim) nor a readable file");
  }
  json j;
  try {
    j = json::parse(f);
  } catch (const json::parse_error& e) {
    throw ParamError("sequence", "sequence file '" + std::string(name_or_path) + "': " + e.what());
  }
  return parse_sequence(j);
}

}  // namespace matbench::core
