#include "server/slurm/slurm_executor.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <set>
#include <sstream>

#include "server/manager/watch_fanout.hpp"
#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"
#include "server/slurm/command.hpp"
#include "server/slurm/job_files.hpp"

namespace pelletdem::server::slurm {

namespace fs = std::filesystem;
using Clock = LiveRun::Clock;

namespace {

constexpr const char* kJobScript =
    "#!/bin/sh\n"
    "# The batch script of pelletdemd --executor slurm. The job's command line comes from sbatch's\n"
    "# argv and is run as it is (no parsing here); exec hands the signals Slurm sends the batch\n"
    "# step (USR1 before the time limit, TERM on scancel) to pelletdemd itself.\n"
    "export HDF5_USE_FILE_LOCKING=FALSE\n"
    "exec \"$@\"\n";

/// Slurm states in which a job still has a future (it may still write the run's file).
bool active(const std::string& state) {
  static const std::set<std::string> states = {"PENDING",  "RUNNING",      "CONFIGURING", "COMPLETING",
                                               "REQUEUED", "REQUEUE_FED",  "REQUEUE_HOLD", "RESIZING",
                                               "SUSPENDED", "SIGNALING",   "STAGE_OUT",   "STOPPED",
                                               "SPECIAL_EXIT", "RESV_DEL_HOLD"};
  return states.count(state) > 0;
}

bool running(const std::string& state) { return state == "RUNNING" || state == "COMPLETING" || state == "SIGNALING"; }

struct QueueEntry {
  std::string state, reason;
};

/// The states of this user's jobs, by job id (array tasks as JOB_TASK); nullopt if squeue failed.
std::optional<std::map<std::string, QueueEntry>> queueStates(std::string* problem) {
  const CommandResult r = runCommand({"squeue", "--noheader", "--array", "--states=all", "--me", "--format=%i|%T|%r"},
                                     {}, std::chrono::seconds(30));
  if (r.exitCode != 0) {
    *problem = r.describe("squeue");
    return std::nullopt;
  }
  std::map<std::string, QueueEntry> out;
  std::istringstream in(r.out);
  for (std::string line; std::getline(in, line);) {
    const auto a = line.find('|');
    const auto b = a == std::string::npos ? a : line.find('|', a + 1);
    if (b == std::string::npos) continue;
    std::string id = line.substr(0, a);
    id.erase(std::remove_if(id.begin(), id.end(), [](unsigned char c) { return std::isspace(c); }), id.end());
    out[id] = {line.substr(a + 1, b - a - 1), line.substr(b + 1)};
  }
  return out;
}

/// The job id sbatch --parsable printed ("123" or "123;cluster"); "" if none.
std::string parseJobId(const std::string& out) {
  std::string id;
  for (char c : out) {
    if (c >= '0' && c <= '9')
      id += c;
    else if (!id.empty())
      break;
  }
  return id;
}

}  // namespace

void checkController() {
  const CommandResult r = runCommand({"sinfo", "--noheader", "--format=%P"}, {}, std::chrono::seconds(20));
  if (r.exitCode == -1)
    throw std::runtime_error("--executor slurm: sinfo cannot be started (" + r.err +
                             "): install the Slurm client (slurm-client) or put it on PATH");
  if (r.exitCode != 0 || r.timedOut)
    throw std::runtime_error("--executor slurm: the Slurm controller cannot be reached (" + r.describe("sinfo") +
                             "); check SLURM_CONF and that slurmctld runs");
}

SlurmExecutor::SlurmExecutor(RunPersistence& persistence, SlurmOptions options)
    : persistence_(persistence), options_(std::move(options)) {
  options_.coresPerRun = std::max(1, options_.coresPerRun);
  std::error_code ec;
  fs::create_directories(jobsDir(options_.storeRoot), ec);
  if (ec) throw StoreError("cannot create " + jobsDir(options_.storeRoot).string() + ": " + ec.message());
  writeTextAtomically(jobScriptPath(options_.storeRoot), kJobScript, true);
  fs::permissions(jobScriptPath(options_.storeRoot), fs::perms::owner_all | fs::perms::group_read |
                                                         fs::perms::group_exec | fs::perms::others_read |
                                                         fs::perms::others_exec,
                  ec);
}

SlurmExecutor::~SlurmExecutor() { stop(); }

std::vector<std::string> SlurmExecutor::sbatchArgv(const std::string& runId) const {
  return sbatchArgv(runId, runId, logPath(options_.storeRoot, runId), "");
}

std::vector<std::string> SlurmExecutor::sbatchArgv(const std::string& name, const std::string& runArg,
                                                   const fs::path& log, const std::string& array) const {
  std::vector<std::string> a = {"sbatch", "--parsable", "--job-name=pd-" + name, "--ntasks=1",
                                "--cpus-per-task=" + std::to_string(options_.coresPerRun),
                                "--output=" + log.string(), "--open-mode=append"};
  if (!array.empty()) a.push_back("--array=" + array);
  if (!options_.partition.empty()) a.push_back("--partition=" + options_.partition);
  if (!options_.account.empty()) a.push_back("--account=" + options_.account);
  if (!options_.timeLimit.empty()) a.push_back("--time=" + options_.timeLimit);
  if (options_.signalSeconds > 0) {
    a.push_back("--signal=B:USR1@" + std::to_string(options_.signalSeconds));
    a.push_back("--requeue");
  }
  a.insert(a.end(), options_.sbatchArgs.begin(), options_.sbatchArgs.end());
  a.push_back(jobScriptPath(options_.storeRoot).string());
  a.push_back(options_.jobProgram.string());
  a.push_back("--run-job");
  a.push_back(runArg);
  a.push_back("--store");
  a.push_back(options_.storeRoot.string());
  a.push_back("--threads-per-run");
  a.push_back(std::to_string(options_.coresPerRun));
  if (!options_.stlDir.empty()) {
    a.push_back("--stl-dir");
    a.push_back(options_.stlDir);
  }
  if (options_.checkpointInterval > 0) {
    a.push_back("--checkpoint-interval");
    a.push_back(formatSeconds(options_.checkpointInterval));
  }
  return a;
}

bool SlurmExecutor::submitted(const std::shared_ptr<LiveRun>& run, const std::string& jobId, const fs::path& log) {
  const std::string id = run->run.runId;
  try {
    writeTextAtomically(jobIdPath(options_.storeRoot, id), jobId + "\n" + log.string() + "\n", true);
  } catch (const std::exception& e) {
    // the job runs all the same; a restart finds it by its name
    spdlog::error("run {}: job id not stored: {}", id, e.what());
  }
  bool cancelled;
  {
    std::lock_guard lock(run->m);
    cancelled = run->state != RunState::Queued;  // a cancel came while sbatch ran
    run->external = !cancelled;
    run->run.attributes["slurm_job_id"] = jobId;
    ++run->version;
  }
  if (cancelled) {
    runCommand({"scancel", jobId});
    return false;
  }
  follow(run, jobId, log);
  notifyWatchers(*run);
  return true;
}

bool SlurmExecutor::executeGroup(const std::vector<std::shared_ptr<LiveRun>>& runs, const std::string& groupId,
                                 unsigned maxConcurrent) {
  if (runs.empty()) return true;
  std::string list;
  for (const auto& r : runs) list += r->run.runId + "\n";
  const fs::path listFile = arrayListPath(options_.storeRoot, groupId);
  std::string array = "0-" + std::to_string(runs.size() - 1);
  if (maxConcurrent > 0) array += "%" + std::to_string(maxConcurrent);
  CommandResult r;
  try {
    writeTextAtomically(listFile, list, true);
    r = runCommand(sbatchArgv(groupId, "@" + listFile.string(), jobsDir(options_.storeRoot) / (groupId + "_%a.log"),
                              array),
                   {}, std::chrono::seconds(60));
  } catch (const std::exception& e) {
    r.exitCode = -1;
    r.err = e.what();
  }
  const std::string jobId = r.exitCode == 0 ? parseJobId(r.out) : "";
  if (jobId.empty()) {
    const std::string why = r.exitCode == 0 ? "sbatch printed no job id" : r.describe("sbatch");
    spdlog::error("sweep {}: not submitted: {}", groupId, why);
    for (const auto& run : runs) endWithoutJob(run, RunState::Failed, "the Slurm job array could not be submitted: " + why);
    return true;
  }
  spdlog::info("sweep {}: submitted as Slurm job array {} ({} tasks{})", groupId, jobId, runs.size(),
               maxConcurrent > 0 ? ", at most " + std::to_string(maxConcurrent) + " at once" : "");
  for (std::size_t k = 0; k < runs.size(); ++k) {
    std::lock_guard lock(runs[k]->m);
    runs[k]->run.attributes["slurm_array_job_id"] = jobId;
  }
  for (std::size_t k = 0; k < runs.size(); ++k)
    submitted(runs[k], jobId + "_" + std::to_string(k),
              jobsDir(options_.storeRoot) / (groupId + "_" + std::to_string(k) + ".log"));
  return true;
}

void SlurmExecutor::execute(const std::shared_ptr<LiveRun>& run) {
  const std::string id = run->run.runId;
  {
    std::lock_guard lock(run->m);
    if (run->state != RunState::Queued) return;  // cancelled meanwhile
  }
  std::error_code ec;
  fs::remove(progressPath(options_.storeRoot, id), ec);  // (a resumed run's earlier job)
  const auto t0 = Clock::now();
  const CommandResult r = runCommand(sbatchArgv(id), {}, std::chrono::seconds(60));
  const std::string jobId = r.exitCode == 0 ? parseJobId(r.out) : "";
  if (jobId.empty()) {
    const std::string why = r.exitCode == 0 ? "sbatch printed no job id" : r.describe("sbatch");
    spdlog::error("run {}: not submitted: {}", id, why);
    endWithoutJob(run, RunState::Failed, "the Slurm job could not be submitted: " + why);
    return;
  }
  spdlog::info("run {}: submitted as Slurm job {} ({:.0f} ms)", id, jobId,
               std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
  submitted(run, jobId, logPath(options_.storeRoot, id));
}

void SlurmExecutor::follow(const std::shared_ptr<LiveRun>& run, const std::string& jobId, const fs::path& log) {
  std::lock_guard lock(mutex_);
  followed_[run->run.runId] = {run, jobId, log, {}};
  cv_.notify_all();
}

void SlurmExecutor::cancel(const std::shared_ptr<LiveRun>& run) {
  std::string jobId;
  {
    std::lock_guard lock(mutex_);
    const auto it = followed_.find(run->run.runId);
    if (it != followed_.end()) jobId = it->second.jobId;
  }
  if (jobId.empty()) return;  // (ended meanwhile)
  const CommandResult r = runCommand({"scancel", jobId}, {}, std::chrono::seconds(30));
  if (r.exitCode != 0) throw std::runtime_error(r.describe("scancel"));
  spdlog::info("run {}: scancel {}", run->run.runId, jobId);
}

void SlurmExecutor::adopt(const std::shared_ptr<LiveRun>& run) {
  const std::string id = run->run.runId;
  std::string jobId;
  fs::path log = logPath(options_.storeRoot, id);
  if (const auto text = readText(jobIdPath(options_.storeRoot, id))) {
    std::istringstream in(*text);
    std::string line;
    if (std::getline(in, line)) jobId = line;
    if (std::getline(in, line) && !line.empty()) log = line;
    if (!std::all_of(jobId.begin(), jobId.end(), [](char c) { return (c >= '0' && c <= '9') || c == '_'; }))
      jobId.clear();
  }
  if (jobId.empty()) {
    // the server died between the run's file and sbatch's answer: look for the job by its name
    const CommandResult r = runCommand({"squeue", "--noheader", "--me", "--name=pd-" + id, "--format=%i"});
    if (r.exitCode == 0) jobId = parseJobId(r.out);
  }
  if (jobId.empty()) {
    spdlog::warn("run {}: was QUEUED under Slurm but has no job; now INTERRUPTED", id);
    endWithoutJob(run, RunState::Interrupted, "the server stopped before the run's Slurm job was submitted");
    return;
  }
  {
    std::lock_guard lock(run->m);
    run->run.attributes["slurm_job_id"] = jobId;
  }
  spdlog::info("run {}: following Slurm job {} again", id, jobId);
  follow(run, jobId, log);
}

void SlurmExecutor::start() {
  // the adopted runs show their jobs' states before the server answers its first call
  try {
    pollOnce();
  } catch (const std::exception& e) {
    spdlog::error("slurm: {}", e.what());
  }
  std::lock_guard lock(mutex_);
  if (thread_.joinable()) return;
  stopping_ = false;
  thread_ = std::thread([this] { loop(); });
}

void SlurmExecutor::stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    cv_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
}

void SlurmExecutor::loop() {
  std::unique_lock lock(mutex_);
  while (!stopping_) {
    cv_.wait_for(lock, std::chrono::duration<double>(options_.pollInterval));
    if (stopping_) break;
    if (followed_.empty()) continue;
    lock.unlock();
    try {
      pollOnce();
    } catch (const std::exception& e) {
      spdlog::error("slurm: {}", e.what());
    }
    lock.lock();
  }
}

void SlurmExecutor::pollOnce() {
  std::vector<Followed> jobs;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, f] : followed_) jobs.push_back(f);
  }
  if (jobs.empty()) return;
  std::string problem;
  const auto states = queueStates(&problem);
  if (!states) {
    static Clock::time_point lastWarned{};
    if (Clock::now() - lastWarned > std::chrono::minutes(1)) {
      spdlog::warn("slurm: cannot read the queue ({}); the runs keep their states", problem);
      lastWarned = Clock::now();
    }
    return;
  }
  for (const Followed& f : jobs) {
    const std::string id = f.run->run.runId;
    const auto it = states->find(f.jobId);
    const auto progress = readProgress(progressPath(options_.storeRoot, id));
    if (it == states->end() || !active(it->second.state)) {
      if (progress && progress->state == "requeued") {
        std::lock_guard lock(mutex_);
        auto g = followed_.find(id);
        if (g != followed_.end() && g->second.endedSince == Clock::time_point{}) g->second.endedSince = Clock::now();
        if (g != followed_.end() && Clock::now() - g->second.endedSince < std::chrono::seconds(30)) continue;
      }
      finish(f, it == states->end() ? "no longer in the queue" : it->second.state);
      continue;
    }
    const bool isRunning = running(it->second.state);
    if (isRunning && f.endedSince != Clock::time_point{}) {
      std::lock_guard lock(mutex_);
      if (auto g = followed_.find(id); g != followed_.end()) g->second.endedSince = {};  // (it may be requeued again)
    }
    bool changed = false;
    {
      std::lock_guard lock(f.run->m);
      LiveRun& r = *f.run;
      if (isTerminal(r.state)) continue;
      if (isRunning && r.state != RunState::Running) {
        r.state = RunState::Running;
        r.run.state = runStateName(RunState::Running);
        r.started = Clock::now();
        r.startedAt = progress && !progress->startedAt.empty() ? progress->startedAt : isoNow();
        r.phase = "setup";
        changed = true;
      } else if (!isRunning && r.state == RunState::Running) {
        // requeued: it waits for a node again
        r.state = RunState::Queued;
        r.run.state = runStateName(RunState::Queued);
        r.phase = "requeued";
        changed = true;
      }
      if (isRunning && progress && progress->state == "running") {
        if (r.phase != progress->phase || r.run.progress != progress->progress ||
            r.simulatedTime != progress->simulatedTime) {
          r.phase = progress->phase;
          r.run.progress = std::clamp(progress->progress, 0.0, 1.0);
          r.simulatedTime = progress->simulatedTime;
          r.diskSampleCount = progress->samples;
          changed = true;
        }
        if (!progress->node.empty()) r.run.attributes["slurm_node"] = progress->node;
      }
      if (progress && progress->checkpointTime > 0)
        r.run.attributes["checkpoint_time"] = formatSeconds(progress->checkpointTime);
      if (changed) ++r.version;
    }
    if (changed) notifyWatchers(*f.run);
  }
}

