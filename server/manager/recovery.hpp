#pragma once
/// What a restart makes of the store: the runs the server ever accepted, as LiveRuns.
///
/// Reads every run file (without series) and the journal through RunPersistence, and the last
/// heartbeat the previous holder left in the lock file. Runs that were QUEUED or RUNNING
/// become INTERRUPTED (resumable), unless the journal holds a later end state (FAILED or
/// CANCELLED: the journal wins over a file written before it) or the run had stalled the
/// previous server when it died (FAILED, with the reason: once during its set-up, twice in a
/// row otherwise). Unreadable files are listed DAMAGED. Every run whose state changed here is
/// written again (with its stored series); the journal is then compacted to the end states no
/// file holds yet.
///
/// Runs on the constructing thread before anyone else sees the runs: it locks none of them.
#include <map>
#include <memory>
#include <string>

#include "server/manager/live_run.hpp"
#include "server/manager/run_persistence.hpp"

namespace pelletdem::server {

/// The run list of a restarted server, by run id. `stallSeconds`: how long a run must have
/// shown no progress, at the previous server's last heartbeat, for its death to count
/// against it (RunManager::Options::stallSeconds). `outsideExecutor` ("" none): the name of
/// the executor whose runs compute outside the server (slurm): its QUEUED and RUNNING runs
/// (their `executor` attribute) keep their state and come back `external`, for the executor
/// to adopt; their files are not written here.
std::map<std::string, std::shared_ptr<LiveRun>> recoverRuns(RunPersistence& persistence, double stallSeconds,
                                                            const std::string& outsideExecutor = {});

}  // namespace pelletdem::server
