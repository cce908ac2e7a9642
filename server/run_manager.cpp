#include "server/run_manager.hpp"

#include <malloc.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <limits>
#include <cstdio>
#include <sstream>
#include <thread>

#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/core/state_archive.hpp"

namespace pelletdem::server {

namespace sc = solver::scenarios;
using Clock = std::chrono::steady_clock;

namespace {

std::string fmtSeconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", s);
  return buf;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

void Subscription::notify() {
  std::lock_guard lock(mutex_);
  if (active_ && wake_) wake_();
}

void Subscription::cancel() {
  std::lock_guard lock(mutex_);
  active_ = false;
}

/// One run: what the store keeps plus the live state. `m` guards everything but `cancel`.
struct RunManager::Record {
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
  std::atomic<bool> cancel{false};
  std::atomic<int> threads{1};  // the run's live thread count (RunManager::rebalanceThreads)
  int baseThreads = 1;          // its own share: the scenario's or --threads-per-run
  bool lendable = false;        // may borrow idle workers' threads (no thread count asked)
  bool interrupt = false;  // the stop comes from a shutdown, not a cancel
  bool abandoned = false;  // stored INTERRUPTED by a shutdown that could not wait for it
  bool finishing = false;  // its worker is writing its end state (a shutdown must not overwrite it)
  bool cancelRequested = false;
  bool resume = false;     // queued again by resume(): go on from the checkpoint if it fits
  Clock::time_point lastCheckpoint{};
  std::string phase;
  double simulatedTime = 0;
  std::string startedAt;
  Clock::time_point started{};
  Clock::time_point lastPersist{};
  std::vector<std::string> warnings;
  std::uint64_t version = 0;
  std::vector<std::weak_ptr<Subscription>> subscribers;
  // the watchdog's view of a running run
  bool inSetup = false;                 // from its start until its first event
  Clock::time_point lastEvent{};        // its last sample, phase, progress or resume
  double rssAtStart = 0;                // the process's resident bytes when it started
  std::string failReason;               // set by the watchdog: the run is stopped and ends FAILED
  Clock::time_point stopAsked{};        // when the watchdog stopped it for its memory
  bool memoryStop = false;
  double lastWriteSeconds = 0;          // its last persist's duration (spaces the next one)
};

namespace {
template <class Rec>
std::size_t sampleCountOf(const Rec& r) {
  return r.samplesOnDisk ? r.diskSampleCount : r.samples.size();
}
template <class Rec>
std::optional<solver::ForceSample> latestSampleOf(const Rec& r) {
  if (r.samplesOnDisk) return r.diskLatest;
  if (r.samples.empty()) return std::nullopt;
  return r.samples.back();
}
/// Drops a finished, stored run's series and request from memory (caller holds r.m).
template <class Rec>
void releaseFinished(Rec& r) {
  r.diskSampleCount = r.samples.size();
  r.diskLatest = r.samples.empty() ? std::nullopt : std::optional<solver::ForceSample>(r.samples.back());
  std::vector<solver::ForceSample>().swap(r.samples);
  r.samplesOnDisk = true;
  const double duration = r.request.duration;
  r.request = {};
  r.request.duration = duration;
}
}  // namespace

/// Feeds the solver's progress into the record (on the run's worker thread).
class RunManager::Observer : public sc::RunObserver {
 public:
  Observer(RunManager& manager, std::shared_ptr<Record> rec)
      : manager_(manager), rec_(std::move(rec)) {}

