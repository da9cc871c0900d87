// Constant slip with a slip reference against train speed (the paper's second slip mode, issue
// 14 item 4): interpolation checked against hand-derived values, bad tables refused naming the
// field.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "control/strategies/constant.h"
#include "control/strategies/constant_json.h"

namespace matbench::control {
namespace {

// Knots: 0 m/s -> 1.0, 2 m/s -> 0.6, 6 m/s -> 0.4 m/s.
SlipSpeedTable three_knots() {
  SlipSpeedTable t;
  t.train_speed_mps = {0.0, 2.0, 6.0};
  t.v_slip_ref_mps = {1.0, 0.6, 0.4};
  return t;
}

StrategyInput at_speed(double v_roller) {
  StrategyInput in;
  in.v_roller = v_roller;
  in.v_wheel = v_roller;
  return in;
}

TEST(SlipSpeedTable, InterpolatesLinearlyBetweenKnotsAndHoldsTheEndsBeyondThem) {
  const SlipSpeedTable t = three_knots();
  EXPECT_NEAR(t.at(0.0), 1.0, 1e-12);
  EXPECT_NEAR(t.at(1.0), 0.8, 1e-12);  // halfway 1.0 -> 0.6
  EXPECT_NEAR(t.at(2.0), 0.6, 1e-12);  // on a knot
  EXPECT_NEAR(t.at(3.0), 0.55, 1e-12); // a quarter of 0.6 -> 0.4
  EXPECT_NEAR(t.at(5.0), 0.45, 1e-12); // three quarters
  EXPECT_NEAR(t.at(9.0), 0.4, 1e-12);  // beyond the last knot: held
  EXPECT_NEAR(t.at(-1.0), 0.8, 1e-12); // |v_R|: a roller turning backwards reads its speed
  EXPECT_NEAR(t.at(std::numeric_limits<double>::quiet_NaN()), 1.0, 1e-12);  // never NaN
}

TEST(ConstantSlip, WithASpeedTableFollowsItsTableInsteadOfTheSetPoint) {
  auto cfg = ConstantSlip::Config::table().defaults();  // v_slip_ref = 1.0
  ConstantSlip s(cfg, std::make_shared<const SlipSpeedTable>(three_knots()));
  for (const auto& [v, ref] : {std::pair{0.5, 0.9}, {3.0, 0.55}, {4.0, 0.5}, {8.0, 0.4}}) {
    const StrategyOutput out = s.step(at_speed(v));
    EXPECT_NEAR(out.v_slip_ref, ref, 1e-12) << v;
    EXPECT_NEAR(out.v_wheel_ref, v + ref, 1e-12) << v;
  }
  ConstantSlip plain(cfg);
  EXPECT_NEAR(plain.step(at_speed(3.0)).v_slip_ref, 1.0, 1e-12);
}

std::string field_of(const nlohmann::json& j, std::string* what = nullptr) {
  try {
    parse_slip_speed_table(j);
  } catch (const ParamError& e) {
    if (what) *what = e.what();
    return e.field();
  }
  return "(no error)";
}

TEST(SlipSpeedTableJson, RoundTripsAndRefusesBadTablesNamingTheField) {
  const nlohmann::json good = {{"train_speed_mps", {0.0, 2.0, 6.0}}, {"v_slip_ref_mps", {1.0, 0.6, 0.4}}};
  EXPECT_EQ(to_json(parse_slip_speed_table(good)), good);
  std::string what;
  auto bad = good;
  bad["train_speed_mps"] = {0.0, 2.0, 2.0};
  EXPECT_EQ(field_of(bad, &what), "train_speed_mps[2]");
  EXPECT_NE(what.find("strictly increasing"), std::string::npos) << what;
  bad = good;
  bad["train_speed_mps"] = {-1.0, 2.0, 6.0};
  EXPECT_EQ(field_of(bad), "train_speed_mps[0]");
  bad = good;
  bad["v_slip_ref_mps"] = {1.0, 3.5, 0.4};  // v_slip_ref's maximum is 3 m/s
  EXPECT_EQ(field_of(bad, &what), "v_slip_ref_mps[1]");
  EXPECT_NE(what.find("maximum 3"), std::string::npos) << what;
  bad = good;
  bad["v_slip_ref_mps"] = {1.0, 0.6};
  EXPECT_EQ(field_of(bad), "v_slip_ref_mps");
  bad = good;
  bad["v_slip_ref_mps"] = {1.0, "fast", 0.4};
  EXPECT_EQ(field_of(bad), "v_slip_ref_mps[1]");
  bad = good;
  bad.erase("train_speed_mps");
  EXPECT_EQ(field_of(bad), "train_speed_mps");
  bad = good;
  bad["speed"] = {1};
  EXPECT_EQ(field_of(bad), "speed");
  bad = {{"train_speed_mps", {1.0}}, {"v_slip_ref_mps", {1.0}}};
  EXPECT_EQ(field_of(bad), "train_speed_mps");  // fewer than 2 knots
  bad = {{"train_speed_mps", nlohmann::json::array()}, {"v_slip_ref_mps", nlohmann::json::array()}};
  for (int i = 0; i < 65; ++i) {
    bad["train_speed_mps"].push_back(i);
    bad["v_slip_ref_mps"].push_back(0.5);
  }
  EXPECT_EQ(field_of(bad, &what), "train_speed_mps");  // the size cap, 64
  EXPECT_NE(what.find("64"), std::string::npos) << what;
}

TEST(SlipSpeedTable, ANonFiniteKnotIsRefusedByTheStrategy) {
  SlipSpeedTable t = three_knots();
  t.v_slip_ref_mps[2] = std::numeric_limits<double>::infinity();
  try {
    ConstantSlip s(ConstantSlip::Config::table().defaults(), std::make_shared<const SlipSpeedTable>(t));
    FAIL() << "accepted an infinite slip reference";
  } catch (const ParamError& e) {
    EXPECT_EQ(e.field(), "v_slip_ref_mps[2]");
  }
}

}  // namespace
}  // namespace matbench::control
