#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "solver/force_statistics.hpp"

using namespace pelletdem::solver;

// Batch-means 95 % CI of an autocorrelated AR(1) series (phi = 0.9, i.e. an integrated
// autocorrelation time of ~19 samples) covers the true mean at about the nominal rate.
// Tolerance: coverage in [0.90, 0.98] over 400 independent series (binomial sd ~1.1 %). A naive
// i.i.d. CI would cover only ~40 % here, so the test fails if batching is broken.
TEST(BatchMeans, CoversTrueMeanOfAutocorrelatedSeriesAtNominalRate) {
  std::mt19937_64 rng(12345);
  std::normal_distribution<double> noise(0.0, 1.0);
  const double trueMean = 3.0, phi = 0.9;
  int covered = 0, naiveCovered = 0;
  const int trials = 400;
  for (int t = 0; t < trials; ++t) {
    std::vector<double> x(2000);
    double e = noise(rng) / std::sqrt(1 - phi * phi);
    for (auto& v : x) {
      e = phi * e + noise(rng);
      v = trueMean + e;
    }
    const MeanWithCi ci = batchMeans(x, 20);
    EXPECT_EQ(ci.batches, 20);
    if (ci.low <= trueMean && trueMean <= ci.high) ++covered;
    double m = 0, var = 0;
    for (double v : x) m += v;
    m /= x.size();
    for (double v : x) var += (v - m) * (v - m);
    var /= (x.size() - 1);
    if (std::abs(m - trueMean) <= 1.96 * std::sqrt(var / x.size())) ++naiveCovered;
  }
  const double coverage = static_cast<double>(covered) / trials;
  EXPECT_GE(coverage, 0.90);
  EXPECT_LE(coverage, 0.98);
  EXPECT_LT(static_cast<double>(naiveCovered) / trials, 0.7);  // the problem batching solves
}

TEST(BatchMeans, ShortSeriesUseFewerBatchesAndConstantSeriesHasZeroWidth) {
  std::vector<double> c(30, 2.5);
  const MeanWithCi ci = batchMeans(c);
  EXPECT_EQ(ci.batches, 10);
  EXPECT_DOUBLE_EQ(ci.mean, 2.5);
  EXPECT_DOUBLE_EQ(ci.low, 2.5);
  EXPECT_DOUBLE_EQ(ci.high, 2.5);
  EXPECT_EQ(batchMeans({}).batches, 0);
}

TEST(StudentT, KnownQuantiles) {
  EXPECT_NEAR(studentT975(9), 2.262, 1e-3);
  EXPECT_NEAR(studentT975(19), 2.093, 1e-3);
  EXPECT_NEAR(studentT975(100), 1.984, 2e-3);
}

// ---------------------------------------------------------------------------------------------
// The sample's statistics on hand-built worlds (PHYSICS.md section 8), measured by the solver
// from its own contacts: a layer at rest, a pellet in flight, the tangential vector sum, zones.
#include "solver/scenarios/chutes.hpp"
#include "solver/simulation.hpp"

namespace {

constexpr double kR = 0.006;  // m

struct World {
  Simulation sim;
  MaterialId pellet = 0, steel = 0;
  explicit World(SimulationConfig c) : sim(c) {
    pellet = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    steel = sim.materials().add({"steel", 7800, 7e10, 0.3});
    const Interaction in{0.5, 0.4, 0.04};
    sim.materials().setInteraction(pellet, pellet, in);
    sim.materials().setInteraction(pellet, steel, in);
    sim.materials().setInteraction(steel, steel, in);
  }
};

SimulationConfig boxConfig(Vec3 lo, Vec3 hi, Vec3 gravity = Vec3(0, 0, -9.81)) {
  SimulationConfig c;
  c.timeStep = 1e-5;
  c.domainMin = lo;
  c.domainMax = hi;
  c.gravity = gravity;
  return c;
}

TriangleMesh square(double h, double z = 0) {
  TriangleMesh m;
  m.addQuad(Vec3(-h, -h, z), Vec3(h, -h, z), Vec3(h, h, z), Vec3(-h, h, z));
  return m;
}

// one sample of run(): the step that reaches it keeps the contacts' tangential vectors
ForceSample sampleAfter(Simulation& sim, double seconds, const ZoneRules* zones = nullptr) {
  struct Last : StepObserver {
    const ZoneRules* zones;
    ForceSample s;
    void onSample(const Simulation& x) override { s = measureForces(x, Region{}, zones); }
  } last;
  last.zones = zones;
  sim.run(sim.time() + seconds, seconds, &last);
  return last.s;
}

}  // namespace