  void onPhase(const std::string& phase) override {
    {
      std::lock_guard lock(rec_->m);
      rec_->inSetup = false;
      rec_->lastEvent = Clock::now();
      rec_->phase = phase;
      rec_->simulatedTime = 0;  // each phase counts its own simulated time
      ++rec_->version;
    }
    spdlog::info("run {}: phase {}", rec_->run.runId, phase);
    after();
  }
  void onSample(const solver::ForceSample& sample, double progress) override {
    {
      std::lock_guard lock(rec_->m);
      rec_->inSetup = false;
      rec_->lastEvent = Clock::now();
      rec_->samples.push_back(sample);
      rec_->run.progress = std::clamp(progress, 0.0, 1.0);
      rec_->simulatedTime = sample.time;
      ++rec_->version;
    }
    after();
  }
  bool checkpointDue() override {
    const double every = manager_.options_.checkpointInterval;
    std::lock_guard lock(rec_->m);
    return every > 0 && Clock::now() - rec_->lastCheckpoint >= std::chrono::duration<double>(every);
  }
  void onCheckpoint(std::string&& state, double simulatedTime) override {
    const auto t0 = Clock::now();
    StoredCheckpoint c;
    c.solverVersion = PELLETDEM_VERSION;
    {
      std::lock_guard lock(rec_->m);
      c.scenarioHash = fnv1a64(rec_->run.scenarioJson);
    }
    c.simulatedTime = simulatedTime;
    c.state = std::move(state);
    try {
      manager_.store_.writeCheckpoint(rec_->run.runId, c);  // its own file: no store lock needed
    } catch (const std::exception& e) {
      // the run goes on; a later resume starts from the previous checkpoint or the beginning
      spdlog::error("run {}: checkpoint not written: {}", rec_->run.runId, e.what());
      std::lock_guard lock(rec_->m);
      rec_->lastCheckpoint = Clock::now();
      return;
    }
    std::size_t samples;
    {
      std::lock_guard lock(rec_->m);
      rec_->lastCheckpoint = Clock::now();
      samples = rec_->samples.size();
      rec_->run.attributes["checkpoint_time"] = fmtSeconds(simulatedTime);
      rec_->run.attributes["checkpoint_samples"] = std::to_string(samples);
    }
    spdlog::info("run {}: checkpoint at t = {:.3f} s ({} samples, {:.1f} MB, {:.0f} ms)", rec_->run.runId,
                 simulatedTime, samples, static_cast<double>(c.state.size()) / 1e6,
                 std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  }
  void onResume(const std::vector<solver::ForceSample>& soFar) override {
    {
      std::lock_guard lock(rec_->m);
      rec_->inSetup = false;
      rec_->lastEvent = Clock::now();
      rec_->samples = soFar;
      ++rec_->version;
    }
    spdlog::info("run {}: resumed from its checkpoint ({} samples kept)", rec_->run.runId, soFar.size());
    after();
  }
  /// Progress without a sample: watchers hear of it at most 10 times a second.
  void onProgress(double progress, double simulatedTime) override {
    {
      std::lock_guard lock(rec_->m);
      rec_->inSetup = false;
      rec_->lastEvent = Clock::now();
      rec_->run.progress = std::clamp(progress, 0.0, 1.0);
      rec_->simulatedTime = simulatedTime;
      ++rec_->version;
    }
    const auto now = Clock::now();
    if (now - lastProgressNotify_ < std::chrono::milliseconds(100)) return;
    lastProgressNotify_ = now;
    after();
  }

 private:
  void after() {
    manager_.notify(rec_);
    bool due;
    {
      // a long series takes long to write: at most a tenth of the time goes to its writes
      std::lock_guard lock(rec_->m);
      const double every = std::max(manager_.options_.persistInterval, 10 * rec_->lastWriteSeconds);
      due = Clock::now() - rec_->lastPersist >= std::chrono::duration<double>(every);
    }
    if (due) manager_.persist(rec_);
  }

  RunManager& manager_;
  std::shared_ptr<Record> rec_;
  Clock::time_point lastProgressNotify_{};
};

// ---------------------------------------------------------------------------------------------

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

/// The last heartbeat of the server that held the store before: run id -> (phase, quiet s).
std::map<std::string, std::pair<std::string, double>> lastHeartbeat(const std::string& lockText) {
  std::map<std::string, std::pair<std::string, double>> out;
  std::istringstream in(lockText);
  for (std::string line; std::getline(in, line);) {
    std::istringstream l(line);
    std::string tag, id, phase;
    double quiet = 0;
    if (l >> tag >> id >> phase >> quiet && tag == "run") out[id] = {phase, quiet};
  }
  return out;
}
}  // namespace

RunManager::RunManager(RunStore& store, Options options) : store_(store), options_(options) {
  options_.workers = std::max(1, options_.workers);
  options_.threadsPerRun = std::max(1, options_.threadsPerRun);
  if (!options_.residentBytes) options_.residentBytes = residentBytesOfThisProcess;
  std::vector<std::string> skipped;
  std::vector<DamagedRun> damaged;
  std::vector<StoredRun> stored;
  std::vector<JournalRecord> journaled;
  {
    std::lock_guard lock(storeMutex_);
    // without their series: a finished run's samples are read from its file when asked for
    stored = store_.readAll(&skipped, &damaged, false);
    journaled = store_.readJournal();
  }
  for (const auto& s : skipped) spdlog::warn("store: unreadable run file: {}", s);
  std::map<std::string, const JournalRecord*> lastJournaled;  // the last record of each run
  for (const auto& j : journaled) lastJournaled[j.runId] = &j;
  const auto beats = lastHeartbeat(store_.previousLockText());
  std::vector<std::shared_ptr<Record>> rewrite;
  for (auto& s : stored) {
    auto rec = std::make_shared<Record>();
    const auto state = runStateFromName(s.state);
    rec->state = state.value_or(RunState::Failed);
    rec->samplesOnDisk = true;
    rec->diskSampleCount = s.sampleCount;
    if (!s.timeseries.empty()) rec->diskLatest = s.timeseries.back();
    s.timeseries.clear();
    rec->run = std::move(s);
    if (auto it = rec->run.attributes.find("started_at"); it != rec->run.attributes.end())
      rec->startedAt = it->second;
    if (auto it = rec->run.attributes.find("warnings"); it != rec->run.attributes.end())
      rec->warnings = warningsFromAttribute(it->second);
    if (auto it = rec->run.attributes.find("phase"); it != rec->run.attributes.end())
      rec->phase = it->second;
    const std::string id = rec->run.runId;
    if (!state || rec->state == RunState::Damaged) {
      rec->run.error = "unknown stored state '" + rec->run.state + "'";
      rec->state = RunState::Failed;
      rec->run.state = runStateName(RunState::Failed);
    }
    // the journal's end state wins over a file that was not written after it
    const bool open = rec->state == RunState::Queued || rec->state == RunState::Running ||
                      rec->state == RunState::Interrupted;
    if (const auto j = lastJournaled.find(id); open && j != lastJournaled.end()) {
      const auto& f = j->second->fields;
      const auto st = f.count("state") ? runStateFromName(f.at("state")) : std::nullopt;
      if (st == RunState::Failed || st == RunState::Cancelled) {
        spdlog::warn("run {}: its file says {}, its journal {}: {}", id, rec->run.state, f.at("state"),
                     f.count("error") ? f.at("error") : "");
        rec->state = *st;
        rec->run.state = runStateName(*st);
        rec->run.error = f.count("error") ? f.at("error") : "";
        rec->run.finishedAt = f.count("finished_at") ? f.at("finished_at") : isoNow();
        rewrite.push_back(rec);
      }
    }
    if (rec->state == RunState::Running) {
      // it died with the last server: resumed (INTERRUPTED) unless it had stalled that server
      const auto beat = beats.find(id);
      const double quiet = beat == beats.end() ? 0.0 : beat->second.second;
      const bool setup = beat != beats.end() && beat->second.first == "setup";
      const bool stalled = quiet >= options_.stallSeconds;
      const auto prev = rec->run.attributes.find("stalled_deaths");
      const int stalls = (stalled ? 1 : 0) + (stalled && prev != rec->run.attributes.end() ? std::atoi(prev->second.c_str()) : 0);
      std::string failed;
      if (stalled && setup)
        failed = fmt::format("the server died during this run's set-up, {:.0f} s without progress; not resumed (a "
                             "set-up that takes the server down would do it again)", quiet);
      else if (stalls >= 2)
        failed = fmt::format("the server died twice in a row while this run showed no progress (the last time for "
                             "{:.0f} s); not resumed (no crash loop)", quiet);
      if (!failed.empty()) {
        spdlog::error("run {}: {}", id, failed);
        rec->state = RunState::Failed;
        rec->run.state = runStateName(RunState::Failed);
        rec->run.error = failed;
        rec->run.attributes.erase("stalled_deaths");
        journal(id, {{"state", runStateName(RunState::Failed)}, {"error", failed}, {"finished_at", isoNow()}});
      } else {
        spdlog::warn("run {}: was RUNNING when the last server died; now INTERRUPTED", id);
        rec->run.error = "the server stopped while the run was RUNNING";
        rec->state = RunState::Interrupted;
        rec->run.state = runStateName(RunState::Interrupted);
        if (stalls > 0)
          rec->run.attributes["stalled_deaths"] = std::to_string(stalls);
        else
          rec->run.attributes.erase("stalled_deaths");
      }
      if (rec->run.finishedAt.empty()) rec->run.finishedAt = isoNow();
      rewrite.push_back(rec);
    } else if (rec->state == RunState::Queued) {
      spdlog::warn("run {}: was QUEUED when the last server stopped; now INTERRUPTED", id);
      rec->run.error = "the server stopped while the run was QUEUED";
      rec->state = RunState::Interrupted;
      rec->run.state = runStateName(RunState::Interrupted);
      if (rec->run.finishedAt.empty()) rec->run.finishedAt = isoNow();
      rewrite.push_back(rec);
    }
    runs_[id] = rec;
  }
  for (const auto& d : damaged) {
    if (runs_.count(d.runId)) continue;
    auto rec = std::make_shared<Record>();
    rec->state = RunState::Damaged;
    rec->run.runId = d.runId;
    rec->run.state = runStateName(RunState::Damaged);
    rec->run.error = "the run's file cannot be read: " + d.reason;
    rec->run.createdAt = d.modifiedAt;
    rec->samplesOnDisk = false;
    spdlog::error("run {}: DAMAGED: {}", d.runId, rec->run.error);
    runs_[d.runId] = rec;
  }
  // the runs whose state changed here are written again (with their stored series)
  std::vector<JournalRecord> keep;
  for (const auto& rec : rewrite)
    if (!persist(rec) && isTerminal(rec->state) && rec->state != RunState::Interrupted)
      keep.push_back({rec->run.runId, {{"state", rec->run.state}, {"error", rec->run.error},
                                       {"finished_at", rec->run.finishedAt}}});
  // the journal keeps only what no file holds yet
  if (!journaled.empty() || !keep.empty()) {
    try {
      std::lock_guard lock(storeMutex_);
      store_.rewriteJournal(keep);
    } catch (const std::exception& e) {
      spdlog::error("store: journal not compacted: {}", storeErrorSummary(e.what()));
    }
  }
  spdlog::info("store {}: {} runs ({} marked INTERRUPTED or FAILED, {} DAMAGED)", store_.location(), runs_.size(),
               rewrite.size(), damaged.size());
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { workerLoop(); });
  watchdog_ = std::thread([this] { watchdogLoop(); });
}

RunManager::~RunManager() { shutdown(); }

RunSnapshot RunManager::submit(RunRequest request) {
  auto rec = std::make_shared<Record>();
  {
    std::lock_guard lock(mutex_);
    if (stopping_) throw ShuttingDownError("the server is shutting down");
    if (!storeWritable_.load()) {
      std::lock_guard hlock(healthMutex_);
      throw StoreUnavailableError("the store cannot be written (" + storeProblem_ + "); try again later");
    }
    if (queue_.size() >= options_.maxQueue)
      throw QueueFullError("the run queue is full (" + std::to_string(options_.maxQueue) +
                           " runs waiting; --max-queue)");
    std::string id;
    do id = newRunId("r");
    while (runs_.count(id) || store_.exists(id));
    rec->run = newRunRecord(id, RunState::Queued,
                            {request.scenarioJson, request.scenarioKind, request.pelletModel, request.chuteType,
                             request.attributes},
                            isoNow());
    rec->request = std::move(request);
    runs_[id] = rec;
    queue_.push_back(nullptr);  // a reserved slot, filled once the file is written
  }
  const std::string id = rec->run.runId;
  if (!writeStored(rec->run)) {
    std::lock_guard lock(mutex_);
    runs_.erase(id);
    if (auto it = std::find(queue_.begin(), queue_.end(), nullptr); it != queue_.end())
      queue_.erase(it);
    std::lock_guard hlock(healthMutex_);
    throw StoreUnavailableError("the store cannot be written (" + storeProblem_ + "); try again later");
  }
  RunSnapshot queued;
  {
    std::lock_guard rlock(rec->m);
    queued = snapshotLocked(*rec, false);
  }
  {
    std::lock_guard lock(mutex_);
    auto slot = std::find(queue_.begin(), queue_.end(), nullptr);
    if (slot == queue_.end() || stopping_)  // a shutdown began meanwhile (it marked the run)
      throw ShuttingDownError("the server is shutting down");
    *slot = rec;
  }
  queueCv_.notify_one();
  spdlog::info("run {}: queued ({} {}{}{})", id, rec->run.scenarioKind, rec->run.pelletModel,
               rec->run.chuteType.empty() ? "" : " ", rec->run.chuteType);
  return queued;
}

RunSnapshot RunManager::resume(const std::string& runId, RunRequest request) {
  auto rec = find(runId);
  RunSnapshot snap;
  {
    std::lock_guard lock(mutex_);
    if (stopping_) throw ShuttingDownError("the server is shutting down");
    std::lock_guard rlock(rec->m);
    if (rec->state != RunState::Interrupted)
      throw WrongStateError("run " + runId + " is " + rec->run.state + "; only INTERRUPTED runs can be resumed");
    if (queue_.size() >= options_.maxQueue)
      throw QueueFullError("the run queue is full (" + std::to_string(options_.maxQueue) +
                           " runs waiting; --max-queue)");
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
    rec->run.attributes["wall_seconds_earlier"] = fmtSeconds(before + rec->run.wallSeconds);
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
    queue_.push_back(rec);
    snap = snapshotLocked(*rec, false);
  }
  persist(rec);
  queueCv_.notify_one();
  notify(rec);
  spdlog::info("run {}: queued again (resume)", runId);
  return snap;
}

std::shared_ptr<RunManager::Record> RunManager::find(const std::string& runId) const {
  std::lock_guard lock(mutex_);
  auto it = runs_.find(runId);
  if (it == runs_.end()) throw RunNotFoundError("run '" + runId + "' is not known");
  return it->second;
}

RunSnapshot RunManager::snapshotLocked(const Record& rec, bool withTimeseries) {
  RunSnapshot s;
  s.stored = rec.run;
  if (withTimeseries) s.stored.timeseries = rec.samples;  // get() reads a finished run's from the store
  s.state = rec.state;
  s.phase = rec.phase;
  s.simulatedTime = rec.simulatedTime;
  s.threads = rec.state == RunState::Running ? rec.threads.load() : 0;
  s.duration = rec.request.duration;
  s.startedAt = rec.startedAt;
  s.cancelRequested = rec.cancelRequested;
  s.warnings = rec.warnings;
  s.sampleCount = sampleCountOf(rec);
  s.latestSample = latestSampleOf(rec);
  if (rec.state == RunState::Running) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - rec.started).count();
    s.stored.wallSeconds = elapsed;
    const double p = rec.run.progress;
    if (p > 0.002) s.etaSeconds = elapsed * (1 - p) / p;
  } else if (isTerminal(rec.state)) {
    s.etaSeconds = 0;
  }
  return s;
}

