#pragma once
/// Output helpers shared by the client's remote commands: progress lines, run summaries and the
/// comparison table (JSON values: client/json.hpp).

#include <chrono>
#include <cstdio>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "client/json.hpp"
#include "pelletdem/v1/service.pb.h"

namespace pelletdem::client {

namespace v1 = ::pelletdem::v1;
/// "SUCCEEDED" for RUN_STATE_SUCCEEDED (server::api::runStateName).
std::string stateName(v1::RunState s);
/// 0:07, 3:25, 1:02:03; "?" for a negative (unknown) time.
std::string clockText(double seconds);
/// "[##########----------]" for a fraction 0..1.
std::string progressBar(double fraction, int width = 24);

/// A progress line on stderr: redrawn in place (at most 10 times a second) on a terminal;
/// elsewhere printed as a line at every tenth of progress and when forced.
class ProgressLine {
 public:
  ProgressLine();
  ~ProgressLine();
  void update(double fraction, const std::string& text, bool force = false);
  /// A full line above the bar.
  void message(const std::string& line);
  /// Removes the bar from a terminal.
  void clear();

 private:
  bool tty_;
  bool shown_ = false;
  int lastTenth_ = -1;
  std::chrono::steady_clock::time_point last_{};
};

/// The run as JSON for `status --json`: run_id, state, progress, scenario, summary ...
JsonValue runJson(const v1::Run& run, bool withScenario = true);
/// The summary as JSON (mean_normal_force, normal_ci95 [low, high], ...).
JsonValue summaryJson(const v1::ForceSummary& s);
/// A multi-line human summary of a finished run.
std::string summaryText(const v1::Run& run);

/// The comparison table as text (aligned columns), csv, md or json ({"rows": [...]}).
/// `extra` fields are added to the JSON object (e.g. fidelity).
std::string tableText(const v1::GetComparisonTableResponse& table, const std::string& format,
                      std::vector<std::pair<std::string, JsonValue>> extra = {});

}  // namespace pelletdem::client
