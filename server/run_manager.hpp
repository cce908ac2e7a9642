#pragma once
/// The run manager: a bounded queue, a pool of workers that run scenarios with the solver,
/// cancellation, progress fan-out to any number of watchers and persistence through a RunStore
/// (ResultsStore on disk). No gRPC or protobuf here (server/simulation_service.cpp maps it to
/// the API).
///
/// A run is a state machine QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED, plus
/// INTERRUPTED when the server stops (or died) while the run was queued or running. Its file is
/// written at submit, at start, every `persistInterval` while it runs, and at the end.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "server/store/results_store.hpp"
#include "server/store/run_state.hpp"
#include "solver/scenarios/scenario.hpp"

namespace pelletdem::server {

/// Errors of the manager's calls (mapped to gRPC codes by the service).
class RunNotFoundError : public std::runtime_error {  // NOT_FOUND
 public:
  using std::runtime_error::runtime_error;
};
class QueueFullError : public std::runtime_error {  // RESOURCE_EXHAUSTED
 public:
  using std::runtime_error::runtime_error;
};
class WrongStateError : public std::runtime_error {  // FAILED_PRECONDITION
 public:
  using std::runtime_error::runtime_error;
};
class ShuttingDownError : public std::runtime_error {  // UNAVAILABLE
 public:
  using std::runtime_error::runtime_error;
};
/// The store cannot be written (full, read-only, gone): UNAVAILABLE, retryable; the message
/// says why in a few words and names no server path.
class StoreUnavailableError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What a submit queues: the solver spec plus the labels the store keeps.
struct RunRequest {
  solver::scenarios::ScenarioSpec spec;
  bool threadsGiven = false;  ///< the scenario asked for spec.threads; else the server chooses
  double duration = 0;        ///< s of the measured phase (rotation, flow ...), for progress
  std::string scenarioJson;   ///< complete scenario, canonical JSON
  std::string scenarioKind, pelletModel, chuteType;
  std::map<std::string, std::string> attributes;  ///< stored with the run (e.g. friction_from)
  double maxRunSeconds = 0;   ///< wall-clock limit of the run (0: none); passing it ends it FAILED
  double memoryEstimate = 0;  ///< bytes the run was admitted with (api::CostEstimate)
  /// Called on the worker before the run starts, to complete the spec (a custom chute's STL is
  /// read again, safely, here rather than held in the queue); throws to fail the run.
  std::function<void(solver::scenarios::ScenarioSpec&)> materialize;
};

/// A consistent copy of one run at one instant.
struct RunSnapshot {
  StoredRun stored;  ///< timeseries only when asked for
  RunState state = RunState::Queued;
  std::string phase;
  double simulatedTime = 0;  ///< s in the current phase
  int threads = 0;           ///< live thread count while RUNNING (idle workers' threads lent)
  double duration = 0;       ///< s of the measured phase
  double etaSeconds = -1;    ///< wall-clock seconds left; < 0 unknown
  std::string startedAt;
  bool cancelRequested = false;
  std::vector<std::string> warnings;
  std::size_t sampleCount = 0;
  std::optional<solver::ForceSample> latestSample;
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

/// A watcher's registration; wake() is called (on some worker thread, no manager lock held)
/// whenever the run changes. cancel() returns once no wake() is running and none will follow.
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

class RunManager {
 public:
  struct Options {
    int workers = 1;                ///< runs at once
    int threadsPerRun = 1;          ///< OpenMP threads of each run (the scenario may ask fewer)
    std::size_t maxQueue = 64;      ///< queued runs (not counting the running ones)
    double persistInterval = 2.0;   ///< s of wall-clock time between writes of a running run
    /// Lend the threads of idle workers (workers x threadsPerRun in all) to the running runs
    /// that did not ask for a thread count; results do not depend on the thread count.
    bool lendIdleThreads = true;
    /// s of wall-clock time between checkpoints of a run that can be checkpointed (tumbling
    /// can, chute: their measured phase); 0: none. A checkpoint is taken at the first sample after that.
    double checkpointInterval = 60.0;
    /// Bytes of resident memory one run may use (0: no limit): a run charged with more ends
    /// FAILED. A run is charged with the process's growth since the earliest running run
    /// started, shared among the running runs in proportion to their admitted estimates (exact
    /// with one run at a time).
    double maxRunMemory = 0;
    /// The process's resident memory in bytes (default: /proc/self/statm).
    std::function<double()> residentBytes;
    /// s between the watchdog's looks at the running runs (wall time, memory), the store's
    /// health and the heartbeat.
    double watchdogPeriod = 0.1;
    /// A run that ignores a memory stop this long is journaled FAILED and the process exits
    /// (status 4) before the machine runs out of memory; the restart keeps it FAILED.
    double memoryStopGrace = 5.0;
    /// A server death counts against a run that had shown no progress (no sample, phase or
    /// progress event) for this long: once during its set-up, twice in a row otherwise, and the
    /// run ends FAILED instead of being resumed (no crash loop).
    double stallSeconds = 5.0;
  };

  /// Rebuilds the run list from the store: runs that were QUEUED or RUNNING when the last server
  /// stopped are marked INTERRUPTED (and their files rewritten), unless the journal holds their
  /// end state or they stalled the last server when it died (then FAILED, with the reason);
  /// unreadable files are listed DAMAGED. Then starts the workers and the watchdog.
  RunManager(RunStore& store, Options options);
  ~RunManager();
  RunManager(const RunManager&) = delete;
  RunManager& operator=(const RunManager&) = delete;

