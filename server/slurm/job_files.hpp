#pragma once
/// The files a Slurm job and the server share beside the run files, under STORE/jobs/ (on a
/// cluster the store is on a shared file system):
///   pelletdem-job.sh   the batch script (written by the server; `exec "$@"`, no parsing)
///   <run_id>.job       the job id of the run's job (written by the server once sbatch answered;
///                      a restart finds its jobs by it)
///   <run_id>.progress  the job's progress, rewritten by the job about twice a second (advisory:
///                      the run's file, written by the job at its end, is the result)
///   <run_id>.log       the job's stdout and stderr (sbatch --output), its last lines name why
///                      a job that died left no result
///   <sweep_id>.runs    the run ids of a job array, one a line (task k runs line k)
/// Run ids are checked (ResultsStore::validRunId) before a path is built from them.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace pelletdem::server::slurm {

std::filesystem::path jobsDir(const std::filesystem::path& storeRoot);
std::filesystem::path jobScriptPath(const std::filesystem::path& storeRoot);
std::filesystem::path jobIdPath(const std::filesystem::path& storeRoot, const std::string& runId);
std::filesystem::path progressPath(const std::filesystem::path& storeRoot, const std::string& runId);
std::filesystem::path logPath(const std::filesystem::path& storeRoot, const std::string& runId);
std::filesystem::path arrayListPath(const std::filesystem::path& storeRoot, const std::string& sweepId);

/// What a running job says of itself.
struct JobProgress {
  std::string state;  ///< "running", "requeued" (checkpointed, waiting to start again), "done"
  std::string phase;
  double progress = 0;       ///< 0..1
  double simulatedTime = 0;  ///< s of the current phase
  std::size_t samples = 0;
  std::string startedAt;  ///< ISO 8601 UTC
  std::string node;       ///< the host the job runs on
  std::string jobId;
  double checkpointTime = 0;  ///< s of simulated time of its last checkpoint (0: none)
};

/// Writes the file whole: a temporary beside it, then a rename (a reader never sees half of it).
/// Throws std::runtime_error.
void writeTextAtomically(const std::filesystem::path& path, const std::string& text, bool sync);
/// The file's text, nullopt if it cannot be read.
std::optional<std::string> readText(const std::filesystem::path& path);

void writeProgress(const std::filesystem::path& path, const JobProgress& progress);
/// nullopt: no file, or not a progress file.
std::optional<JobProgress> readProgress(const std::filesystem::path& path);

/// The last `lines` non-empty lines of a text file, joined by " | " (empty if none).
std::string lastLines(const std::filesystem::path& path, std::size_t lines);

/// Removes the temporaries a write of `runId`'s file left in STORE/runs (a job killed while it
/// wrote); the server calls it once the job has ended.
void removeRunTemporaries(const std::filesystem::path& storeRoot, const std::string& runId);

}  // namespace pelletdem::server::slurm
