#include "db/buckets.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/core/sample.h"

namespace matbench::db {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

nlohmann::json sample_buckets(const RunStore& store, std::int64_t id, const BucketQuery& q) {
  if (q.points < 1 || q.points > kMaxBucketPoints)
    throw std::invalid_argument("points must be an integer in [1, " + std::to_string(kMaxBucketPoints) +
                                "] (got " + std::to_string(q.points) + ")");
  if (q.from && q.to && *q.to < *q.from)
    throw std::invalid_argument("to must not be below from (from = " + std::to_string(*q.from) +
                                " s, to = " + std::to_string(*q.to) + " s)");
  // Pass 1: the range actually covered and how many samples it holds.
  SampleRange range;
  if (q.from) range.from = *q.from;
  if (q.to) range.to = *q.to;
  double t_lo = kInf, t_hi = -kInf;
  std::size_t count = 0;
  store.for_each_sample(id, range, [&](const core::Sample& s) {
    if (s.t < range.from || s.t > range.to) return true;
    t_lo = std::min(t_lo, s.t);
    t_hi = std::max(t_hi, s.t);
    ++count;
    return true;
  });
  const double from = q.from ? *q.from : (count ? t_lo : 0.0);
  const double to = q.to ? *q.to : (count ? t_hi : 0.0);
  const bool full = count <= 2 * static_cast<std::size_t>(q.points);
  const std::size_t nb = full ? count : static_cast<std::size_t>(q.points);
  const double width = to > from ? (to - from) / static_cast<double>(q.points) : 0.0;

  constexpr std::size_t C = core::kChannelCount;
  std::vector<std::array<double, C>> mn(nb), mx(nb);
  std::vector<std::size_t> n(nb, 0);
  std::size_t i = 0;
  if (nb) {
    store.for_each_sample(id, range, [&](const core::Sample& s) {
      if (s.t < range.from || s.t > range.to) return true;
      std::size_t k = i++;
      if (!full) {
        const double x = width > 0 ? std::floor((s.t - from) / width) : 0.0;
        k = static_cast<std::size_t>(std::clamp(x, 0.0, static_cast<double>(nb - 1)));
      }
      if (k >= nb) return false;  // samples appended after pass 1 (a run still recording)
      for (std::size_t c = 0; c < C; ++c) {
        const double v = s.*core::kChannels[c].member;
        if (n[k] == 0) {
          mn[k][c] = mx[k][c] = v;
        } else if (std::isfinite(v)) {
          // NaN never wins a comparison: a finite value replaces a NaN seen first.
          if (!(v >= mn[k][c])) mn[k][c] = v;
          if (!(v <= mx[k][c])) mx[k][c] = v;
        }
      }
      mx[k][0] = s.t;  // t: first sample time in min, last in max (samples come in time order)
      ++n[k];
      return true;
    });
  }
  nlohmann::json channels = nlohmann::json::array();
  for (const auto& ch : core::kChannels)
    channels.push_back({{"name", std::string(ch.name)}, {"unit", std::string(ch.unit)}});
  nlohmann::json jmin = nlohmann::json::array(), jmax = nlohmann::json::array();
  nlohmann::json jn = nlohmann::json::array();
  for (std::size_t k = 0; k < nb; ++k)
    if (n[k]) jn.push_back(n[k]);
  for (std::size_t c = 0; c < C; ++c) {
    nlohmann::json a = nlohmann::json::array(), b = nlohmann::json::array();
    for (std::size_t k = 0; k < nb; ++k) {
      if (!n[k]) continue;  // empty buckets (gaps in time) are left out
      a.push_back(std::isfinite(mn[k][c]) ? nlohmann::json(mn[k][c]) : nlohmann::json(nullptr));
      b.push_back(std::isfinite(mx[k][c]) ? nlohmann::json(mx[k][c]) : nlohmann::json(nullptr));
    }
    jmin.push_back(std::move(a));
    jmax.push_back(std::move(b));
  }
  return {{"run", id},           {"from", from},         {"to", to},
          {"points", q.points},  {"full", full},         {"samples", count},
          {"bucket_s", full ? 0.0 : width}, {"channels", std::move(channels)},
          {"n", std::move(jn)},  {"min", std::move(jmin)}, {"max", std::move(jmax)}};
}

}  // namespace matbench::db
