#pragma once
/// Running an outside command (sbatch, squeue, scancel, scontrol) without a shell: the program
/// is looked up on PATH and given its arguments as an argv vector (posix_spawnp), so no part of
/// a run id, a path or an option the admin gave is ever read by a shell.
#include <chrono>
#include <string>
#include <vector>

namespace pelletdem::server::slurm {

struct CommandResult {
  int exitCode = -1;      ///< the exit status; -1: it could not be started; 128+N: killed by signal N
  std::string out, err;   ///< what it wrote (each cut at 1 MiB)
  bool timedOut = false;  ///< killed after the timeout
  /// "sbatch: <the last line of stderr, or the exit status>" for an error message.
  [[nodiscard]] std::string describe(const std::string& program) const;
};

/// Runs argv[0] (found on PATH) with argv, stdin from `input` (empty: /dev/null), and waits for
/// it at most `timeout` (then SIGKILL). Thread-safe; never throws for a failing command.
CommandResult runCommand(const std::vector<std::string>& argv, const std::string& input = {},
                         std::chrono::duration<double> timeout = std::chrono::seconds(60));

}  // namespace pelletdem::server::slurm
