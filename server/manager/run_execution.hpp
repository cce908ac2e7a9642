#pragma once
/// Executes one run on the calling worker thread, from QUEUED to its end state: marks it
/// RUNNING, takes its thread share from the pool and puts it under the watchdog, completes its
/// spec (RunRequest::materialize), picks its checkpoint when it resumes, runs the solver with
/// an observer that feeds samples, phases and progress into the LiveRun, wakes its watchers
/// and writes its file every persistInterval (at most a tenth of the time goes to those
/// writes) and its checkpoints, and at the end writes the finished run (writeFinishedRun:
/// FAILED and CANCELLED journaled first) before it publishes the end state. A run that is no
/// longer QUEUED when its worker takes it (cancelled, interrupted) is left as it is.
///
/// Writes the LiveRun under its lock (never holding it across a store call that takes the
/// run's lock, a solver step or a wake()).
#include <functional>
#include <memory>

#include "server/manager/live_run.hpp"
#include "server/manager/run_persistence.hpp"
#include "server/manager/watchdog.hpp"
#include "server/manager/worker_pool.hpp"

namespace pelletdem::server {

struct ExecutionContext {
  RunPersistence& persistence;
  WorkerPool& pool;
  Watchdog& watchdog;
  double persistInterval = 2.0;     ///< s of wall-clock time between writes of a running run
  double checkpointInterval = 60.0;  ///< s between checkpoints (0: none)
  std::function<double()> residentBytes;  ///< the process's resident memory, bytes
};

void executeRun(const std::shared_ptr<LiveRun>& run, ExecutionContext& context);

}  // namespace pelletdem::server