RunSnapshot RunManager::get(const std::string& runId, bool withTimeseries) const {
  auto rec = find(runId);
  RunSnapshot s;
  bool onDisk;
  {
    std::lock_guard lock(rec->m);
    s = snapshotLocked(*rec, withTimeseries);
    onDisk = rec->samplesOnDisk;
  }
  if (withTimeseries && onDisk)
    s.stored.timeseries = readStoredSamples(runId, 0, std::numeric_limits<std::size_t>::max(), nullptr);
  return s;
}

std::vector<solver::ForceSample> RunManager::readStoredSamples(const std::string& runId, std::size_t from,
                                                               std::size_t count, std::size_t* total) const {
  try {
    std::lock_guard lock(storeMutex_);
    return store_.readSeries(runId, from, count, total);
  } catch (const RunNotFound&) {
    if (total) *total = 0;  // (its first write failed: nothing stored)
    return {};
  } catch (const std::exception& e) {
    spdlog::error("run {}: cannot read its stored series: {}", runId, e.what());
    throw;
  }
}

std::vector<RunSnapshot> RunManager::listPage(const std::function<bool(RunState)>& keep,
                                              const std::string& pageToken, std::size_t limit,
                                              std::string* nextToken) const {
  // keys first (created_at, run id: the order of list()), then copies of the page's runs only
  struct Key {
    std::string createdAt, runId;
    std::shared_ptr<Record> rec;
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
    out.push_back(snapshotLocked(*keys[k].rec, false));
  }
  if (nextToken) *nextToken = end < keys.size() && end > first ? keys[end - 1].createdAt + "|" + keys[end - 1].runId : "";
  return out;
}

