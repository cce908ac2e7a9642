// The benchmark cases mirror the LIGGGHTS baseline (shared/bench/): geometry, fill, pour
// schedule and the constants of run-baseline.sh.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "solver/bench_cases.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::bench;

namespace {

void expectNoOverlapInside(const Simulation& sim, const Vec3& lo, const Vec3& hi) {
  const auto& x = sim.spheres().position;
  const auto& r = sim.spheres().radius;
  for (std::size_t i = 0; i < x.size(); ++i) {
    for (int d = 0; d < 3; ++d) {
      EXPECT_GE(x[i][d] - r[i], lo[d] - 1e-12) << "sphere " << i;
      EXPECT_LE(x[i][d] + r[i], hi[d] + 1e-12) << "sphere " << i;
    }
    for (std::size_t j = i + 1; j < x.size(); ++j)
      ASSERT_GE((x[i] - x[j]).norm(), r[i] + r[j]) << "spheres " << i << " and " << j << " overlap";
  }
}

}  // namespace

TEST(BenchCases, NamesAndConstantsMatchTheBaseline) {
  ASSERT_EQ(benchCaseNames().size(), 4u);
  for (const auto& n : benchCaseNames()) EXPECT_EQ(benchCaseName(parseBenchCase(n)), n);
  EXPECT_THROW(parseBenchCase("drum179"), SetupError);

  const BenchCaseSpec d1 = benchCaseSpec(BenchCase::Drum179);
  EXPECT_EQ(d1.spheres, 179u);
  EXPECT_DOUBLE_EQ(d1.diameter, 0.015568);
  EXPECT_DOUBLE_EQ(d1.skin, 0.0039);
  EXPECT_EQ(d1.prepSteps, 20'000u);
  EXPECT_EQ(d1.timedSteps, 100'000u);
  const BenchCaseSpec d2 = benchCaseSpec(BenchCase::Drum6000);
  EXPECT_EQ(d2.spheres, 6000u);
  EXPECT_DOUBLE_EQ(d2.diameter, 0.006);
  EXPECT_DOUBLE_EQ(d2.skin, 0.0015);
  EXPECT_EQ(d2.prepSteps, 20'000u);
  EXPECT_EQ(d2.timedSteps, 20'000u);
  const BenchCaseSpec s = benchCaseSpec(BenchCase::Stream);
  EXPECT_DOUBLE_EQ(s.diameter, 0.012);
  EXPECT_DOUBLE_EQ(s.skin, 0.003);
  EXPECT_EQ(s.prepSteps, 57'804u);
  EXPECT_EQ(s.timedSteps, 20'000u);
  for (const auto& c : {d1, d2, s}) EXPECT_NEAR(c.skin, 0.25 * c.diameter, 1e-5);

  // 20,000 spheres/s at dt = 1.73e-5 s, batches every 0.1 m / 3 m/s
  EXPECT_NEAR(kStreamBatch / (kStreamInsertEvery * kBenchTimeStep), 20'000, 20);
  // the README's counts: ~20,700 after the preparation, ~27,300 at the end
  EXPECT_EQ(streamSpheresInsertedBy(57'804), 20'646u);
  EXPECT_EQ(streamSpheresInsertedBy(77'804), 27'306u);
}

TEST(BenchCases, DrumsAreFilledAtRestWithoutOverlap) {
  for (BenchCase c : {BenchCase::Drum179, BenchCase::Drum6000}) {
    const BenchCaseSpec spec = benchCaseSpec(c);
    auto sim = makeBenchWorld(c, 1);
    ASSERT_EQ(sim->spheres().size(), spec.spheres);
    EXPECT_DOUBLE_EQ(sim->spheres().radius[0], spec.diameter / 2);
    EXPECT_DOUBLE_EQ(sim->config().timeStep, 1.73e-5);
    EXPECT_DOUBLE_EQ(sim->config().skin, spec.skin);
    EXPECT_EQ(sim->config().gravity, Vec3(0, 0, -9.81));
    EXPECT_DOUBLE_EQ(sim->bodies().mass[0],
                     1389 * 4.0 / 3.0 * std::numbers::pi * std::pow(spec.diameter / 2, 3));
    for (const auto& v : sim->bodies().velocity) EXPECT_EQ(v, Vec3::Zero());
    expectNoOverlapInside(*sim, Vec3(-0.14, -0.055, -0.14), Vec3(0.14, 0.055, 0.0));
    ASSERT_EQ(sim->walls().size(), 1u);
    const Wall& box = sim->walls()[0];
    EXPECT_EQ(box.mesh.triangles.size(), 12u);
    EXPECT_TRUE(box.mesh.isClosed());
    EXPECT_NEAR(std::abs(box.mesh.signedVolume()), 0.3 * 0.125 * 0.3, 1e-12);
    EXPECT_EQ(box.motion.kind, WallMotion::Kind::Fixed);  // still while settling
  }
}

TEST(BenchCases, DrumSegmentRotatesAt50RpmAboutY) {
  auto sim = makeBenchWorld(BenchCase::Drum179, 1);
  for (int s = 0; s < 50; ++s) sim->step();
  const Vec3 v0 = sim->walls()[0].worldVertices[0];
  startBenchSegment(BenchCase::Drum179, *sim);
  const double t0 = sim->time();
  for (int s = 0; s < 100; ++s) sim->step();
  const Wall& box = sim->walls()[0];
  EXPECT_NEAR(box.angularVelocity.y(), 2 * std::numbers::pi / 1.2, 1e-12);
  EXPECT_NEAR(box.angularVelocity.x(), 0, 1e-15);
  EXPECT_NEAR(box.angularVelocity.z(), 0, 1e-15);
  // the vertex turned by omega * (t - t0) about y through the origin
  const double a = 2 * std::numbers::pi / 1.2 * (sim->time() - t0);
  const Vec3 expect = Eigen::AngleAxisd(a, Vec3::UnitY()) * v0;
  EXPECT_NEAR((box.worldVertices[0] - expect).norm(), 0, 1e-12);
}

TEST(BenchCases, StreamPoursBatchesOnSchedule) {
  auto sim = makeBenchWorld(BenchCase::Stream, 1);
  ASSERT_EQ(sim->spheres().size(), kStreamBatch);
  expectNoOverlapInside(*sim, Vec3(-0.22, -0.13, 0.88), Vec3(-0.02, 0.13, 0.98));
  for (const auto& v : sim->bodies().velocity) EXPECT_EQ(v, Vec3(0, 0, -3));
  EXPECT_EQ(sim->walls().size(), 2u);  // bin (floor + 4 sides), 45 degree plate
  for (std::uint64_t s = 1; s < kStreamInsertEvery; ++s) sim->step();
  EXPECT_EQ(sim->spheres().size(), kStreamBatch);
  sim->step();  // step 1926: the second batch
  EXPECT_EQ(sim->spheres().size(), streamSpheresInsertedBy(sim->stepCount()));
  EXPECT_EQ(sim->spheres().size(), 2u * kStreamBatch);
  // the first batch has left the insertion box by then: the new one is placed without overlap
  for (std::size_t i = kStreamBatch; i < sim->spheres().size(); ++i)
    EXPECT_GT(sim->spheres().position[i].z(), 0.88);
  for (std::size_t i = 0; i < kStreamBatch; ++i) EXPECT_LT(sim->spheres().position[i].z(), 0.88);
}

TEST(BenchCases, RunBenchTimesTheSegment) {
  BenchOptions o;
  o.prepSteps = 200;
  o.timedSteps = 300;
  const BenchResult r = runBench(BenchCase::Drum179, o);
  EXPECT_EQ(r.caseName, "drum-179");
  EXPECT_EQ(r.steps, 300u);
  EXPECT_EQ(r.prepSteps, 200u);
  EXPECT_EQ(r.threads, 1);
  EXPECT_DOUBLE_EQ(r.spheres, 179);
  EXPECT_GT(r.seconds, 0);
  EXPECT_NEAR(r.sphereStepsPerSecond, 179 * 300 / r.seconds, 1e-6 * r.sphereStepsPerSecond);
}

TEST(Scaling, DenseLatticeTouchesAndGasFlies) {
  // the scaling worlds: the dense bed is in contact (each sphere touches its lattice
  // neighbours: ~3 pair contacts per sphere), the gas almost never; both keep every sphere
  const ScalingResult dense = runScaling(ScalingCase::Dense, 2000, 1, 5, 20);
  EXPECT_EQ(dense.spheres, 2000u);
  EXPECT_GT(dense.contactsPerSphere, 1.0);
  EXPECT_LT(dense.contactsPerSphere, 3.5);
  const ScalingResult gas = runScaling(ScalingCase::Flowing, 2000, 1, 5, 20);
  EXPECT_LT(gas.contactsPerSphere, 0.2);
  EXPECT_GT(gas.secondsPerStep, 0);
  EXPECT_THROW(runScaling(ScalingCase::Dense, 10, 1, 0, 1), pelletdem::solver::SetupError);
}

// drum-pellets: 500 rigid simple pellets (3 x 12 mm spheres, 22 mm) inside the drum box without
// overlap between pellets; the fill settles in its preparation into a bed on the floor.
TEST(BenchCases, PelletDrumFillsTheBoxAndSettles) {
  const BenchCaseSpec spec = benchCaseSpec(BenchCase::DrumPellets);
  EXPECT_EQ(spec.pellets, 500u);
  EXPECT_EQ(spec.spheres, 1500u);
  auto sim = makeBenchWorld(BenchCase::DrumPellets, 1);
  ASSERT_EQ(sim->bodies().position.size(), 500u);
  const auto& x = sim->spheres().position;
  const auto& r = sim->spheres().radius;
  const auto& body = sim->spheres().body;
  ASSERT_EQ(x.size(), 1500u);
  for (std::size_t i = 0; i < x.size(); ++i) {
    for (int d = 0; d < 3; ++d) {
      const double half = d == 1 ? 0.0625 : 0.15;
      EXPECT_LE(std::abs(x[i][d]) + r[i], half) << "sphere " << i;
    }
    for (std::size_t j = i + 1; j < x.size(); ++j) {
      if (body[i] == body[j]) continue;  // a pellet's own spheres overlap
      ASSERT_GE((x[i] - x[j]).norm(), r[i] + r[j]) << "spheres " << i << " and " << j;
    }
  }
  // the pellet's union mass at 1389 kg/m^3 (docs/physics.md: 2.7368 g)
  EXPECT_NEAR(sim->bodies().mass[0], 2.7368e-3, 1e-6);
  sim->advance(spec.prepSteps);
  double zMax = -1;
  for (const Vec3& p : sim->bodies().position) zMax = std::max(zMax, p.z());
  // 500 pellets of 1.97 cm^3 on the 0.3 x 0.125 m floor: a bed a few pellets deep, at rest
  EXPECT_LT(zMax, -0.05);
  EXPECT_LT(sim->kineticEnergy() / 500, 1e-6);  // J per pellet: 2 cm/s at most
}
