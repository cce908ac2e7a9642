// Checkpoint and resume: a world saved mid-run and loaded into a fresh world set up the
// same way goes on bit for bit as the uninterrupted one, whatever the thread count; a checkpoint
// that does not fit is refused.
#include <gtest/gtest.h>

#include <random>

#include "solver/pellet_models.hpp"
#include "solver/scenarios/fidelity.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/scenarios/tumbling_can.hpp"
#include "solver/scenarios/world_setup.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::scenarios;

namespace {

// A rotating can with rigid and bonded pellets: contacts, tangential and rolling history, wall
// contacts on a moving wall and bonds all carry state between steps.
void buildWorld(Simulation& sim, const ScenarioSpec& spec) {
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, "pellet", "pellet");
  const MaterialId steel = materialByName(sim, "steel", "steel");
  WallMotion rot;
  rot.kind = WallMotion::Kind::Rotation;
  rot.axis = Vec3::UnitY();
  rot.angularVelocity = 5.0;
  rot.startTime = 0.02;
  sim.addWall("can", tumblingCanBox(spec.tumblingCan), steel, rot);
  const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres(
      "simple", makePelletModel("simple").variants[0].spheres, sim.materials().material(pellet).density));
  std::mt19937_64 rng(11);
  int k = 0;
  for (int i = 0; i < 12; ++i)  // a packed heap on the floor (spacing 13 mm > a pellet's length)
    for (int j = 0; j < 6; ++j, ++k) {
      const Vec3 p(-0.07 + 0.013 * i, 0.0, -0.143 + 0.013 * j);
      if (k % 3 == 0)
        sim.addBondedPellet(t, p, randomOrientation(rng), pellet, spec.bond);
      else
        sim.addClump(t, p, randomOrientation(rng), pellet);
    }
}

SimulationConfig config(const ScenarioSpec& spec, int threads) {
  SimulationConfig cfg;
  cfg.timeStep = spec.timeStep;
  cfg.threads = threads;
  cfg.trialTeams = false;  // (the configured team throughout)
  cfg.domainMin = Vec3(-0.3, -0.1, -0.3);
  cfg.domainMax = Vec3(0.3, 0.1, 0.3);
  return cfg;
}

void expectSameState(const Simulation& a, const Simulation& b) {
  ASSERT_EQ(a.spheres().size(), b.spheres().size());
  ASSERT_EQ(a.stepCount(), b.stepCount());
  EXPECT_EQ(a.time(), b.time());
  for (std::size_t i = 0; i < a.spheres().size(); ++i) {
    // bit for bit, not within a tolerance
    ASSERT_EQ(a.spheres().position[i], b.spheres().position[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().velocity[i], b.spheres().velocity[i]) << "sphere " << i;
  }
  for (std::size_t q = 0; q < a.bodies().size(); ++q)
    ASSERT_EQ(a.bodies().angularMomentum[q], b.bodies().angularMomentum[q]) << "body " << q;
  EXPECT_EQ(a.brokenBonds(), b.brokenBonds());
  EXPECT_EQ(a.neighborRebuilds(), b.neighborRebuilds());
}

}  // namespace

TEST(Checkpoint, LoadedWorldGoesOnBitForBit) {
  const ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  Simulation reference(config(spec, 1));
  buildWorld(reference, spec);
  for (int s = 0; s < 6000; ++s) reference.step();
  StateWriter w;
  reference.saveState(w);
  const std::string saved = w.take();
  for (int s = 0; s < 6000; ++s) reference.step();

  for (int threads : {1, 2}) {
    Simulation resumed(config(spec, threads));
    buildWorld(resumed, spec);  // set-up only: the checkpoint replaces the state
    StateReader r(saved);
    resumed.loadState(r);
    EXPECT_TRUE(r.atEnd());
    EXPECT_EQ(resumed.stepCount(), 6000u);
    for (int s = 0; s < 6000; ++s) resumed.step();
    expectSameState(reference, resumed);
  }
  // the run moved: contacts and walls did something
  EXPECT_GT(reference.neighborRebuilds(), 2u);
  EXPECT_GT(reference.walls()[0].rotation.trace(), -1.0);
  EXPECT_LT(reference.walls()[0].rotation.trace(), 3.0 - 1e-6);
}

