#pragma once
/// The Slurm executor (`pelletdemd --executor slurm`): each run is one batch job that runs the
/// solver on a compute node (`pelletdemd --run-job RUN_ID --store STORE`, server/run_job.hpp)
/// and writes the run's file into the shared store itself (temporary name, fsync, rename).
///
/// - Submission: `sbatch` started without a shell (argv), the batch script STORE/jobs/
///   pelletdem-job.sh (`exec "$@"`: the job's command line is sbatch's argv), job name
///   `pd-RUN_ID`, output STORE/jobs/RUN_ID.log; the job id goes to STORE/jobs/RUN_ID.job.
///   A refused sbatch ends the run FAILED with sbatch's message.
/// - Following: one thread asks `squeue` for the jobs' states every pollInterval and reads
///   each running job's progress file: PENDING (and a requeued job) is QUEUED, RUNNING and
///   COMPLETING are RUNNING. A job that has left the queue, or ended, is done: its run takes
///   the end state of its file (the store is the truth: Slurm forgets finished jobs), or, when
///   the file does not hold one, ends CANCELLED (a cancel was asked) or FAILED with the job's
///   state and the last lines of its log. A failing squeue changes nothing (logged).
/// - Cancel: `scancel` (a pending job never starts; a running one gets SIGTERM, writes
///   CANCELLED with its partial series and exits).
/// - Long runs: `--signal=B:USR1@signalSeconds --requeue`: on USR1 the job checkpoints, asks
///   Slurm to requeue it and exits; the next start (after the cluster's credential lifetime,
///   AuthInfo cred_expire, 120 s by default) goes on from the checkpoint. The run shows QUEUED
///   (phase "requeued") meanwhile.
/// - Restart: adopt() takes back the runs the store lists QUEUED or RUNNING under "slurm".
///
/// Thread-safe: its own mutex guards the followed jobs and is never held while a run's lock
/// is taken or a command runs.
#include <condition_variable>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "server/manager/executor.hpp"
#include "server/manager/run_persistence.hpp"

namespace pelletdem::server::slurm {

struct SlurmOptions {
  std::string partition;                ///< sbatch --partition ("" : the cluster's default)
  std::string account;                  ///< sbatch --account
  std::string timeLimit;                ///< sbatch --time ("" : the partition's default)
  int coresPerRun = 1;                  ///< sbatch --cpus-per-task, and the run's threads
  std::vector<std::string> sbatchArgs;  ///< more sbatch arguments, each one argv entry
  double pollInterval = 2.0;            ///< s between looks at the queue
  int signalSeconds = 300;  ///< USR1 this long before the time limit (checkpoint, requeue); 0: none
  double checkpointInterval = 0;  ///< s of wall time between a job's own checkpoints (0: only on USR1)
  std::filesystem::path storeRoot;   ///< the store as the nodes see it (absolute)
  std::filesystem::path jobProgram;  ///< the pelletdemd the job runs (absolute; on the nodes' path)
  std::string stlDir;                ///< the server's --stl-dir, handed to the jobs
};

/// Checks that the Slurm commands are there and the controller answers; throws
/// std::runtime_error with one line saying what is missing.
void checkController();

class SlurmExecutor : public RunExecutor {
 public:
  SlurmExecutor(RunPersistence& persistence, SlurmOptions options);
  ~SlurmExecutor() override;

  [[nodiscard]] std::string name() const override { return "slurm"; }
  [[nodiscard]] bool outside() const override { return true; }
  void execute(const std::shared_ptr<LiveRun>& run) override;
  /// A sweep: one job array (`--array=0-N%maxConcurrent`), task k running line k of
  /// STORE/jobs/GROUP.runs, its log STORE/jobs/GROUP_k.log. A refused sbatch ends every run
  /// FAILED with its message. Always true.
  bool executeGroup(const std::vector<std::shared_ptr<LiveRun>>& runs, const std::string& groupId,
                    unsigned maxConcurrent) override;
  void cancel(const std::shared_ptr<LiveRun>& run) override;
  void adopt(const std::shared_ptr<LiveRun>& run) override;
  void start() override;
  void stop() override;

  /// The sbatch argv for a run (tests read it).
  [[nodiscard]] std::vector<std::string> sbatchArgv(const std::string& runId) const;
  /// The sbatch argv of a job named pd-NAME running `--run-job RUN_ARG` with its output in
  /// `log` (`array`: sbatch's --array value, "" none).
  [[nodiscard]] std::vector<std::string> sbatchArgv(const std::string& name, const std::string& runArg,
                                                    const std::filesystem::path& log, const std::string& array) const;
  /// One look at the queue and the progress files (the following thread's step; tests call it).
  void pollOnce();

 private:
  struct Followed {
    std::shared_ptr<LiveRun> run;
    std::string jobId;
    std::filesystem::path log;  // the job's output
    // when the job was first seen ended while its progress said "requeued" (Slurm shows the
    // requeue's end of the job for a moment before it is PENDING again)
    LiveRun::Clock::time_point endedSince{};
  };
  void follow(const std::shared_ptr<LiveRun>& run, const std::string& jobId, const std::filesystem::path& log);
  /// After sbatch answered: the run's job id (and log) in its .job file, the run external.
  /// False if a cancel came meanwhile (the job is then cancelled).
  bool submitted(const std::shared_ptr<LiveRun>& run, const std::string& jobId, const std::filesystem::path& log);
  /// The run's job has ended (`how`: its last Slurm state, or "gone"): its end state.
  void finish(const Followed& f, const std::string& how);
  /// Ends a run that never got a job (sbatch refused it, or a restart found none) as `state`.
  void endWithoutJob(const std::shared_ptr<LiveRun>& run, RunState state, const std::string& error);
  void loop();

  RunPersistence& persistence_;
  SlurmOptions options_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::map<std::string, Followed> followed_;  // by run id, under mutex_
  bool stopping_ = false;                     // under mutex_
  std::thread thread_;
};

}  // namespace pelletdem::server::slurm
