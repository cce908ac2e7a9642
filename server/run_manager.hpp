#pragma once
/// The run manager: the coordinator of a run's life in the server. It holds the registry of
/// every run the server knows (by id) and wires the units of server/manager/ together: the
/// queue and its admission (RunQueue), the worker pool and its thread lending (WorkerPool,
/// each worker executing runs with executeRun), the watch fan-out (watch_fanout.hpp), the
/// persistence through a RunStore (RunPersistence; ResultsStore on disk), the restart's
/// recovery (recoverRuns) and the watchdog (Watchdog). No gRPC or protobuf here
/// (server/simulation_service.cpp maps it to the API).
///
/// A run is a state machine QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED, plus
/// INTERRUPTED when the server stops (or died) while the run was queued or running. Its file is
/// written at submit, at start, every `persistInterval` while it runs, and at the end.
///
/// Thread-safe. Lock order: the registry's lock, then a run's lock (LiveRun::m), then the
/// units' own locks (queue, pool, watchdog, store, store health), which never nest.
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "server/manager/executor.hpp"
#include "server/manager/live_run.hpp"
#include "server/manager/run_execution.hpp"
#include "server/manager/run_persistence.hpp"
#include "server/manager/run_queue.hpp"
#include "server/manager/watch_fanout.hpp"
#include "server/manager/watchdog.hpp"
#include "server/manager/worker_pool.hpp"
#include "server/store/results_store.hpp"
#include "server/store/run_state.hpp"

namespace pelletdem::server {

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
    /// Makes the executor the workers hand their runs to (executor.hpp); empty: the local
    /// one (the run computes on the worker's thread). An outside executor's runs (Slurm jobs)
    /// carry its name in their `executor` attribute, outlive a shutdown and are adopted again
    /// by the next server's executor of that name.
    std::function<std::unique_ptr<RunExecutor>(RunPersistence&)> executor;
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
  /// Queues a group of runs (a sweep, `groupId`, stored in each run's `sweep_id`): every file
  /// is written before the executor takes them, all at once when it can (a Slurm job array, at
  /// most `maxConcurrent` at a time). All or none: throws as submit() before any is queued; the
  /// queue's --max-queue does not apply (the caller bounds the group's size).
  std::vector<RunSnapshot> submitGroup(std::vector<RunRequest> requests, const std::string& groupId,
                                       unsigned maxConcurrent);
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
  /// cancel check, well under a second); a run an outside executor holds (a submitted job) is
  /// cancelled there and ends CANCELLED once its job has ended. Throws RunNotFoundError,
  /// WrongStateError (finished), StoreUnavailableError (the scheduler refused the cancel).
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
  [[nodiscard]] bool storeWritable() const { return persistence_.writable(); }
  /// The executor's name ("local", "slurm").
  [[nodiscard]] std::string executorName() const { return executor_->name(); }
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
  /// INTERRUPTED with their partial series) and joins the workers; an outside executor's runs
  /// (submitted jobs) go on and are left as they are. Returns false if a run did
  /// not stop within `grace`: it is stored INTERRUPTED anyway and its thread is detached, so the
  /// caller must end the process. Idempotent.
  bool shutdown(std::chrono::duration<double> grace = std::chrono::seconds(10));

 private:
  std::shared_ptr<LiveRun> find(const std::string& runId) const;
  /// A new QUEUED run of `request` under a fresh id in the registry (its file not yet written;
  /// an outside executor's name in its `executor` attribute). mutex_ held.
  std::shared_ptr<LiveRun> registerLocked(RunRequest request);
  /// Takes the next queued run and executes it; false once the queue is stopped (a worker's
  /// loop).
  bool workOne();

  Options options_;
  RunPersistence persistence_;
  RunQueue queue_;
  WorkerPool pool_;
  Watchdog watchdog_;
  ExecutionContext execution_;
  std::unique_ptr<RunExecutor> executor_;
  mutable std::mutex mutex_;  // runs_: taken before any run's lock
  std::map<std::string, std::shared_ptr<LiveRun>> runs_;
};

}  // namespace pelletdem::server
