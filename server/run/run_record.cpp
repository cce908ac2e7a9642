#include "server/run/run_record.hpp"

#include "solver/vec.hpp"

#include <cstdint>
#include <cstdio>
#include <ctime>
#include <mutex>
#include <random>
#include <sstream>

namespace pelletdem::server {

std::string isoNow(TimestampPrecision precision) {
  return isoTimestamp(std::chrono::system_clock::now(), precision);
}

std::string newRunId(std::string_view prefix) {
  static std::mutex m;
  static std::mt19937_64 rng{std::random_device{}()};
  std::uint32_t r;
  {
    std::lock_guard lock(m);
    r = static_cast<std::uint32_t>(rng() & 0xffffffu);
  }
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%S", &tm);
  char tail[48];
  std::snprintf(tail, sizeof tail, "-%s-%06x", stamp, r);
  return std::string(prefix) + tail;
}

StoredRun newRunRecord(std::string runId, RunState state, const RunLabels& labels, std::string createdAt) {
  StoredRun run;
  run.runId = std::move(runId);
  run.state = runStateName(state);
  run.scenarioJson = labels.scenarioJson;
  run.scenarioKind = labels.scenarioKind;
  run.pelletModel = labels.pelletModel;
  run.chuteType = labels.chuteType;
  run.attributes = labels.attributes;
  run.createdAt = std::move(createdAt);
  run.solverVersion = PELLETDEM_VERSION;
  return run;
}

RunState endState(const RunOutcome& o) {
  if (!o.error.empty() || !o.result) return RunState::Failed;
  if (!o.result->cancelled) return RunState::Succeeded;
  if (!o.stopReason.empty()) return RunState::Failed;
  return o.interrupted ? RunState::Interrupted : RunState::Cancelled;
}

RunState finishRunRecord(StoredRun& run, RunOutcome& o, std::string finishedAt, double wallSeconds) {
  const RunState state = endState(o);
  run.wallSeconds = wallSeconds;
  run.finishedAt = std::move(finishedAt);
  if (!o.error.empty() || !o.result) {
    run.error = o.error;
  } else if (o.result->cancelled) {
    if (!o.stopReason.empty())
      run.error = o.stopReason;
    else if (o.interrupted)
      run.error = "interrupted by a server shutdown";
  } else {
    run.progress = 1.0;
    run.summary = o.result->summary;
  }
  if (o.result) {
    if (o.result->samples.size() >= run.timeseries.size()) run.timeseries = o.result->samples;
    run.snapshots = std::move(o.result->snapshots);
    o.result->snapshots.clear();
    run.attributes["pellets"] = std::to_string(o.result->pellets);
    run.attributes["spheres"] = std::to_string(o.result->spheres);
    run.attributes["steps"] = std::to_string(o.result->steps);
    if (std::string w = warningsAttribute(o.result->warnings); !w.empty()) run.attributes["warnings"] = std::move(w);
  }
  run.state = runStateName(state);
  return state;
}

std::string warningsAttribute(const std::vector<std::string>& warnings) {
  std::string s;
  for (const auto& x : warnings) s += (s.empty() ? "" : "\n") + x;
  return s;
}

std::vector<std::string> warningsFromAttribute(const std::string& text) {
  std::vector<std::string> v;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);)
    if (!line.empty()) v.push_back(line);
  return v;
}

std::string runFailureText(const std::exception_ptr& thrown) {
  try {
    std::rethrow_exception(thrown);
  } catch (const solver::SetupError& e) {
    return std::string("invalid set-up: ") + e.what();
  } catch (const solver::SimulationError& e) {
    return std::string("simulation failed: ") + e.what();
  } catch (const std::exception& e) {
    return e.what();
  } catch (...) {
    return "unknown error";
  }
}

}  // namespace pelletdem::server
