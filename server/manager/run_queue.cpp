#include "server/manager/run_queue.hpp"

#include <algorithm>
#include <string>

#include "server/manager/live_run.hpp"

namespace pelletdem::server {

void RunQueue::admitLocked() const {
  if (stopped_) throw ShuttingDownError("the server is shutting down");
  if (places_.size() >= maxQueue_)
    throw QueueFullError("the run queue is full (" + std::to_string(maxQueue_) + " runs waiting; --max-queue)");
}

void RunQueue::reserve(bool bounded) {
  std::lock_guard lock(mutex_);
  if (bounded)
    admitLocked();
  else if (stopped_)
    throw ShuttingDownError("the server is shutting down");
  places_.push_back(nullptr);
}

bool RunQueue::fill(Entry run) {
  {
    std::lock_guard lock(mutex_);
    auto slot = std::find(places_.begin(), places_.end(), nullptr);
    if (slot == places_.end() || stopped_) return false;
    *slot = std::move(run);
  }
  cv_.notify_one();
  return true;
}

void RunQueue::unreserve() {
  std::lock_guard lock(mutex_);
  if (auto it = std::find(places_.begin(), places_.end(), nullptr); it != places_.end()) places_.erase(it);
}

void RunQueue::push(Entry run) {
  {
    std::lock_guard lock(mutex_);
    admitLocked();
    places_.push_back(std::move(run));
  }
  cv_.notify_one();
}

bool RunQueue::remove(const Entry& run) {
  std::lock_guard lock(mutex_);
  auto it = std::find(places_.begin(), places_.end(), run);
  if (it == places_.end()) return false;
  places_.erase(it);
  return true;
}

RunQueue::Entry RunQueue::take() {
  std::unique_lock lock(mutex_);
  cv_.wait(lock, [&] { return stopped_ || (!places_.empty() && places_.front()); });
  if (stopped_) return nullptr;
  Entry run = std::move(places_.front());
  places_.pop_front();
  return run;
}

void RunQueue::stop() {
  {
    std::lock_guard lock(mutex_);
    stopped_ = true;
    places_.clear();
  }
  cv_.notify_all();
}

bool RunQueue::stopped() const {
  std::lock_guard lock(mutex_);
  return stopped_;
}

std::size_t RunQueue::size() const {
  std::lock_guard lock(mutex_);
  return places_.size();
}

}  // namespace pelletdem::server