void SlurmExecutor::finish(const Followed& f, const std::string& how) {
  const std::string id = f.run->run.runId;
  std::optional<StoredRun> stored;
  try {
    stored = persistence_.read(id);
  } catch (const std::exception& e) {
    spdlog::error("run {}: its file cannot be read after its job ended: {}", id, e.what());
  }
  const auto parsed = stored ? runStateFromName(stored->state) : std::nullopt;
  const RunState storedState = parsed.value_or(RunState::Queued);
  removeRunTemporaries(options_.storeRoot, id);
  if (isTerminal(storedState) && storedState != RunState::Interrupted) {
    // the job wrote its end: the file is the result
    std::size_t count = stored->timeseries.size();
    std::optional<solver::ForceSample> last;
    if (!stored->timeseries.empty()) last = stored->timeseries.back();
    stored->timeseries.clear();
    stored->timeseries.shrink_to_fit();
    {
      std::lock_guard lock(f.run->m);
      LiveRun& r = *f.run;
      r.run = std::move(*stored);
      r.samples.clear();
      r.samplesOnDisk = true;
      r.diskSampleCount = count;
      r.diskLatest = last;
      r.state = storedState;
      if (auto it = r.run.attributes.find("started_at"); it != r.run.attributes.end()) r.startedAt = it->second;
      if (auto it = r.run.attributes.find("warnings"); it != r.run.attributes.end())
        r.warnings = warningsFromAttribute(it->second);
      r.phase = r.run.attributes.count("phase") ? r.run.attributes.at("phase") : "";
      r.external = false;
      ++r.version;
    }
    spdlog::info("run {}: Slurm job {} ended: {}", id, f.jobId, runStateName(storedState));
  } else {
    bool cancelled;
    {
      std::lock_guard lock(f.run->m);
      cancelled = f.run->cancelRequested;
    }
    std::string error;
    if (!cancelled) {
      const std::string tail = lastLines(f.log, 5);
      error = "the Slurm job " + f.jobId + " ended (" + how + ") without a result" +
              (tail.empty() ? "" : ": " + tail);
      spdlog::error("run {}: {}", id, error);
    }
    endWithoutJob(f.run, cancelled ? RunState::Cancelled : RunState::Failed, error);
  }
  std::error_code ec;
  fs::remove(progressPath(options_.storeRoot, id), ec);
  fs::remove(jobIdPath(options_.storeRoot, id), ec);
  {
    std::lock_guard lock(mutex_);
    followed_.erase(id);
  }
  notifyWatchers(*f.run);
}

void SlurmExecutor::endWithoutJob(const std::shared_ptr<LiveRun>& run, RunState state, const std::string& error) {
  StoredRun copy;
  {
    std::lock_guard lock(run->m);
    run->run.state = runStateName(state);
    run->run.error = error;
    run->run.finishedAt = isoNow();
    run->run.summary.reset();
    run->finishing = true;
    copy = storedCopyOf(*run, false, Clock::now());
  }
  FinishedRunWrite written;
  if (state == RunState::Interrupted) {
    written.stored = persistence_.write(copy);
    written.state = state;
  } else {
    written = writeFinishedRun(persistence_.finishedRunSink(), copy);
  }
  {
    std::lock_guard lock(run->m);
    run->state = written.state;
    run->run.state = copy.state;
    run->run.error = copy.error;
    run->finishing = false;
    run->external = false;
    run->phase = "";
    releaseFinished(*run);
    run->samplesOnDisk = written.stored;
    ++run->version;
  }
  notifyWatchers(*run);
}

}  // namespace pelletdem::server::slurm
