// Min/max buckets of a stored run (db/buckets.h), the data behind the console's stored-run plots.
#include <gtest/gtest.h>

#include <cmath>

#include "db/buckets.h"
#include "tests/db/test_util.h"

namespace matbench::db {
namespace {

using test::make_run;
using test::make_samples;

// 10 000 samples of test::make_sample: t = i ms, torque_ref = 1000 + 0.1·i,
// v_slip = 0.1 + (i mod 7)/3 ms, mu_true 0.31 on even i and NaN on odd i.
class Buckets : public ::testing::Test {
 protected:
  void SetUp() override {
    id_ = store_.create_run(make_run("constant", kStatusCompleted));
    store_.append_samples(id_, make_samples(10000));
  }
  static int ch(std::string_view name) {
    for (std::size_t c = 0; c < core::kChannelCount; ++c)
      if (core::kChannels[c].name == name) return static_cast<int>(c);
    return -1;
  }
  RunStore store_{":memory:"};
  std::int64_t id_ = 0;
};

TEST_F(Buckets, TenOneSecondBucketsCarryTheMinAndMaxOfTheirThousandSamples) {
  const auto j = sample_buckets(store_, id_, {0.0, 10.0, 10});
  EXPECT_FALSE(j["full"].get<bool>());
  EXPECT_EQ(j["samples"].get<int>(), 10000);
  EXPECT_DOUBLE_EQ(j["bucket_s"].get<double>(), 1.0);
  ASSERT_EQ(j["n"].size(), 10u);
  ASSERT_EQ(j["channels"].size(), core::kChannelCount);
  const int tq = ch("torque_ref"), vs = ch("v_slip"), mt = ch("mu_true");
  for (int k = 0; k < 10; ++k) {
    EXPECT_EQ(j["n"][k].get<int>(), 1000) << "bucket " << k;
    // t: first and last sample time of the bucket, 1 ms apart from the neighbours'.
    EXPECT_NEAR(j["min"][0][k].get<double>(), k, 1e-9);
    EXPECT_NEAR(j["max"][0][k].get<double>(), k + 0.999, 1e-9);
    EXPECT_NEAR(j["min"][tq][k].get<double>(), 1000.0 + 100.0 * k, 1e-9);
    EXPECT_NEAR(j["max"][tq][k].get<double>(), 1000.0 + 100.0 * k + 99.9, 1e-9);
    EXPECT_NEAR(j["min"][vs][k].get<double>(), 0.1, 1e-12);
    EXPECT_NEAR(j["max"][vs][k].get<double>(), 0.1 + 6.0 / 3.0 * 1e-3, 1e-12);
    // NaN on every odd sample does not hide the finite values of the even ones.
    EXPECT_DOUBLE_EQ(j["min"][mt][k].get<double>(), 0.31);
    EXPECT_DOUBLE_EQ(j["max"][mt][k].get<double>(), 0.31);
  }
}

TEST_F(Buckets, AOneSampleSpikeSurvivesDecimation) {
  core::Sample spike = test::make_sample(10000);
  spike.torque_ref = 1e6;
  store_.append_samples(id_, std::span<const core::Sample>(&spike, 1));
  const auto j = sample_buckets(store_, id_, {0.0, 10.0, 10});
  const int tq = ch("torque_ref");
  // t = 10.000 s is the end of the range: it falls into the last bucket, which now has 1001.
  EXPECT_EQ(j["n"][9].get<int>(), 1001);
  EXPECT_DOUBLE_EQ(j["max"][tq][9].get<double>(), 1e6);
  EXPECT_NEAR(j["max"][tq][8].get<double>(), 1000.0 + 899.9, 1e-9);
}

TEST_F(Buckets, ANarrowRangeComesBackAtFullResolution) {
  // 0.9995 … 1.0105 s holds samples 1000…1010: 11 ≤ 2·10, so each is its own bucket.
  const auto j = sample_buckets(store_, id_, {0.9995, 1.0105, 10});
  EXPECT_TRUE(j["full"].get<bool>());
  EXPECT_EQ(j["samples"].get<int>(), 11);
  ASSERT_EQ(j["n"].size(), 11u);
  const int tq = ch("torque_ref"), mt = ch("mu_true");
  for (int k = 0; k < 11; ++k) {
    EXPECT_EQ(j["n"][k].get<int>(), 1);
    EXPECT_NEAR(j["min"][0][k].get<double>(), (1000 + k) * 1e-3, 1e-12);
    EXPECT_EQ(j["min"][tq][k], j["max"][tq][k]);
    EXPECT_NEAR(j["min"][tq][k].get<double>(), 1000.0 + 0.1 * (1000 + k), 1e-9);
    // odd samples have no true μ: null in JSON, not a number
    EXPECT_EQ(j["min"][mt][k].is_null(), k % 2 == 1) << "sample " << 1000 + k;
  }
}

TEST_F(Buckets, WithoutARangeTheRunsOwnFirstAndLastSampleAreUsed) {
  const auto j = sample_buckets(store_, id_, {std::nullopt, std::nullopt, 5});
  EXPECT_DOUBLE_EQ(j["from"].get<double>(), 0.0);
  EXPECT_NEAR(j["to"].get<double>(), 9.999, 1e-12);
  int total = 0;
  for (const auto& n : j["n"]) total += n.get<int>();
  EXPECT_EQ(total, 10000);
}

TEST_F(Buckets, BadQueriesAreRefusedNamingTheValueAndTheLimit) {
  try {
    sample_buckets(store_, id_, {0.0, 1.0, 0});
    FAIL() << "points = 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "points must be an integer in [1, 20000] (got 0)");
  }
  EXPECT_THROW(sample_buckets(store_, id_, {0.0, 1.0, kMaxBucketPoints + 1}), std::invalid_argument);
  EXPECT_THROW(sample_buckets(store_, id_, {2.0, 1.0, 10}), std::invalid_argument);
  EXPECT_THROW(sample_buckets(store_, id_ + 99, {0.0, 1.0, 10}), RunNotFound);
}

}  // namespace
}  // namespace matbench::db
