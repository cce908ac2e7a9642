#include "solver/scenarios/scenario_run.hpp"

#include <cmath>
#include <optional>
#include <random>

#include "solver/number_text.hpp"
#include "solver/scenarios/calibration_scenarios.hpp"
#include "solver/scenarios/chutes.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/tumbling_can.hpp"
#include "solver/scenarios/world_setup.hpp"

namespace pelletdem::solver::scenarios {

namespace {

// m/s: the fastest impact in the can (a pellet thrown across it by the baffle)
constexpr double kCanImpactSpeed = 3.0;

void checkCommon(const ScenarioSpec& spec) {
  if (!(spec.timeStep > 0 && spec.timeStep < 1e-3))
    throw SetupError("scenario.time_step must be in (0, 1e-3) s, got " + std::to_string(spec.timeStep));
  if (!(spec.duration > 0)) throw SetupError("scenario.duration must be > 0 s");
  if (!(spec.outputInterval >= spec.timeStep))
    throw SetupError("scenario.output_interval must be >= time_step");
  if (spec.threads < 1 || spec.threads > 256) throw SetupError("scenario.threads must be in [1, 256]");
}

ScenarioResult runTumblingCan(const ScenarioSpec& spec, RunObserver* out,
                              const std::atomic<bool>* cancel, const std::string* resumeFrom) {
  const TumblingCanSpec& can = spec.tumblingCan;
  if (!(can.width > 0.05 && can.height > 0.05 && can.depth > 0.03))
    throw SetupError("scenario.tumbling_can dimensions must be > 0.05 m (depth > 0.03 m)");
  if (!(can.rpm > 0 && can.rpm <= 600))
    throw SetupError("scenario.tumbling_can.rpm must be in (0, 600], got " + std::to_string(can.rpm));
  if (!(can.baffleLength >= 0 && can.baffleWidth >= 0 && can.baffleWidth < can.depth))
    throw SetupError("scenario.tumbling_can baffle must fit inside the can");

  std::vector<std::string> timeStepWhy;
  const double timeStep = tumblingCanTimeStep(spec, &timeStepWhy);
  SimulationConfig cfg;
  cfg.timeStep = timeStep;
  cfg.threads = spec.threads;
  cfg.threadBudget = spec.threadBudget;
  cfg.reorderEveryRebuilds = kReorderEveryRebuilds;
  cfg.pointSphereOrientations = spec.snapshotInterval > 0;  // only snapshots report them
  const double reach = 0.5 * std::sqrt(can.width * can.width + can.height * can.height) + 0.02;
  cfg.domainMin = Vec3(-reach, -can.depth / 2 - 0.02, -reach);
  cfg.domainMax = Vec3(reach, can.depth / 2 + 0.02, reach);
  Simulation sim(cfg);
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId wallMat = materialByName(sim, can.wallMaterial, "scenario.tumbling_can.wall_material");
  const WallId box = sim.addWall("can", tumblingCanBox(can), wallMat);
  std::vector<WallId> walls{box};
  if (can.baffleLength > 0 && can.baffleWidth > 0)
    walls.push_back(sim.addWall("baffle", tumblingCanBaffle(can), wallMat));

  std::mt19937_64 rng(spec.seed);
  const PelletModel model = makePelletModel(spec.pelletModel);
  PelletSample sample = planSample(sim, model, pellet, spec.bond, spec.sampleMass, rng);
  if (sample.order.empty()) throw SetupError("scenario.sample_mass is smaller than one pellet");
  const double rb = sample.boundingRadius + 0.0005;
  const Vec3 lo(-can.width / 2, -can.depth / 2, -can.height / 2), hi = -lo;
  const auto slots = latticeSlots(lo, hi, 2 * rb, rb + 0.0005, [&](const Vec3& p) {
    for (std::size_t w = 1; w < walls.size(); ++w)
      if (distanceToWall(sim.walls()[walls[w]], p) < rb) return true;
    return false;
  });
  if (slots.size() < sample.order.size())
    throw SetupError("scenario.sample_mass: " + std::to_string(sample.order.size()) +
                     " pellets do not fit the tumbling can (room for " + std::to_string(slots.size()) + ")");
  ScenarioResult result;
  if (cancel && cancel->load(std::memory_order_relaxed)) {  // (a large can's lattice takes a while)
    result.cancelled = true;
    return result;
  }
  for (std::size_t k = 0; k < sample.order.size(); ++k)
    addPellet(sim, sample, sample.order[k], slots[k], randomOrientation(rng));

  result.pellets = sim.pelletCount();
  result.spheres = static_cast<std::uint32_t>(sim.spheres().size());
  result.sampleMassKg = sample.totalMass;
  result.warnings = sim.checkTimeStep(kCanImpactSpeed).warnings;
  if (timeStep != spec.timeStep) {
    std::string w = "time step " + numberText(timeStep) + " s instead of " + numberText(spec.timeStep) +
                    " s (none given: the largest stable one for " + spec.pelletModel + "); at " +
                    numberText(spec.timeStep) + " s";
    for (std::size_t k = 0; k < timeStepWhy.size(); ++k) w += (k ? "; " : ": ") + timeStepWhy[k];
    result.warnings.insert(result.warnings.begin(), w);
  }

  // fill and settle with the can at rest (a resumed run: the set-up above, deterministic, gives
  // the same world, and the checkpoint replaces its state with that of the rotating can)
  const double settleShare = spec.settleTime / (spec.settleTime + spec.duration);
  std::optional<StateReader> resume;
  double t0 = 0;
  if (resumeFrom) {
    resume.emplace(*resumeFrom);
    resume->section("tumbling_can");
    resume->value(t0);
    sim.loadState(*resume);
  } else {
    if (out) out->onPhase("settle");
    if (!settle(sim, std::min(0.3, spec.settleTime), spec.settleTime, 2e-6, out, 0.0, settleShare, cancel)) {
      result.cancelled = true;
      result.steps = sim.stepCount();
      return result;
    }
    t0 = sim.time();
    WallMotion rot;
    rot.kind = WallMotion::Kind::Rotation;
    rot.axis = Vec3::UnitY();
    rot.origin = Vec3::Zero();
    rot.angularVelocity = tumblingCanOmega(can);
    rot.startTime = t0;
    for (WallId w : walls) sim.setWallMotion(w, rot);
  }

  if (out) out->onPhase("rotate");
  SeriesObserver obs(result, out, spec.regionOfInterest.value_or(Region{}), t0, t0 + spec.duration,
                     settleShare, 1.0, spec.snapshotInterval);
  obs.enableCheckpoints([&](const Simulation& s, StateWriter& w) {
    w.section("tumbling_can");
    w.value(t0);
    s.saveState(w);
    obs.saveSeries(w);
  });
  if (resume) {
    obs.loadSeries(*resume);
    if (!resume->atEnd()) throw CheckpointError("checkpoint has trailing bytes");
  }
  const RunResult r = sim.run(t0 + spec.duration, spec.outputInterval, &obs, cancel, t0);
  result.cancelled = r.cancelled;
  result.steps = sim.stepCount();
  const double windowStart = spec.steadyStart >= 0 ? spec.steadyStart : 60.0 / can.rpm;
  result.summary = summarizeSamples(result.samples, windowStart);
  result.summary.extras["pellets"] = result.pellets;
  result.summary.extras["spheres"] = result.spheres;
  result.summary.extras["sample_mass_kg"] = result.sampleMassKg;
  result.summary.extras["settle_time_s"] = t0;
  result.summary.extras["rotations"] = (sim.time() - t0) * can.rpm / 60.0;
  result.summary.extras["broken_bonds"] = static_cast<double>(sim.brokenBonds());
  result.summary.extras["neighbor_rebuilds"] = static_cast<double>(sim.neighborRebuilds());
  return result;
}

}  // namespace

// (a world of its own: the run's random draws are untouched)
TimeStepReport tumblingCanTimeStepCheck(const ScenarioSpec& spec) {
  SimulationConfig cfg;
  cfg.timeStep = spec.timeStep;
  Simulation probe(cfg);
  addMaterials(probe, spec);
  const MaterialId pellet = materialByName(probe, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId wallMat = materialByName(probe, spec.tumblingCan.wallMaterial, "scenario.tumbling_can.wall_material");
  TriangleMesh floor;
  floor.addQuad(Vec3(-1, -1, -0.5), Vec3(1, -1, -0.5), Vec3(1, 1, -0.5), Vec3(-1, 1, -0.5));
  probe.addWall("can", floor, wallMat);
  const PelletSample sample = registerModel(probe, makePelletModel(spec.pelletModel), pellet, spec.bond);
  for (std::size_t v = 0; v < sample.templates.size(); ++v)
    addPellet(probe, sample, static_cast<int>(v), Vec3(0.1 * static_cast<double>(v) - 0.5, 0, 0), Quat::Identity());
  return probe.checkTimeStep(kCanImpactSpeed);
}

double tumblingCanTimeStep(const ScenarioSpec& spec, std::vector<std::string>* why) {
  if (!spec.timeStepDefaulted) return spec.timeStep;
  const TimeStepReport r = tumblingCanTimeStepCheck(spec);
  if (!(r.stableTimeStep > 0) || r.stableTimeStep >= spec.timeStep) return spec.timeStep;
  if (why) *why = r.warnings;
  return r.stableTimeStep;
}

bool checkpointsSupported(ScenarioKind kind) {
  return kind == ScenarioKind::TumblingCan || kind == ScenarioKind::Chute;
}

ScenarioResult runScenario(const ScenarioSpec& spec, RunObserver* observer,
                           const std::atomic<bool>* cancel, const std::string* resumeFrom) {
  checkCommon(spec);
  if (resumeFrom && !checkpointsSupported(spec.kind))
    throw CheckpointError(std::string("runs of kind '") + scenarioKindName(spec.kind) + "' do not resume from checkpoints");
  switch (spec.kind) {
    case ScenarioKind::TumblingCan: return runTumblingCan(spec, observer, cancel, resumeFrom);
    case ScenarioKind::LedgeTest: return runLedgeTest(spec, observer, cancel);
    case ScenarioKind::LiftingCan: return runLiftingCan(spec, observer, cancel);
    case ScenarioKind::BulkDensity: return runBulkDensity(spec, observer, cancel);
    case ScenarioKind::Chute: return runChute(spec, observer, cancel, resumeFrom);
    default:
      throw SetupError(std::string("scenario kind '") + scenarioKindName(spec.kind) +
                       "' is not implemented yet");
  }
}

}  // namespace pelletdem::solver::scenarios