// A layer of 3-sphere pellets lying apart on a floor, settled: every pellet's compressive force
// (the sum of its contacts' normal force magnitudes) is its weight, so the domain and the
// touching means are the weight and all of them touch; a pellet in flight adds a zero to the
// domain mean and is absent from the touching one.
TEST(ForceSampleStatistics, LayerAtRestCarriesItsWeightAndAPelletInFlightCountsZero) {
  World w(boxConfig(Vec3(-0.2, -0.2, -0.02), Vec3(0.2, 0.2, 0.5)));
  w.sim.addWall("floor", square(0.3), w.steel);
  const TemplateId t = w.sim.addClumpTemplate(
      ClumpTemplate::fromSpheres("simple", {{Vec3(-0.005, 0, 0), kR}, {Vec3::Zero(), kR}, {Vec3(0.005, 0, 0), kR}}, 1389));
  const double mass = w.sim.clumpTemplate(t).mass;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      w.sim.addClump(t, Vec3(-0.06 + 0.06 * i, -0.06 + 0.06 * j, kR - 1e-5), Quat::Identity(), w.pellet);
  w.sim.run(0.6, 0, nullptr);  // settled (restitution 0.5: the ringing dies within ~0.1 s)
  const double weight = mass * 9.81;
  const ForceSample rest = sampleAfter(w.sim, 0.01);
  std::printf("[layer] weight %.9g N, domain %.9g N, touching %.9g N\n", weight, rest.domainMeanNormalForce,
              rest.touchingMeanNormalForce);
  EXPECT_EQ(rest.domainParticles, 9u);
  EXPECT_NEAR(rest.domainMeanNormalForce / weight, 1.0, 1e-6);
  EXPECT_NEAR(rest.touchingMeanNormalForce / weight, 1.0, 1e-6);
  EXPECT_EQ(rest.touchingFraction, 1.0);
  EXPECT_NEAR(rest.meanNormalForce / weight, 1.0, 1e-6);  // the default region is the domain

  w.sim.addClump(t, Vec3(0, 0, 0.4), Quat::Identity(), w.pellet);  // far above: in flight
  const ForceSample flying = sampleAfter(w.sim, 0.01);
  EXPECT_EQ(flying.domainParticles, 10u);
  EXPECT_NEAR(flying.domainMeanNormalForce / weight, 0.9, 1e-6);
  EXPECT_NEAR(flying.touchingMeanNormalForce / weight, 1.0, 1e-6);
  EXPECT_DOUBLE_EQ(flying.touchingFraction, 0.9);
}

