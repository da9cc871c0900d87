#pragma once
// Shared by the harnesses: bytes -> JSON the way the server parses a request body (depth-limited,
// so that what the REST layer accepts is what is fuzzed further down).
#include <nlohmann/json.hpp>

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

namespace matbench::fuzz {

inline std::optional<nlohmann::json> parse_bounded(const std::uint8_t* data, std::size_t size) {
  struct TooDeep {};
  try {
    auto j = nlohmann::json::parse(
        data, data + size,
        [](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
          if (depth > 32) throw TooDeep{};
          return true;
        },
        false);
    if (j.is_discarded()) return std::nullopt;
    return j;
  } catch (const TooDeep&) {
    return std::nullopt;
  }
}

}  // namespace matbench::fuzz
