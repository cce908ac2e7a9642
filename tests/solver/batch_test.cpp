// Batched stepping (Simulation::advance, and run() between samples): the steps between two
// neighbour-list rebuilds share one parallel region with spin barriers. It must be
// step() to the bit - rebuilds, reorders, breaking bonds, escapes and samples included - on one
// thread and on several.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "solver/clump_template.hpp"
#include "solver/observer.hpp"
#include "solver/simulation.hpp"
#include "shaken_box.hpp"

using namespace pelletdem::solver;

namespace {

SimulationConfig config(int threads) {
  SimulationConfig cfg = test_worlds::shakenBoxConfig(threads);
  cfg.reorderEveryRebuilds = 3;
  cfg.escape = SimulationConfig::EscapePolicy::Remove;
  return cfg;
}

// A rotating box of spheres, 3-sphere clumps and bonded pellets whose bonds break in the
// shaking, plus two spheres outside the box flying out of the domain (removed on the way); with
// `flyerFirst` a third one, leaving first, as body 0.
void build(Simulation& sim, bool flyerFirst = false) {
  const auto [m, rod] = test_worlds::addShakenBox(sim, 6.0);
  if (flyerFirst) sim.addSphere(Vec3(0.06, -0.06, 0.0), 0.004, m, Vec3(10, 0, 0));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  BondParams bond;
  bond.radius = 0.002;
  bond.normalStiffness = bond.shearStiffness = 5e6;
  bond.criticalNormalStress = bond.criticalShearStress = 1.5e4;  // weak: some break in the shaking
  int s = 0;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 5; ++k, ++s) {
        const Vec3 x(-0.035 + 0.014 * i, -0.035 + 0.014 * j, -0.035 + 0.014 * k);
        const Vec3 v = 1.5 * Vec3(u(rng), u(rng), u(rng));
        const Quat q(Eigen::AngleAxisd(3 * u(rng), Vec3(u(rng), u(rng), 1).normalized()));
        if (s % 3 == 0) sim.addSphere(x, 0.004, m, v);
        else if (s % 3 == 1) sim.addClump(rod, x, q, m, v);
        else sim.addBondedPellet(rod, x, q, m, bond, v);
      }
  sim.addSphere(Vec3(0.06, 0, 0.06), 0.004, m, Vec3(2, 0, 1));
  sim.addSphere(Vec3(-0.06, 0.06, -0.06), 0.004, m, Vec3(-1, 3, 0));
}

