#pragma once
// Shared helpers for the db tests: deterministic samples and a temp directory per test.
#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <unistd.h>

#include "db/run_store.h"
#include "server/core/sample.h"

namespace matbench::db::test {

//! Sample i of a 1 kHz run: every channel distinct, the simulation-only channels NaN on odd i.
inline core::Sample make_sample(std::size_t i) {
  core::Sample s;
  const double k = static_cast<double>(i);
  s.t = k * 1e-3;
  s.state = 2;
  s.phase = static_cast<double>(i / 1000);
  s.torque_ref = 1000.0 + k * 0.1;
  s.torque_cmd = 999.0 + k * 0.1000001;
  s.torque_est = -1.0 / (k + 3.0);
  s.v_wheel = 10.0 + 1e-7 * k;
  s.v_roller = 9.9 + 1e-7 * k;
  s.v_slip_ref = 0.1;
  s.v_slip = 0.1 + 1.0 / 3.0 * 1e-3 * static_cast<double>(i % 7);
  s.mu_hat = 0.3 + 1e-9 * k;
  if (i % 2 == 0) {
    s.mu_true = 0.31;
    s.mu_peak = 0.35;
    s.v_peak = 0.12;
    s.wetness = 0.5;
  }
  s.slip_active = static_cast<double>(i % 2);
  return s;
}

inline std::vector<core::Sample> make_samples(std::size_t n, std::size_t first = 0) {
  std::vector<core::Sample> v;
  v.reserve(n);
  for (std::size_t i = 0; i < n; ++i) v.push_back(make_sample(first + i));
  return v;
}

//! True when every channel has the same bits (so NaN == NaN).
inline bool bit_equal(const core::Sample& a, const core::Sample& b) {
  for (const auto& c : core::kChannels)
    if (std::bit_cast<std::uint64_t>(a.*(c.member)) != std::bit_cast<std::uint64_t>(b.*(c.member)))
      return false;
  return true;
}

inline RunRecord make_run(const std::string& strategy = "constant",
                          const std::string& status = kStatusQueued) {
  RunRecord r;
  r.strategy = strategy;
  r.status = status;
  r.params = {{"v_slip_ref", 0.1}};
  r.sequence = {{"name", "dry-wet-dry"}, {"steps", nlohmann::json::array()}};
  r.rig = {{"kind", "sim"}};
  r.seed = 0xfedcba9876543210ULL;  // above INT64_MAX: checks the unsigned round trip
  return r;
}

//! A fresh directory under the system temp dir, removed with the object.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("matbench_db_" + std::string(info ? info->name() : "x") + "_" +
             std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace matbench::db::test