std::vector<RunSnapshot> RunManager::list() const { return listPage({}, "", 0, nullptr); }

RunSnapshot RunManager::cancel(const std::string& runId) {
  auto rec = find(runId);
  bool wasQueued = false;
  RunSnapshot snap;
  {
    std::lock_guard lock(mutex_);
    std::lock_guard rlock(rec->m);
    if (isTerminal(rec->state))
      throw WrongStateError("run " + runId + " is already " + rec->run.state +
                            "; only QUEUED or RUNNING runs can be cancelled");
    rec->cancelRequested = true;
    if (rec->state == RunState::Queued) {
      auto it = std::find(queue_.begin(), queue_.end(), rec);
      if (it != queue_.end()) queue_.erase(it);
      rec->run.finishedAt = isoNow();
      // durable before anyone hears of it (the journal takes it even on a full disk)
      journal(runId, {{"state", runStateName(RunState::Cancelled)}, {"finished_at", rec->run.finishedAt}});
      rec->state = RunState::Cancelled;
      rec->run.state = runStateName(RunState::Cancelled);
      wasQueued = true;
    }
    rec->cancel = true;
    ++rec->version;
    snap = snapshotLocked(*rec, false);
  }
  spdlog::info("run {}: cancel requested ({})", runId, wasQueued ? "was queued" : "running");
  if (wasQueued) persist(rec);
  notify(rec);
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
  return readStoredSamples(runId, from, max, total);  // a finished run: from its file
}

std::shared_ptr<Subscription> RunManager::subscribe(const std::string& runId,
                                                    std::function<void()> wake) {
  auto rec = find(runId);
  auto sub = std::make_shared<Subscription>(std::move(wake));
  std::lock_guard lock(rec->m);
  // drop the watchers that are gone: a finished run is never notified again, and each expired
  // weak_ptr kept its Subscription's memory (~150 bytes a WatchRun) for the server's life
  auto& v = rec->subscribers;
  v.erase(std::remove_if(v.begin(), v.end(), [](const auto& w) { return w.expired(); }), v.end());
  v.push_back(sub);
  return sub;
}

