#include "server/manager/recovery.hpp"

#include <spdlog/spdlog.h>

#include <cstdlib>
#include <sstream>
#include <vector>

#include "server/run/run_record.hpp"

namespace pelletdem::server {

namespace {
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

std::map<std::string, std::shared_ptr<LiveRun>> recoverRuns(RunPersistence& persistence, double stallSeconds,
                                                            const std::string& outsideExecutor) {
  std::map<std::string, std::shared_ptr<LiveRun>> runs;
  RunPersistence::Contents contents = persistence.readAll();
  for (const auto& s : contents.skipped) spdlog::warn("store: unreadable run file: {}", s);
  std::map<std::string, const JournalRecord*> lastJournaled;  // the last record of each run
  for (const auto& j : contents.journal) lastJournaled[j.runId] = &j;
  const auto beats = lastHeartbeat(persistence.previousLockText());
  std::vector<std::shared_ptr<LiveRun>> rewrite;
  for (auto& s : contents.runs) {
    auto rec = std::make_shared<LiveRun>();
    const auto state = runStateFromName(s.state);
    rec->state = state.value_or(RunState::Failed);
    rec->samplesOnDisk = true;
    rec->diskSampleCount = s.sampleCount;
    if (!s.timeseries.empty()) {
      rec->diskLatest = s.timeseries.back();
      // the simulated time its status shows: where its file's series ends
      rec->simulatedTime = s.timeseries.back().time;
    }
    s.timeseries.clear();
    rec->run = std::move(s);
    if (auto it = rec->run.attributes.find("started_at"); it != rec->run.attributes.end())
      rec->startedAt = it->second;
    if (auto it = rec->run.attributes.find("warnings"); it != rec->run.attributes.end())
      rec->warnings = warningsFromAttribute(it->second);
    if (auto it = rec->run.attributes.find("phase"); it != rec->run.attributes.end()) rec->phase = it->second;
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
    const auto executor = rec->run.attributes.find("executor");
    if (!outsideExecutor.empty() && executor != rec->run.attributes.end() && executor->second == outsideExecutor &&
        (rec->state == RunState::Queued || rec->state == RunState::Running)) {
      // its job may still run, or have ended while no server watched: the executor looks
      rec->external = true;
      runs[id] = rec;
      continue;
    }
    if (rec->state == RunState::Running) {
      // it died with the last server: resumed (INTERRUPTED) unless it had stalled that server
      const auto beat = beats.find(id);
      const double quiet = beat == beats.end() ? 0.0 : beat->second.second;
      const bool setup = beat != beats.end() && beat->second.first == "setup";
      const bool stalled = quiet >= stallSeconds;
      const auto prev = rec->run.attributes.find("stalled_deaths");
      const int stalls = (stalled ? 1 : 0) +
                         (stalled && prev != rec->run.attributes.end() ? std::atoi(prev->second.c_str()) : 0);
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
        persistence.journal(id, {{"state", runStateName(RunState::Failed)}, {"error", failed}, {"finished_at", isoNow()}});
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
    runs[id] = rec;
  }
  for (const auto& d : contents.damaged) {
    if (runs.count(d.runId)) continue;
    auto rec = std::make_shared<LiveRun>();
    rec->state = RunState::Damaged;
    rec->run.runId = d.runId;
    rec->run.state = runStateName(RunState::Damaged);
    rec->run.error = "the run's file cannot be read: " + d.reason;
    rec->run.createdAt = d.modifiedAt;
    rec->samplesOnDisk = false;
    spdlog::error("run {}: DAMAGED: {}", d.runId, rec->run.error);
    runs[d.runId] = rec;
  }
  // the runs whose state changed here are written again (with their stored series)
  std::vector<JournalRecord> keep;
  for (const auto& rec : rewrite)
    if (!persistence.persist(*rec) && isTerminal(rec->state) && rec->state != RunState::Interrupted)
      keep.push_back({rec->run.runId, {{"state", rec->run.state}, {"error", rec->run.error},
                                       {"finished_at", rec->run.finishedAt}}});
  // the journal keeps only what no file holds yet
  if (!contents.journal.empty() || !keep.empty()) persistence.rewriteJournal(keep);
  spdlog::info("store {}: {} runs ({} marked INTERRUPTED or FAILED, {} DAMAGED)", persistence.location(), runs.size(),
               rewrite.size(), contents.damaged.size());
  return runs;
}

}  // namespace pelletdem::server
