#pragma once
/// The worker pool: `workers` threads that each take and execute runs until told to stop, and
/// the lending of idle workers' threads to the running runs.
///
/// The server's share of the machine is workers x threadsPerRun threads. A running run holds a
/// ThreadShare from lend() to giveBack(): its own count (the scenario's, capped at
/// threadsPerRun, or threadsPerRun when it asked for none) plus, if it asked for none and
/// lending is on, an equal part of what the running runs leave unused (earliest lent first for
/// the remainder). The solver reads `ThreadShare::threads` at every step; results do not
/// depend on it.
///
/// Thread-safe: one mutex guards the list of shares lent and the count of workers that
/// exited; it is never held while a worker executes a run, and it locks nothing else (callers
/// may hold a run's lock). The pool knows nothing of runs, the queue or the store: a worker
/// calls the `work` function it was started with, which takes one run, executes it and
/// returns true, or returns false once the queue is stopped (the worker then exits).
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace pelletdem::server {

/// The thread count of one running run. `threads` is written by the pool (under its lock) and
/// read by anyone; `base`, `lendable` and `label` are set by lend() and read under the pool's
/// lock. A share must stay alive from lend() to giveBack().
struct ThreadShare {
  std::atomic<int> threads{1};  ///< the live count
  int base = 1;                 ///< its own count
  bool lendable = false;        ///< may borrow idle workers' threads (asked for no count)
  std::string label;            ///< for the log (the run id)
};

class WorkerPool {
 public:
  struct Options {
    int workers = 1;        ///< threads taking runs (at least 1)
    int threadsPerRun = 1;  ///< a run's own share at most (at least 1)
    bool lendIdleThreads = true;
  };

  explicit WorkerPool(Options options);
  /// Joins the workers that are still joinable (call join() or detach() first: a worker that
  /// never exits would block here).
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  /// Starts the workers; each calls `work` until it returns false. Once only.
  void start(std::function<bool()> work);

  /// The count a run gets of its own: `asked` (none: threadsPerRun) capped to
  /// [1, threadsPerRun], with a warning naming `label` when capped.
  [[nodiscard]] int ownThreads(std::optional<int> asked, const std::string& label) const;
  /// Counts `share` as running with `base` threads of its own (lendable: it may borrow) and
  /// spreads the spare threads again. Returns its live count.
  int lend(ThreadShare& share, int base, bool lendable, std::string label);
  /// It runs no more: its threads go back to the others that may borrow.
  void giveBack(ThreadShare& share);
  /// The shares lent now, in the order they were lent.
  [[nodiscard]] std::size_t lentCount() const;

  /// Waits up to `grace` for every worker to exit (its `work` returned false) and joins them:
  /// true if they did (also when there are none).
  bool join(std::chrono::duration<double> grace);
  /// Leaves the workers that did not exit behind (the caller ends the process).
  void detach();
  /// No workers are held (never started, joined or detached).
  [[nodiscard]] bool empty() const;

  [[nodiscard]] const Options& options() const { return options_; }

 private:
  void rebalance();  // mutex_ held

  Options options_;
  mutable std::mutex mutex_;
  std::condition_variable exitCv_;
  std::size_t exited_ = 0;             // under mutex_
  std::vector<ThreadShare*> lent_;     // under mutex_, in lend order
  std::vector<std::thread> threads_;   // start(), join(), detach(): the owner's thread only
};

}  // namespace pelletdem::server
