// server/api/sweep_api: a sweep request refused whole with the field named, or expanded into
// its runs in the order and with the names calibrate has always used.
#include <gtest/gtest.h>

#include "server/api/sweep_api.hpp"

namespace {

using namespace pelletdem::server;
namespace v1 = pelletdem::v1;

v1::SubmitSweepRequest grid(double s0, double s1, double ds, double r0, double r1, double dr) {
  v1::SubmitSweepRequest r;
  r.set_kind(v1::SWEEP_KIND_GRID);
  r.mutable_base()->mutable_tumbling_can();
  r.mutable_base()->set_fidelity("quick");
  r.mutable_mu_s()->set_start(s0);
  r.mutable_mu_s()->set_stop(s1);
  r.mutable_mu_s()->set_step(ds);
  r.mutable_mu_r()->set_start(r0);
  r.mutable_mu_r()->set_stop(r1);
  r.mutable_mu_r()->set_step(dr);
  return r;
}

std::string refusal(const v1::SubmitSweepRequest& r, api::SweepLimits limits = {}) {
  try {
    api::planSweep(r, {}, limits);
  } catch (const api::CostLimitError& e) {
    return std::string("RESOURCE_EXHAUSTED ") + e.what();
  } catch (const api::ValidationError& e) {
    return std::string("INVALID_ARGUMENT ") + e.what();
  }
  return "accepted";
}

TEST(SweepApi, BadGridsAndSizesAreRefusedWithTheFieldNamed) {
  EXPECT_EQ(refusal(grid(0.4, 0.3, 0.1, 0.01, 0.01, 0.01)),
            "INVALID_ARGUMENT mu_s is an empty grid: stop 0.3 is below start 0.4");
  EXPECT_EQ(refusal(grid(0.3, 0.4, 0.1, 0.01, 0.02, 0)), "INVALID_ARGUMENT mu_r.step must be > 0, got 0");
  EXPECT_EQ(refusal(grid(-0.1, 0.4, 0.1, 0.01, 0.02, 0.01)), "INVALID_ARGUMENT mu_s.start must be >= 0, got -0.1");
  auto noGrid = grid(0.3, 0.4, 0.1, 0.01, 0.02, 0.01);
  noGrid.clear_mu_r();
  EXPECT_EQ(refusal(noGrid), "INVALID_ARGUMENT mu_r is required (start, stop, step)");
  auto noKind = grid(0.3, 0.4, 0.1, 0.01, 0.02, 0.01);
  noKind.set_kind(v1::SWEEP_KIND_UNSPECIFIED);
  EXPECT_NE(refusal(noKind).find("INVALID_ARGUMENT kind "), std::string::npos);
  api::SweepLimits small;
  small.maxRuns = 3;
  EXPECT_EQ(refusal(grid(0.3, 0.4, 0.1, 0.01, 0.02, 0.01), small),
            "RESOURCE_EXHAUSTED mu_s x mu_r is 2 x 2 points = 4 runs, more than the server's --max-sweep-runs 3");
  auto badBase = grid(0.3, 0.4, 0.1, 0.01, 0.02, 0.01);
  badBase.mutable_base()->mutable_tumbling_can()->set_rpm(-5);
  EXPECT_EQ(refusal(badBase).rfind("INVALID_ARGUMENT base.scenario.tumbling_can.rpm ", 0), 0u) << refusal(badBase);
}

TEST(SweepApi, ACalibrationIsALedgeTestAndALiftingCanPerPointAndReplicate) {
  v1::SubmitSweepRequest r = grid(0.3, 0.4, 0.1, 0.04, 0.04, 0.01);
  r.clear_base();
  r.set_kind(v1::SWEEP_KIND_CALIBRATION);
  r.set_replicates(2);
  const auto plan = api::planSweep(r, {}, {});
  ASSERT_EQ(plan.size(), 8u);
  EXPECT_EQ(plan[0].scenario.name(), "calibrate-ledge-mus0.3-mur0.04-quick-seed0");
  EXPECT_EQ(plan[1].scenario.name(), "calibrate-lifting-can-mus0.3-mur0.04-quick-seed0");
  EXPECT_EQ(plan[2].scenario.name(), "calibrate-ledge-mus0.3-mur0.04-quick-seed1");
  EXPECT_EQ(plan[2].replicate, 1);
  EXPECT_EQ(plan[2].scenario.seed(), plan[0].prepared.spec.seed + 1);
  EXPECT_EQ(plan[4].point, 1u);
  EXPECT_DOUBLE_EQ(plan[4].muS, 0.4);
  EXPECT_TRUE(plan[4].ledge);
  EXPECT_FALSE(plan[5].ledge);
  r.set_replicates(11);
  EXPECT_EQ(refusal(r), "INVALID_ARGUMENT replicates must be in [1, 10], got 11");
}

TEST(SweepApi, AListSweepValidatesEachScenarioWithItsIndex) {
  v1::SubmitSweepRequest r;
  r.set_kind(v1::SWEEP_KIND_LIST);
  EXPECT_EQ(refusal(r), "INVALID_ARGUMENT scenarios is empty: a list sweep needs at least one scenario");
  r.add_scenarios()->mutable_tumbling_can();
  r.add_scenarios()->mutable_tumbling_can()->set_rpm(-5);
  EXPECT_EQ(refusal(r).rfind("INVALID_ARGUMENT scenarios[1].scenario.tumbling_can.rpm ", 0), 0u) << refusal(r);
  r.mutable_scenarios(1)->mutable_tumbling_can()->set_rpm(50);
  EXPECT_EQ(api::planSweep(r, {}, {}).size(), 2u);
  api::SweepLimits one;
  one.maxRuns = 1;
  EXPECT_EQ(refusal(r, one), "RESOURCE_EXHAUSTED scenarios holds 2 runs, more than the server's --max-sweep-runs 1");
}

}  // namespace
