#pragma once
/// Where the server's runs compute: the seam between the run manager (registry, queue,
/// admission, persistence, watchers) and what runs the solver.
///
/// A worker of the pool takes a queued run and hands it to the executor (execute). The local
/// executor computes it on that worker thread and returns at its end (executeRun). An outside
/// executor (Slurm: server/slurm/) submits it and returns at once; the run is then `external`
/// (LiveRun): a job elsewhere writes its file, the executor follows the job and publishes its
/// states, a shutdown leaves it running and a restart hands it back (adopt).
#include <memory>
#include <string>
#include <vector>

#include "server/manager/live_run.hpp"
#include "server/manager/run_execution.hpp"

namespace pelletdem::server {

class RunExecutor {
 public:
  virtual ~RunExecutor() = default;
  /// "local", "slurm": the run's `executor` attribute.
  [[nodiscard]] virtual std::string name() const = 0;
  /// Whether its runs compute outside this process (and outlive it).
  [[nodiscard]] virtual bool outside() const = 0;
  /// Takes charge of a run a worker took from the queue (QUEUED; one that is not any more
  /// when the executor looks is left as it is). Called on a worker thread.
  virtual void execute(const std::shared_ptr<LiveRun>& run) = 0;
  /// Takes charge of a group of QUEUED runs at once (a sweep; `maxConcurrent` of them at a
  /// time, 0: no limit), in the submitting thread: true if it did (Slurm: one job array),
  /// false if the runs are to be queued one by one (local). Throws StoreUnavailableError if
  /// the scheduler refused the group (the runs are then FAILED with the reason).
  virtual bool executeGroup(const std::vector<std::shared_ptr<LiveRun>>& /*runs*/, const std::string& /*groupId*/,
                            unsigned /*maxConcurrent*/) {
    return false;
  }
  /// Asks an external run to stop; it ends CANCELLED (or as its job ended first). Throws
  /// std::runtime_error if the request did not reach the scheduler.
  virtual void cancel(const std::shared_ptr<LiveRun>& /*run*/) {}
  /// A restart found the run QUEUED or RUNNING under this executor: follow it again (it is
  /// external already). Called once per run before start().
  virtual void adopt(const std::shared_ptr<LiveRun>& /*run*/) {}
  /// Starts following (after the restart's adopt calls) and stops (the shutdown: the jobs go on).
  virtual void start() {}
  virtual void stop() {}
};

/// Today's pool: the run computes on the worker thread that took it.
class LocalExecutor : public RunExecutor {
 public:
  explicit LocalExecutor(ExecutionContext& context) : context_(context) {}
  [[nodiscard]] std::string name() const override { return "local"; }
  [[nodiscard]] bool outside() const override { return false; }
  void execute(const std::shared_ptr<LiveRun>& run) override { executeRun(run, context_); }

 private:
  ExecutionContext& context_;
};

}  // namespace pelletdem::server
