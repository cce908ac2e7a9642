#include "server/manager/run_execution.hpp"

#include <malloc.h>
#include <spdlog/spdlog.h>

#include <algorithm>

#include "server/manager/watch_fanout.hpp"
#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/core/state_archive.hpp"

namespace pelletdem::server {

namespace sc = solver::scenarios;
using Clock = LiveRun::Clock;

namespace {

/// Feeds the solver's progress into the run (on its worker thread).
class Observer : public sc::RunObserver {
 public:
  Observer(ExecutionContext& context, std::shared_ptr<LiveRun> run) : ctx_(context), rec_(std::move(run)) {}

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
    const double every = ctx_.checkpointInterval;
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
      ctx_.persistence.writeCheckpoint(rec_->run.runId, c);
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
      rec_->run.attributes["checkpoint_time"] = formatSeconds(simulatedTime);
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
    notifyWatchers(*rec_);
    bool due;
    {
      // a long series takes long to write: at most a tenth of the time goes to its writes
      std::lock_guard lock(rec_->m);
      const double every = std::max(ctx_.persistInterval, 10 * rec_->lastWriteSeconds);
      due = Clock::now() - rec_->lastPersist >= std::chrono::duration<double>(every);
    }
    if (due) ctx_.persistence.persist(*rec_);
  }

  ExecutionContext& ctx_;
  std::shared_ptr<LiveRun> rec_;
  Clock::time_point lastProgressNotify_{};
};

/// The checkpoint a resumed run goes on from, if one fits; `*from` says where it starts.
std::optional<StoredCheckpoint> checkpointToResume(RunPersistence& persistence, const LiveRun& rec,
                                                   const std::string& id, std::string* from) {
  std::optional<StoredCheckpoint> checkpoint;
  *from = "start";
  try {
    checkpoint = persistence.readCheckpoint(id);
    if (!checkpoint) {
      *from = "start (no checkpoint)";
    } else if (checkpoint->solverVersion != PELLETDEM_VERSION) {
      *from = "start (checkpoint of solver " + checkpoint->solverVersion + ")";
      checkpoint.reset();
    } else if (checkpoint->scenarioHash != fnv1a64(rec.run.scenarioJson)) {
      *from = "start (checkpoint of another scenario)";
      checkpoint.reset();
    } else {
      *from = formatSeconds(checkpoint->simulatedTime);
    }
  } catch (const std::exception& e) {
    spdlog::error("run {}: checkpoint unusable: {}", id, e.what());
    *from = "start (checkpoint damaged)";
    checkpoint.reset();
  }
  return checkpoint;
}

}  // namespace

void executeRun(const std::shared_ptr<LiveRun>& rec, ExecutionContext& ctx) {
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
  rec->rssAtStart = ctx.residentBytes();
  const bool threadsGiven = rec->request.threadsGiven;
  const int own = ctx.pool.ownThreads(threadsGiven ? std::optional<int>(spec.threads) : std::nullopt, id);
  spec.threads = ctx.pool.lend(rec->share, own, !threadsGiven, id);
  ctx.watchdog.watch(rec);
  spec.threadBudget = &rec->share.threads;
  spdlog::info("run {}: started ({} thread{})", id, spec.threads, spec.threads == 1 ? "" : "s");
  ctx.persistence.persist(*rec);
  notifyWatchers(*rec);

  Observer observer(ctx, rec);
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
    std::string from;
    checkpoint = checkpointToResume(ctx.persistence, *rec, id, &from);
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
  } catch (...) {
    outcome.error = runFailureText(std::current_exception());
  }
  ctx.pool.giveBack(rec->share);
  ctx.watchdog.forget(rec);
  // The end state is stored first and published after: a client that sees SUCCEEDED (GetRun,
  // WatchRun) finds the finished file, and a kill in between leaves the run INTERRUPTED on
  // restart, never a SUCCEEDED run without its results.
  LiveRun fin;  // the finished run as it is written, published once written
  {
    std::lock_guard lock(rec->m);
    fin.run = rec->run;
    fin.samples = rec->samples;
    fin.warnings = rec->warnings;
    fin.startedAt = rec->startedAt;
    fin.phase = rec->phase;
    fin.started = rec->started;
    outcome.interrupted = rec->interrupt;
    outcome.stopReason = rec->failReason;  // stopped by the watchdog: its wall time or its memory
    rec->finishing = true;
  }
  fin.run.timeseries = std::move(fin.samples);
  const double wallSeconds = std::chrono::duration<double>(Clock::now() - fin.started).count();
  RunState state = finishRunRecord(fin.run, outcome, isoNow(), wallSeconds);
  fin.samples = std::move(fin.run.timeseries);
  fin.run.timeseries.clear();
  if (outcome.result) fin.warnings = outcome.result->warnings;
  const std::string failure = state == RunState::Failed ? fin.run.error : std::string();
  // the snapshots move into the written copy (they can be large): the record keeps none
  StoredRun out = storedCopyOf(fin, false, Clock::now());
  out.snapshots = std::move(fin.run.snapshots);
  fin.run.snapshots.clear();
  // FAILED and CANCELLED are in the journal before anything else (it keeps room for them):
  // durable even when the file cannot be written. SUCCEEDED is published only once its file
  // is written. A full disk or an unwritable store makes the run FAILED with the reason,
  // journaled first, in memory and (if the store takes the smaller record without its series
  // and snapshots) on disk; it then serves only what its file holds (what a restart finds).
  const FinishedRunWrite written = writeFinishedRun(ctx.persistence.finishedRunSink(), out);
  const bool stored = written.stored;
  state = written.state;
  if (!stored) {
    fin.run.state = out.state;
    fin.run.error = out.error;
    fin.run.summary.reset();
    if (!written.recordStored) spdlog::error("run {}: FAILED is in the journal only", id);
  }
  out = StoredRun{};
  if (stored && state != RunState::Interrupted) ctx.persistence.removeCheckpoint(id);  // not needed any more
  // what the file holds, read back before the end state is published: a client that sees FAILED
  // is served exactly that series (what a restart finds), never the in-memory count first
  std::size_t diskTotal = 0;
  std::optional<solver::ForceSample> diskLast;
  if (!stored) {
    try {
      auto last = ctx.persistence.readSamples(id, 0, 0, &diskTotal);
      if (diskTotal > 0) last = ctx.persistence.readSamples(id, diskTotal - 1, 1, &diskTotal);
      if (!last.empty()) diskLast = last.back();
    } catch (const std::exception&) {
      diskTotal = 0;
      diskLast.reset();
    }
  }
  {
    std::lock_guard lock(rec->m);
    rec->run = std::move(fin.run);  // without the snapshots: they live in the file only
    rec->finishing = false;
    rec->samples = std::move(fin.samples);
    rec->warnings = std::move(fin.warnings);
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
  notifyWatchers(*rec);
  ::malloc_trim(0);  // the run's world goes back to the system (the server's memory stays flat)
  if (!failure.empty())
    spdlog::error("run {}: FAILED after {:.1f} s: {}", id, rec->run.wallSeconds, failure);
  else
    spdlog::info("run {}: {} after {:.1f} s ({} samples)", id, rec->run.state, rec->run.wallSeconds,
                 sampleCountOf(*rec));
}

}  // namespace pelletdem::server
