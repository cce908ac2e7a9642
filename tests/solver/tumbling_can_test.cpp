#include <gtest/gtest.h>

#include <random>

#include "solver/pellet_models.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/scenarios/tumbling_can.hpp"
#include "solver/scenarios/world_setup.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::scenarios;

namespace {
struct Expect {
  const char* model;
  std::vector<int> counts;
};
}  // namespace

// Paper Table 1: pellets in a 500 g sample; the sample stays at or below 500 g and within one
// pellet of it.
TEST(PelletSample, CountsAndMassPerModel) {
  const std::vector<Expect> expected = {
      {"simple", {182}},          {"simple_bonded", {182}},         {"advanced", {179}},
      {"advanced_bonded", {179}}, {"distribution", {73, 42, 68}},   {"distribution_bonded", {73, 42, 68}},
      {"sphere_equivalent", {182}}};
  for (const auto& e : expected) {
    SimulationConfig cfg;
    Simulation sim(cfg);
    const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    std::mt19937_64 rng(7);
    const PelletSample s = planSample(sim, makePelletModel(e.model), p, BondParams{}, 0.5, rng);
    EXPECT_EQ(s.counts, e.counts) << e.model;
    EXPECT_LE(s.totalMass, 0.5) << e.model;
    EXPECT_GT(s.totalMass, 0.5 - 0.0036) << e.model;
    if (s.counts.size() == 3) {  // mass ratio 4:3:3 within one pellet's mass
      for (int v = 0; v < 3; ++v)
        EXPECT_NEAR(s.counts[v] * s.variantMass[v] / s.totalMass, s.model.variants[v].massFraction, 0.008);
    }
  }
}

// A filled can at rest: after settling, the walls carry the sample's weight within 2 %.
TEST(TumblingCan, FilledCanAtRestCarriesItsWeightOnItsWalls) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.pelletModel = "simple";
  SimulationConfig cfg;
  cfg.timeStep = spec.timeStep;
  cfg.domainMin = Vec3(-0.25, -0.09, -0.25);
  cfg.domainMax = Vec3(0.25, 0.09, 0.25);
  cfg.threads = 1;  // ctest runs suites side by side on 2 cores
  Simulation sim(cfg);
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, "pellet", "pellet");
  const MaterialId steel = materialByName(sim, "steel", "steel");
  sim.addWall("can", tumblingCanBox(spec.tumblingCan), steel);
  sim.addWall("baffle", tumblingCanBaffle(spec.tumblingCan), steel);
  std::mt19937_64 rng(3);
  PelletSample sample = planSample(sim, makePelletModel("simple"), pellet, spec.bond, 0.5, rng);
  const double rb = sample.boundingRadius + 0.0005;
  const Vec3 lo(-0.15, -0.0625, -0.15);
  const auto slots = latticeSlots(lo, -lo, 2 * rb, rb + 0.0005, [&](const Vec3& x) {
    return distanceToWall(sim.walls()[1], x) < rb;
  });
  for (std::size_t k = 0; k < sample.order.size(); ++k)
    addPellet(sim, sample, sample.order[k], slots[k], randomOrientation(rng));
  sim.run(0.8, 0);
  const double weight = sample.totalMass * 9.81;
  const Vec3 onWalls = sim.forceOnWall(0) + sim.forceOnWall(1);
  EXPECT_NEAR(-onWalls.z(), weight, 0.02 * weight);
  EXPECT_LT(sim.kineticEnergy() / sim.pelletCount(), 1e-5);
}

// A short tumbling-can run through the scenario runner produces a time series of the expected
// length and a summary window of what remains after one rotation.
TEST(TumblingCan, ShortRunProducesSeriesAndSummary) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.duration = 0.3;
  spec.settleTime = 0.5;
  spec.steadyStart = 0.1;
  spec.threads = 1;
  const ScenarioResult r = runScenario(spec);
  EXPECT_EQ(r.pellets, 182u);
  ASSERT_NEAR(static_cast<double>(r.samples.size()), 30.0, 1.0);
  EXPECT_NEAR(r.samples.front().time, 0.01, 1e-6);
  EXPECT_GT(r.summary.normal.mean, 0.0);
  EXPECT_LE(r.summary.normal.low, r.summary.normal.mean);
  EXPECT_GE(r.summary.normal.high, r.summary.normal.mean);
  EXPECT_GT(r.summary.tangentialToNormal, 0.0);
  EXPECT_LT(r.summary.tangentialToNormal, 1.0);
  EXPECT_NEAR(r.summary.windowStart, 0.1, 0.011);
}

