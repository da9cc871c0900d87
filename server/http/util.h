#pragma once
// Small HTTP helpers with no Beast dependency: percent-decoding, query strings, JSON error
// bodies, and the static-file path check.
#include <nlohmann/json.hpp>

#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace matbench::http {

//! Percent-decodes (and '+' -> ' ' when `plus_is_space`); nullopt on a malformed escape or a
//! decoded NUL byte.
std::optional<std::string> percent_decode(std::string_view s, bool plus_is_space = false);

//! Splits "a=1&b=2" into a map (later keys win); nullopt when an escape is malformed.
std::optional<std::map<std::string, std::string>> parse_query(std::string_view q);

//! Splits a request target into path and query (without '?').
void split_target(std::string_view target, std::string_view& path, std::string_view& query);

//! The relative file path for a static request path ("/" -> "index.html"), or nullopt when the
//! decoded path could escape the web root: a ".." or "." segment, a backslash, a NUL byte, a
//! malformed escape, or a path that is not absolute.
std::optional<std::string> static_relative_path(std::string_view raw_path);

//! {"error": message, "field": field}
std::string error_body(std::string_view message, std::string_view field);

//! Content type by file extension.
std::string_view mime_type(std::string_view path);

}  // namespace matbench::http
