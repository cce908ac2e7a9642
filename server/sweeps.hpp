#pragma once
/// Sweeps as server resources (SubmitSweep, GetSweep, ListSweeps, WatchSweep, CancelSweep): a
/// sweep is the list of its runs (ordinary runs whose `sweep_id` names it) with its points, kept
/// in STORE/sweeps/<sweep_id>.json (and the request beside it, .request.json) so that a restart
/// knows it. Its state, counts and result are computed from the runs each time it is read: a
/// calibration's points ranked (solver rankCalibration) from the stored angles of repose.
///
/// Thread-safe: one mutex guards the sweep list; it is never held while the run manager is
/// called.
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "pelletdem/v1/service.pb.h"
#include "server/api/sweep_api.hpp"
#include "server/run_manager.hpp"

namespace pelletdem::server {

class SweepRegistry {
 public:
  /// Reads the sweeps of `dir` (STORE/sweeps; created if missing).
  SweepRegistry(RunManager& manager, std::filesystem::path dir, api::SweepLimits limits);

  /// Plans (api::planSweep: refused whole, the field named), reuses the SUCCEEDED runs of the
  /// same complete scenario and solver version (unless no_reuse), queues the rest as one group
  /// and stores the sweep. Throws as planSweep and RunManager::submitGroup.
  v1::Sweep submit(const v1::SubmitSweepRequest& request, const api::AdmissionLimits& limits);
  /// Throws RunNotFoundError ("sweep 'ID' is not known").
  [[nodiscard]] v1::Sweep get(const std::string& sweepId) const;
  /// Newest first, without points.
  [[nodiscard]] std::vector<v1::Sweep> list() const;
  /// Cancels the runs that have not ended. Throws RunNotFoundError.
  v1::Sweep cancel(const std::string& sweepId);

 private:
  struct Record {
    v1::SubmitSweepRequest request;
    v1::Sweep stored;  // id, name, kind, created_at, executor, run ids, points (mu, run ids), reused
  };
  [[nodiscard]] v1::Sweep view(const Record& record, bool withPoints) const;
  void save(const Record& record) const;

  RunManager& manager_;
  std::filesystem::path dir_;
  api::SweepLimits limits_;
  mutable std::mutex mutex_;
  std::map<std::string, std::shared_ptr<Record>> sweeps_;
};

}  // namespace pelletdem::server