// Regression: a settle time that is not a whole number of steps (0.05 s / 1.73e-5 s leaves a
// remainder under half a step) must end, not spin forever.
TEST(TumblingCan, SettleTimeNotAMultipleOfTheStepEnds) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.settleTime = 0.05;
  spec.duration = 0.02;
  spec.sampleMass = 0.02;
  const ScenarioResult r = runScenario(spec);
  EXPECT_GE(r.samples.size(), 1u);
}

namespace {
// The can's time-step check for `model` at step dt (the paper's Table 2 materials).
TimeStepReport canTimeStepCheck(const std::string& model, double dt) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.pelletModel = model;
  spec.timeStep = dt;
  return tumblingCanTimeStepCheck(spec);
}
}  // namespace

// The bonded 35-sphere pellet's spheres carry their share of the union's mass (7.7e-5 kg for a
// 3.33 mm sphere, a third of its own volume's): at the paper's 1.73e-5 s its e = 0.02 damping
// takes about its whole approach speed in one step (a can run blew up at t = 1.9 s), and the
// check says so; at the stable step it reports all three limits met. The other six models meet
// them at the paper's step.
TEST(TumblingCan, TimeStepCheckFindsTheBondedAdvancedPelletsLimit) {
  const TimeStepReport bonded = canTimeStepCheck("advanced_bonded", 1.73e-5);
  std::printf("[time step] advanced_bonded at 1.73e-5 s: %.1f %% of T_R, %.1f steps a contact, damping %.3f a step, "
              "stable %.3g s\n", 100 * bonded.fractionOfRayleigh, bonded.stepsPerContact, bonded.dampingPerStep,
              bonded.stableTimeStep);
  EXPECT_GT(bonded.dampingPerStep, kMaxDampingPerStep);
  EXPECT_GT(bonded.fractionOfRayleigh, kMaxFractionOfRayleigh);  // at its own density: 1/3 of the material's
  EXPECT_EQ(bonded.warnings.size(), 3u);
  EXPECT_GT(bonded.stableTimeStep, 5e-6);
  EXPECT_LT(bonded.stableTimeStep, 1.0e-5);
  const TimeStepReport atStable = canTimeStepCheck("advanced_bonded", bonded.stableTimeStep);
  EXPECT_TRUE(atStable.warnings.empty()) << atStable.warnings.front();
  EXPECT_LE(atStable.dampingPerStep, kMaxDampingPerStep * (1 + 1e-12));
  EXPECT_NEAR(atStable.stableTimeStep, bonded.stableTimeStep, 1e-12 * bonded.stableTimeStep);
  for (const char* m : {"simple", "simple_bonded", "advanced", "distribution", "distribution_bonded", "sphere_equivalent"}) {
    const TimeStepReport r = canTimeStepCheck(m, 1.73e-5);
    std::printf("[time step] %s at 1.73e-5 s: %.1f %% of T_R, %.1f steps a contact, damping %.3f a step, stable %.3g s\n",
                m, 100 * r.fractionOfRayleigh, r.stepsPerContact, r.dampingPerStep, r.stableTimeStep);
    EXPECT_TRUE(r.warnings.empty()) << m << ": " << r.warnings.front();
    EXPECT_GE(r.stableTimeStep, 1.73e-5) << m;
  }
}

// A can whose scenario gives no time step runs the bonded advanced pellet at its stable step
// and says so first among its warnings; one that gives the paper's step keeps it (and is warned).
TEST(TumblingCan, DefaultedTimeStepIsTheStableOneForTheModel) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.pelletModel = "advanced_bonded";
  spec.settleTime = 0.05;
  spec.duration = 0.02;
  spec.sampleMass = 0.02;
  spec.timeStepDefaulted = true;
  const double stable = canTimeStepCheck("advanced_bonded", 1.73e-5).stableTimeStep;
  const ScenarioResult r = runScenario(spec);
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_EQ(r.warnings.front().rfind("time step ", 0), 0u) << r.warnings.front();
  EXPECT_NE(r.warnings.front().find("instead of 1.73e-05 s"), std::string::npos) << r.warnings.front();
  EXPECT_EQ(r.warnings.size(), 1u) << r.warnings.back();  // the run's own check: nothing left
  // the rotation's steps: 0.02 s at the stable step (the settle's are counted too: at least)
  EXPECT_GE(static_cast<double>(r.steps), 0.02 / stable);
  spec.timeStepDefaulted = false;
  const ScenarioResult given = runScenario(spec);
  ASSERT_EQ(given.warnings.size(), 3u);
  EXPECT_EQ(given.warnings.front().rfind("time step 1.73e-05 s is ", 0), 0u) << given.warnings.front();
  EXPECT_LT(given.steps, r.steps);
}
