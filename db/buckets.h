#pragma once
// Min/max buckets of a stored run for plotting: GET /api/v1/runs/{id}/samples?points=N.
// The range [from, to] is cut into `points` equal time buckets; each non-empty bucket reports,
// per channel, the min and max of its samples (so a one-sample spike survives decimation) and
// its sample count. When the range holds no more than 2·points samples there is nothing to
// decimate and every sample comes back as its own bucket (min = max, "full": true): zooming in
// far enough gives full resolution.
#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>

#include "db/run_store.h"

namespace matbench::db {

struct BucketQuery {
  std::optional<double> from;  //!< [s] start of the range; default: the run's first sample
  std::optional<double> to;    //!< [s] end of the range; default: the run's last sample
  int points = 1000;           //!< [-] number of buckets, in [1, kMaxBucketPoints]
};

inline constexpr int kMaxBucketPoints = 20000;

//! {"run", "from", "to", "points", "full", "samples" (in range), "bucket_s",
//!  "channels": [{"name", "unit"}...], "n": [samples per bucket],
//!  "min": [[channel c over buckets]...], "max": [[...]...]} (channel 0 is t: its min is the
//! bucket's first sample time, its max the last). NaN is null. Throws RunNotFound, and
//! std::invalid_argument naming the field for points outside [1, kMaxBucketPoints] or to < from.
nlohmann::json sample_buckets(const RunStore& store, std::int64_t id, const BucketQuery& q);

}  // namespace matbench::db