void expectSameState(const Simulation& a, const Simulation& b) {
  ASSERT_EQ(a.stepCount(), b.stepCount());
  ASSERT_EQ(a.time(), b.time());
  ASSERT_EQ(a.neighborRebuilds(), b.neighborRebuilds());
  ASSERT_EQ(a.spheres().size(), b.spheres().size());
  for (std::size_t i = 0; i < a.spheres().size(); ++i) {
    ASSERT_EQ(a.spheres().pellet[i], b.spheres().pellet[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().position[i], b.spheres().position[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().velocity[i], b.spheres().velocity[i]) << "sphere " << i;
  }
  for (std::size_t k = 0; k < a.bonds().size(); ++k) ASSERT_EQ(a.bonds().broken[k], b.bonds().broken[k]) << "bond " << k;
}

std::size_t brokenBonds(const Simulation& sim) {
  std::size_t n = 0;
  for (auto x : sim.bonds().broken) n += x;
  return n;
}

}  // namespace

// advance(n) against n calls of step(), on 1 and 2 threads: the same state to the bit after
// 4000 steps with dozens of rebuilds (a third of them reorders), breaking bonds and two escapes.
TEST(Batch, AdvanceIsStepByStepToTheBit) {
  for (int threads : {1, 2}) {
    Simulation stepped(config(threads)), batched(config(threads));
    build(stepped);
    build(batched);
    const std::size_t spheres0 = stepped.spheres().size();
    ASSERT_EQ(batched.threadsPerStep(), threads);
    for (int k = 0; k < 4000; ++k) stepped.step();
    batched.advance(1500);
    batched.advance(2500);
    expectSameState(stepped, batched);
    std::printf("[batch] %d threads: %llu rebuilds, %zu broken bonds, %zu spheres left of %zu\n", threads,
                static_cast<unsigned long long>(stepped.neighborRebuilds()), brokenBonds(stepped),
                stepped.spheres().size(), spheres0);
    EXPECT_GT(stepped.neighborRebuilds(), 20u) << threads << " threads";
    EXPECT_GT(brokenBonds(stepped), 0u) << threads << " threads";
    EXPECT_EQ(stepped.spheres().size(), spheres0 - 2) << threads << " threads: the two escapes";
    if (threads == 2) {  // the load balance moved the shares of both, each its own way (timings)
      ASSERT_EQ(batched.threadShares().size(), 3u);
      ASSERT_EQ(stepped.threadShares().size(), 3u);
      EXPECT_NE(batched.threadShares()[1], 0.5);
      EXPECT_NE(stepped.threadShares()[1], 0.5);
    }
  }
}

namespace {
struct Recorder : StepObserver {
  std::vector<std::uint64_t> steps;
  std::vector<Vec3> first;
  std::atomic<bool>* cancelAt3 = nullptr;
  void onSample(const Simulation& s) override {
    steps.push_back(s.stepCount());
    first.push_back(s.spheres().position[0]);
    if (cancelAt3 && steps.size() == 3) cancelAt3->store(true);
  }
};
}  // namespace

// run() between samples goes in batches: its samples fall after the same steps as a loop of
// step() with the same rule (time >= next sample - dt/2), with the same states, and a cancel
// raised in a sample stops it before the next step, as before.
TEST(Batch, RunSamplesAfterTheSameStepsAndStopsOnCancel) {
  Simulation run(config(2)), manual(config(2));
  build(run);
  build(manual);
  Recorder rec;
  const RunResult r = run.run(0.03, 0.0025, &rec);
  EXPECT_FALSE(r.cancelled);
  std::vector<std::uint64_t> steps;
  std::vector<Vec3> first;
  const double dt = 1e-5;
  std::uint64_t k = 1;
  std::uint64_t n = 0;
  while (manual.time() < 0.03 - 0.5 * dt) {
    manual.step();
    ++n;
    if (manual.time() >= k * 0.0025 - 0.5 * dt) {
      steps.push_back(manual.stepCount());
      first.push_back(manual.spheres().position[0]);
      ++k;
    }
  }
  EXPECT_EQ(r.steps, n);
  ASSERT_EQ(rec.steps, steps);
  ASSERT_EQ(rec.first, first);
  expectSameState(manual, run);

  Simulation cancelled(config(2));
  build(cancelled);
  std::atomic<bool> cancel{false};
  Recorder rc;
  rc.cancelAt3 = &cancel;
  const RunResult rcr = cancelled.run(0.03, 0.0025, &rc, &cancel);
  EXPECT_TRUE(rcr.cancelled);
  ASSERT_EQ(rc.steps.size(), 3u);
  EXPECT_EQ(cancelled.stepCount(), steps[2]);  // not one step past the third sample
}

// An escape under Fail stops a batch as it stops step(): the same error (the body, its place,
// the time), at the same step, on 1 and 2 threads, with the escaping sphere in the last thread's
// range (the batch's other threads have drifted on when they learn of it) or in the first's.
TEST(Batch, AnEscapeUnderFailStopsAsStepByStep) {
  for (int threads : {1, 2})
    for (bool flyerFirst : {false, true}) {
      SimulationConfig cfg = config(threads);
      cfg.escape = SimulationConfig::EscapePolicy::Fail;
      cfg.reorderEveryRebuilds = 0;  // (the bodies keep their indices, so their threads)
      Simulation stepped(cfg), batched(cfg);
      build(stepped, flyerFirst);  // (its two other flyers are its last bodies)
      build(batched, flyerFirst);
      std::string byStep, byBatch;
      try {
        for (int k = 0; k < 4000; ++k) stepped.step();
      } catch (const SimulationError& e) {
        byStep = e.what();
      }
      try {
        batched.advance(4000);
      } catch (const SimulationError& e) {
        byBatch = e.what();
      }
      const std::string what = std::to_string(threads) + " threads, flyer first " + std::to_string(flyerFirst);
      EXPECT_NE(byStep.find("particle escaped: body "), std::string::npos) << what << ": " << byStep;
      EXPECT_EQ(byBatch, byStep) << what;
      EXPECT_EQ(batched.stepCount(), stepped.stepCount()) << what;
      EXPECT_EQ(batched.time(), stepped.time()) << what;
      EXPECT_LT(stepped.stepCount(), 4000u) << what;
      if (flyerFirst) {
        EXPECT_NE(byStep.find("body 0 "), std::string::npos) << what << ": " << byStep;
      }
    }
}

// A timed hook (Simulation::setTimedHook) is called only at the steps it is due and lets the
// steps in between run batched; the run equals that of the same action as a step hook (called
// at every step, acting at the same ones), to the bit, on 1 and 2 threads.
TEST(Batch, TimedHookEqualsTheStepHookAndLetsTheRunBatch) {
  constexpr std::uint64_t kEvery = 700;  // steps between two added spheres
  auto addOne = [](Simulation& s) {
    const double k = static_cast<double>(s.stepCount() / kEvery);
    s.addSphere(Vec3(0.07, -0.07 + 0.012 * k, 0.07), 0.004, 0, Vec3(0, 0, -0.5));
  };
  for (int threads : {1, 2}) {
    Simulation stepHooked(config(threads)), timed(config(threads));
    build(stepHooked);
    build(timed);
    std::uint64_t stepCalls = 0, timedCalls = 0;
    stepHooked.setStepHook([&](Simulation& s) {
      ++stepCalls;
      if (s.stepCount() % kEvery == 0) addOne(s);
    });
    const double dt = timed.config().timeStep;
    timed.setTimedHook(
        [&](Simulation& s) {
          ++timedCalls;
          if (s.stepCount() % kEvery == 0) addOne(s);
          const std::uint64_t next = (s.stepCount() / kEvery + 1) * kEvery;
          return s.time() + static_cast<double>(next - s.stepCount()) * dt;
        },
        0.0);
    stepHooked.advance(4000);
    timed.advance(4000);
    expectSameState(stepHooked, timed);
    EXPECT_EQ(stepCalls, 4000u);
    // once after the first step, then at each due step (plus, at most, the steps a rebuild or
    // an escape ended a batch just before one)
    EXPECT_GE(timedCalls, 1 + 4000 / kEvery) << threads << " threads";
    EXPECT_LE(timedCalls, 2 * (1 + 4000 / kEvery)) << threads << " threads";
    EXPECT_EQ(timed.spheres().size(), stepHooked.spheres().size());
  }
}

// The team trials (SimulationConfig::trialTeams) run a small world now on both threads, now on
// one, between batches, and keep the faster: the state after 4000 steps is the one of a run on
// two threads throughout, to the bit, whichever team each batch had.
TEST(Batch, TeamTrialsChangeNoResult) {
  SimulationConfig trialled = config(2);
  trialled.trialTeams = true;
  Simulation fixed(config(2)), tried(trialled);
  build(fixed);
  build(tried);
  bool sawOne = false, sawTwo = false;
  const auto start = std::chrono::steady_clock::now();
  // at least the first trial's slices on both teams (in batches of up to 512 steps); the time
  // limit only stops a hang (on a loaded host the slices take seconds)
  while (tried.stepCount() < 4000 ||
         (!(sawOne && sawTwo) && std::chrono::steady_clock::now() - start < std::chrono::seconds(120))) {
    tried.advance(50);
    sawOne = sawOne || tried.threadsPerStep() == 1;
    sawTwo = sawTwo || tried.threadsPerStep() == 2;
  }
  EXPECT_TRUE(sawOne && sawTwo) << "the trial ran both teams";
  fixed.advance(tried.stepCount());
  ASSERT_EQ(fixed.threadsPerStep(), 2);
  expectSameState(fixed, tried);
}

// A wall set moving or stopped voids the last trial's choice (the work of a step changed): the
// next batch starts a trial, and that trial runs the team not chosen (its slices alternate, the
// last choice's first), not the next timed trial 10 s later. Checked by the trial's state, not
// by wall-clock deadlines: on a loaded CI host (both cores shared) 64 steps on two spinning
// threads took several seconds, and two earlier versions timed out there.
TEST(Batch, AChangeOfWallMotionStartsATeamTrial) {
  SimulationConfig trialled = config(2);
  trialled.trialTeams = true;
  Simulation sim(trialled);
  build(sim);
  using Clock = std::chrono::steady_clock;
  constexpr auto kHang = std::chrono::seconds(120);  // only a hang exceeds it
  // the first trial: both teams run, then it ends with a choice
  bool sawOne = false, sawTwo = false;
  const auto start = Clock::now();
  while (!(sawOne && sawTwo && !sim.teamTrialUnderWay()) && Clock::now() - start < kHang) {
    sim.advance(20);
    sawOne = sawOne || sim.threadsPerStep() == 1;
    sawTwo = sawTwo || sim.threadsPerStep() == 2;
  }
  ASSERT_TRUE(sawOne && sawTwo) << "the first trial ran both teams";
  ASSERT_FALSE(sim.teamTrialUnderWay()) << "the first trial ended";
  const int chosen = sim.threadsPerStep();
  WallMotion still;  // the box stops
  sim.setWallMotion(0, still);
  // 20 steps are fewer than the kRoundSteps (64) each team must run: the trial the change
  // started is still under way (without the change none is due for 10 s, unless the host slowed)
  sim.advance(20);
  EXPECT_TRUE(sim.teamTrialUnderWay()) << "the batch after the change started a trial";
  bool sawOther = sim.threadsPerStep() != chosen;
  const auto changed = Clock::now();
  while (sim.teamTrialUnderWay() && Clock::now() - changed < kHang) {
    sim.advance(20);
    sawOther = sawOther || sim.threadsPerStep() != chosen;
  }
  EXPECT_FALSE(sim.teamTrialUnderWay()) << "the trial ended";
  EXPECT_TRUE(sawOther) << "the trial after the change ran the team not chosen (" << chosen << ")";
}