bool RunManager::nextEvent(const std::string& runId, WatchCursor& c, WatchEvent& ev) const {
  auto rec = find(runId);
  if (!c.finishedSent) {
    // a finished run's samples come from its file, a chunk at a time (a long series is never
    // read whole for a watcher)
    bool onDisk;
    std::size_t count;
    {
      std::lock_guard lock(rec->m);
      onDisk = rec->samplesOnDisk;
      count = rec->diskSampleCount;
    }
    const std::size_t have = c.storedSamples ? c.storedFrom + c.storedSamples->size() : 0;
    if (onDisk && c.started && c.nextSample < count && (!c.storedSamples || c.nextSample >= have)) {
      constexpr std::size_t kChunk = 4096;
      c.storedFrom = c.nextSample;
      c.storedSamples = std::make_shared<const std::vector<solver::ForceSample>>(
          readStoredSamples(runId, c.nextSample, kChunk, nullptr));
    }
  }
  std::lock_guard lock(rec->m);
  const bool fromDisk = rec->samplesOnDisk;
  const std::size_t sampleCount = sampleCountOf(*rec);
  auto sampleAt = [&](std::size_t i) -> const solver::ForceSample* {
    if (!fromDisk) return i < rec->samples.size() ? &rec->samples[i] : nullptr;
    if (!c.storedSamples || i < c.storedFrom || i >= c.storedFrom + c.storedSamples->size()) return nullptr;
    return &(*c.storedSamples)[i - c.storedFrom];
  };
  auto light = [&] {
    RunSnapshot s;
    s.state = rec->state;
    s.stored.progress = rec->run.progress;
    s.phase = rec->phase;
    s.simulatedTime = rec->simulatedTime;
    s.threads = rec->state == RunState::Running ? rec->threads.load() : 0;
    s.duration = rec->request.duration;
    s.sampleCount = sampleCountOf(*rec);
    s.latestSample = latestSampleOf(*rec);
    if (rec->state == RunState::Running) {
      const double elapsed = std::chrono::duration<double>(Clock::now() - rec->started).count();
      const double p = rec->run.progress;
      if (p > 0.002) s.etaSeconds = elapsed * (1 - p) / p;
    } else if (isTerminal(rec->state)) {
      s.etaSeconds = 0;
    }
    return s;
  };
  if (c.finishedSent) return false;
  if (!c.started) {
    c.started = true;
    c.replayEnd = sampleCount;
    c.lastState = rec->state;
    c.seenVersion = rec->version;
    ev = WatchEvent{WatchEvent::Type::State, snapshotLocked(*rec, false), std::nullopt, 0, false};
    return true;
  }
  if (c.nextSample < sampleCount) {
    if (const solver::ForceSample* at = sampleAt(c.nextSample)) {
      const std::size_t i = c.nextSample++;
      ev = WatchEvent{WatchEvent::Type::Sample, light(), *at, i, i < c.replayEnd};
      return true;
    }
    c.nextSample = sampleCount;  // (the file holds fewer than it said: the rest is not replayed)
  }
  if (rec->state != c.lastState) {
    c.lastState = rec->state;
    c.seenVersion = rec->version;
    ev = WatchEvent{WatchEvent::Type::State, light(), std::nullopt, 0, false};
    return true;
  }
  if (isTerminal(rec->state)) {
    c.finishedSent = true;
    ev = WatchEvent{WatchEvent::Type::Finished, snapshotLocked(*rec, false), std::nullopt, 0, false};
    return true;
  }
  if (rec->version != c.seenVersion) {
    c.seenVersion = rec->version;
    ev = WatchEvent{WatchEvent::Type::Progress, light(), std::nullopt, 0, false};
    return true;
  }
  return false;
}

void RunManager::notify(const std::shared_ptr<Record>& rec) {
  std::vector<std::shared_ptr<Subscription>> subs;
  {
    std::lock_guard lock(rec->m);
    auto& v = rec->subscribers;
    v.erase(std::remove_if(v.begin(), v.end(), [](const auto& w) { return w.expired(); }), v.end());
    for (const auto& w : v)
      if (auto s = w.lock()) subs.push_back(std::move(s));
  }
  for (const auto& s : subs) s->notify();
}

namespace {
/// What the store gets of a record (caller holds rec.m).
template <class Rec>
StoredRun storedCopy(const Rec& rec, bool running, std::chrono::steady_clock::time_point now) {
  StoredRun copy = rec.run;
  copy.timeseries = rec.samples;
  if (running) copy.wallSeconds = std::chrono::duration<double>(now - rec.started).count();
  if (!rec.startedAt.empty()) copy.attributes["started_at"] = rec.startedAt;
  if (!rec.phase.empty()) copy.attributes["phase"] = rec.phase;
  if (!rec.warnings.empty()) copy.attributes["warnings"] = warningsAttribute(rec.warnings);
  return copy;
}
}  // namespace

bool RunManager::persist(const std::shared_ptr<Record>& rec) {
  StoredRun copy;
  bool onDisk;
  {
    std::lock_guard lock(rec->m);
    if (rec->abandoned && rec->state == RunState::Running) return true;
    if (rec->state == RunState::Damaged) return true;  // its file is left as it is
    copy = storedCopy(*rec, rec->state == RunState::Running, Clock::now());
    onDisk = rec->samplesOnDisk;
    rec->lastPersist = Clock::now();
  }
  if (onDisk) {
    // a finished run keeps its series in its file only: the new file carries it over
    try {
      std::lock_guard lock(storeMutex_);
      std::size_t total = 0;
      copy.timeseries = store_.readSeries(copy.runId, 0, std::numeric_limits<std::size_t>::max(), &total);
    } catch (const RunNotFound&) {
    } catch (const std::exception& e) {
      spdlog::error("run {}: its stored series cannot be read: {}", copy.runId, e.what());
      return false;
    }
  }
  const auto t0 = Clock::now();
  const bool ok = writeStored(copy);
  std::lock_guard lock(rec->m);
  rec->lastWriteSeconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return ok;
}

bool RunManager::writeStored(const StoredRun& copy) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.write(copy);
  } catch (const std::exception& e) {
    const std::string why = storeErrorSummary(e.what());
    spdlog::error("run {}: cannot store ({}): {}", copy.runId, why, e.what());
    setStoreWritable(false, why);
    return false;
  }
  if (!storeWritable_.load()) setStoreWritable(true);
  return true;
}

bool RunManager::journal(const std::string& runId, const std::map<std::string, std::string>& fields) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.appendJournal({runId, fields});
    return true;
  } catch (const std::exception& e) {
    const std::string why = storeErrorSummary(e.what());
    spdlog::error("run {}: journal not written ({}): {}", runId, why, e.what());
    setStoreWritable(false, why);
    return false;
  }
}