  /// Queues a run (its file is written QUEUED before this returns) and returns it as queued.
  /// Throws QueueFullError, ShuttingDownError, StoreError.
  RunSnapshot submit(RunRequest request);
  /// Throws RunNotFoundError.
  [[nodiscard]] RunSnapshot get(const std::string& runId, bool withTimeseries = false) const;
  /// Every run, newest first (no time series).
  [[nodiscard]] std::vector<RunSnapshot> list() const;
  /// A page of the runs, newest first: those `keep` accepts (by state), after the run of
  /// `pageToken` ("" : from the newest), at most `limit` (0: no limit). `*nextToken` is the token
  /// of the page's last run when more follow, else "". Only the page's runs are copied. Throws
  /// std::invalid_argument for a token this manager did not make.
  [[nodiscard]] std::vector<RunSnapshot> listPage(const std::function<bool(RunState)>& keep,
                                                  const std::string& pageToken, std::size_t limit,
                                                  std::string* nextToken) const;
  /// Cancels a queued run at once, or asks a running one to stop (it stops within the solver's
  /// cancel check, well under a second). Throws RunNotFoundError, WrongStateError (finished).
  RunSnapshot cancel(const std::string& runId);
  /// Queues an INTERRUPTED run again (`request`: its stored scenario, prepared again). It goes
  /// on from its last checkpoint when there is one that fits (same solver version, same
  /// scenario), else from the beginning; either way its result equals an uninterrupted run's.
  /// Throws RunNotFoundError, WrongStateError (not INTERRUPTED), QueueFullError,
  /// ShuttingDownError, StoreError.
  RunSnapshot resume(const std::string& runId, RunRequest request);
  /// Samples [from, from + max) (fewer at the end) and the total count. A finished run's come
  /// from its file (only what is stored is served). Throws RunNotFoundError, WrongStateError
  /// (a DAMAGED run).
  std::vector<solver::ForceSample> timeSeries(const std::string& runId, std::size_t from, std::size_t max,
                                              std::size_t* total, RunState* state) const;

  /// Whether the store takes writes (false after a failed write until a probe succeeds).
  [[nodiscard]] bool storeWritable() const { return storeWritable_.load(); }
  /// Told (on some thread) whenever storeWritable() changes, and once at once.
  void setStoreHealthListener(std::function<void(bool writable)> listener);
  /// The first line of the store's lock file (who holds it), written with the heartbeat.
  void setHolderDescription(std::string text);

  /// Registers a watcher of a run. Throws RunNotFoundError.
  std::shared_ptr<Subscription> subscribe(const std::string& runId, std::function<void()> wake);
  /// The watcher's next event, if any (false: nothing new now; once cursor.finishedSent, the
  /// stream is over). Order: the initial State, the samples so far (replay), then live
  /// samples, state changes and progress, and finally Finished.
  bool nextEvent(const std::string& runId, WatchCursor& cursor, WatchEvent& event) const;

  /// Stops accepting runs, marks queued ones INTERRUPTED, interrupts the running ones (stored
  /// INTERRUPTED with their partial series) and joins the workers. Returns false if a run did
  /// not stop within `grace`: it is stored INTERRUPTED anyway and its thread is detached, so the
  /// caller must end the process. Idempotent.
  bool shutdown(std::chrono::duration<double> grace = std::chrono::seconds(10));

 private:
  struct Record;
  class Observer;

  void workerLoop();
  void rebalanceThreads();  // mutex_ held
  void execute(const std::shared_ptr<Record>& rec);
  /// Writes the run's file (with its stored series if it keeps them on disk); false (logged,
  /// the store marked unwritable) if the store refused it.
  bool persist(const std::shared_ptr<Record>& rec);
  /// Writes a stored copy (under the store's lock); false (logged) if the store refused it.
  bool writeStored(const StoredRun& copy);
  void notify(const std::shared_ptr<Record>& rec);
  std::shared_ptr<Record> find(const std::string& runId) const;
  static RunSnapshot snapshotLocked(const Record& rec, bool withTimeseries);
  /// Samples [from, from + count) of a run's stored series (finished runs: their samples are
  /// not kept in memory); `*total` the number stored.
  std::vector<solver::ForceSample> readStoredSamples(const std::string& runId, std::size_t from, std::size_t count,
                                                     std::size_t* total) const;

  void watchdogLoop();
  void watchRuns();
  void heartbeat();
  /// Marks the store (un)writable and tells the listener on a change.
  void setStoreWritable(bool writable, const std::string& why = {});
  /// Appends a journal record (an end state, before it is published); false (logged) if not.
  bool journal(const std::string& runId, const std::map<std::string, std::string>& fields);

  RunStore& store_;
  Options options_;
  std::atomic<bool> storeWritable_{true};
  std::string storeProblem_;  // under healthMutex_
  std::mutex healthMutex_;
  std::function<void(bool)> healthListener_;  // under healthMutex_
  std::string holder_;                        // under healthMutex_
  std::thread watchdog_;
  std::mutex watchdogMutex_;
  std::condition_variable watchdogCv_;
  bool watchdogStop_ = false;
  std::vector<std::shared_ptr<Record>> running_;  // under mutex_, in start order
  mutable std::mutex mutex_;  // runs_, queue_, stopping_
  std::condition_variable queueCv_;
  std::condition_variable exitCv_;
  std::size_t exitedWorkers_ = 0;
  std::map<std::string, std::shared_ptr<Record>> runs_;
  std::deque<std::shared_ptr<Record>> queue_;
  bool stopping_ = false;
  mutable std::mutex storeMutex_;  // one store call at a time (HDF5 is not built thread-safe)
  std::vector<std::thread> workers_;
};

}  // namespace pelletdem::server
