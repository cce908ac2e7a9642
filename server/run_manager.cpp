#include "server/run_manager.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <thread>

#include "server/manager/recovery.hpp"
#include "server/run/run_record.hpp"

namespace pelletdem::server {

using Clock = LiveRun::Clock;

namespace {
/// The process's resident memory, bytes (/proc/self/statm).
double residentBytesOfThisProcess() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (!f) return 0;
  unsigned long size = 0, resident = 0;
  const int n = std::fscanf(f, "%lu %lu", &size, &resident);
  std::fclose(f);
  return n == 2 ? static_cast<double>(resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) : 0;
}

RunManager::Options completed(RunManager::Options o) {
  o.workers = std::max(1, o.workers);
  o.threadsPerRun = std::max(1, o.threadsPerRun);
  if (!o.residentBytes) o.residentBytes = residentBytesOfThisProcess;
  return o;
}
}  // namespace

RunManager::RunManager(RunStore& store, Options options)
    : options_(completed(std::move(options))),
      persistence_(store),
      queue_(options_.maxQueue),
      pool_({options_.workers, options_.threadsPerRun, options_.lendIdleThreads}),
      watchdog_({options_.maxRunMemory, options_.residentBytes, options_.watchdogPeriod, options_.memoryStopGrace, {}},
                persistence_, [](LiveRun& run) { notifyWatchers(run); }),
      execution_{persistence_, pool_, watchdog_, options_.persistInterval, options_.checkpointInterval,
                 options_.residentBytes} {
  executor_ = options_.executor ? options_.executor(persistence_) : std::make_unique<LocalExecutor>(execution_);
  runs_ = recoverRuns(persistence_, options_.stallSeconds, executor_->outside() ? executor_->name() : "");
  for (const auto& [id, rec] : runs_)
    if (rec->external) executor_->adopt(rec);
  executor_->start();
  pool_.start([this] { return workOne(); });
  watchdog_.start();
}

RunManager::~RunManager() { shutdown(); }

bool RunManager::workOne() {
  const std::shared_ptr<LiveRun> run = queue_.take();
  if (!run) return false;
  executor_->execute(run);
  return true;
}

std::shared_ptr<LiveRun> RunManager::registerLocked(RunRequest request) {
  if (executor_->outside()) request.attributes["executor"] = executor_->name();
  auto rec = std::make_shared<LiveRun>();
  std::string id;
  do id = newRunId("r");
  while (runs_.count(id) || persistence_.exists(id));
  rec->run = newRunRecord(id, RunState::Queued,
                          {request.scenarioJson, request.scenarioKind, request.pelletModel, request.chuteType,
                           request.attributes},
                          isoNow());
  rec->request = std::move(request);
  runs_[id] = rec;
  return rec;
}

RunSnapshot RunManager::submit(RunRequest request) {
  if (queue_.stopped()) throw ShuttingDownError("the server is shutting down");
  if (!persistence_.writable())
    throw StoreUnavailableError("the store cannot be written (" + persistence_.problem() + "); try again later");
  queue_.reserve();  // a place, filled once the file is written
  std::shared_ptr<LiveRun> rec;
  {
    std::lock_guard lock(mutex_);
    rec = registerLocked(std::move(request));
  }
  const std::string id = rec->run.runId;
  if (!persistence_.write(rec->run)) {
    {
      std::lock_guard lock(mutex_);
      runs_.erase(id);
    }
    queue_.unreserve();
    throw StoreUnavailableError("the store cannot be written (" + persistence_.problem() + "); try again later");
  }
  RunSnapshot queued;
  {
    std::lock_guard rlock(rec->m);
    queued = snapshotOf(*rec, false);
  }
  if (!queue_.fill(rec)) {
    // a shutdown began meanwhile: the run ends as the shutdown ends every queued run (it may
    // have marked it already)
    bool marked;
    {
      std::lock_guard rlock(rec->m);
      marked = interruptForShutdown(*rec);
    }
    if (marked) {
      persistence_.persist(*rec);
      notifyWatchers(*rec);
    }
    throw ShuttingDownError("the server is shutting down");
  }
  spdlog::info("run {}: queued ({} {}{}{})", id, rec->run.scenarioKind, rec->run.pelletModel,
               rec->run.chuteType.empty() ? "" : " ", rec->run.chuteType);
  return queued;
}

