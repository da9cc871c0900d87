#include "server/analysis/test_record.h"

#include "control/params.h"

namespace matbench::analysis {

using nlohmann::json;

namespace {
std::string checked_string(const json& v, const std::string& field, std::size_t max_len, bool allow_empty) {
  if (!v.is_string()) throw ParamError(field, field + " must be a string, got " + v.dump());
  std::string s = v.get<std::string>();
  if (s.size() > max_len)
    throw ParamError(field, field + " is " + std::to_string(s.size()) + " characters long, at most " +
                                std::to_string(max_len) + " are allowed");
  if (!allow_empty && s.empty()) throw ParamError(field, field + " must not be empty");
  for (unsigned char ch : s)
    if (ch < 0x20 && ch != '\n' && ch != '\t' && ch != '\r')
      throw ParamError(field, field + " contains a control character");
  return s;
}
}  // namespace

std::string checked_notes(const json& v) { return checked_string(v, "notes", kMaxNotesLength, true); }

void apply_test_record(const json& j, db::RunRecord& r) {
  if (!j.is_object()) return;
  if (j.contains("specimen")) r.specimen = checked_string(j["specimen"], "specimen", kMaxIdLength, true);
  if (j.contains("operator")) r.operator_name = checked_string(j["operator"], "operator", kMaxIdLength, true);
  if (j.contains("notes")) r.notes = checked_notes(j["notes"]);
  if (j.contains("tags")) {
    const json& t = j["tags"];
    if (!t.is_array()) throw ParamError("tags", "tags must be an array of strings, got " + t.dump());
    if (t.size() > kMaxTags)
      throw ParamError("tags", "tags has " + std::to_string(t.size()) + " entries, at most " +
                                   std::to_string(kMaxTags) + " are allowed");
    json out = json::array();
    for (std::size_t i = 0; i < t.size(); ++i)
      out.push_back(checked_string(t[i], "tags[" + std::to_string(i) + "]", kMaxIdLength, false));
    r.tags = out;
  }
}

}  // namespace matbench::analysis
