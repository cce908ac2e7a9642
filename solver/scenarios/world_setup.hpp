#pragma once
/// Shared set-up of a scenario's simulation: materials and interactions from the spec.
#include <atomic>
#include <functional>

#include "solver/scenarios/angle_of_repose.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/simulation.hpp"

namespace pelletdem::solver::scenarios {

/// Adds the spec's materials and interactions to `sim`; throws SetupError naming the field.
void addMaterials(Simulation& sim, const ScenarioSpec& spec);

/// The material id of a named material, with `field` named in the error.
MaterialId materialByName(const Simulation& sim, const std::string& name, const std::string& field);

/// Turns simulation samples into the scenario's time series (time from the measured phase's
/// start) and forwards them with the run's progress.
class SeriesObserver : public StepObserver {
 public:
  /// `snapshotInterval` > 0: a ParticleSnapshot into result.snapshots at the first sample and
  /// then at the first sample at least that long after the previous one (s).
  /// `zones`: optional, kept by the caller for the observer's life.
  SeriesObserver(ScenarioResult& result, RunObserver* out, Region region, double t0, double tEnd,
                 double progress0, double progress1 = 1.0, double snapshotInterval = 0,
                 const ZoneRules* zones = nullptr)
      : result_(result), out_(out), region_(region), zones_(zones), t0_(t0), tEnd_(tEnd), p0_(progress0),
        p1_(progress1), snapshotInterval_(snapshotInterval) {}
  void onSample(const Simulation& sim) override;

  /// After each sample, if the run's observer says a checkpoint is due, `write` saves the
  /// scenario's state (it calls saveSeries for this observer's part).
  using CheckpointWriter = std::function<void(const Simulation&, StateWriter&)>;
  void enableCheckpoints(CheckpointWriter write) { checkpoint_ = std::move(write); }
  /// The series so far (samples, snapshots, warnings, snapshot cadence).
  void saveSeries(StateWriter& out) const;
  /// Restores what saveSeries wrote and tells the run's observer (onResume) the samples it had
  /// reported: `reportedBefore` (earlier replicates of a chute), then this series'.
  void loadSeries(StateReader& in, const std::vector<ForceSample>& reportedBefore = {});

 private:
  ScenarioResult& result_;
  RunObserver* out_;
  Region region_;
  const ZoneRules* zones_;
  double t0_, tEnd_, p0_, p1_;
  double snapshotInterval_ = 0, nextSnapshot_ = 0;
  std::size_t snapshotRecords_ = 0;  // spheres and contacts in result.snapshots
  bool snapshotsCapped_ = false;
  CheckpointWriter checkpoint_;
  template <class Archive, class Self>
  static void archiveSeries(Archive& a, Self& self);  // saveSeries / loadSeries, one list
  static constexpr std::size_t kMaxSnapshotRecords = 20'000'000;
};

/// Particle snapshots in a checkpoint.
void saveSnapshots(StateWriter& out, const std::vector<ParticleSnapshot>& snapshots);
void loadSnapshots(StateReader& in, std::vector<ParticleSnapshot>& snapshots);

/// Lets a fill fall and settle: at least `minTime`, until the kinetic energy per pellet is
/// below `kePerPellet` (J) or `maxTime` is reached. Progress goes from p0 to p1. Returns false
/// if cancelled.
bool settle(Simulation& sim, double minTime, double maxTime, double kePerPellet, RunObserver* out,
            double p0, double p1, const std::atomic<bool>* cancel);

/// Centre of mass and mass of every pellet id.
void pelletCentres(const Simulation& sim, std::vector<Vec3>& com, std::vector<double>& mass);

/// Removes every pellet whose centre of mass satisfies `pred`; returns how many.
std::size_t removePelletsWhere(Simulation& sim, const std::function<bool(const Vec3&)>& pred);

/// The spheres as surface points (for the angle of repose).
std::vector<SurfaceSphere> surfaceSpheres(const Simulation& sim);

}  // namespace pelletdem::solver::scenarios
