#include "server/manager/worker_pool.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace pelletdem::server {

WorkerPool::WorkerPool(Options options) : options_(options) {
  options_.workers = std::max(1, options_.workers);
  options_.threadsPerRun = std::max(1, options_.threadsPerRun);
}

WorkerPool::~WorkerPool() {
  for (auto& t : threads_)
    if (t.joinable()) t.join();
}

void WorkerPool::start(std::function<bool()> work) {
  for (int i = 0; i < options_.workers; ++i)
    threads_.emplace_back([this, work] {
      while (work()) {
      }
      std::lock_guard lock(mutex_);
      ++exited_;
      exitCv_.notify_all();
    });
}

int WorkerPool::ownThreads(std::optional<int> asked, const std::string& label) const {
  const int wanted = asked.value_or(options_.threadsPerRun);
  if (wanted > options_.threadsPerRun)
    spdlog::warn("run {}: asks for {} threads; capped at --threads-per-run {}", label, wanted,
                 options_.threadsPerRun);
  return std::clamp(wanted, 1, options_.threadsPerRun);
}

int WorkerPool::lend(ThreadShare& share, int base, bool lendable, std::string label) {
  std::lock_guard lock(mutex_);
  share.base = base;
  share.lendable = lendable;
  share.label = std::move(label);
  lent_.push_back(&share);
  rebalance();
  return share.threads.load();
}

void WorkerPool::giveBack(ThreadShare& share) {
  std::lock_guard lock(mutex_);
  lent_.erase(std::remove(lent_.begin(), lent_.end(), &share), lent_.end());
  rebalance();
}

std::size_t WorkerPool::lentCount() const {
  std::lock_guard lock(mutex_);
  return lent_.size();
}

void WorkerPool::rebalance() {
  // whatever the running runs do not use is spread over those that did not ask for a thread
  // count, earliest first
  const int total = options_.workers * options_.threadsPerRun;
  int used = 0;
  std::vector<ThreadShare*> lendable;
  for (ThreadShare* s : lent_) {
    used += s->base;
    if (s->lendable && options_.lendIdleThreads) lendable.push_back(s);
  }
  const int spare = std::max(0, total - used);
  for (ThreadShare* s : lent_) s->threads.store(s->base);
  const int n = static_cast<int>(lendable.size());
  for (int i = 0; i < n; ++i) {
    const int t = lendable[i]->base + spare / n + (i < spare % n ? 1 : 0);
    if (t != lendable[i]->threads.load()) spdlog::debug("run {}: {} threads", lendable[i]->label, t);
    lendable[i]->threads.store(t);
  }
}

bool WorkerPool::join(std::chrono::duration<double> grace) {
  bool exited;
  {
    std::unique_lock lock(mutex_);
    exited = exitCv_.wait_for(lock, grace, [&] { return exited_ >= threads_.size(); });
  }
  if (!exited) return false;
  for (auto& t : threads_) t.join();
  threads_.clear();
  return true;
}

void WorkerPool::detach() {
  for (auto& t : threads_) t.detach();
  threads_.clear();
}

bool WorkerPool::empty() const { return threads_.empty(); }

}  // namespace pelletdem::server
