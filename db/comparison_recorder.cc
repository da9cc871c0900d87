#include "db/comparison_recorder.h"

#include "server/core/criteria.h"

namespace matbench::db {

using nlohmann::json;

namespace {
constexpr std::size_t kBatch = 4096;  // samples per append (~4 s of a run)

std::string status_of(core::RunState s) {
  switch (s) {
    case core::RunState::completed: return kStatusCompleted;
    case core::RunState::aborted: return kStatusAborted;
    default: return kStatusFaulted;
  }
}
}  // namespace

core::CompareHooks ComparisonRecorder::hooks(std::function<void(std::size_t, std::size_t)> progress) {
  core::CompareHooks h;
  h.on_progress = std::move(progress);
  if (!store_) return h;
  h.on_start = [this](std::size_t e, int, const core::RunConfig& c) -> std::function<void(const core::Sample&)> {
    RunRecord r;
    const json j = core::to_json(c);
    r.strategy = c.strategy;
    r.params = j["params"];
    r.sequence = j["sequence"];
    r.rig = j["rig"];
    r.pace = pace_;
    r.seed = c.seed;
    r.status = kStatusRunning;
    r.source = "comparison";
    const auto id = store_->create_run(r);
    ids_[e].push_back(id);
    auto buf = std::make_shared<std::vector<core::Sample>>();
    buffers_[id] = buf;
    return [this, id, buf](const core::Sample& s) {
      if (buf->capacity() < kBatch) buf->reserve(kBatch);
      buf->push_back(s);
      if (buf->size() >= kBatch) {
        store_->append_samples(id, *buf);
        buf->clear();
      }
    };
  };
  h.on_end = [this](std::size_t e, int k, const core::RunConfig& c, const core::RunResult& r) {
    const auto id = ids_[e][static_cast<std::size_t>(k)];
    auto& buf = *buffers_.at(id);
    store_->append_samples(id, buf);
    std::vector<core::Sample>().swap(buf);
    json ph = json::array();
    for (const auto& m : r.phases) ph.push_back(core::to_json(m));
    const std::string verdict = core::apply_criteria(c.sequence, ph, r.state == core::RunState::completed);
    store_->finish_run(id, status_of(r.state), r.alarm == core::Alarm::none ? "" : core::alarm_name(r.alarm), ph,
                       verdict);
  };
  return h;
}

void ComparisonRecorder::annotate(json& result) const {
  if (!store_) {
    result["summary_only"] = true;  // no run records: the table is all there is
    return;
  }
  result["summary_only"] = false;
  for (std::size_t e = 0; e < result["results"].size() && e < ids_.size(); ++e)
    result["results"][e]["run_ids"] = ids_[e];
}

}  // namespace matbench::db
