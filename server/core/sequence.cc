#include "server/core/json_brief.h"
#include "server/core/sequence.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "control/params.h"
#include "server/core/metrics.h"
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

std::vector<Criterion> parse_criteria(const json& j, const std::string& path) {
  if (!j.is_array()) fail(path, "must be an array of {\"metric\", \"min\" and/or \"max\"}");
  std::vector<Criterion> out;
  for (std::size_t k = 0; k < j.size(); ++k) {
    const std::string cp = path + "[" + std::to_string(k) + "]";
    const json& c = j[k];
    if (!c.is_object()) fail(cp, "must be an object");
    reject_unknown(c, cp, {"metric", "min", "max"});
    const json& m = need(c, "metric", cp);
    std::string names;
    bool known = false;
    for (const auto& f : kMetricFields) {
      names += (names.empty() ? "" : ", ") + std::string(f.name);
      known = known || (m.is_string() && m.get<std::string>() == f.name);
    }
    if (!known) fail(cp + ".metric", "unknown metric " + m.dump() + " (known: " + names + ")");
    Criterion cr;
    cr.metric = m.get<std::string>();
    for (const char* b : {"min", "max"}) {
      if (!c.contains(b)) continue;
      const json& v = c[b];
      if (!v.is_number() || !std::isfinite(v.get<double>())) fail(cp + "." + b, "must be a finite number, got " + v.dump());
      (std::string(b) == "min" ? cr.min : cr.max) = v.get<double>();
    }
    if (!cr.min && !cr.max) fail(cp, "needs \"min\" and/or \"max\"");
    if (cr.min && cr.max && *cr.min > *cr.max)
      fail(cp + ".min", "min = " + format_number(*cr.min) + " is above max = " + format_number(*cr.max));
    out.push_back(std::move(cr));
  }
  return out;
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
    if (st.contains("criteria")) {
      if (step.phase.empty()) fail(path + ".criteria", "needs a \"phase\" on the same step (criteria judge a phase)");
      step.criteria = parse_criteria(st["criteria"], path + ".criteria");
    }
    const json& act = need(st, "action", path);
    if (!act.is_string()) fail(path + ".action", "must be a string");
    const std::string a = act.get<std::string>();
    if (a == "torque_ramp") {
      reject_unknown(st, path, {"at_s", "action", "phase", "criteria", "target_Nm", "rate_Nm_per_s"});
      TorqueRamp r;
      r.target_Nm = field(st, a, "target_Nm", path);
      r.rate_Nm_per_s = field(st, a, "rate_Nm_per_s", path);
      step.action = r;
    } else if (a == "spray") {
      reject_unknown(st, path, {"at_s", "action", "phase", "criteria", "on"});
      const json& on = need(st, "on", path);
      if (!on.is_boolean()) fail(path + ".on", "must be true or false");
      step.action = Spray{on.get<bool>()};
    } else if (a == "set_adhesion") {
      reject_unknown(st, path, {"at_s", "action", "phase", "criteria", "model", "target"});
      SetAdhesion sa;
      sa.model = parse_adhesion(need(st, "model", path), path + ".model");
      if (st.contains("target")) {
        const json& t = st["target"];
        if (!t.is_string() || (t != "dry" && t != "wet")) fail(path + ".target", "must be \"dry\" or \"wet\"");
        sa.wet = t == "wet";
      }
      step.action = sa;
    } else if (a == "roller_speed") {
      reject_unknown(st, path, {"at_s", "action", "phase", "criteria", "rpm"});
      step.action = RollerSpeed{field(st, a, "rpm", path)};
    } else if (a == "fault") {
      reject_unknown(st, path, {"at_s", "action", "phase", "criteria", "kind", "duration_s"});
      const json& k = need(st, "kind", path);
      static const FaultKind kinds[] = {FaultKind::speed_freeze, FaultKind::encoder_glitch,
                                        FaultKind::torque_estimate_nan, FaultKind::torque_saturation,
                                        FaultKind::drive_fault, FaultKind::feedback_delay};
      InjectFault f;
      bool found = false;
      for (FaultKind fk : kinds)
        if (k.is_string() && k.get<std::string>() == fault_kind_name(fk)) f.kind = fk, found = true;
      if (!found)
        fail(path + ".kind", "must be one of speed_freeze, encoder_glitch, torque_estimate_nan, torque_saturation, "
                             "drive_fault, feedback_delay; got " + brief_json(k));
      f.duration_s = field(st, a, "duration_s", path);
      step.action = f;
    } else {
      fail(path + ".action", "unknown action '" + a + "' (known: torque_ramp, spray, set_adhesion, roller_speed, fault)");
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
          } else if constexpr (std::is_same_v<T, RollerSpeed>) {
            o["action"] = "roller_speed";
            o["rpm"] = a.rpm;
          } else {
            o["action"] = "fault";
            o["kind"] = fault_kind_name(a.kind);
            o["duration_s"] = a.duration_s;
          }
        },
        st.action);
    if (!st.phase.empty()) o["phase"] = st.phase;
    if (!st.criteria.empty()) {
      json cs = json::array();
      for (const auto& c : st.criteria) {
        json cj = {{"metric", c.metric}};
        if (c.min) cj["min"] = *c.min;
        if (c.max) cj["max"] = *c.max;
        cs.push_back(cj);
      }
      o["criteria"] = cs;
    }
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
    out.push_back({st.phase, st.at_s, duration_s, st.criteria});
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

