#include "server/core/criteria.h"

namespace matbench::core {

using nlohmann::json;

namespace {
// Severity order: fail > not_measured > pass.
int rank(const std::string& v) { return v == "fail" ? 2 : v == "not_measured" ? 1 : 0; }
const char* name_of(int r) { return r == 2 ? "fail" : r == 1 ? "not_measured" : "pass"; }
}  // namespace

std::string apply_criteria(const Sequence& seq, json& phases, bool completed) {
  if (!phases.is_array()) phases = json::array();
  bool any = false;
  int overall = 0;
  for (const Phase& ph : seq.phases()) {
    json* obj = nullptr;
    for (auto& p : phases)
      if (p.is_object() && p.value("name", "") == ph.name) obj = &p;
    if (!obj) {
      if (ph.criteria.empty()) continue;
      phases.push_back({{"name", ph.name}});
      obj = &phases.back();
    }
    json cs = json::array();
    int worst = 0;
    for (const Criterion& c : ph.criteria) {
      json cj = {{"metric", c.metric}};
      if (c.min) cj["min"] = *c.min;
      if (c.max) cj["max"] = *c.max;
      const json& v = obj->contains(c.metric) ? (*obj)[c.metric] : json();
      int r = 1;
      if (v.is_number()) {
        const double x = v.get<double>();
        r = (c.min && x < *c.min) || (c.max && x > *c.max) ? 2 : 0;
        cj["value"] = x;
      } else {
        cj["value"] = nullptr;
      }
      cj["verdict"] = name_of(r);
      worst = std::max(worst, r);
      cs.push_back(std::move(cj));
    }
    (*obj)["criteria"] = cs;
    (*obj)["verdict"] = ph.criteria.empty() ? json(nullptr) : json(name_of(worst));
    if (!ph.criteria.empty()) {
      any = true;
      overall = std::max(overall, worst);
    }
  }
  if (!any) return "";
  if (!completed) overall = std::max(overall, 1);
  return name_of(overall);
}

}  // namespace matbench::core
