// The team trials' rule (solver/parallel/team_trials.hpp) on given batch times: the rounds and their
// minimum length, a decisive second round's early end, the choice of the faster team, the next
// trial 10 s later, a restart (the last choice's round first), and a trial started when the
// chosen team slows down. (tests/solver/batch_test.cpp runs the trials
// in a Simulation: they change no result.)
#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include "solver/parallel/team_trials.hpp"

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

// The first trial, the teams' slices alternating at `fullRate` and `oneRate` steps per second,
// batches of 0.05 s (each a slice), until it ends (each team's 0.1 s ends it whatever the
// rates: at most 4 slices): the team chosen, and the slices it took.
std::pair<int, int> firstTrial(TeamTrials& t, double& now, double fullRate, double oneRate) {
  auto steps = [](double rate, double seconds) { return static_cast<std::uint64_t>(std::lround(rate * seconds)); };
  int slices = 0;
  while (slices < 6 && (slices == 0 || t.trying())) {
    const bool full = slices % 2 == 0;  // (the full team's first: no choice before)
    EXPECT_EQ(batch(t, now, steps(full ? fullRate : oneRate, 0.05), 0.05), full ? kFull : 1) << "slice " << slices;
    ++slices;
  }
  EXPECT_FALSE(t.trying());
  return {t.team(kFull), slices};
}

}  // namespace

TEST(TeamTrials, RunBothTeamsAndKeepTheFaster) {
  // (decisive as soon as each team has run 64 steps: 4000 and 1500 steps per second after a
  // slice each, 2000 and 1000 after the full team's second, 1000 and 1400 after the full team's
  // second too; 1000 and 1100 not: after each team's 0.1 s)
  for (const auto& [fullRate, oneRate, want, batches] :
       {std::tuple{4000.0, 1500.0, kFull, 2}, std::tuple{2000.0, 1000.0, kFull, 4}, std::tuple{1000.0, 1400.0, 1, 3},
        std::tuple{1000.0, 1100.0, 1, 4}, std::tuple{1100.0, 1000.0, kFull, 4}}) {
    TeamTrials t;
    double now = 0;
    const auto [chosen, took] = firstTrial(t, now, fullRate, oneRate);
    EXPECT_EQ(chosen, want) << fullRate << " vs " << oneRate << " steps/s";
    EXPECT_EQ(took, batches) << fullRate << " vs " << oneRate << " steps/s";
  }
}

// A slice needs kSliceSeconds and kSliceSteps; a trial's end needs kRoundSteps of each team,
// then a decisive ratio or kRoundSeconds of each.
TEST(TeamTrials, SlicesAndRoundsNeedBothTheirTimeAndTheirSteps) {
  TeamTrials t;
  double now = 0;
  EXPECT_EQ(batch(t, now, 8, 0.05), kFull);  // 0.05 s but 8 steps: the slice goes on
  EXPECT_EQ(t.team(kFull), kFull);
  EXPECT_EQ(batch(t, now, 8, 0.001), kFull);  // 16 steps: the slice ends
  EXPECT_EQ(t.team(kFull), 1);
  EXPECT_EQ(batch(t, now, 16, 0.005), 1);  // 0.005 s: on
  EXPECT_EQ(t.team(kFull), 1);
  EXPECT_EQ(batch(t, now, 4, 0.005), 1);  // 0.01 s, 20 steps: ends; the rounds have 16 and 20 steps
  EXPECT_EQ(t.team(kFull), kFull);
  EXPECT_EQ(batch(t, now, 48, 0.1), kFull);  // 64 steps in 0.151 s
  EXPECT_EQ(batch(t, now, 44, 0.1), 1);      // 64 steps in 0.11 s: 1.37x decisive
  EXPECT_FALSE(t.trying());
  EXPECT_EQ(t.team(kFull), 1);
}

TEST(TeamTrials, BatchesEndAtTheirLimit) {
  TeamTrials t;
  EXPECT_EQ(t.begin(100000, kFull, at(0)), TeamTrials::kBatchSteps);
  EXPECT_EQ(t.begin(100, kFull, at(0)), 100u);
}

TEST(TeamTrials, TheNextTrialComesTenSecondsLater) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 2000, 1000).first, kFull);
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

// A restart starts a trial at the next batch; its first round is the last choice's team.
TEST(TeamTrials, ARestartStartsATrialAtTheNextBatchWithTheLastChoice) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 1000, 1400).first, 1);
  EXPECT_EQ(batch(t, now, 140, 0.1), 1);
  EXPECT_FALSE(t.trying());
  t.restart();
  EXPECT_EQ(batch(t, now, 140, 0.1), 1) << "one thread's round first: the last choice";
  EXPECT_TRUE(t.trying());
  EXPECT_EQ(batch(t, now, 300, 0.1), kFull) << "then the full team's";
  EXPECT_FALSE(t.trying());
  EXPECT_EQ(t.team(kFull), kFull) << "now the faster";
}

TEST(TeamTrials, AChosenTeamThatSlowsDownStartsATrial) {
  TeamTrials t;
  double now = 0;
  ASSERT_EQ(firstTrial(t, now, 2000, 1000).first, kFull);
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
