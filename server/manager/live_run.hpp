#pragma once
/// One run as the server holds it while it lives (LiveRun), the errors of the run manager's
/// calls, what a submit queues (RunRequest) and the consistent copy handed out (RunSnapshot).
/// Every unit of server/manager/ works on LiveRun; none of them owns it: RunManager's registry
/// and a running run's worker hold it by shared_ptr.
///
/// Locking: `LiveRun::m` guards every field but the atomics (`cancel`, `share.threads`) and
/// `share`'s other fields (the worker pool's lock guards those). It is the innermost lock but
/// for the queue's, the pool's, the watchdog's list and the store's: code holding `m` may call
/// RunQueue, WorkerPool, Watchdog and RunPersistence, never the reverse (none of those locks
/// `m` while holding its own).
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/manager/worker_pool.hpp"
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

class Subscription;

/// One run: what the store keeps plus the live state. Written by RunManager (submit, resume,
/// cancel, shutdown), the restart's recovery (before anyone else sees it), the run's worker
/// (executeRun) and the watchdog (failReason and the stop); read by all of them.
struct LiveRun {
  using Clock = std::chrono::steady_clock;

  mutable std::mutex m;
  StoredRun run;  // run.timeseries stays empty: the samples live in `samples`
  std::vector<solver::ForceSample> samples;
  // A finished run whose file holds its series keeps none of it in memory (nor its request's
  // spec): a server that has finished many runs does not grow with them. Only the count and
  // the latest sample stay.
  bool samplesOnDisk = false;
  std::size_t diskSampleCount = 0;
  std::optional<solver::ForceSample> diskLatest;
  RunState state = RunState::Queued;
  RunRequest request;
  std::atomic<bool> cancel{false};  // the solver's cancel flag
  ThreadShare share;                // its live thread count (WorkerPool)
  bool interrupt = false;  // the stop comes from a shutdown, not a cancel
  bool abandoned = false;  // stored INTERRUPTED by a shutdown that could not wait for it
  bool finishing = false;  // its worker is writing its end state (a shutdown must not overwrite it)
  // held by an executor outside this process (a Slurm job): the job writes its file, it
  // outlives a shutdown, and a restart takes it back (RunExecutor::adopt)
  bool external = false;
  bool cancelRequested = false;
  bool resume = false;     // queued again by resume(): go on from the checkpoint if it fits
  Clock::time_point lastCheckpoint{};
  std::string phase;
  double simulatedTime = 0;
  std::string startedAt;
  Clock::time_point started{};
  Clock::time_point lastPersist{};
  std::vector<std::string> warnings;
  std::uint64_t version = 0;  // moves with every change a watcher hears of
  std::vector<std::weak_ptr<Subscription>> subscribers;
  // the watchdog's view of a running run
  bool inSetup = false;           // from its start until its first event
  Clock::time_point lastEvent{};  // its last sample, phase, progress or resume
  double rssAtStart = 0;          // the process's resident bytes when it started
  std::string failReason;         // set by the watchdog: the run is stopped and ends FAILED
  Clock::time_point stopAsked{};  // when the watchdog stopped it for its memory
  bool memoryStop = false;
  double lastWriteSeconds = 0;  // its last persist's duration (spaces the next one)
};

/// The samples a run has (on disk or in memory); caller holds r.m.
std::size_t sampleCountOf(const LiveRun& r);
/// Its latest sample, if any; caller holds r.m.
std::optional<solver::ForceSample> latestSampleOf(const LiveRun& r);
/// The snapshot of a run (its in-memory series with `withTimeseries`: a finished run's is on
/// disk, read by the caller); caller holds r.m.
RunSnapshot snapshotOf(const LiveRun& r, bool withTimeseries);
/// What the store gets of a run: its record with its in-memory series and the attributes of
/// its live state (started_at, phase, warnings); wall seconds up to `now` if `running`.
/// Caller holds r.m.
StoredRun storedCopyOf(const LiveRun& r, bool running, LiveRun::Clock::time_point now);
/// Drops a finished, stored run's series and request from memory, keeping the sample count,
/// the latest sample and the measured phase's duration; caller holds r.m.
void releaseFinished(LiveRun& r);
/// Marks a run that had not finished as stopped by a shutdown (interrupt and cancel set); a
/// QUEUED one becomes INTERRUPTED at once ("interrupted by a server shutdown before it
/// started"). Returns true for that case (its file is to be written). A run held outside the
/// process (external) is left as it is. Caller holds r.m.
bool interruptForShutdown(LiveRun& r);

/// "%.6g" of a number of seconds (log lines and attributes).
std::string formatSeconds(double s);

}  // namespace pelletdem::server