// A sphere between two walls whose surfaces move along z: in opposite directions, their
// tangential forces on it oppose (vector sum ~0, sum of magnitudes 2 |Ft|); in the same
// direction they add (vector sum = sum of magnitudes). The sample's vector statistic follows.
TEST(ForceSampleStatistics, OpposedTangentialContactsCancelInTheVectorSum) {
  for (const double sense : {-1.0, 1.0}) {
    World w(boxConfig(Vec3(-0.05, -0.05, -0.05), Vec3(0.05, 0.05, 0.05), Vec3::Zero()));
    auto side = [&](double x) {
      TriangleMesh m;
      m.addQuad(Vec3(x, -0.04, -0.04), Vec3(x, 0.04, -0.04), Vec3(x, 0.04, 0.04), Vec3(x, -0.04, 0.04));
      return m;
    };
    WallMotion up, other;
    up.surfaceVelocity = Vec3(0, 0, 0.1);
    other.surfaceVelocity = Vec3(0, 0, 0.1 * sense);
    w.sim.addWall("left", side(-kR + 2e-5), w.steel, up);
    w.sim.addWall("right", side(kR - 2e-5), w.steel, other);
    w.sim.addSphere(Vec3::Zero(), kR, w.pellet);
    const ForceSample s = sampleAfter(w.sim, 2e-4);
    std::printf("[vector sum] walls %s: sum |Ft| %.6g N, |sum Ft| %.6g N, mobilisation %.4f, Fn %.6g N\n",
                sense < 0 ? "opposed" : "same sense", s.domainMeanTangentialForce, s.tangentialVectorMean,
                s.mobilisationMean, s.domainMeanNormalForce);
    ASSERT_GT(s.domainMeanTangentialForce, 0.0);
    if (sense < 0) {
      EXPECT_LT(s.tangentialVectorMean, 1e-9 * s.domainMeanTangentialForce) << "opposed";
    } else {
      EXPECT_NEAR(s.tangentialVectorMean / s.domainMeanTangentialForce, 1.0, 1e-9) << "same sense";
    }
    EXPECT_GT(s.mobilisationMean, 0.0);
    EXPECT_LE(s.mobilisationMean, 1.0 + 1e-9);
  }
}

// Zones of a sloped chute on a hand-built state: a pellet on the feed belt, one in flight, one
// on the plate and one resting on that one (the chute's through the contact network), one on
// the receiving belt in the landing zone and one past it.
TEST(ForceSampleStatistics, ChuteZonesFromWhatAPelletTouchesAndWhereItIs) {
  using namespace pelletdem::solver::scenarios;
  ChuteSpec c;
  c.type = ChuteType::Sloped;
  c.beltWidth = 0.2;
  c.receivingLength = 10;
  const auto parts = transferParts(c);
  const ChuteLayout layout = chuteLayout(c);
  World w(boxConfig(Vec3(-3, -1, -0.5), Vec3(11, 1, 6), Vec3::Zero()));
  for (const auto& p : parts) w.sim.addWall(p.name, p.mesh, w.steel);
  const ZoneRules zones = chuteZones(c, parts);
  // the plate: from its top (layout) down at 45 deg; a point on it and its upward normal
  // (the profile is listed bottom-up: the plate's end, its tangent point, the lead-in's start)
  const Eigen::Vector2d top = layout.surfaces.front().profile[1], bottom = layout.surfaces.front().profile[0];
  const Eigen::Vector2d mid = 0.5 * (top + bottom), along = (bottom - top).normalized();
  const Vec3 onPlate(mid.x(), 0, mid.y()), up(-along.y(), 0, along.x());  // (sin 45, 0, cos 45)
  const double touch = kR - 1e-5;
  w.sim.addSphere(Vec3(-0.5, 0, c.dropHeight + touch), kR, w.pellet);                 // feed belt
  w.sim.addSphere(Vec3(1.0, 0, 2.0), kR, w.pellet);                                   // in flight
  w.sim.addSphere(onPlate + touch * up, kR, w.pellet);                                // on the plate
  w.sim.addSphere(onPlate + (3 * kR - 2e-5) * up, kR, w.pellet);                      // on that one
  w.sim.addSphere(Vec3(layout.landingEnd - 0.5, 0, touch), kR, w.pellet);             // landing
  w.sim.addSphere(Vec3(layout.landingEnd + 0.5, 0, touch), kR, w.pellet);             // receiving belt
  w.sim.step();
  const ForceSample s = measureForces(w.sim, Region{}, &zones);
  const std::vector<std::string>& names = chuteZoneNames();
  ASSERT_EQ(names.size(), 5u);
  const std::uint32_t expected[] = {1, 1, 2, 1, 1};  // feed_belt, free_fall, chute, landing, receiving_belt
  for (int z = 0; z < 5; ++z) EXPECT_EQ(s.zonePellets[z], expected[z]) << names[z];
  EXPECT_EQ(s.zoneMeanNormalForce[1], 0.0);  // in flight: no load
  EXPECT_GT(s.zoneMeanNormalForce[2], 0.0);
}