TEST(Checkpoint, MismatchedOrTruncatedStateIsRefused) {
  const ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  Simulation sim(config(spec, 1));
  buildWorld(sim, spec);
  for (int s = 0; s < 50; ++s) sim.step();
  StateWriter w;
  sim.saveState(w);
  const std::string saved = w.take();

  {  // truncated
    Simulation other(config(spec, 1));
    buildWorld(other, spec);
    StateReader r(std::string_view(saved).substr(0, saved.size() / 2));
    EXPECT_THROW(other.loadState(r), CheckpointError);
  }
  {  // another set-up: one wall more
    Simulation other(config(spec, 1));
    buildWorld(other, spec);
    other.addWall("baffle", tumblingCanBaffle(spec.tumblingCan), materialByName(other, "steel", "steel"));
    StateReader r(saved);
    EXPECT_THROW(other.loadState(r), CheckpointError);
  }
  {  // another time step
    ScenarioSpec s2 = spec;
    s2.timeStep = spec.timeStep / 2;
    Simulation other(config(s2, 1));
    buildWorld(other, s2);
    StateReader r(saved);
    EXPECT_THROW(other.loadState(r), CheckpointError);
  }
  {  // not a state at all
    Simulation other(config(spec, 1));
    buildWorld(other, spec);
    StateReader r("garbage bytes that are not a checkpoint");
    EXPECT_THROW(other.loadState(r), CheckpointError);
  }
}

namespace {
// Takes a checkpoint at the `at`-th sample and keeps what the run reports.
class CheckpointingObserver : public RunObserver {
 public:
  explicit CheckpointingObserver(std::size_t at) : at_(at) {}
  void onSample(const ForceSample& s, double) override { samples.push_back(s); }
  bool checkpointDue() override { return samples.size() == at_; }
  void onCheckpoint(std::string&& state, double t) override {
    checkpoint = std::move(state);
    checkpointTime = t;
  }
  void onResume(const std::vector<ForceSample>& soFar) override { samples = soFar; ++resumes; }
  std::vector<ForceSample> samples;
  std::string checkpoint;
  double checkpointTime = 0;
  int resumes = 0;

 private:
  std::size_t at_;
};

void expectSameSamples(const std::vector<ForceSample>& a, const std::vector<ForceSample>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].time, b[i].time) << i;
    EXPECT_EQ(a[i].meanNormalForce, b[i].meanNormalForce) << i;
    EXPECT_EQ(a[i].meanTangentialForce, b[i].meanTangentialForce) << i;
    EXPECT_EQ(a[i].contacts, b[i].contacts) << i;
    EXPECT_EQ(a[i].kineticEnergy, b[i].kineticEnergy) << i;
  }
}
}  // namespace

