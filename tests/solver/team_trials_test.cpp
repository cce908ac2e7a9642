// The team trials' rule (solver/team_trials.hpp) on given batch times: the rounds and their
// minimum length, the choice of the faster team, the next trial 10 s later, a restart, and a
// trial started when the chosen team slows down. (tests/solver/batch_test.cpp runs the trials
// in a Simulation: they change no result.)
#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include "solver/team_trials.hpp"

using namespace pelletdem::solver;
using Clock = TeamTrials::Clock;

namespace {

constexpr int kFull = 2;

// a clock of our own: seconds after an arbitrary origin
Clock::time_point at(double seconds) {
  return Clock::time_point{} + std::chrono::hours(1) +
         std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// One batch of `steps` steps taking `seconds` s from `now` on: the team it ran on, now advanced.
int batch(TeamTrials& t, double& now, std::uint64_t steps, double seconds) {
  t.begin(steps, kFull, at(now));
  const int team = t.team(kFull);
  now += seconds;
  t.end(steps, seconds, at(now));
  return team;
}

// The first trial, the full team's round at `fullRate` and one thread's at `oneRate` steps per
// second, each in two batches (0.05 s: the round goes on; 0.06 s: it ends): the team chosen.
int firstTrial(TeamTrials& t, double& now, double fullRate, double oneRate) {
  auto steps = [](double rate, double seconds) { return static_cast<std::uint64_t>(std::lround(rate * seconds)); };
  EXPECT_EQ(batch(t, now, steps(fullRate, 0.05), 0.05), kFull);
  EXPECT_TRUE(t.trying());
  EXPECT_EQ(batch(t, now, steps(fullRate, 0.06), 0.06), kFull);
  EXPECT_EQ(batch(t, now, steps(oneRate, 0.05), 0.05), 1);
  EXPECT_EQ(batch(t, now, steps(oneRate, 0.06), 0.06), 1);
  EXPECT_FALSE(t.trying());
  return t.team(kFull);
}

}  // namespace

TEST(TeamTrials, RunBothTeamsAndKeepTheFaster) {
  for (const auto& [fullRate, oneRate, want] : {std::tuple{2000.0, 1000.0, kFull}, std::tuple{1000.0, 1400.0, 1}}) {
    TeamTrials t;
    double now = 0;
    EXPECT_EQ(firstTrial(t, now, fullRate, oneRate), want) << fullRate << " vs " << oneRate << " steps/s";
  }
}

TEST(TeamTrials, ARoundNeedsBothItsTimeAndItsSteps) {
  TeamTrials t;
  double now = 0;
  EXPECT_EQ(batch(t, now, 32, 0.2), kFull);  // 0.2 s but 32 steps
  EXPECT_EQ(batch(t, now, 16, 0.1), kFull);  // 48 steps
  EXPECT_EQ(batch(t, now, 16, 0.01), kFull);  // 64: the round ends here
  EXPECT_EQ(batch(t, now, 64, 0.05), 1);     // 64 steps but 0.05 s
  EXPECT_TRUE(t.trying());
  EXPECT_EQ(batch(t, now, 1, 0.05), 1);
  EXPECT_FALSE(t.trying());
  // full team 64 steps in 0.31 s, one thread 65 in 0.1 s: one thread
  EXPECT_EQ(t.team(kFull), 1);
  EXPECT_EQ(t.team(1), 1);
}

TEST(TeamTrials, BatchesEndAtTheirLimit) {
  TeamTrials t;
  EXPECT_EQ(t.begin(100000, kFull, at(0)), TeamTrials::kBatchSteps);
  EXPECT_EQ(t.begin(100, kFull, at(0)), 100u);
}

TEST(TeamTrials, TheNextTrialComesTenSecondsLater) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 2000, 1000), kFull);
  const double chosenAt = now;
  double startedAt = -1;
  while (now < chosenAt + TeamTrials::kEverySeconds + 1) {
    const double before = now;
    EXPECT_EQ(batch(t, now, 200, 0.1), kFull);  // 2000 steps/s, as in its round
    if (t.trying()) {  // (the batch was the full team's round)
      startedAt = before;
      break;
    }
  }
  EXPECT_NEAR(startedAt, chosenAt + TeamTrials::kEverySeconds, 0.1 + 1e-9);
  EXPECT_EQ(batch(t, now, 200, 0.1), 1) << "the second trial's second round";
}

TEST(TeamTrials, ARestartStartsATrialAtTheNextBatch) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 1000, 1400), 1);
  EXPECT_EQ(batch(t, now, 140, 0.1), 1);
  t.restart();
  EXPECT_EQ(batch(t, now, 64, 0.1), kFull) << "the full team's round";
  EXPECT_TRUE(t.trying());
}

TEST(TeamTrials, AChosenTeamThatSlowsDownStartsATrial) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 2000, 1000), kFull);
  // 20 % slower (the world's work varies): no trial
  for (int k = 0; k < 10; ++k) EXPECT_EQ(batch(t, now, 160, 0.1), kFull);
  EXPECT_FALSE(t.trying());
  // half speed over a round's worth of batches (two of 0.05 s): a trial at the next batch,
  // which now keeps one thread
  EXPECT_EQ(batch(t, now, 50, 0.05), kFull);
  EXPECT_EQ(batch(t, now, 50, 0.05), kFull);
  EXPECT_FALSE(t.trying());
  EXPECT_EQ(batch(t, now, 100, 0.1), kFull);
  EXPECT_TRUE(t.trying()) << "the slow-down started a trial";
  EXPECT_EQ(batch(t, now, 130, 0.1), 1);  // one thread at 1300 steps/s, two at 1000
  EXPECT_FALSE(t.trying());
  EXPECT_EQ(t.team(kFull), 1);
}

TEST(TeamTrials, StopDropsATrialUnderWay) {
  TeamTrials t;
  double now = 0;
  EXPECT_EQ(batch(t, now, 64, 0.1), kFull);
  EXPECT_TRUE(t.trying());
  t.stop();
  EXPECT_FALSE(t.trying());
  EXPECT_EQ(t.team(kFull), kFull);
  EXPECT_EQ(batch(t, now, 64, 0.05), kFull) << "a fresh trial: the full team's round again";
  EXPECT_TRUE(t.trying());
}
