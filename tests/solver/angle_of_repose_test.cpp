#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "solver/scenarios/angle_of_repose.hpp"
#include "solver/scenarios/calibration.hpp"
#include "solver/scenarios/calibration_scenarios.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::scenarios;

namespace {
constexpr double kDeg = std::numbers::pi / 180.0;

// A synthetic ledge-test bed: a slope of `angle` from the back wall (x = -0.11) falling towards
// the door, a flat crest near the wall, sphere tops jittered by +-1 mm, and a random interior.
std::vector<SurfaceSphere> wedge(double angleDeg, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> jitter(-0.001, 0.001), u(0.0, 1.0);
  const double r = 0.006, crest = 0.14;
  std::vector<SurfaceSphere> s;
  for (double x = -0.11 + 0.006; x < 0.11; x += 0.012)
    for (double y = -0.054; y <= 0.054; y += 0.012) {
      const double h = std::max(0.0, std::min(crest, crest - std::tan(angleDeg * kDeg) * (x + 0.08)));
      if (h <= 0) continue;
      s.push_back({Vec3(x, y, h - r + jitter(rng)), r});
      for (int k = 0; k < 3; ++k) s.push_back({Vec3(x, y, (h - 3 * r) * u(rng)), r});  // below the surface
    }
  return s;
}

// A synthetic cone heap of slope `angle` (apex 0.12 m) on z = 0 around the origin.
std::vector<SurfaceSphere> cone(double angleDeg, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> jitter(-0.001, 0.001);
  const double r = 0.006, apex = 0.12;
  std::vector<SurfaceSphere> s;
  for (double x = -0.4; x <= 0.4; x += 0.008)
    for (double y = -0.4; y <= 0.4; y += 0.008) {
      const double h = apex - std::tan(angleDeg * kDeg) * std::hypot(x, y);
      if (h <= 0.002) continue;
      s.push_back({Vec3(x, y, h - r + jitter(rng)), r});
    }
  return s;
}
}  // namespace

// Tolerance 0.5 deg: the fit recovers the slope of a synthetic heap of known angle.
TEST(AngleOfRepose, LedgeFitRecoversKnownSlope) {
  std::mt19937_64 rng(11);
  for (double angle : {24.0, 33.0, 41.1, 48.0}) {
    const SlopeFit f = fitSlopeAlongX(wedge(angle, rng), -0.11, 0.11, 0.012, -0.06, 0.06);
    ASSERT_TRUE(f.valid) << angle;
    EXPECT_NEAR(f.angleDeg, angle, 0.5) << angle;
    EXPECT_GE(f.binsUsed, 3);
  }
}

TEST(AngleOfRepose, PileFitRecoversKnownSlopeInEveryDirection) {
  std::mt19937_64 rng(5);
  for (double angle : {20.0, 24.4, 30.0}) {
    const PileAngles p = fitPileAngles(cone(angle, rng), Vec3::Zero(), 5, 0.4, 0.012, 0.02);
    ASSERT_EQ(p.anglesDeg.size(), 5u);
    EXPECT_NEAR(p.meanDeg, angle, 0.5) << angle;
    for (double a : p.anglesDeg) EXPECT_NEAR(a, angle, 1.0);
    EXPECT_LT(p.spreadDeg, 1.0);
  }
}

// Bulk density of a known packing (simple cubic lattice of 5 mm spheres: solid fraction pi/6)
// filling a 0.2 m x 0.1 m cylinder: within 2 %.
TEST(BulkDensity, KnownLatticePackingWithinTwoPercent) {
  SimulationConfig cfg;
  Simulation sim(cfg);
  const double rho = 1389, d = 0.005;
  const MaterialId m = sim.materials().add({"pellet", rho, 1e8, 0.1});
  const double R = 0.1, H = 0.1;
  for (double x = -0.12; x <= 0.12; x += d)
    for (double y = -0.12; y <= 0.12; y += d)
      for (double z = d / 2; z < 0.13; z += d) sim.addSphere(Vec3(x + d / 4, y + d / 3, z), d / 2, m);
  const double expected = rho * std::numbers::pi / 6.0;
  EXPECT_NEAR(bulkDensityOf(sim, R, 0.0, H), expected, 0.02 * expected);
}

TEST(Calibration, RanksPointsInsideBothIntervalsAndPicksLowestRankSum) {
  const ExperimentInterval ledge{39.9, 42.3, 41.1}, lift{23.1, 25.7, 24.4};
  auto point = [](double muS, double muR, double a, double b) {
    CalibrationPoint p;
    p.muS = muS;
    p.muR = muR;
    p.ledgeAngleDeg = a;
    p.liftingCanAngleDeg = b;
    return p;
  };
  // ledge distances to 41.1: 1.1, 0.1, 0.4, -, 0.0 -> ranks 4, 2, 3, -, 1
  // lift distances to 24.4:   0.1, 1.1, 0.05, 0.0, - -> ranks 3, 4, 2, 1, -
  std::vector<CalibrationPoint> pts = {point(0.3, 0.02, 40.0, 24.5), point(0.4, 0.04, 41.0, 25.5),
                                       point(0.4, 0.03, 41.5, 24.35), point(0.5, 0.05, 45.0, 24.4),
                                       point(0.2, 0.00, 41.1, 20.0)};
  const auto best = rankCalibration(pts, ledge, lift);
  ASSERT_TRUE(best.has_value());
  EXPECT_EQ(*pts[4].ledgeRank, 1);
  EXPECT_FALSE(pts[4].liftingCanRank.has_value());
  EXPECT_FALSE(pts[4].withinBoth);
  EXPECT_FALSE(pts[3].ledgeRank.has_value());
  EXPECT_EQ(*pts[3].liftingCanRank, 1);
  EXPECT_FALSE(pts[3].rankSum.has_value());
  EXPECT_EQ(*pts[0].rankSum, 4 + 3);
  EXPECT_EQ(*pts[1].rankSum, 2 + 4);
  EXPECT_EQ(*pts[2].rankSum, 3 + 2);
  EXPECT_EQ(*best, 2u);
}

TEST(Calibration, GridIncludesBothEnds) {
  const auto g = gridValues(0.2, 0.5, 0.05);
  ASSERT_EQ(g.size(), 7u);
  EXPECT_DOUBLE_EQ(g.front(), 0.2);
  EXPECT_DOUBLE_EQ(g.back(), 0.5);
  EXPECT_EQ(gridValues(0, 0.05, 0.01).size(), 6u);
  EXPECT_THROW(gridValues(0.5, 0.2, 0.05), SetupError);
  EXPECT_THROW(gridValues(0.2, 0.5, 0), SetupError);
}