// The tumbling can through the scenario runner: resumed from a checkpoint of its rotating phase
// (with a snapshot taken before it), the run's series, summary and snapshots equal the
// uninterrupted run's, with one thread or two.
TEST(Checkpoint, ResumedTumblingCanEqualsTheUninterruptedRun) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.pelletModel = "simple_bonded";
  spec.sampleMass = 0.15;
  spec.duration = 0.2;
  spec.settleTime = 0.3;
  spec.steadyStart = 0.05;
  spec.outputInterval = 0.01;
  spec.snapshotInterval = 0.05;
  spec.threads = 1;
  CheckpointingObserver first(8);
  const ScenarioResult full = runScenario(spec, &first);
  ASSERT_FALSE(first.checkpoint.empty());
  ASSERT_EQ(full.samples.size(), 20u);
  EXPECT_GT(first.checkpointTime, spec.settleTime * 0.9);

  for (int threads : {1, 2}) {
    ScenarioSpec again = spec;
    again.threads = threads;
    CheckpointingObserver second(1000);
    const ScenarioResult resumed = runScenario(again, &second, nullptr, &first.checkpoint);
    EXPECT_EQ(second.resumes, 1);
    expectSameSamples(full.samples, resumed.samples);
    expectSameSamples(full.samples, second.samples);  // what the server's record ends with
    EXPECT_EQ(full.steps, resumed.steps);
    EXPECT_EQ(full.summary.normal.mean, resumed.summary.normal.mean);
    EXPECT_EQ(full.summary.normal.low, resumed.summary.normal.low);
    EXPECT_EQ(full.summary.tangential.mean, resumed.summary.tangential.mean);
    EXPECT_EQ(full.summary.extras.at("broken_bonds"), resumed.summary.extras.at("broken_bonds"));
    ASSERT_EQ(full.snapshots.size(), resumed.snapshots.size());
    for (std::size_t k = 0; k < full.snapshots.size(); ++k) {
      EXPECT_EQ(full.snapshots[k].time, resumed.snapshots[k].time);
      EXPECT_EQ(full.snapshots[k].position, resumed.snapshots[k].position);
    }
  }
}

TEST(Checkpoint, CheckpointOfAnotherScenarioIsRefused) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  spec.sampleMass = 0.05;
  spec.duration = 0.05;
  spec.settleTime = 0.3;
  spec.threads = 1;
  CheckpointingObserver obs(2);
  runScenario(spec, &obs);
  ASSERT_FALSE(obs.checkpoint.empty());
  // (a checkpoint of another tumbling can would load: the server checks the scenario's hash
  // before it passes one)
  ScenarioSpec ledge = defaultScenario(ScenarioKind::LedgeTest);
  EXPECT_THROW(runScenario(ledge, nullptr, nullptr, &obs.checkpoint), CheckpointError);
  std::string cut = obs.checkpoint.substr(0, obs.checkpoint.size() - 8);
  EXPECT_THROW(runScenario(spec, nullptr, nullptr, &cut), CheckpointError);
}

// A chute with two replicates: resumed from a checkpoint in the first replicate and from one in
// the second (the first's result carried in it), the run ends exactly as the uninterrupted one:
// the feeder's random state and mass account, removals and both series go on unchanged.
TEST(Checkpoint, ResumedChuteEqualsTheUninterruptedRun) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
  spec.chute.type = ChuteType::Sloped;
  applyFidelity(spec, Fidelity::Quick);
  spec.chute.duration = 0.4;
  spec.chute.replicates = 2;
  spec.chute.steadyStart = 0.2;
  spec.outputInterval = 0.01;
  spec.threads = 1;
  CheckpointingObserver inFirst(15), inSecond(55);  // 40 samples per replicate
  const ScenarioResult full = runScenario(spec, &inFirst);
  runScenario(spec, &inSecond);
  ASSERT_FALSE(inFirst.checkpoint.empty());
  ASSERT_FALSE(inSecond.checkpoint.empty());
  ASSERT_EQ(inFirst.samples.size(), 80u);
  EXPECT_GT(full.summary.extras.at("inserted_pellets"), 50.0);
  for (const std::string* ck : {&inFirst.checkpoint, &inSecond.checkpoint}) {
    CheckpointingObserver again(1000);
    const ScenarioResult resumed = runScenario(spec, &again, nullptr, ck);
    EXPECT_EQ(again.resumes, 1);
    expectSameSamples(full.samples, resumed.samples);
    expectSameSamples(inFirst.samples, again.samples);  // both replicates, as the server keeps them
    EXPECT_EQ(full.summary.normal.mean, resumed.summary.normal.mean);
    EXPECT_EQ(full.summary.normal.high, resumed.summary.normal.high);
    EXPECT_EQ(full.summary.extras, resumed.summary.extras);
    EXPECT_EQ(full.steps, resumed.steps);
    EXPECT_EQ(full.pellets, resumed.pellets);
  }
}
