#pragma once
// The HTML report of `pelletdem report` as one self-contained page: the comparison table with
// every statistic, the paper's Figures 7 and 8 and each run's force series as inline SVG, the
// calibration ranking where the store holds one, and every run's parameters and solver version.
// Reads only the structures below (no gRPC, no files): the command fills them.
#include <optional>
#include <string>
#include <vector>

#include "pelletdem/v1/service.pb.h"
#include "solver/scenarios/calibration.hpp"

namespace pelletdem::client::report {

/// One row of the comparison table with its run and its force series.
struct ReportRun {
  v1::ComparisonRow row;
  v1::Run run;                          // GetRun's (scenario, solver version, warnings)
  std::vector<v1::ForceSample> series;  // empty for rows without one drawn (calibration tests)
};

/// The calibration tests' points: mu_s, mu_r and the two angles (NaN: no run of that test).
struct Calibration {
  std::vector<solver::scenarios::CalibrationPoint> points;  // ranked (rankCalibration)
  solver::scenarios::ExperimentInterval ledge, liftingCan;
};

struct ReportData {
  std::string title = "pelletdem: durability test against transfer chutes";
  std::string generatedAt;  // ISO 8601 UTC
  std::string source;       // "server HOST:PORT" or "store DIR"
  std::string clientVersion;
  std::string referenceRunId;  // the can row the ratios divide by ("" none)
  std::vector<ReportRun> runs;  // in the table's order
  std::optional<Calibration> calibration;
};

/// The page (UTF-8 HTML5; every text from the data escaped).
std::string renderReport(const ReportData& data);

/// Text as HTML element content or attribute value: & < > " ' escaped, control characters
/// other than tab and newline written as U+FFFD (a run's name or label may hold anything).
std::string escapeHtml(const std::string& s);

}  // namespace pelletdem::client::report
