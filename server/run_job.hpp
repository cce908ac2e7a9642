#pragma once
/// `pelletdemd --run-job RUN_ID --store STORE`: one run of the store computed in this process,
/// as a Slurm job of the server's Slurm executor runs it on a compute node (server/slurm/).
///
/// Reads the run's file (its complete scenario), validates and prepares it as a submit does,
/// runs the solver, and writes the run's file with its end state, series and summary (a
/// temporary name, fsync, rename: the file is never seen half-written). It goes on from the
/// run's checkpoint where one fits (a requeued job). While it runs it rewrites
/// STORE/jobs/RUN_ID.progress about twice a second. Signals: TERM (scancel) stops the run, which
/// ends CANCELLED with its partial series; USR1 (Slurm, before the time limit) makes it
/// checkpoint, ask Slurm to requeue the job (`scontrol requeue`) and exit without an end state:
/// the next start goes on from the checkpoint. A run whose file already holds an end state is
/// left as it is (exit 0).
#include <filesystem>
#include <string>

#include "server/api/scenario_api.hpp"

namespace pelletdem::server {

struct JobOptions {
  std::string runId;  ///< or "@LIST": line SLURM_ARRAY_TASK_ID of the file LIST (a job array)
  std::filesystem::path store;
  int threads = 1;                ///< OpenMP threads (a scenario that asks fewer gets those)
  double checkpointInterval = 0;  ///< s of wall time between checkpoints; 0: only on USR1
  api::AdmissionLimits limits;
};

/// Exit status: 0 the run's end state is written (or was there, or the job was requeued); 1 it
/// could not be written; 2 the run cannot be found or read.
int runJob(const JobOptions& options);

}  // namespace pelletdem::server
