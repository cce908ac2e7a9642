#pragma once
/// A sweep request checked and expanded into its runs' scenarios (SubmitSweep), all before any
/// run is queued: a bad grid, a run that does not validate or a sweep larger than the server
/// takes refuses the whole sweep, with the field named.
#include <string>
#include <vector>

#include "pelletdem/v1/service.pb.h"
#include "server/api/scenario_api.hpp"

namespace pelletdem::server::api {

struct SweepLimits {
  std::size_t maxRuns = 64;  ///< runs one sweep may hold (pelletdemd --max-sweep-runs)
};

/// One run of a sweep: its point and test, and its scenario, prepared as a submit prepares it.
struct PlannedSweepRun {
  std::size_t point = 0;
  double muS = 0, muR = 0;
  bool ledge = false;  ///< CALIBRATION: the ledge test (else the lifting can)
  int replicate = 0;   ///< CALIBRATION: seed = the base's seed + replicate
  v1::Scenario scenario;
  PreparedScenario prepared;
};

/// The runs of `request` in order: point by point (mu_s outer, mu_r inner), then replicate by
/// replicate, a calibration's ledge test before its lifting can (the order and the names
/// `pelletdem calibrate` has always used). Throws ValidationError ("mu_s.step must be > 0, got 0",
/// "mu_r is required", "kind ...", "ledge_base.scenario.ledge_test..."), CostLimitError
/// ("mu_s x mu_r is 10 x 6 points = 120 runs, more than the server's --max-sweep-runs 64").
std::vector<PlannedSweepRun> planSweep(const v1::SubmitSweepRequest& request, const AdmissionLimits& limits,
                                       const SweepLimits& sweepLimits);

/// The default experiment intervals (the paper, section 3.1), degrees.
v1::AngleInterval defaultLedgeInterval();
v1::AngleInterval defaultLiftingCanInterval();

}  // namespace pelletdem::server::api
