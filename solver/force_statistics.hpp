#pragma once
/// Force statistics, the quantity the whole study compares (PHYSICS.md section 8).
#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "solver/observer.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Zones a scenario's pellets are split into at a sample (chutes: feed belt, free fall, chute
/// surfaces, landing, receiving belt); at most this many.
inline constexpr int kMaxZones = 5;

/// One point of the time series, taken every output interval. A pellet's compressive force is
/// the sum of the normal force magnitudes of its contacts with other pellets and walls (EDEM's
/// "Compressive Force": the sum of the surface normal force magnitudes), its tangential force
/// likewise; contacts inside one pellet are none of its load (PHYSICS.md section 8).
struct ForceSample {
  double time = 0;                  ///< s
  // the region of interest (the scenario's region; by default the whole domain)
  double meanNormalForce = 0;       ///< N, mean over pellets in the region (zeros included)
  double meanTangentialForce = 0;   ///< N, likewise (sum of |Ft| per pellet)
  std::uint32_t particles = 0;      ///< pellets in the region
  std::uint32_t contacts = 0;       ///< contacts touching those pellets (internal ones excluded)
  double meanContactNormalForce = 0;  ///< N, mean over contacts
  double contactNormalP50 = 0, contactNormalP95 = 0, contactNormalP99 = 0, contactNormalMax = 0;  ///< N
  double meanAngularVelocity = 0;   ///< rad/s, mean |omega| over the region's bodies
  std::uint64_t brokenBonds = 0;    ///< cumulative
  double kineticEnergy = 0;         ///< J, whole system
  // the domain: every pellet in the simulation, zeros included (the paper's average
  // compressive force, its Figures 7 and 8)
  std::uint32_t domainParticles = 0;
  double domainMeanNormalForce = 0;      ///< N
  double domainMeanTangentialForce = 0;  ///< N, sum of |Ft| per pellet
  /// N, mean over the domain's pellets of |the vector sum of the tangential forces on it|
  double tangentialVectorMean = 0;
  // pellets of the domain with at least one contact
  double touchingMeanNormalForce = 0;      ///< N
  double touchingMeanTangentialForce = 0;  ///< N
  double touchingFraction = 0;             ///< touching / domain pellets
  // the domain's contacts with friction (mu_s > 0): |Ft| / (mu_s |Fn|)
  double mobilisationMean = 0;
  double coulombFraction = 0;  ///< fraction at the Coulomb limit (sliding)
  // zones (ZoneRules; all zero without them)
  std::array<std::uint32_t, kMaxZones> zonePellets{};
  std::array<double, kMaxZones> zoneMeanNormalForce{};  ///< N, mean over the zone's pellets (0 if none)
};

/// How a scenario assigns its pellets to zones at a sample, from what they touch and where they
/// are. Each wall has role bits; a pellet touching walls starts from their roles, a pellet
/// touching none takes the zones of the pellets it touches, in rounds outwards (the contact
/// network: a bed resting on a chute's ledge is the chute's, a stream on a belt the belt's),
/// and `resolve` turns the bits seen and the pellet's centre into its zone. A pellet that
/// reaches no wall through contacts (in flight) is resolved with no bits (0): by where it is.
struct ZoneRules {
  std::vector<std::string> names;       ///< at most kMaxZones
  std::vector<std::uint32_t> wallRoles;  ///< per wall id: its role bits (resolve's to read)
  /// (role or zone bits seen, centre of mass m) -> zone in [0, names.size())
  std::function<int(std::uint32_t bits, const Vec3& centre)> resolve;
  /// The bit a pellet of zone z passes to the pellets it touches (1 << (16 + z): apart from the
  /// walls' role bits, which use the low 16).
  static constexpr std::uint32_t zoneBit(int z) { return 1u << (16 + z); }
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

/// Averages `samples` with time >= windowStart (batch-means CIs). Beside the region's means
/// (normal, tangential) the extras hold every other statistic of ForceSample over the window:
/// `domain_mean_normal_force` with `domain_normal_ci95_low` / `_high`, likewise
/// `domain_mean_tangential_force` (`domain_tangential_ci95_*`), `touching_mean_normal_force`
/// (`touching_normal_ci95_*`), `touching_mean_tangential_force`, `touching_fraction`,
/// `tangential_vector_mean` (`tangential_vector_ci95_*`), `tangential_to_normal_vector` (its
/// ratio to the domain normal mean), `tangential_to_normal_domain`, `mobilisation_mean`,
/// `coulomb_fraction`, the contact percentiles' means (`contact_normal_p50` ... `_max`), and
/// with `zones` per zone `zone_<name>_pellets` (mean count) and `zone_<name>_mean_normal_force`
/// (over the window's pellets in it).
ForceSummary summarizeSamples(const std::vector<ForceSample>& samples, double windowStart,
                              const ZoneRules* zones = nullptr);

/// Computes a ForceSample of a simulation now (`zones`: optional). The tangential vector sums
/// need the step's contact vectors (Simulation::contactVectorsCurrent(): run() records them for
/// the steps that reach its samples); without them tangentialVectorMean is NaN.
ForceSample measureForces(const Simulation& sim, const Region& region, const ZoneRules* zones = nullptr);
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
