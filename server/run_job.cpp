#include "server/run_job.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <sstream>
#include <thread>

#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"
#include "server/simulation_service.hpp"
#include "server/slurm/command.hpp"
#include "server/slurm/job_files.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/core/state_archive.hpp"

namespace pelletdem::server {

namespace sc = solver::scenarios;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

std::atomic<bool> gStop{false};        // TERM: the run stops (CANCELLED)
std::atomic<bool> gCheckpoint{false};  // USR1: checkpoint, requeue, exit
extern "C" void onTerm(int) { gStop = true; }
extern "C" void onUsr1(int) { gCheckpoint = true; }

std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v ? v : "";
}

std::string hostName() {
  char host[256] = {};
  ::gethostname(host, sizeof host - 1);
  return host;
}

/// The solver's events into the progress file, the series and the checkpoints.
class JobObserver : public sc::RunObserver {
 public:
  JobObserver(const ResultsStore& store, const StoredRun& run, const JobOptions& o)
      : store_(store), run_(run), options_(o) {
    progress_.state = "running";
    progress_.phase = "setup";
    progress_.startedAt = isoNow();
    progress_.node = hostName();
    progress_.jobId = env("SLURM_JOB_ID");
    write(true);
  }

  void onPhase(const std::string& phase) override {
    progress_.phase = phase;
    progress_.simulatedTime = 0;
    write(true);
  }
  void onSample(const solver::ForceSample& s, double progress) override {
    samples.push_back(s);
    progress_.progress = progress;
    progress_.simulatedTime = s.time;
    progress_.samples = samples.size();
    write(false);
  }
  void onProgress(double progress, double simulatedTime) override {
    progress_.progress = progress;
    progress_.simulatedTime = simulatedTime;
    write(false);
  }
  bool checkpointDue() override {
    if (gCheckpoint) return true;
    return options_.checkpointInterval > 0 &&
           Clock::now() - lastCheckpoint_ >= std::chrono::duration<double>(options_.checkpointInterval);
  }
  void onCheckpoint(std::string&& state, double simulatedTime) override {
    StoredCheckpoint c;
    c.solverVersion = PELLETDEM_VERSION;
    c.scenarioHash = fnv1a64(run_.scenarioJson);
    c.simulatedTime = simulatedTime;
    c.state = std::move(state);
    lastCheckpoint_ = Clock::now();
    try {
      store_.writeCheckpoint(run_.runId, c);
      progress_.checkpointTime = simulatedTime;
      spdlog::info("run {}: checkpoint at t = {:.3f} s ({} samples)", run_.runId, simulatedTime, samples.size());
      if (gCheckpoint) requeue = true;  // the checkpoint asked for: stop here
    } catch (const std::exception& e) {
      spdlog::error("run {}: checkpoint not written: {}", run_.runId, e.what());
    }
    write(true);
  }
  void onResume(const std::vector<solver::ForceSample>& soFar) override {
    samples = soFar;
    progress_.samples = samples.size();
    spdlog::info("run {}: resumed from its checkpoint ({} samples kept)", run_.runId, soFar.size());
    write(true);
  }

  /// The solver's cancel flag: TERM, or a checkpoint was taken for a requeue. A USR1 outside a
  /// phase that checkpoints (the settling) stops after a few seconds without one: the next
  /// start begins again.
  [[nodiscard]] bool stopNow() {
    if (gCheckpoint && usr1At_ == Clock::time_point{}) usr1At_ = Clock::now();
    if (gCheckpoint && !requeue && Clock::now() - usr1At_ > std::chrono::seconds(5)) requeue = true;
    return gStop || requeue;
  }
  [[nodiscard]] double checkpointTime() const { return progress_.checkpointTime; }
  void setState(const std::string& state) {
    progress_.state = state;
    write(true);
  }

  std::vector<solver::ForceSample> samples;
  bool requeue = false;

 private:
  void write(bool now) {
    const auto t = Clock::now();
    if (!now && t - lastWrite_ < std::chrono::milliseconds(500)) return;
    lastWrite_ = t;
    try {
      slurm::writeProgress(slurm::progressPath(options_.store, run_.runId), progress_);
    } catch (const std::exception& e) {
      spdlog::warn("run {}: progress not written: {}", run_.runId, e.what());
    }
  }

  const ResultsStore& store_;
  const StoredRun& run_;
  const JobOptions& options_;
  slurm::JobProgress progress_;
  Clock::time_point lastWrite_{}, lastCheckpoint_ = Clock::now(), usr1At_{};
};

/// The end state goes into the store's file; no journal here (the server's, which holds the
/// store's lock, journals what it writes itself).
class JobSink : public FinishedRunSink {
 public:
  explicit JobSink(const ResultsStore& store) : store_(store) {}
  bool journal(const std::string&, const std::map<std::string, std::string>&) override { return true; }
  bool write(const StoredRun& run) override {
    try {
      store_.write(run);
      return true;
    } catch (const std::exception& e) {
      problem_ = storeErrorSummary(e.what());
      spdlog::error("run {}: not written: {}", run.runId, e.what());
      return false;
    }
  }
  std::string problem() override { return problem_; }

 private:
  const ResultsStore& store_;
  std::string problem_;
};

/// The run id of this job: the option's, or the array task's line of the list.
std::string jobRunId(const std::string& given) {
  if (given.empty() || given[0] != '@') return given;
  const auto text = slurm::readText(given.substr(1));
  if (!text) throw std::runtime_error("cannot read the array's run list " + given.substr(1));
  const long task = std::atol(env("SLURM_ARRAY_TASK_ID").c_str());
  std::istringstream in(*text);
  long k = 0;
  for (std::string line; std::getline(in, line); ++k)
    if (k == task) return line;
  throw std::runtime_error("the array's run list has no line " + std::to_string(task));
}

}  // namespace

