#include "server/run_manager.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <random>
#include <sstream>
#include <thread>

#include "solver/scenarios/scenario_run.hpp"
#include "solver/state_archive.hpp"

namespace pelletdem::server {

namespace sc = solver::scenarios;
using Clock = std::chrono::steady_clock;

const char* runStateName(RunState s) {
  switch (s) {
    case RunState::Queued: return "QUEUED";
    case RunState::Running: return "RUNNING";
    case RunState::Succeeded: return "SUCCEEDED";
    case RunState::Failed: return "FAILED";
    case RunState::Cancelled: return "CANCELLED";
    case RunState::Interrupted: return "INTERRUPTED";
  }
  return "UNSPECIFIED";
}

std::optional<RunState> runStateFromName(const std::string& name) {
  for (RunState s : {RunState::Queued, RunState::Running, RunState::Succeeded, RunState::Failed,
                     RunState::Cancelled, RunState::Interrupted})
    if (name == runStateName(s)) return s;
  return std::nullopt;
}

namespace {

/// ISO 8601 UTC with milliseconds, e.g. 2025-03-01T12:00:00.123Z.
std::string isoNow() {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms));
  return out;
}

std::string fmtSeconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", s);
  return buf;
}

std::string joinLines(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : "\n") + x;
  return s;
}

std::vector<std::string> splitLines(const std::string& s) {
  std::vector<std::string> v;
  std::istringstream in(s);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) v.push_back(line);
  return v;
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
      std::lock_guard lock(rec_->m);
      due = Clock::now() - rec_->lastPersist >=
            std::chrono::duration<double>(manager_.options_.persistInterval);
    }
    if (due) manager_.persist(rec_);
  }

  RunManager& manager_;
  std::shared_ptr<Record> rec_;
  Clock::time_point lastProgressNotify_{};
};

// ---------------------------------------------------------------------------------------------

RunManager::RunManager(ResultsStore& store, Options options) : store_(store), options_(options) {
  options_.workers = std::max(1, options_.workers);
  options_.threadsPerRun = std::max(1, options_.threadsPerRun);
  std::vector<std::string> skipped;
  std::vector<StoredRun> stored;
  {
    std::lock_guard lock(storeMutex_);
    stored = store_.readAll(&skipped);
  }
  for (const auto& s : skipped) spdlog::warn("store: skipped unreadable run file {}", s);
  std::vector<std::shared_ptr<Record>> rewrite;
  for (auto& s : stored) {
    auto rec = std::make_shared<Record>();
    const auto state = runStateFromName(s.state);
    rec->state = state.value_or(RunState::Failed);
    rec->samples = std::move(s.timeseries);
    s.timeseries.clear();
    rec->run = std::move(s);
    if (auto it = rec->run.attributes.find("started_at"); it != rec->run.attributes.end())
      rec->startedAt = it->second;
    if (auto it = rec->run.attributes.find("warnings"); it != rec->run.attributes.end())
      rec->warnings = splitLines(it->second);
    if (auto it = rec->run.attributes.find("phase"); it != rec->run.attributes.end())
      rec->phase = it->second;
    rec->request.scenarioJson = rec->run.scenarioJson;
    if (!state) {
      rec->run.error = "unknown stored state '" + rec->run.state + "'";
      rec->run.state = runStateName(RunState::Failed);
    }
    if (!isTerminal(rec->state)) {
      spdlog::warn("run {}: was {} when the last server stopped; now INTERRUPTED", rec->run.runId,
                   rec->run.state);
      rec->run.error = "the server stopped while the run was " + rec->run.state;
      rec->state = RunState::Interrupted;
      rec->run.state = runStateName(RunState::Interrupted);
      if (rec->run.finishedAt.empty()) rec->run.finishedAt = isoNow();
      rewrite.push_back(rec);
    }
    runs_[rec->run.runId] = rec;
  }
  for (const auto& rec : rewrite) persist(rec);
  for (auto& [id, rec] : runs_) releaseFinished(*rec);  // every loaded run is terminal and stored
  spdlog::info("store {}: {} runs ({} marked INTERRUPTED)", store_.root().string(), runs_.size(),
               rewrite.size());
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { workerLoop(); });
}

RunManager::~RunManager() { shutdown(); }

std::string RunManager::newRunId() {
  static std::mutex m;
  static std::mt19937_64 rng{std::random_device{}()};
  std::uint32_t r;
  {
    std::lock_guard lock(m);
    r = static_cast<std::uint32_t>(rng() & 0xffffffu);
  }
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%S", &tm);
  char id[48];
  std::snprintf(id, sizeof id, "r-%s-%06x", stamp, r);
  return id;
}