std::vector<RunSnapshot> RunManager::submitGroup(std::vector<RunRequest> requests, const std::string& groupId,
                                                 unsigned maxConcurrent) {
  if (queue_.stopped()) throw ShuttingDownError("the server is shutting down");
  if (!persistence_.writable())
    throw StoreUnavailableError("the store cannot be written (" + persistence_.problem() + "); try again later");
  const bool outside = executor_->outside();
  // a place for each in the local queue (a sweep is admitted by its own limit, not the queue's)
  std::size_t reserved = 0;
  if (!outside) {
    try {
      for (; reserved < requests.size(); ++reserved) queue_.reserve(false);
    } catch (...) {
      for (; reserved > 0; --reserved) queue_.unreserve();
      throw;
    }
  }
  std::vector<std::shared_ptr<LiveRun>> recs;
  {
    std::lock_guard lock(mutex_);
    for (auto& request : requests) {
      request.attributes["sweep_id"] = groupId;
      recs.push_back(registerLocked(std::move(request)));
    }
  }
  for (std::size_t k = 0; k < recs.size(); ++k)
    if (!persistence_.write(recs[k]->run)) {
      std::lock_guard lock(mutex_);
      for (const auto& r : recs) runs_.erase(r->run.runId);
      for (; reserved > 0; --reserved) queue_.unreserve();
      throw StoreUnavailableError("the store cannot be written (" + persistence_.problem() + "); try again later");
    }
  std::vector<RunSnapshot> out;
  for (const auto& rec : recs) {
    std::lock_guard rlock(rec->m);
    out.push_back(snapshotOf(*rec, false));
  }
  spdlog::info("sweep {}: {} runs queued", groupId, recs.size());
  if (outside && executor_->executeGroup(recs, groupId, maxConcurrent)) return out;
  for (const auto& rec : recs) {
    const bool queued = outside ? (queue_.push(rec), true) : queue_.fill(rec);
    if (!queued) {
      bool marked;
      {
        std::lock_guard rlock(rec->m);
        marked = interruptForShutdown(*rec);
      }
      if (marked) persistence_.persist(*rec);
    }
  }
  return out;
}

RunSnapshot RunManager::resume(const std::string& runId, RunRequest request) {
  auto rec = find(runId);
  RunSnapshot snap;
  {
    if (queue_.stopped()) throw ShuttingDownError("the server is shutting down");
    std::lock_guard rlock(rec->m);
    if (rec->state != RunState::Interrupted)
      throw WrongStateError("run " + runId + " is " + rec->run.state + "; only INTERRUPTED runs can be resumed");
    queue_.reserve();  // a place, filled once the file is written
    // the stored scenario stays the run's (the checkpoint's hash is of it); its attributes
    // (friction_from ...) are in rec->run already
    request.scenarioJson = rec->run.scenarioJson;
    rec->request = std::move(request);
    rec->state = RunState::Queued;
    rec->run.state = runStateName(RunState::Queued);
    rec->run.error.clear();
    rec->run.finishedAt.clear();
    rec->run.summary.reset();
    const auto it = rec->run.attributes.find("resumes");
    const int resumes = it == rec->run.attributes.end() ? 0 : std::atoi(it->second.c_str());
    rec->run.attributes["resumes"] = std::to_string(resumes + 1);
    // wall time spent by the earlier attempts (this attempt's own is wall_seconds)
    const auto earlier = rec->run.attributes.find("wall_seconds_earlier");
    const double before = earlier == rec->run.attributes.end() ? 0.0 : std::atof(earlier->second.c_str());
    rec->run.attributes["wall_seconds_earlier"] = formatSeconds(before + rec->run.wallSeconds);
    rec->run.wallSeconds = 0;
    rec->cancel = false;
    rec->interrupt = false;
    rec->abandoned = false;
    rec->cancelRequested = false;
    rec->resume = true;
    // the interrupted attempt's series is void: a checkpoint brings back its own (onResume)
    rec->samples.clear();
    rec->samplesOnDisk = false;
    rec->diskSampleCount = 0;
    rec->diskLatest.reset();
    ++rec->version;
    snap = snapshotOf(*rec, false);
  }
  persistence_.persist(*rec);
  bool interrupted = false;
  if (!queue_.fill(rec)) {
    // a shutdown began meanwhile: it ends the resumed run as it ends every queued one (it may
    // have marked it already)
    std::lock_guard rlock(rec->m);
    interrupted = interruptForShutdown(*rec);
  }
  if (interrupted) persistence_.persist(*rec);
  notifyWatchers(*rec);
  spdlog::info("run {}: queued again (resume)", runId);
  return snap;
}

