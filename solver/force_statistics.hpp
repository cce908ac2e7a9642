#pragma once
/// Force statistics, the quantity the whole study compares (PHYSICS.md section 8).
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "solver/observer.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// One point of the time series, taken every output interval.
struct ForceSample {
  double time = 0;                  ///< s
  double meanNormalForce = 0;       ///< N, mean over pellets in the region (zeros included)
  double meanTangentialForce = 0;   ///< N, likewise
  std::uint32_t particles = 0;      ///< pellets in the region
  std::uint32_t contacts = 0;       ///< contacts touching those pellets (internal ones excluded)
  double meanContactNormalForce = 0;  ///< N, mean over contacts
  double contactNormalP50 = 0, contactNormalP95 = 0, contactNormalP99 = 0, contactNormalMax = 0;  ///< N
  double meanAngularVelocity = 0;   ///< rad/s, mean |omega| over the region's bodies
  std::uint64_t brokenBonds = 0;    ///< cumulative
  double kineticEnergy = 0;         ///< J, whole system
};

/// Time average over the steady window with a batch-means 95 % confidence interval.
struct MeanWithCi {
  double mean = 0;
  double low = 0;
  double high = 0;
  int batches = 0;
};

/// Summary of a run: the steady window and the averages over it, plus scenario-specific scalars
/// (angle_of_repose_deg, bulk_density ...).
struct ForceSummary {
  double windowStart = 0, windowEnd = 0;  ///< s
  MeanWithCi normal, tangential;          ///< N
  double tangentialToNormal = 0;
  std::map<std::string, double> extras;
};

/// Batch means with Student's t (10-20 batches, fewer if the series is short; at least 2).
MeanWithCi batchMeans(const std::vector<double>& series, int maxBatches = 20);
/// Two-sided 97.5 % quantile of Student's t with `dof` degrees of freedom.
double studentT975(int dof);

/// Axis-aligned region of interest; pellets whose centre of mass is inside count.
struct Region {
  Vec3 min = Vec3::Constant(-1e300), max = Vec3::Constant(1e300);
  [[nodiscard]] bool contains(const Vec3& x) const {
    return (x.array() >= min.array()).all() && (x.array() <= max.array()).all();
  }
};

/// Averages `samples` with time >= windowStart (batch-means CIs).
ForceSummary summarizeSamples(const std::vector<ForceSample>& samples, double windowStart);

/// Computes a ForceSample of a simulation now.
ForceSample measureForces(const Simulation& sim, const Region& region);
/// The compressive force of every pellet id (N): the sum of the normal forces of its contacts.
std::vector<double> pelletCompressiveForces(const Simulation& sim);

/// Observer that records the time series.
class ForceStatistics : public StepObserver {
 public:
  explicit ForceStatistics(Region region = {}) : region_(region) {}
  void onSample(const Simulation& sim) override { samples_.push_back(measureForces(sim, region_)); }
  [[nodiscard]] const std::vector<ForceSample>& samples() const { return samples_; }
  /// Averages the samples with time >= windowStart.
  [[nodiscard]] ForceSummary summarize(double windowStart) const;

 private:
  Region region_;
  std::vector<ForceSample> samples_;
};

}  // namespace pelletdem::solver
