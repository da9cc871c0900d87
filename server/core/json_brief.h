#pragma once
// Quoting a bad value back in an error message, safely: at most a short prefix, never a
// recursive dump (a 100,000-deep array in a request used to overflow the stack through
// json::dump() on the way into the message).
#include <nlohmann/json.hpp>

#include <string>

namespace matbench::core {

//! At most `max_chars` characters describing `v`: a number, a boolean or null as JSON, a string
//! quoted and cut with "...", and an array or object by its kind and size (never its contents).
inline std::string brief_json(const nlohmann::json& v, std::size_t max_chars = 40) {
  std::string out;
  if (v.is_array()) {
    out = "an array of " + std::to_string(v.size()) + (v.size() == 1 ? " element" : " elements");
  } else if (v.is_object()) {
    out = "an object of " + std::to_string(v.size()) + (v.size() == 1 ? " field" : " fields");
  } else if (v.is_string()) {
    const auto& s = v.get_ref<const std::string&>();
    // dump() of a string is flat (no recursion) and escapes control characters.
    out = nlohmann::json(s.size() > max_chars ? s.substr(0, max_chars) : s)
              .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    if (s.size() > max_chars) out.insert(out.size() - 1, "...");
  } else {
    out = v.dump();  // a scalar
  }
  return out;
}

}  // namespace matbench::core
