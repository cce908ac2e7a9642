#pragma once
/// Watch fan-out: any number of watchers of one run, each pulling the run's events at its own
/// pace. Nothing is queued per watcher: a run keeps its samples (in memory while it lives, in
/// its file once finished) and a watcher's cursor says how far it got, so a slow watcher only
/// lags (it gets every sample, and the latest of several progress changes), and neither a slow
/// nor a vanished one holds the run's worker up.
///
/// Who does what: the run's writers (its worker, the manager's calls, the watchdog) change the
/// LiveRun under its lock, bump its `version`, release the lock and call notifyWatchers(); that
/// calls each live watcher's wake() with no run lock held. The watcher then calls
/// nextWatchEvent() (from wake() or any thread of its own) until it returns false.
/// nextWatchEvent() locks the run; it reads a finished run's samples through `readStored`
/// (the store's lock), before it takes the run's lock.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "server/manager/live_run.hpp"

namespace pelletdem::server {

/// A watcher's registration; wake() is called (on some worker thread, no manager lock held)
/// whenever the run changes. cancel() returns once no wake() is running and none will follow.
/// Dropping the last shared_ptr of it unregisters it too.
class Subscription {
 public:
  explicit Subscription(std::function<void()> wake) : wake_(std::move(wake)) {}
  void notify();
  void cancel();

 private:
  std::mutex mutex_;
  bool active_ = true;
  std::function<void()> wake_;
};

/// Where a watcher is in a run's event sequence (owned by the watcher, advanced by nextEvent).
struct WatchCursor {
  bool started = false;
  std::size_t nextSample = 0;
  std::size_t replayEnd = 0;  ///< samples that existed when the watch began
  RunState lastState = RunState::Queued;
  std::uint64_t seenVersion = 0;
  bool finishedSent = false;
  /// A finished run's series, read from the store once for this watcher (finished runs keep
  /// their samples on disk only).
  std::shared_ptr<const std::vector<solver::ForceSample>> storedSamples;
  std::size_t storedFrom = 0;  ///< index of storedSamples' first sample (read in chunks)
};

struct WatchEvent {
  enum class Type { State, Progress, Sample, Finished } type = Type::State;
  RunSnapshot snapshot;  ///< without timeseries
  std::optional<solver::ForceSample> sample;  ///< Sample events
  std::size_t sampleIndex = 0;
  bool replay = false;
};

/// Registers a watcher of `run` (takes its lock) and drops the registrations that are gone.
std::shared_ptr<Subscription> subscribeWatcher(LiveRun& run, std::function<void()> wake);

/// Wakes every live watcher of `run`: takes the run's lock to collect them (dropping the ones
/// that are gone), releases it, then calls each wake(). Call with no run lock held.
void notifyWatchers(LiveRun& run);

/// Samples [from, from + count) of a finished run's stored series (a chunk for one watcher).
using StoredSampleReader = std::function<std::vector<solver::ForceSample>(std::size_t from, std::size_t count)>;

/// Samples a watcher reads from a finished run's file at a time.
inline constexpr std::size_t kWatchChunk = 4096;

/// The watcher's next event, if any (false: nothing new now; once cursor.finishedSent, the
/// stream is over). Order: the initial State, the samples so far (replay), then live samples,
/// state changes and progress, and finally Finished. Throws what `readStored` throws.
bool nextWatchEvent(const LiveRun& run, WatchCursor& cursor, WatchEvent& event, const StoredSampleReader& readStored);

}  // namespace pelletdem::server