int runJob(const JobOptions& o) {
  std::signal(SIGTERM, onTerm);
  std::signal(SIGINT, onTerm);
  std::signal(SIGUSR1, onUsr1);
  std::string id;
  std::unique_ptr<ResultsStore> storePtr;
  StoredRun run;
  try {
    id = jobRunId(o.runId);
    if (!ResultsStore::validRunId(id)) throw std::runtime_error("not a run id: '" + id + "'");
    // others write into the store meanwhile (the server, other jobs): their temporaries stay
    storePtr = std::make_unique<ResultsStore>(o.store, false, false);
    run = storePtr->read(id);
  } catch (const std::exception& e) {
    spdlog::error("job: {}", e.what());
    return 2;
  }
  const ResultsStore& store = *storePtr;
  if (const auto st = runStateFromName(run.state); st && isTerminal(*st) && *st != RunState::Interrupted) {
    spdlog::info("run {}: already {}; nothing to do", id, run.state);
    return 0;
  }
  const std::string jobId = env("SLURM_JOB_ID");
  spdlog::info("run {}: job {} on {} (restart {})", id, jobId, hostName(), env("SLURM_RESTART_COUNT").empty()
                                                                                ? "0"
                                                                                : env("SLURM_RESTART_COUNT"));
  run.attributes["executor"] = "slurm";
  // an array task is JOB_TASK to squeue and the server (its own SLURM_JOB_ID requeues it)
  const std::string shownId =
      env("SLURM_ARRAY_JOB_ID").empty() ? jobId : env("SLURM_ARRAY_JOB_ID") + "_" + env("SLURM_ARRAY_TASK_ID");
  if (!shownId.empty()) run.attributes["slurm_job_id"] = shownId;
  run.attributes["slurm_node"] = hostName();
  run.timeseries.clear();
  JobObserver observer(store, run, o);
  run.attributes["started_at"] = isoNow();

  RunOutcome outcome;
  const auto t0 = Clock::now();
  std::atomic<bool> cancel{false};
  // the solver reads `cancel`; a small thread turns the signals into it
  std::atomic<bool> done{false};
  std::thread watcher([&] {
    while (!done) {
      if (observer.stopNow()) cancel = true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  });
  try {
    sc::ScenarioSpec spec;
    RunRequest request;
    try {
      request = runRequest(api::prepareScenario(api::parseScenarioJson(run.scenarioJson), o.limits), o.limits);
      spec = request.spec;
      if (request.materialize) request.materialize(spec);
    } catch (const std::exception& e) {
      throw solver::SetupError(e.what());
    }
    const int threads = std::max(1, o.threads);
    spec.threads = request.threadsGiven ? std::min(spec.threads, threads) : threads;
    std::optional<StoredCheckpoint> checkpoint;
    try {
      checkpoint = store.readCheckpoint(id);
      if (checkpoint && (checkpoint->solverVersion != PELLETDEM_VERSION ||
                         checkpoint->scenarioHash != fnv1a64(run.scenarioJson)))
        checkpoint.reset();
    } catch (const std::exception& e) {
      spdlog::error("run {}: checkpoint unusable: {}", id, e.what());
      checkpoint.reset();
    }
    if (checkpoint) {
      run.attributes["resumed_from"] = formatSeconds(checkpoint->simulatedTime);
      const auto it = run.attributes.find("resumes");
      run.attributes["resumes"] = std::to_string((it == run.attributes.end() ? 0 : std::atoi(it->second.c_str())) + 1);
    }
    try {
      outcome.result = sc::runScenario(spec, &observer, &cancel, checkpoint ? &checkpoint->state : nullptr);
    } catch (const solver::CheckpointError& e) {
      if (!checkpoint) throw;
      spdlog::error("run {}: checkpoint does not fit ({}); starting again from the beginning", id, e.what());
      run.attributes["resumed_from"] = "start (checkpoint did not fit)";
      observer.samples.clear();
      outcome.result = sc::runScenario(spec, &observer, &cancel);
    }
  } catch (...) {
    outcome.error = runFailureText(std::current_exception());
  }
  done = true;
  watcher.join();

  if (observer.requeue && !gStop && outcome.result && outcome.result->cancelled && !jobId.empty()) {
    observer.setState("requeued");
    spdlog::info("run {}: stopped for a requeue ({})", id,
                 observer.checkpointTime() > 0 ? "checkpoint at " + formatSeconds(observer.checkpointTime()) + " s"
                                               : "no checkpoint: it starts again");
    const slurm::CommandResult r = slurm::runCommand({"scontrol", "requeue", jobId});
    if (r.exitCode == 0) return 0;  // (Slurm ends this process with the requeue)
    spdlog::error("run {}: {}; it ends here", id, r.describe("scontrol"));
    outcome.stopReason = "the job was to be requeued before its time limit, and Slurm refused: " +
                         r.describe("scontrol");
  }
  run.timeseries = std::move(observer.samples);
  finishRunRecord(run, outcome, isoNow(), std::chrono::duration<double>(Clock::now() - t0).count());
  JobSink sink(store);
  const FinishedRunWrite written = writeFinishedRun(sink, run);
  if (written.stored && written.state != RunState::Interrupted) store.removeCheckpoint(id);
  observer.setState("done");
  spdlog::info("run {}: {} ({} samples){}{}", id, run.state, run.timeseries.size(), run.error.empty() ? "" : ": ",
               run.error);
  return written.stored || written.recordStored ? 0 : 1;
}

}  // namespace pelletdem::server
