#pragma once
/// The team trials of a small world (SimulationConfig::trialTeams): which thread team runs the
/// next batch of steps. What the threads share costs a different amount on every machine and
/// every minute, so the batches are timed on the full team and on one thread, the faster runs on
/// until the next trial: kEverySeconds later; at the next batch after restart() (the work of a
/// step changed: a wall set moving or stopped); or at the next batch after the chosen team ran,
/// over a round's worth of batches, at less than kSlowerThan of the rate it had in its round (the
/// host slowed: on this project's two-core machine both cores at times run at about half speed
/// together, and two threads then lost to one on drum-179 while a trial chosen before kept two).
/// A trial alternates slices of at least kSliceSeconds and kSliceSteps on the two teams, the
/// last choice's first (the full team's before any), and ends when each team has run
/// kRoundSteps and one's rate is more than kDecisive times the other's, or when each has run
/// kRoundSeconds: a clearly slower team costs a slice, not a round (drum-179's two threads,
/// 1.5-2x slower than one on a host whose cores are far apart, would cost 3 % of its 1 s
/// benchmark in a round of 0.1 s; a slice of 0.01 s is a few batches, and a 1 ms hiccup of the
/// host's in it is well under the kDecisive margin), and the slices' alternation compares the
/// teams on the same stretch of the run (a drum that starts turning costs 1.4x more a step
/// after 0.1 s: the team timed first had the cheaper steps).
/// No result depends on it, only which threads run the steps. Pure: the caller passes the times.
#include <algorithm>
#include <chrono>
#include <cstdint>

namespace pelletdem::solver {

class TeamTrials {
 public:
  using Clock = std::chrono::steady_clock;
  static constexpr double kRoundSeconds = 0.1, kEverySeconds = 10.0, kSlowerThan = 0.7;
  static constexpr double kSliceSeconds = 0.01, kDecisive = 1.25;
  static constexpr std::uint64_t kRoundSteps = 64, kSliceSteps = 16, kBatchSteps = 512;

  /// The team of the next batch for a full team of `full` (>= 1) threads: the one under trial,
  /// else the last trial's choice, else the full team.
  [[nodiscard]] int team(int full) const {
    const int t = trying_ > 0 ? trying_ : chosen_;
    return t > 0 ? std::min(t, full) : full;
  }
  /// Before a batch on a full team of `full` (> 1) threads at `now`: starts a trial when one is
  /// due. Returns the most steps the batch may take (it ends there, so that the trial moves on
  /// and the chosen team's rate is watched; a batch's end changes no result).
  std::uint64_t begin(std::uint64_t maxSteps, int full, Clock::time_point now) {
    if (trying_ == 0 && now >= next_) {
      trying_ = chosen_ == 1 ? 1 : full;  // the last choice first
      full_ = full;
      seconds_[0] = seconds_[1] = sliceSeconds_ = 0;
      steps_[0] = steps_[1] = sliceSteps_ = 0;
    }
    return std::min(maxSteps, kBatchSteps);
  }
  /// After that batch: it took `steps` steps in `seconds` s, ending at `now`.
  void end(std::uint64_t steps, double seconds, Clock::time_point now) {
    if (trying_ == 0) return watch(steps, seconds, now);
    const int round = trying_ == 1 ? 1 : 0;  // (the full team has two threads or more)
    seconds_[round] += seconds;
    steps_[round] += steps;
    sliceSeconds_ += seconds;
    sliceSteps_ += steps;
    if (sliceSeconds_ < kSliceSeconds || sliceSteps_ < kSliceSteps) return;  // the slice goes on
    sliceSeconds_ = 0;
    sliceSteps_ = 0;
    // the rates, steps per second, compared without dividing
    const double fullRate = static_cast<double>(steps_[0]) * seconds_[1];
    const double oneRate = static_cast<double>(steps_[1]) * seconds_[0];
    const bool measured = steps_[0] >= kRoundSteps && steps_[1] >= kRoundSteps;
    const bool done = measured && ((seconds_[0] >= kRoundSeconds && seconds_[1] >= kRoundSeconds) ||
                                   fullRate > kDecisive * oneRate || oneRate > kDecisive * fullRate);
    if (!done) {
      trying_ = round == 0 ? 1 : full_;  // the other team's slice
      return;
    }
    const int kept = oneRate > fullRate ? 1 : 0;  // one thread only when it is faster
    chosen_ = kept;  // (0: the full team, whatever it is then)
    chosenRate_ = static_cast<double>(steps_[kept]) / seconds_[kept];
    trying_ = 0;
    next_ = now + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(kEverySeconds));
    watchSteps_ = 0;
    watchSeconds_ = 0;
  }
  /// A trial at the next batch (the work of a step changed: the last choice is stale).
  void restart() {
    trying_ = 0;
    next_ = {};
  }
  /// The trials do not apply now (the world grew): a trial under way is dropped, and starts
  /// afresh when they apply again.
  void stop() { trying_ = 0; }
  [[nodiscard]] bool trying() const { return trying_ > 0; }

 private:
  void watch(std::uint64_t steps, double seconds, Clock::time_point now) {
    if (!(chosenRate_ > 0)) return;  // no trial has chosen yet
    watchSteps_ += steps;
    watchSeconds_ += seconds;
    if (watchSeconds_ < kRoundSeconds || watchSteps_ < kRoundSteps) return;
    if (static_cast<double>(watchSteps_) < kSlowerThan * chosenRate_ * watchSeconds_) next_ = now;
    watchSteps_ = 0;
    watchSeconds_ = 0;
  }

  int chosen_ = 0;  ///< the last trial's choice: 1, or 0 for the full team
  int trying_ = 0;  ///< the team under trial (0: none running; 1: one thread's round)
  int full_ = 0;    ///< the full team of the trial under way
  double sliceSeconds_ = 0;  ///< the slice under way
  std::uint64_t sliceSteps_ = 0;
  double seconds_[2] = {0, 0};  ///< per round (its slices together): the full team, one thread
  std::uint64_t steps_[2] = {0, 0};
  double chosenRate_ = 0;  ///< steps per second of the chosen team in its round
  double watchSeconds_ = 0;  ///< the chosen team's batches since the trial or the last look
  std::uint64_t watchSteps_ = 0;
  Clock::time_point next_{};  ///< when the next trial starts
};

}  // namespace pelletdem::solver