// Wheel-slide protection on the rig, after EN 15595's test conditions (braking on low and very
// low adhesion, and sudden changes during one brake application). The curves are flat double
// exponentials (b/a = 6, as a soaped rail): peak mu at slip v_p.
plant::DoubleExponentialParams de_peak(double mu_p, double v_p, double ratio = 6.0) {
  plant::DoubleExponentialParams p;
  p.a = std::log(ratio) / ((ratio - 1.0) * v_p);
  p.b = ratio * p.a;
  p.c = mu_p / (std::exp(-p.a * v_p) - std::exp(-p.b * v_p));
  return p;
}
plant::DoubleExponentialParams wsp_low() { return de_peak(0.08, 0.4); }       // mu peak 0.08 @ 0.4 m/s
plant::DoubleExponentialParams wsp_very_low() { return de_peak(0.04, 0.5); }  // mu peak 0.04 @ 0.5 m/s

// Traction on low adhesion, then the torque ramps through zero into braking (a 2.5 N*m brake
// demands mu 0.167 at 450 N, twice the peak), then released.
json wsp_low_seq() {
  return {{"name", "wsp-low"},
          {"description", "WSP (EN 15595): drive, then brake through zero on low adhesion (mu peak 0.08)"},
          {"duration_s", 19.0},
          {"normal_force_N", 450.0},
          {"roller_speed_rpm", 60.0},
          {"adhesion", {{"dry", de(wsp_low())}, {"wet", de(wsp_very_low())}}},
          {"steps",
           {{{"at_s", 1.0}, {"action", "torque_ramp"}, {"target_Nm", 2.5}, {"rate_Nm_per_s", 10.0},
             {"phase", "drive"}},
            {{"at_s", 5.0}, {"action", "torque_ramp"}, {"target_Nm", -2.5}, {"rate_Nm_per_s", 5.0},
             {"phase", "brake"}},
            {{"at_s", 17.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 10.0},
             {"phase", "release"}}}}};
}

// Braking on very low adhesion: 1.5 N*m demands mu 0.1, 2.5x the peak.
json wsp_very_low_seq() {
  return {{"name", "wsp-very-low"},
          {"description", "WSP (EN 15595): braking on very low adhesion (mu peak 0.04)"},
          {"duration_s", 15.0},
          {"normal_force_N", 450.0},
          {"roller_speed_rpm", 60.0},
          {"adhesion", {{"dry", de(wsp_very_low())}, {"wet", de(wsp_low())}}},
          {"steps",
           {{{"at_s", 1.0}, {"action", "torque_ramp"}, {"target_Nm", -1.5}, {"rate_Nm_per_s", 5.0},
             {"phase", "brake"}},
            {{"at_s", 13.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 10.0},
             {"phase", "release"}}}}};
}

// One brake application (10 N*m demands mu 0.667, above the dry peak) across sudden changes:
// low -> very low -> dry -> low.
json wsp_change_seq() {
  return {{"name", "wsp-change"},
          {"description", "WSP (EN 15595): sudden changes low -> very low -> dry -> low during one brake application"},
          {"duration_s", 23.0},
          {"normal_force_N", 450.0},
          {"roller_speed_rpm", 60.0},
          {"adhesion", {{"dry", de(wsp_low())}, {"wet", de(wsp_very_low())}}},
          {"steps",
           {{{"at_s", 1.0}, {"action", "torque_ramp"}, {"target_Nm", -10.0}, {"rate_Nm_per_s", 20.0},
             {"phase", "low"}},
            {{"at_s", 6.0}, {"action", "set_adhesion"}, {"model", de(wsp_very_low())}, {"phase", "very_low"}},
            {{"at_s", 11.0}, {"action", "set_adhesion"}, {"model", de(plant::profiles::dry())}, {"phase", "dry"}},
            {{"at_s", 16.0}, {"action", "set_adhesion"}, {"model", de(wsp_low())}, {"phase", "low_again"}},
            {{"at_s", 21.0}, {"action", "torque_ramp"}, {"target_Nm", 0.0}, {"rate_Nm_per_s", 20.0},
             {"phase", "release"}}}}};
}

}  // namespace

const std::vector<std::string>& builtin_sequence_names() {
  static const std::vector<std::string> n = {"paper-dry-wet", "paper-sim", "wsp-low", "wsp-very-low",
                                              "wsp-change"};
  return n;
}

Sequence builtin_sequence(std::string_view name) {
  if (name == "paper-dry-wet") return parse_sequence(paper_dry_wet());
  if (name == "paper-sim") return parse_sequence(paper_sim());
  if (name == "wsp-low") return parse_sequence(wsp_low_seq());
  if (name == "wsp-very-low") return parse_sequence(wsp_very_low_seq());
  if (name == "wsp-change") return parse_sequence(wsp_change_seq());
  throw ParamError("sequence", "sequence: unknown built-in '" + std::string(name) +
                                   "' (known: paper-dry-wet, paper-sim, wsp-low, wsp-very-low, wsp-change, or a JSON file)");
}

Sequence load_sequence(std::string_view name_or_path) {
  for (const auto& n : builtin_sequence_names())
    if (n == name_or_path) return builtin_sequence(name_or_path);
  std::ifstream f{std::string(name_or_path)};
  if (!f) {
    throw ParamError("sequence", "sequence: '" + std::string(name_or_path) +
                                     "' is neither a built-in (paper-dry-wet, paper-sim, wsp-low, wsp-very-low, wsp-change) nor a readable file");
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
