#pragma once
// Stores every run of a comparison (core::compare) in the history with its samples (source
// "comparison"), batched per run, so no comparison run record is left without samples; keeps
// the run ids per entry and seed for the comparison record. Used by `matbench compare --db` and
// REST `POST /comparisons`.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "db/run_store.h"
#include "server/core/compare.h"

namespace matbench::db {

class ComparisonRecorder {
 public:
  //! `store` may be null (nothing stored: the hooks only report progress).
  ComparisonRecorder(RunStore* store, std::size_t entries, std::string pace = "fast")
      : store_(store), ids_(entries), pace_(std::move(pace)) {}

  //! Hooks for core::compare; `progress` (optional) gets (done, total).
  core::CompareHooks hooks(std::function<void(std::size_t, std::size_t)> progress = {});
  //! Run ids per entry, in seed order (after compare() returned).
  const std::vector<std::vector<std::int64_t>>& ids() const { return ids_; }
  //! Writes "run_ids" into each result of compare()'s JSON.
  void annotate(nlohmann::json& result) const;

 private:
  RunStore* store_;
  std::vector<std::vector<std::int64_t>> ids_;
  std::string pace_;
  std::map<std::int64_t, std::shared_ptr<std::vector<core::Sample>>> buffers_;  // filled before the runs start
};

}  // namespace matbench::db