std::shared_ptr<LiveRun> RunManager::find(const std::string& runId) const {
  std::lock_guard lock(mutex_);
  auto it = runs_.find(runId);
  if (it == runs_.end()) throw RunNotFoundError("run '" + runId + "' is not known");
  return it->second;
}

RunSnapshot RunManager::get(const std::string& runId, bool withTimeseries) const {
  auto rec = find(runId);
  RunSnapshot s;
  bool onDisk;
  {
    std::lock_guard lock(rec->m);
    s = snapshotOf(*rec, withTimeseries);
    onDisk = rec->samplesOnDisk;
  }
  if (withTimeseries && onDisk)
    s.stored.timeseries = persistence_.readSamples(runId, 0, std::numeric_limits<std::size_t>::max(), nullptr);
  return s;
}

std::vector<RunSnapshot> RunManager::listPage(const std::function<bool(RunState)>& keep,
                                              const std::string& pageToken, std::size_t limit,
                                              std::string* nextToken) const {
  // keys first (created_at, run id: the order of list()), then copies of the page's runs only
  struct Key {
    std::string createdAt, runId;
    std::shared_ptr<LiveRun> rec;
  };
  std::vector<Key> keys;
  {
    std::lock_guard lock(mutex_);
    keys.reserve(runs_.size());
    for (const auto& [id, r] : runs_) {
      std::lock_guard rlock(r->m);
      if (keep && !keep(r->state)) continue;
      keys.push_back({r->run.createdAt, id, r});
    }
  }
  std::sort(keys.begin(), keys.end(), [](const Key& a, const Key& b) {
    return std::tie(a.createdAt, a.runId) > std::tie(b.createdAt, b.runId);
  });
  std::size_t first = 0;
  if (!pageToken.empty()) {
    const auto bar = pageToken.find('|');
    const std::string created = bar == std::string::npos ? "" : pageToken.substr(0, bar);
    const std::string id = bar == std::string::npos ? "" : pageToken.substr(bar + 1);
    const bool createdOk = !created.empty() && created.size() <= 40 &&
                           std::all_of(created.begin(), created.end(), [](char c) {
                             return (c >= '0' && c <= '9') || c == 'T' || c == 'Z' || c == ':' || c == '.' || c == '-';
                           });
    if (!createdOk || !ResultsStore::validRunId(id))
      throw std::invalid_argument("page_token is not a page token of this server");
    // the first run after the token's (runs are never removed, so the order is stable)
    first = static_cast<std::size_t>(
        std::upper_bound(keys.begin(), keys.end(), std::make_pair(created, id),
                         [](const std::pair<std::string, std::string>& t, const Key& k) {
                           return std::tie(t.first, t.second) > std::tie(k.createdAt, k.runId);
                         }) -
        keys.begin());
  }
  const std::size_t end = limit == 0 ? keys.size() : std::min(keys.size(), first + limit);
  std::vector<RunSnapshot> out;
  out.reserve(end > first ? end - first : 0);
  for (std::size_t k = first; k < end; ++k) {
    std::lock_guard lock(keys[k].rec->m);
    out.push_back(snapshotOf(*keys[k].rec, false));
  }
  if (nextToken) *nextToken = end < keys.size() && end > first ? keys[end - 1].createdAt + "|" + keys[end - 1].runId : "";
  return out;
}

std::vector<RunSnapshot> RunManager::list() const { return listPage({}, "", 0, nullptr); }

RunSnapshot RunManager::cancel(const std::string& runId) {
  auto rec = find(runId);
  bool wasQueued = false, external = false;
  RunSnapshot snap;
  {
    std::lock_guard rlock(rec->m);
    if (isTerminal(rec->state))
      throw WrongStateError("run " + runId + " is already " + rec->run.state +
                            "; only QUEUED or RUNNING runs can be cancelled");
    rec->cancelRequested = true;
    external = rec->external;
    if (rec->state == RunState::Queued && !external) {
      queue_.remove(rec);
      rec->run.finishedAt = isoNow();
      // durable before anyone hears of it (the journal takes it even on a full disk)
      persistence_.journal(runId, {{"state", runStateName(RunState::Cancelled)}, {"finished_at", rec->run.finishedAt}});
      rec->state = RunState::Cancelled;
      rec->run.state = runStateName(RunState::Cancelled);
      wasQueued = true;
    }
    rec->cancel = true;
    ++rec->version;
    snap = snapshotOf(*rec, false);
  }
  spdlog::info("run {}: cancel requested ({})", runId,
               wasQueued ? "was queued" : external ? "its job is asked to stop" : "running");
  if (external) {
    try {
      executor_->cancel(rec);
    } catch (const std::exception& e) {
      throw StoreUnavailableError(std::string("the cancel did not reach the scheduler (") + e.what() +
                                  "); try again");
    }
  }
  if (wasQueued) persistence_.persist(*rec);
  notifyWatchers(*rec);
  return snap;
}

