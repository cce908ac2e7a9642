#pragma once
#include <exception>
/// A run's record from its id to its end, the same for the server's runs (RunManager) and
/// `pelletdem run --local`: run ids, timestamps, the new record and the record completed with
/// what the solver returned.
#include <chrono>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/store/results_store.hpp"
#include "server/store/run_state.hpp"
#include "server/store/timestamp.hpp"
#include "solver/scenarios/scenario_run.hpp"

namespace pelletdem::server {

/// isoTimestamp (server/store/timestamp.hpp) of now.
std::string isoNow(TimestampPrecision precision = TimestampPrecision::Milliseconds);

/// A fresh run id, <prefix>-<yyyymmddThhmmss>-<6 hex> (UTC, random hex): prefix "r" for the
/// server's runs, "local" for run --local's. Thread-safe.
std::string newRunId(std::string_view prefix);

/// What a run's record keeps of its scenario.
struct RunLabels {
  std::string scenarioJson;  ///< the complete scenario, canonical JSON
  std::string scenarioKind, pelletModel, chuteType;
  std::map<std::string, std::string> attributes;  ///< stored with the run (e.g. friction_from)
};

/// A new run's record: its id, `state`, the labels, created_at and this build's solver version.
StoredRun newRunRecord(std::string runId, RunState state, const RunLabels& labels, std::string createdAt);

/// How a run's computation ended.
struct RunOutcome {
  /// What the solver returned; none when it threw.
  std::optional<solver::scenarios::ScenarioResult> result;
  std::string error;  ///< why it threw (FAILED)
  /// A stopped run (result->cancelled) with a reason ends FAILED with it (the server's
  /// watchdog: wall time, memory); one without ends INTERRUPTED if `interrupted` (a server
  /// shutdown), else CANCELLED.
  std::string stopReason;
  bool interrupted = false;
};

/// The end state of an outcome (see RunOutcome).
RunState endState(const RunOutcome& outcome);

/// RunOutcome::error of what a run's set-up or solver threw (call in a catch block):
/// "invalid set-up: ..." (solver::SetupError), "simulation failed: ..." (SimulationError), else
/// the exception's own message.
std::string runFailureText(const std::exception_ptr& thrown);

/// Completes a run's record with its outcome: state (endState) and error ("interrupted by a
/// server shutdown" for INTERRUPTED), progress 1 and the summary when SUCCEEDED, finished_at
/// and wall seconds; and from the solver's result the samples (unless the record already holds
/// more), the snapshots (moved out of the outcome), the pellets, spheres and steps attributes
/// and the warnings (attribute "warnings", when there are any). Returns the end state.
RunState finishRunRecord(StoredRun& run, RunOutcome& outcome, std::string finishedAt, double wallSeconds);

/// The "warnings" attribute: one warning a line.
std::string warningsAttribute(const std::vector<std::string>& warnings);
/// Inverse of warningsAttribute (empty lines dropped).
std::vector<std::string> warningsFromAttribute(const std::string& text);

}  // namespace pelletdem::server