void RunManager::setStoreWritable(bool writable, const std::string& why) {
  std::function<void(bool)> listener;
  {
    std::lock_guard lock(healthMutex_);
    if (!writable) storeProblem_ = why.empty() ? "I/O error" : why;
    if (storeWritable_.exchange(writable) == writable) return;
    listener = healthListener_;
  }
  if (writable)
    spdlog::info("store {}: writable again", store_.location());
  else
    spdlog::error("store {}: cannot be written ({}): new runs are refused, health NOT_SERVING",
                  store_.location(), why);
  if (listener) listener(writable);
}

void RunManager::setStoreHealthListener(std::function<void(bool)> listener) {
  {
    std::lock_guard lock(healthMutex_);
    healthListener_ = listener;
  }
  if (listener) listener(storeWritable_.load());
}

void RunManager::setHolderDescription(std::string text) {
  {
    std::lock_guard lock(healthMutex_);
    holder_ = std::move(text);
  }
  heartbeat();
}

void RunManager::workerLoop() {
  for (;;) {
    std::shared_ptr<Record> rec;
    {
      std::unique_lock lock(mutex_);
      queueCv_.wait(lock, [&] { return stopping_ || (!queue_.empty() && queue_.front()); });
      if (stopping_) {
        ++exitedWorkers_;
        exitCv_.notify_all();
        return;
      }
      rec = queue_.front();
      queue_.pop_front();
    }
    execute(rec);
  }
}

void RunManager::rebalanceThreads() {
  // The machine's share is workers x threadsPerRun threads; whatever the running runs do not
  // use is spread over those that did not ask for a thread count, earliest first. A run reads
  // its count at every step; its results do not depend on it.
  const int total = options_.workers * options_.threadsPerRun;
  int used = 0;
  std::vector<Record*> lendable;
  for (const auto& r : running_) {
    used += r->baseThreads;
    if (r->lendable && options_.lendIdleThreads) lendable.push_back(r.get());
  }
  const int spare = std::max(0, total - used);
  for (const auto& r : running_) r->threads.store(r->baseThreads);
  const int n = static_cast<int>(lendable.size());
  for (int i = 0; i < n; ++i) {
    const int t = lendable[i]->baseThreads + spare / n + (i < spare % n ? 1 : 0);
    if (t != lendable[i]->threads.load()) spdlog::debug("run {}: {} threads", lendable[i]->run.runId, t);
    lendable[i]->threads.store(t);
  }
}

