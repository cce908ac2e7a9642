#pragma once
/// The queue of runs waiting for a worker, and admission to it: first in, first out, at most
/// `maxQueue` places (reserved ones count), none once stopped.
///
/// A submit reserves a place before its run's file is written and fills it after: workers do
/// not pass a reserved place at the front, and a filled place keeps its order (the first
/// reserved place is the one filled, so the earliest reservation runs first whichever file is
/// written first).
///
/// Thread-safe: one mutex guards the places and the stop flag; take() waits on it. The queue
/// holds runs by shared_ptr and never looks into them or locks them, so a caller may hold a
/// run's lock while calling it (LiveRun::m before the queue's lock, never the reverse).
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>

namespace pelletdem::server {

struct LiveRun;

class RunQueue {
 public:
  using Entry = std::shared_ptr<LiveRun>;

  explicit RunQueue(std::size_t maxQueue) : maxQueue_(maxQueue) {}

  /// Reserves a place at the back. Throws ShuttingDownError once stopped, QueueFullError
  /// ("the run queue is full (N runs waiting; --max-queue)") when maxQueue places are taken.
  /// Without `bounded` only a stopped queue refuses (a sweep, admitted by its own limit).
  void reserve(bool bounded = true);
  /// Puts `run` into the first reserved place; false (nothing queued) if the queue was stopped
  /// meanwhile (the place went with it).
  bool fill(Entry run);
  /// Gives the first reserved place up (its run's file could not be written).
  void unreserve();
  /// Queues `run` at the back. Throws as reserve().
  void push(Entry run);
  /// Takes `run` out if it waits here (a cancel); false if it is not queued.
  bool remove(const Entry& run);
  /// The next run, waiting while the queue is empty or its front is reserved; nullptr once
  /// stopped (also if runs were waiting: stop() dropped them).
  Entry take();
  /// Drops every place and wakes every take(); later calls are refused. Idempotent.
  void stop();
  [[nodiscard]] bool stopped() const;
  /// Places taken, reserved ones included.
  [[nodiscard]] std::size_t size() const;

 private:
  void admitLocked() const;  // throws as reserve()

  const std::size_t maxQueue_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<Entry> places_;  // nullptr: a reserved place
  bool stopped_ = false;
};

}  // namespace pelletdem::server
