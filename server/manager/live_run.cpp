#include "server/manager/live_run.hpp"

#include <cstdio>

#include "server/run/run_record.hpp"

namespace pelletdem::server {

std::size_t sampleCountOf(const LiveRun& r) { return r.samplesOnDisk ? r.diskSampleCount : r.samples.size(); }

std::optional<solver::ForceSample> latestSampleOf(const LiveRun& r) {
  if (r.samplesOnDisk) return r.diskLatest;
  if (r.samples.empty()) return std::nullopt;
  return r.samples.back();
}

RunSnapshot snapshotOf(const LiveRun& r, bool withTimeseries) {
  RunSnapshot s;
  s.stored = r.run;
  if (withTimeseries) s.stored.timeseries = r.samples;
  s.state = r.state;
  s.phase = r.phase;
  s.simulatedTime = r.simulatedTime;
  s.threads = r.state == RunState::Running ? r.share.threads.load() : 0;
  s.duration = r.request.duration;
  s.startedAt = r.startedAt;
  s.cancelRequested = r.cancelRequested;
  s.warnings = r.warnings;
  s.sampleCount = sampleCountOf(r);
  s.latestSample = latestSampleOf(r);
  if (r.state == RunState::Running) {
    const double elapsed = std::chrono::duration<double>(LiveRun::Clock::now() - r.started).count();
    s.stored.wallSeconds = elapsed;
    const double p = r.run.progress;
    if (p > 0.002) s.etaSeconds = elapsed * (1 - p) / p;
  } else if (isTerminal(r.state)) {
    s.etaSeconds = 0;
  }
  return s;
}

StoredRun storedCopyOf(const LiveRun& r, bool running, LiveRun::Clock::time_point now) {
  StoredRun copy = r.run;
  copy.timeseries = r.samples;
  if (running) copy.wallSeconds = std::chrono::duration<double>(now - r.started).count();
  if (!r.startedAt.empty()) copy.attributes["started_at"] = r.startedAt;
  if (!r.phase.empty()) copy.attributes["phase"] = r.phase;
  if (!r.warnings.empty()) copy.attributes["warnings"] = warningsAttribute(r.warnings);
  return copy;
}

void releaseFinished(LiveRun& r) {
  r.diskSampleCount = r.samples.size();
  r.diskLatest = r.samples.empty() ? std::nullopt : std::optional<solver::ForceSample>(r.samples.back());
  std::vector<solver::ForceSample>().swap(r.samples);
  r.samplesOnDisk = true;
  const double duration = r.request.duration;
  r.request = {};
  r.request.duration = duration;
}

bool interruptForShutdown(LiveRun& r) {
  if (isTerminal(r.state) || r.external) return false;  // (a job goes on without the server)
  r.interrupt = true;
  r.cancel = true;
  if (r.state != RunState::Queued) return false;
  r.state = RunState::Interrupted;
  r.run.state = runStateName(RunState::Interrupted);
  r.run.error = "interrupted by a server shutdown before it started";
  r.run.finishedAt = isoNow();
  ++r.version;
  return true;
}

std::string formatSeconds(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", s);
  return buf;
}

}  // namespace pelletdem::server