void RunManager::execute(const std::shared_ptr<Record>& rec) {
  sc::ScenarioSpec spec;
  const std::string id = rec->run.runId;
  {
    std::lock_guard lock(rec->m);
    if (rec->state != RunState::Queued) return;  // cancelled or interrupted meanwhile
    rec->state = RunState::Running;
    rec->run.state = runStateName(RunState::Running);
    rec->startedAt = isoNow();
    rec->started = Clock::now();
    rec->inSetup = true;
    rec->lastEvent = rec->started;
    rec->failReason.clear();
    rec->memoryStop = false;
    rec->phase = "setup";
    ++rec->version;
    spec = rec->request.spec;
  }
  const double rss0 = options_.residentBytes();
  const int wanted = rec->request.threadsGiven ? spec.threads : options_.threadsPerRun;
  spec.threads = std::clamp(wanted, 1, options_.threadsPerRun);
  if (wanted > options_.threadsPerRun)
    spdlog::warn("run {}: asks for {} threads; capped at --threads-per-run {}", id, wanted,
                 options_.threadsPerRun);
  rec->baseThreads = spec.threads;
  rec->lendable = !rec->request.threadsGiven;
  {
    std::lock_guard lock(mutex_);
    rec->rssAtStart = rss0;
    running_.push_back(rec);
    rebalanceThreads();
  }
  spec.threads = rec->threads.load();
  spec.threadBudget = &rec->threads;
  spdlog::info("run {}: started ({} thread{})", id, spec.threads, spec.threads == 1 ? "" : "s");
  persist(rec);
  notify(rec);

  Observer observer(*this, rec);
  RunOutcome outcome;
  // a resumed run: its checkpoint, if one fits (else it starts again from the beginning)
  std::optional<StoredCheckpoint> checkpoint;
  bool resuming = false;
  {
    std::lock_guard lock(rec->m);
    resuming = rec->resume;
    rec->resume = false;
    rec->lastCheckpoint = Clock::now();
  }
  if (resuming) {
    std::string from = "start";
    try {
      checkpoint = store_.readCheckpoint(id);
      if (!checkpoint) {
        from = "start (no checkpoint)";
      } else if (checkpoint->solverVersion != PELLETDEM_VERSION) {
        from = "start (checkpoint of solver " + checkpoint->solverVersion + ")";
        checkpoint.reset();
      } else if (checkpoint->scenarioHash != fnv1a64(rec->run.scenarioJson)) {
        from = "start (checkpoint of another scenario)";
        checkpoint.reset();
      } else {
        from = fmtSeconds(checkpoint->simulatedTime);
      }
    } catch (const std::exception& e) {
      spdlog::error("run {}: checkpoint unusable: {}", id, e.what());
      from = "start (checkpoint damaged)";
      checkpoint.reset();
    }
    spdlog::info("run {}: resumes from {}{}", id, from, checkpoint ? " s" : "");
    std::lock_guard lock(rec->m);
    rec->run.attributes["resumed_from"] = from;  // (resume() cleared the interrupted series)
    ++rec->version;
  }
  try {
    if (rec->request.materialize) {
      try {
        rec->request.materialize(spec);  // (a custom chute's STL, read safely again)
      } catch (const std::exception& e) {
        throw solver::SetupError(e.what());
      }
    }
    try {
      outcome.result = sc::runScenario(spec, &observer, &rec->cancel, checkpoint ? &checkpoint->state : nullptr);
    } catch (const solver::CheckpointError& e) {
      if (!checkpoint) throw;
      spdlog::error("run {}: checkpoint does not fit ({}); starting again from the beginning", id, e.what());
      checkpoint.reset();
      {
        std::lock_guard lock(rec->m);
        rec->run.attributes["resumed_from"] = "start (checkpoint did not fit)";
        rec->samples.clear();
        ++rec->version;
      }
      outcome.result = sc::runScenario(spec, &observer, &rec->cancel);
    }
  } catch (const solver::SetupError& e) {
    outcome.error = std::string("invalid set-up: ") + e.what();
  } catch (const solver::SimulationError& e) {
    outcome.error = std::string("simulation failed: ") + e.what();
  } catch (const std::exception& e) {
    outcome.error = e.what();
  }
  {
    std::lock_guard lock(mutex_);
    running_.erase(std::remove(running_.begin(), running_.end(), rec), running_.end());
    rebalanceThreads();
  }
  // The end state is stored first and published after: a client that sees SUCCEEDED (GetRun,
  // WatchRun) finds the finished file, and a kill in between leaves the run INTERRUPTED on
  // restart, never a SUCCEEDED run without its results.
  std::shared_ptr<Record> fin = std::make_shared<Record>();
  {
    std::lock_guard lock(rec->m);
    fin->run = rec->run;
    fin->samples = rec->samples;
    fin->warnings = rec->warnings;
    fin->startedAt = rec->startedAt;
    fin->phase = rec->phase;
    fin->started = rec->started;
    outcome.interrupted = rec->interrupt;
    outcome.stopReason = rec->failReason;  // stopped by the watchdog: its wall time or its memory
    rec->finishing = true;
  }
  fin->run.timeseries = std::move(fin->samples);
  const double wallSeconds = std::chrono::duration<double>(Clock::now() - fin->started).count();
  RunState state = finishRunRecord(fin->run, outcome, isoNow(), wallSeconds);
  fin->samples = std::move(fin->run.timeseries);
  fin->run.timeseries.clear();
  if (outcome.result) fin->warnings = outcome.result->warnings;
  const std::string failure = state == RunState::Failed ? fin->run.error : std::string();
  // the snapshots move into the written copy (they can be large): the record keeps none
  StoredRun out = storedCopy(*fin, false, Clock::now());
  out.snapshots = std::move(fin->run.snapshots);
  fin->run.snapshots.clear();
  // FAILED and CANCELLED are in the journal before anything else (it keeps room for them):
  // durable even when the file cannot be written. SUCCEEDED is published only once its file
  // is written. A full disk or an unwritable store makes the run FAILED with the reason,
  // journaled first, in memory and (if the store takes the smaller record without its series
  // and snapshots) on disk; it then serves only what its file holds (what a restart finds).
  struct StoreSink : FinishedRunSink {  // through the manager: its store lock, the store's health
    explicit StoreSink(RunManager& manager) : m(manager) {}
    bool journal(const std::string& runId, const std::map<std::string, std::string>& fields) override {
      return m.journal(runId, fields);
    }
    bool write(const StoredRun& run) override { return m.writeStored(run); }
    std::string problem() override {
      std::lock_guard hlock(m.healthMutex_);
      return m.storeProblem_;
    }
    RunManager& m;
  } sink(*this);
  const FinishedRunWrite written = writeFinishedRun(sink, out);
  const bool stored = written.stored;
  state = written.state;
  if (!stored) {
    fin->run.state = out.state;
    fin->run.error = out.error;
    fin->run.summary.reset();
    if (!written.recordStored) spdlog::error("run {}: FAILED is in the journal only", id);
  }
  out = StoredRun{};
  if (stored && state != RunState::Interrupted) store_.removeCheckpoint(id);  // not needed any more
  // what the file holds, read back before the end state is published: a client that sees FAILED
  // is served exactly that series (what a restart finds), never the in-memory count first
  std::size_t diskTotal = 0;
  std::optional<solver::ForceSample> diskLast;
  if (!stored) {
    try {
      auto last = readStoredSamples(id, 0, 0, &diskTotal);
      if (diskTotal > 0) last = readStoredSamples(id, diskTotal - 1, 1, &diskTotal);
      if (!last.empty()) diskLast = last.back();
    } catch (const std::exception&) {
      diskTotal = 0;
      diskLast.reset();
    }
  }
  {
    std::lock_guard lock(rec->m);
    rec->run = std::move(fin->run);  // without the snapshots: they live in the file only
    rec->finishing = false;
    rec->samples = std::move(fin->samples);
    rec->warnings = std::move(fin->warnings);
    rec->state = state;
    rec->phase = rec->phase == "setup" ? "" : rec->phase;
    rec->lastPersist = Clock::now();
    releaseFinished(*rec);  // its file has the series (or what of it could be stored)
    if (!stored) {
      rec->diskSampleCount = diskTotal;
      rec->diskLatest = diskLast;
    }
    ++rec->version;
  }
  notify(rec);
  ::malloc_trim(0);  // the run's world goes back to the system (the server's memory stays flat)
  if (!failure.empty())
    spdlog::error("run {}: FAILED after {:.1f} s: {}", id, rec->run.wallSeconds, failure);
  else
    spdlog::info("run {}: {} after {:.1f} s ({} samples)", id, rec->run.state, rec->run.wallSeconds,
                 sampleCountOf(*rec));
}

void RunManager::watchdogLoop() {
  auto lastBeat = Clock::now() - std::chrono::hours(1), lastProbe = Clock::now();
  for (;;) {
    {
      std::unique_lock lock(watchdogMutex_);
      if (watchdogCv_.wait_for(lock, std::chrono::duration<double>(options_.watchdogPeriod),
                               [&] { return watchdogStop_; }))
        return;
    }
    watchRuns();
    const auto now = Clock::now();
    if (now - lastBeat >= std::chrono::milliseconds(500)) {
      heartbeat();
      lastBeat = now;
    }
    if (!storeWritable_.load() && now - lastProbe >= std::chrono::seconds(2)) {
      lastProbe = now;
      try {
        std::lock_guard lock(storeMutex_);
        store_.probeWritable();
      } catch (const std::exception&) {
        continue;
      }
      setStoreWritable(true);
    }
  }
}

