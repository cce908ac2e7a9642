#pragma once
/// The calibration sweep's ranking (paper section 3.1): each test's points inside its
/// experimental 95 % interval are ranked by closeness to the experimental mean (rank 1 = closest);
/// points inside both intervals get the sum of their two ranks; the lowest sum is the best pair.
#include <optional>
#include <vector>

namespace pelletdem::solver::scenarios {

struct CalibrationPoint {
  double muS = 0, muR = 0;
  double ledgeAngleDeg = 0, liftingCanAngleDeg = 0;
  bool ledgeValid = true, liftingCanValid = true;  ///< false: the sub-run failed or no fit
  // filled by rankCalibration
  std::optional<int> ledgeRank, liftingCanRank;
  bool withinBoth = false;
  std::optional<int> rankSum;
};

struct ExperimentInterval {
  double low = 0, high = 0, mean = 0;  ///< degrees
  [[nodiscard]] bool contains(double a) const { return a >= low && a <= high; }
};

/// The paper's experiments (section 2.2): 95 % intervals and means of the angles, degrees.
inline constexpr ExperimentInterval kLedgeExperiment{39.9, 42.3, 41.1};
inline constexpr ExperimentInterval kLiftingCanExperiment{23.1, 25.7, 24.4};

/// Ranks the points in place; returns the index of the best point, if any lies inside both.
std::optional<std::size_t> rankCalibration(std::vector<CalibrationPoint>& points,
                                           const ExperimentInterval& ledge,
                                           const ExperimentInterval& liftingCan);

/// start:stop:step with both ends included (ARCHITECTURE.md's calibrate grids).
std::vector<double> gridValues(double start, double stop, double step);

}  // namespace pelletdem::solver::scenarios
