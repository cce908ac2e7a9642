#pragma once
#include <array>
/// Runs a ScenarioSpec: builds the world, fills it, runs it and reports samples and a summary
/// through RunObserver. No I/O; cancellation through an atomic flag.
#include <atomic>
#include <functional>
#include <string>

#include "solver/force_statistics.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/simulation.hpp"

namespace pelletdem::solver::scenarios {

/// Progress and results of a scenario run (called on the run's thread).
class RunObserver {
 public:
  virtual ~RunObserver() = default;
  /// A phase starts ("fill", "settle", "rotate", ...).
  virtual void onPhase(const std::string& /*phase*/) {}
  /// A sample of the measured phase (time counted from its start).
  virtual void onSample(const ForceSample& /*sample*/, double /*progress 0..1*/) {}
  /// Progress without a sample (during fill and settle), 0..1 of the whole run.
  virtual void onProgress(double /*progress*/, double /*simulatedTime s*/) {}
  /// Asked after every sample of a measured phase that can be checkpointed (tumbling can,
  /// chute): true makes the run save its complete state and hand it to onCheckpoint.
  virtual bool checkpointDue() { return false; }
  /// A checkpoint: the run's complete state after the sample just reported (opaque bytes for
  /// runScenario's `resumeFrom`); `simulatedTime` s of the whole run.
  virtual void onCheckpoint(std::string&& /*state*/, double /*simulatedTime*/) {}
  /// The run goes on from a checkpoint: these are the samples it had reported up to it (the
  /// ones reported after it by the interrupted run are void).
  virtual void onResume(const std::vector<ForceSample>& /*samplesSoFar*/) {}
};

/// The particles and walls at one moment of the measured phase (for ParaView / VTK).
/// Per sphere; the body values are those of the sphere's body (a rigid pellet's spheres share
/// them), the compressive force that of the sphere's pellet (the sum of the normal forces of
/// its contacts, as ForceSample's mean counts it). Walls: every wall's triangles as moved.
struct ParticleSnapshot {
  double time = 0;  ///< s from the measured phase's start
  std::vector<Vec3> position, velocity, angularVelocity;  ///< m, m/s, rad/s
  std::vector<Eigen::Vector4d> orientation;             ///< unit quaternion (w, x, y, z) of the body
  std::vector<double> radius;                           ///< m
  std::vector<std::uint32_t> pellet;                    ///< pellet id
  std::vector<double> compressiveForce;                 ///< N, of the pellet
  std::vector<Vec3> wallVertices;                       ///< m
  std::vector<std::array<std::uint32_t, 3>> wallTriangles;  ///< into wallVertices
  std::vector<std::uint32_t> wallOfTriangle;            ///< wall index of each triangle
  std::vector<std::string> wallNames;                   ///< each wall's name, by wall index
  /// The contacts touching now between two pellets and between a pellet and a wall (the force
  /// network; contacts inside one pellet are left out, as the force statistics leave them).
  /// Contact k runs from end 2k to end 2k + 1: sphere a's centre, then sphere b's (the image
  /// nearest a across a periodic side), or for a wall contact its contact point (at the wall, in
  /// the middle of the overlap).
  std::vector<Vec3> contactEnds;                                ///< m, two per contact
  std::vector<std::array<std::int32_t, 2>> contactSpheres;      ///< sphere indices a, b (-1: a wall)
  std::vector<std::int32_t> contactWall;                        ///< the wall's index, -1: two spheres
  std::vector<double> contactNormalForce;                       ///< N, |Fn|
  std::vector<Vec3> contactTangentialForce;                     ///< N, on sphere a (NaN: not kept this step)
};

/// Takes a snapshot of `sim` now (time counted from t0).
ParticleSnapshot takeSnapshot(const Simulation& sim, double t0);

struct ScenarioResult {
  std::vector<ParticleSnapshot> snapshots;  ///< of the measured phase (scenario.snapshot_interval)
  bool cancelled = false;
  std::vector<ForceSample> samples;
  ForceSummary summary;
  std::uint32_t pellets = 0;
  std::uint32_t spheres = 0;
  double sampleMassKg = 0;
  std::uint64_t steps = 0;
  std::vector<std::string> warnings;  ///< time-step check etc.
};

/// Runs the scenario to the end (or until *cancel). Throws SetupError on an invalid spec and
/// SimulationError when the run breaks an invariant. `resumeFrom`: a checkpoint of the same
/// scenario (RunObserver::onCheckpoint) to go on from; the result equals the uninterrupted
/// run's. Throws CheckpointError (before any step) if it does not fit the scenario.
ScenarioResult runScenario(const ScenarioSpec& spec, RunObserver* observer = nullptr,
                           const std::atomic<bool>* cancel = nullptr,
                           const std::string* resumeFrom = nullptr);

/// The time step a tumbling can runs at: the scenario's, or, where it gave none
/// (`timeStepDefaulted`), the largest stable one (Simulation::checkTimeStep at the can's fastest
/// impact, 3 m/s, for one pellet of each of the model's variants on the can's wall) where that is
/// below it. Of the paper's models only the bonded 35-sphere pellet needs less than 1.73e-5 s:
/// its spheres carry their share of the union's mass, a third of their own volume's, and
/// e = 0.02's damping on them overshoots within a step. `why`: the check's warnings at the
/// scenario's step (when a smaller one is taken).
double tumblingCanTimeStep(const ScenarioSpec& spec, std::vector<std::string>* why = nullptr);
/// The time-step check behind it, at the scenario's `timeStep`: one pellet of each of the
/// model's variants on the can's wall material, at the can's fastest impact (3 m/s).
TimeStepReport tumblingCanTimeStepCheck(const ScenarioSpec& spec);

/// Whether runs of this kind write checkpoints (in their measured phase); the others start
/// again from the beginning when resumed (they take minutes).
bool checkpointsSupported(ScenarioKind kind);

}  // namespace pelletdem::solver::scenarios