RunSnapshot RunManager::submit(RunRequest request) {
  auto rec = std::make_shared<Record>();
  {
    std::lock_guard lock(mutex_);
    if (stopping_) throw ShuttingDownError("the server is shutting down");
    if (queue_.size() >= options_.maxQueue)
      throw QueueFullError("the run queue is full (" + std::to_string(options_.maxQueue) +
                           " runs waiting; --max-queue)");
    std::string id;
    do id = newRunId();
    while (runs_.count(id) || store_.exists(id));
    rec->run.runId = id;
    rec->run.state = runStateName(RunState::Queued);
    rec->run.scenarioJson = request.scenarioJson;
    for (const auto& [k, v] : request.attributes) rec->run.attributes[k] = v;
    rec->run.scenarioKind = request.scenarioKind;
    rec->run.pelletModel = request.pelletModel;
    rec->run.chuteType = request.chuteType;
    rec->run.createdAt = isoNow();
    rec->run.solverVersion = PELLETDEM_VERSION;
    rec->request = std::move(request);
    runs_[id] = rec;
    queue_.push_back(nullptr);  // a reserved slot, filled once the file is written
  }
  const std::string id = rec->run.runId;
  try {
    std::lock_guard lock(storeMutex_);
    store_.write(rec->run);
  } catch (const std::exception& e) {
    std::lock_guard lock(mutex_);
    runs_.erase(id);
    if (auto it = std::find(queue_.begin(), queue_.end(), nullptr); it != queue_.end())
      queue_.erase(it);
    spdlog::error("run {}: cannot store: {}", id, e.what());
    throw StoreError(std::string("cannot store the run: ") + e.what());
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
  if (withTimeseries && onDisk) s.stored.timeseries = readStoredSamples(runId);
  return s;
}

std::vector<solver::ForceSample> RunManager::readStoredSamples(const std::string& runId) const {
  try {
    std::lock_guard lock(storeMutex_);
    return store_.read(runId).timeseries;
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
      rec->state = RunState::Cancelled;
      rec->run.state = runStateName(RunState::Cancelled);
      rec->run.finishedAt = isoNow();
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

std::vector<solver::ForceSample> RunManager::timeSeries(const std::string& runId, std::size_t from,
                                                        std::size_t* total, RunState* state) const {
  auto rec = find(runId);
  std::vector<solver::ForceSample> stored;
  {
    std::lock_guard lock(rec->m);
    if (state) *state = rec->state;
    if (!rec->samplesOnDisk) {
      if (total) *total = rec->samples.size();
      if (from >= rec->samples.size()) return {};
      return {rec->samples.begin() + static_cast<std::ptrdiff_t>(from), rec->samples.end()};
    }
  }
  stored = readStoredSamples(runId);  // a finished run: from its file
  if (total) *total = stored.size();
  if (from >= stored.size()) return {};
  stored.erase(stored.begin(), stored.begin() + static_cast<std::ptrdiff_t>(from));
  return stored;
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
  if (!c.storedSamples && !c.finishedSent) {
    bool onDisk;
    {
      std::lock_guard lock(rec->m);
      onDisk = rec->samplesOnDisk;
    }
    if (onDisk) c.storedSamples = std::make_shared<const std::vector<solver::ForceSample>>(readStoredSamples(runId));
  }
  std::lock_guard lock(rec->m);
  static const std::vector<solver::ForceSample> kNone;
  const std::vector<solver::ForceSample>& samples =
      rec->samplesOnDisk ? (c.storedSamples ? *c.storedSamples : kNone) : rec->samples;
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
    c.replayEnd = samples.size();
    c.lastState = rec->state;
    c.seenVersion = rec->version;
    ev = WatchEvent{WatchEvent::Type::State, snapshotLocked(*rec, false), std::nullopt, 0, false};
    return true;
  }
  if (c.nextSample < samples.size()) {
    const std::size_t i = c.nextSample++;
    ev = WatchEvent{WatchEvent::Type::Sample, light(), samples[i], i, i < c.replayEnd};
    return true;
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
  if (!rec.warnings.empty()) copy.attributes["warnings"] = joinLines(rec.warnings);
  return copy;
}
}  // namespace

void RunManager::persist(const std::shared_ptr<Record>& rec) {
  StoredRun copy;
  {
    std::lock_guard lock(rec->m);
    if (rec->abandoned && rec->state == RunState::Running) return;
    copy = storedCopy(*rec, rec->state == RunState::Running, Clock::now());
    rec->lastPersist = Clock::now();
  }
  writeStored(copy);
}

bool RunManager::writeStored(const StoredRun& copy) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.write(copy);
    return true;
  } catch (const std::exception& e) {
    spdlog::error("run {}: cannot store: {}", copy.runId, e.what());
    return false;
  }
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
    ++rec->version;
    spec = rec->request.spec;
  }
  const int wanted = rec->request.threadsGiven ? spec.threads : options_.threadsPerRun;
  spec.threads = std::clamp(wanted, 1, options_.threadsPerRun);
  if (wanted > options_.threadsPerRun)
    spdlog::warn("run {}: asks for {} threads; capped at --threads-per-run {}", id, wanted,
                 options_.threadsPerRun);
  rec->baseThreads = spec.threads;
  rec->lendable = !rec->request.threadsGiven;
  {
    std::lock_guard lock(mutex_);
    running_.push_back(rec);
    rebalanceThreads();
  }
  spec.threads = rec->threads.load();
  spec.threadBudget = &rec->threads;
  spdlog::info("run {}: started ({} thread{})", id, spec.threads, spec.threads == 1 ? "" : "s");
  persist(rec);
  notify(rec);

  Observer observer(*this, rec);
  std::optional<sc::ScenarioResult> result;
  std::string error;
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
    try {
      result = sc::runScenario(spec, &observer, &rec->cancel, checkpoint ? &checkpoint->state : nullptr);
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
      result = sc::runScenario(spec, &observer, &rec->cancel);
    }
  } catch (const solver::SetupError& e) {
    error = std::string("invalid set-up: ") + e.what();
  } catch (const solver::SimulationError& e) {
    error = std::string("simulation failed: ") + e.what();
  } catch (const std::exception& e) {
    error = e.what();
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
    fin->interrupt = rec->interrupt;
    rec->finishing = true;
  }
  RunState state;
  fin->run.wallSeconds = std::chrono::duration<double>(Clock::now() - fin->started).count();
  fin->run.finishedAt = isoNow();
  if (!error.empty()) {
    state = RunState::Failed;
    fin->run.error = error;
  } else if (result->cancelled) {
    state = fin->interrupt ? RunState::Interrupted : RunState::Cancelled;
    if (fin->interrupt) fin->run.error = "interrupted by a server shutdown";
  } else {
    state = RunState::Succeeded;
    fin->run.progress = 1.0;
    fin->run.summary = result->summary;
  }
  if (result) {
    if (result->samples.size() >= fin->samples.size()) fin->samples = result->samples;
    fin->warnings = result->warnings;
    fin->run.attributes["pellets"] = std::to_string(result->pellets);
    fin->run.attributes["spheres"] = std::to_string(result->spheres);
    fin->run.attributes["steps"] = std::to_string(result->steps);
    fin->run.snapshots = std::move(result->snapshots);
  }
  fin->run.state = runStateName(state);
  // the snapshots move into the written copy (they can be large): the record keeps none
  std::vector<sc::ParticleSnapshot> snapshots = std::move(fin->run.snapshots);
  fin->run.snapshots.clear();
  StoredRun out = storedCopy(*fin, false, Clock::now());
  out.snapshots = std::move(snapshots);
  const bool stored = writeStored(out);
  out = StoredRun{};
  if (stored && state != RunState::Interrupted) store_.removeCheckpoint(id);  // not needed any more
  if (!stored) {
    // a full disk or an unwritable store: the run is FAILED with the reason, in memory and (if
    // the store takes the smaller record without its series and snapshots) on disk
    state = RunState::Failed;
    fin->run.state = runStateName(state);
    fin->run.error = "the result could not be stored (disk full or store not writable; see the server log)";
    fin->run.summary.reset();
    fin->run.snapshots.clear();
    StoredRun small = storedCopy(*fin, false, Clock::now());
    small.timeseries.clear();
    writeStored(small);
  }
  {
    std::lock_guard lock(rec->m);
    rec->run = std::move(fin->run);  // without the snapshots: they live in the file only
    rec->finishing = false;
    rec->samples = std::move(fin->samples);
    rec->warnings = std::move(fin->warnings);
    rec->state = state;
    rec->lastPersist = Clock::now();
    if (stored) releaseFinished(*rec);  // its file has the series
    ++rec->version;
  }
  notify(rec);
  if (!error.empty())
    spdlog::error("run {}: FAILED after {:.1f} s: {}", id, rec->run.wallSeconds, error);
  else
    spdlog::info("run {}: {} after {:.1f} s ({} samples)", id, rec->run.state, rec->run.wallSeconds,
                 sampleCountOf(*rec));
}

bool RunManager::shutdown(std::chrono::duration<double> grace) {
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