void RunManager::watchRuns() {
  std::vector<std::shared_ptr<Record>> running;
  {
    std::lock_guard lock(mutex_);
    running = running_;
  }
  if (running.empty()) return;
  const auto now = Clock::now();
  // memory: the growth since the earliest running run started, shared by admitted estimate
  double rss = 0, base = 0, weights = 0;
  if (options_.maxRunMemory > 0) {
    rss = options_.residentBytes();
    base = rss;
    for (const auto& r : running) {
      base = std::min(base, r->rssAtStart);
      weights += std::max(r->request.memoryEstimate, 1.0);
    }
  }
  for (const auto& r : running) {
    std::string stop;
    bool memory = false;
    {
      std::lock_guard lock(r->m);
      if (r->state != RunState::Running || r->finishing) continue;
      if (!r->failReason.empty()) {
        // stopped for its memory and still computing: the machine comes first
        if (r->memoryStop && now - r->stopAsked > std::chrono::duration<double>(options_.memoryStopGrace)) {
          const std::string why = r->failReason + "; it did not stop within " +
                                  fmtSeconds(options_.memoryStopGrace) + " s, so the server exits";
          spdlog::critical("run {}: {}", r->run.runId, why);
          journal(r->run.runId, {{"state", runStateName(RunState::Failed)}, {"error", why}, {"finished_at", isoNow()}});
          std::fflush(nullptr);
          std::_Exit(4);
        }
        continue;
      }
      const double elapsed = std::chrono::duration<double>(now - r->started).count();
      if (r->request.maxRunSeconds > 0 && elapsed > r->request.maxRunSeconds) {
        stop = "ran past its wall-time limit of " + fmtSeconds(r->request.maxRunSeconds) +
               " s (scenario.max_run_seconds or --max-run-seconds); stopped with its partial series";
      } else if (options_.maxRunMemory > 0) {
        const double charge = (rss - base) * std::max(r->request.memoryEstimate, 1.0) / weights;
        if (charge > options_.maxRunMemory) {
          char buf[160];
          std::snprintf(buf, sizeof buf, "used about %.0f MB of memory, more than --max-run-memory %.0f MB (admitted "
                        "with an estimate of %.0f MB); stopped with its partial series",
                        charge / 1e6, options_.maxRunMemory / 1e6, r->request.memoryEstimate / 1e6);
          stop = buf;
          memory = true;
        }
      }
      if (stop.empty()) continue;
      r->failReason = stop;
      r->memoryStop = memory;
      r->stopAsked = now;
      r->cancel = true;
      ++r->version;
    }
    spdlog::warn("run {}: {}", r->run.runId, stop);
    notify(r);
  }
}

void RunManager::heartbeat() {
  // the lock file: who holds the store, then each running run's phase and how long it has
  // shown no progress (a restart after a crash reads it: RunManager's constructor)
  std::string text;
  {
    std::lock_guard lock(healthMutex_);
    text = holder_.empty() ? "pelletdemd pid " + std::to_string(::getpid()) : holder_;
  }
  text += "\nheartbeat " + isoNow() + "\n";
  std::vector<std::shared_ptr<Record>> running;
  {
    std::lock_guard lock(mutex_);
    running = running_;
  }
  const auto now = Clock::now();
  for (const auto& r : running) {
    std::lock_guard lock(r->m);
    if (r->state != RunState::Running) continue;
    char line[160];
    std::snprintf(line, sizeof line, "run %s %s %.1f\n", r->run.runId.c_str(),
                  r->inSetup ? "setup" : (r->phase.empty() ? "-" : r->phase.c_str()),
                  std::chrono::duration<double>(now - r->lastEvent).count());
    text += line;
  }
  store_.setLockText(text);
}

bool RunManager::shutdown(std::chrono::duration<double> grace) {
  {
    std::lock_guard lock(watchdogMutex_);
    watchdogStop_ = true;
  }
  watchdogCv_.notify_all();
  if (watchdog_.joinable()) watchdog_.join();
  std::vector<std::shared_ptr<Record>> dequeued;
  {
    std::lock_guard lock(mutex_);
    if (stopping_ && workers_.empty()) return true;
    stopping_ = true;
    queue_.clear();
    for (const auto& [id, rec] : runs_) {
      std::lock_guard rlock(rec->m);
      if (isTerminal(rec->state)) continue;
      rec->interrupt = true;
      rec->cancel = true;
      if (rec->state == RunState::Queued) {
        rec->state = RunState::Interrupted;
        rec->run.state = runStateName(RunState::Interrupted);
        rec->run.error = "interrupted by a server shutdown before it started";
        rec->run.finishedAt = isoNow();
        ++rec->version;
        dequeued.push_back(rec);
      }
    }
  }
  queueCv_.notify_all();
  for (const auto& rec : dequeued) {
    persist(rec);
    notify(rec);
  }
  bool stopped;
  {
    std::unique_lock lock(mutex_);
    stopped = exitCv_.wait_for(lock, grace, [&] { return exitedWorkers_ == workers_.size(); });
  }
  if (stopped) {
    for (auto& w : workers_) w.join();
    workers_.clear();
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
  std::vector<std::shared_ptr<Record>> stuck;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, rec] : runs_) {
      std::lock_guard rlock(rec->m);
      // a run whose worker is writing its end state is not stuck: its own write wins
      if (rec->state == RunState::Running && !rec->finishing) stuck.push_back(rec);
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
    spdlog::error("run {}: did not stop within {:.0f} s of the shutdown; stored INTERRUPTED",
                  copy.runId, grace.count());
    try {
      std::lock_guard slock(storeMutex_);
      store_.write(copy);
    } catch (const std::exception& e) {
      spdlog::error("run {}: cannot store: {}", copy.runId, e.what());
    }
  }
  for (auto& w : workers_) w.detach();
  workers_.clear();
  return false;
}

}  // namespace pelletdem::server
