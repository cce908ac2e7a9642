// The load balance's rebalance step (solver/parallel/thread_balance.hpp): where the shares move for
// measured busy times, and that repeated steps reach an even cost for a fixed cost profile.
#include "solver/parallel/thread_balance.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

using pelletdem::solver::rebalancedSplit;

TEST(ThreadBalance, ABusierThreadGivesUpHalfTheWayToTheEvenCost) {
  // thread 0 took 3x thread 1's time on half the spheres each: cost density 6 and 2, the even
  // point is at 1/3; the boundary moves halfway there
  const auto out = rebalancedSplit({0, 0.5, 1}, {3, 1});
  ASSERT_EQ(out.size(), 3u);
  EXPECT_DOUBLE_EQ(out[0], 0);
  EXPECT_DOUBLE_EQ(out[1], 0.5 + 0.5 * (1.0 / 3 - 0.5));
  EXPECT_DOUBLE_EQ(out[2], 1);
  EXPECT_EQ(rebalancedSplit({0, 0.5, 1}, {2, 2}), (std::vector<double>{0, 0.5, 1}));  // balanced
}

TEST(ThreadBalance, BadTimingsOrSizesLeaveTheSharesAlone) {
  const std::vector<double> even{0, 0.5, 1};
  EXPECT_EQ(rebalancedSplit(even, {1, 0}), even);
  EXPECT_EQ(rebalancedSplit(even, {1, std::nan("")}), even);
  EXPECT_EQ(rebalancedSplit(even, {1, 1, 1}), even);
  EXPECT_EQ(rebalancedSplit({0, 1, 1}, {1, 1}), (std::vector<double>{0, 1, 1}));  // an empty share
  EXPECT_EQ(rebalancedSplit({0, 1}, {1}), (std::vector<double>{0, 1}));            // one thread
}

TEST(ThreadBalance, NoShareShrinksBelowAQuarterOfAnEvenOne) {
  const auto out = rebalancedSplit({0, 0.5, 1}, {1e9, 1});
  EXPECT_GE(out[1] - out[0], 0.125 - 1e-15);
  const auto out3 = rebalancedSplit({0, 0.1, 0.2, 1}, {1, 1, 1e9});
  for (int t = 0; t < 3; ++t) EXPECT_GE(out3[t + 1] - out3[t], 0.25 / 3 - 1e-12) << t;
}

TEST(ThreadBalance, RepeatedStepsReachAnEvenCostForAFixedProfile) {
  // a dense heap in the first fifth of the spheres (10x the cost), as a can's bed; each step
  // "measures" the exact cost of each share
  auto cost = [](double a, double b) {  // integral of the density over [a, b]
    auto primitive = [](double x) { return x < 0.2 ? 10 * x : 2 + (x - 0.2); };
    return primitive(b) - primitive(a);
  };
  for (int nt : {2, 3, 4}) {
    std::vector<double> split(nt + 1);
    for (int t = 0; t <= nt; ++t) split[t] = static_cast<double>(t) / nt;
    for (int step = 0; step < 30; ++step) {
      std::vector<double> busy(nt);
      for (int t = 0; t < nt; ++t) busy[t] = cost(split[t], split[t + 1]);
      split = rebalancedSplit(split, busy);
    }
    const double even = cost(0, 1) / nt;
    for (int t = 0; t < nt; ++t) EXPECT_NEAR(cost(split[t], split[t + 1]), even, 0.01 * even) << nt << " threads, share " << t;
  }
}
