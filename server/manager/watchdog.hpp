#pragma once
/// The watchdog: a thread that looks at the running runs every `period` and stops the ones
/// past their wall-time limit or their share of memory (they end FAILED with the reason), ends
/// the process when a run ignores a memory stop for `memoryStopGrace`, writes the heartbeat
/// into the store's lock file (who holds it, each running run's phase and how long it has
/// shown no progress: what a restart's recovery reads) and probes an unwritable store.
///
/// Memory: a run is charged with the process's growth since the earliest running run started,
/// shared among the running runs in proportion to their admitted estimates.
///
/// Reads the runs it watches (under each run's lock); writes only their stop fields
/// (failReason, memoryStop, stopAsked, cancel, version). Thread-safe: its own lock guards the
/// list of watched runs and the holder text; it is never held while a run's lock is taken.
/// look() and heartbeat() may be called from any thread (tests call them without start()).
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/manager/live_run.hpp"
#include "server/manager/run_persistence.hpp"

namespace pelletdem::server {

class Watchdog {
 public:
  struct Options {
    double maxRunMemory = 0;               ///< bytes a run may be charged with (0: no limit)
    std::function<double()> residentBytes;  ///< the process's resident memory, bytes
    double period = 0.1;                    ///< s between looks
    double memoryStopGrace = 5.0;           ///< s a run may ignore a memory stop
    /// Ends the process after a run ignored its memory stop (journaled FAILED first);
    /// default: flush and _Exit(4).
    std::function<void()> exitProcess;
  };

  /// `notify`: tells a run's watchers it changed (called with no lock held).
  Watchdog(Options options, RunPersistence& persistence, std::function<void(LiveRun&)> notify);
  ~Watchdog();
  Watchdog(const Watchdog&) = delete;
  Watchdog& operator=(const Watchdog&) = delete;

  void start();
  /// Stops and joins the thread. Idempotent.
  void stop();

  /// Watches a run from its start (`run.rssAtStart` set by the caller) to forget().
  void watch(std::shared_ptr<LiveRun> run);
  void forget(const std::shared_ptr<LiveRun>& run);
  /// The runs watched now, in start order.
  [[nodiscard]] std::vector<std::shared_ptr<LiveRun>> watched() const;

  /// One look at the watched runs at `now`.
  void look(LiveRun::Clock::time_point now);
  /// Writes the lock file's text: the holder, "heartbeat <time>", then a line
  /// "run <id> <phase|setup|-> <quiet s>" per running run.
  void heartbeat();
  /// The lock file's first line (default "pelletdemd pid N"); writes the heartbeat at once.
  void setHolder(std::string text);

 private:
  void loop();

  Options options_;
  RunPersistence& persistence_;
  std::function<void(LiveRun&)> notify_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;                             // under mutex_
  std::vector<std::shared_ptr<LiveRun>> runs_;    // under mutex_, in start order
  std::string holder_;                            // under mutex_
  std::thread thread_;
};

}  // namespace pelletdem::server