std::vector<solver::ForceSample> RunManager::timeSeries(const std::string& runId, std::size_t from, std::size_t max,
                                                        std::size_t* total, RunState* state) const {
  auto rec = find(runId);
  {
    std::lock_guard lock(rec->m);
    if (state) *state = rec->state;
    if (rec->state == RunState::Damaged)
      throw WrongStateError("run " + runId + " is DAMAGED: " + rec->run.error);
    if (!rec->samplesOnDisk) {
      if (total) *total = rec->samples.size();
      if (from >= rec->samples.size()) return {};
      const std::size_t end = from + std::min(max, rec->samples.size() - from);
      return {rec->samples.begin() + static_cast<std::ptrdiff_t>(from),
              rec->samples.begin() + static_cast<std::ptrdiff_t>(end)};
    }
  }
  return persistence_.readSamples(runId, from, max, total);  // a finished run: from its file
}

std::shared_ptr<Subscription> RunManager::subscribe(const std::string& runId, std::function<void()> wake) {
  return subscribeWatcher(*find(runId), std::move(wake));
}

bool RunManager::nextEvent(const std::string& runId, WatchCursor& cursor, WatchEvent& event) const {
  const auto rec = find(runId);
  return nextWatchEvent(*rec, cursor, event, [&](std::size_t from, std::size_t count) {
    return persistence_.readSamples(runId, from, count, nullptr);
  });
}

void RunManager::setStoreHealthListener(std::function<void(bool)> listener) {
  persistence_.setHealthListener(std::move(listener));
}

void RunManager::setHolderDescription(std::string text) { watchdog_.setHolder(std::move(text)); }

bool RunManager::shutdown(std::chrono::duration<double> grace) {
  watchdog_.stop();
  if (queue_.stopped() && pool_.empty()) return true;
  queue_.stop();
  std::vector<std::shared_ptr<LiveRun>> dequeued;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, rec] : runs_) {
      std::lock_guard rlock(rec->m);
      if (interruptForShutdown(*rec)) dequeued.push_back(rec);
    }
  }
  for (const auto& rec : dequeued) {
    persistence_.persist(*rec);
    notifyWatchers(*rec);
  }
  if (pool_.join(grace)) {
    executor_->stop();
    return true;
  }
  // Runs whose worker is writing the end state get up to a minute more (a large file with
  // snapshots); the caller exits the process when this returns.
  for (int k = 0; k < 1200; ++k) {
    bool writing = false;
    {
      std::lock_guard lock(mutex_);
      for (const auto& [id, rec] : runs_) {
        std::lock_guard rlock(rec->m);
        writing = writing || rec->finishing;
      }
    }
    if (!writing) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  // A run that does not react to its cancel flag: store it INTERRUPTED now and leave its
  // thread behind (the caller exits the process).
  std::vector<std::shared_ptr<LiveRun>> stuck;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, rec] : runs_) {
      std::lock_guard rlock(rec->m);
      // a run whose worker is writing its end state is not stuck: its own write wins
      if (rec->state == RunState::Running && !rec->finishing && !rec->external) stuck.push_back(rec);
    }
  }
  for (const auto& rec : stuck) {
    StoredRun copy;
    {
      std::lock_guard rlock(rec->m);
      rec->run.error = "interrupted by a server shutdown (the run did not stop in time)";
      rec->run.finishedAt = isoNow();
      copy = rec->run;
      copy.state = runStateName(RunState::Interrupted);
      copy.timeseries = rec->samples;
      rec->abandoned = true;
    }
    spdlog::error("run {}: did not stop within {:.0f} s of the shutdown; stored INTERRUPTED", copy.runId,
                  grace.count());
    persistence_.writeLast(copy);
  }
  pool_.detach();
  executor_->stop();
  return false;
}

}  // namespace pelletdem::server
