#pragma once
// On-disk layout of a sample chunk: n samples, each kChannelCount IEEE-754 float64 in
// little-endian byte order, in core::kChannels order. Bit-exact (NaN payloads included), which a
// REAL column is not: SQLite stores NaN as NULL.
#include <bit>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "server/core/sample.h"

namespace matbench::db::codec {

inline constexpr std::size_t kSampleBytes = core::kChannelCount * sizeof(double);

inline void put_f64(unsigned char* p, double v) {
  auto u = std::bit_cast<std::uint64_t>(v);
  if constexpr (std::endian::native == std::endian::little) {
    std::memcpy(p, &u, 8);
  } else {
    for (int b = 0; b < 8; ++b) p[b] = static_cast<unsigned char>(u >> (8 * b));
  }
}

inline double get_f64(const unsigned char* p) {
  std::uint64_t u = 0;
  if constexpr (std::endian::native == std::endian::little) {
    std::memcpy(&u, p, 8);
  } else {
    for (int b = 0; b < 8; ++b) u |= static_cast<std::uint64_t>(p[b]) << (8 * b);
  }
  return std::bit_cast<double>(u);
}

//! Replaces `out` with the encoding of `samples`.
inline void encode(std::span<const core::Sample> samples, std::vector<unsigned char>& out) {
  out.resize(samples.size() * kSampleBytes);
  unsigned char* p = out.data();
  for (const core::Sample& s : samples)
    for (const core::Channel& c : core::kChannels) {
      put_f64(p, s.*(c.member));
      p += 8;
    }
}

//! Decodes sample `i` of a chunk (caller checks the bounds).
inline core::Sample decode(const unsigned char* chunk, std::size_t i) {
  core::Sample s;
  const unsigned char* p = chunk + i * kSampleBytes;
  for (const core::Channel& c : core::kChannels) {
    s.*(c.member) = get_f64(p);
    p += 8;
  }
  return s;
}

}  // namespace matbench::db::codec
