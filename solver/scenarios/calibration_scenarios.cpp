#include "solver/scenarios/calibration_scenarios.hpp"

#include <cmath>
#include <numbers>
#include <random>

#include "solver/scenarios/angle_of_repose.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/world_setup.hpp"

namespace pelletdem::solver::scenarios {

LedgeBoxMeshes ledgeTestMeshes(const LedgeTestSpec& s) {
  const double X = s.width / 2, Y = s.depth / 2, H = s.height, hd = s.doorHeight;
  LedgeBoxMeshes m;
  m.floor.addQuad({-X, -Y, 0}, {-X, Y, 0}, {X, Y, 0}, {X, -Y, 0});
  m.sides.addQuad({-X, -Y, 0}, {X, -Y, 0}, {X, -Y, H}, {-X, -Y, H});
  m.sides.addQuad({-X, Y, 0}, {-X, Y, H}, {X, Y, H}, {X, Y, 0});
  m.back.addQuad({-X, -Y, 0}, {-X, -Y, H}, {-X, Y, H}, {-X, Y, 0});
  m.frontStrip.addQuad({X, -Y, hd}, {X, Y, hd}, {X, Y, H}, {X, -Y, H});
  // the door spans the box's depth; a hair narrower than the opening so it swings freely
  m.door.addQuad({X, -Y, 0}, {X, Y, 0}, {X, Y, hd}, {X, -Y, hd});
  return m;
}

TriangleMesh cylinderMesh(double radius, double z0, double height, int segments) {
  TriangleMesh m;
  for (int k = 0; k < segments; ++k) {
    const double a0 = 2 * std::numbers::pi * k / segments, a1 = 2 * std::numbers::pi * (k + 1) / segments;
    const Vec3 p0(radius * std::cos(a0), radius * std::sin(a0), z0), p1(radius * std::cos(a1), radius * std::sin(a1), z0);
    const Vec3 up(0, 0, height);
    m.addQuad(p0, p1, p1 + up, p0 + up);
  }
  m.weld(1e-12);
  return m;
}

TriangleMesh discMesh(double radius, double z, int segments) {
  TriangleMesh m;
  const Vec3 c(0, 0, z);
  for (int k = 0; k < segments; ++k) {
    const double a0 = 2 * std::numbers::pi * k / segments, a1 = 2 * std::numbers::pi * (k + 1) / segments;
    m.addTriangle(c, Vec3(radius * std::cos(a1), radius * std::sin(a1), z), Vec3(radius * std::cos(a0), radius * std::sin(a0), z));
  }
  m.weld(1e-12);
  return m;
}

TriangleMesh plateMesh(double size, double z) {
  TriangleMesh m;
  const double h = size / 2;
  m.addQuad({-h, -h, z}, {h, -h, z}, {h, h, z}, {-h, h, z});
  m.weld(1e-12);
  return m;
}

double bulkDensityOf(const Simulation& sim, double radius, double z0, double height) {
  std::vector<Vec3> com;
  std::vector<double> mass;
  pelletCentres(sim, com, mass);
  double m = 0;
  for (std::size_t p = 0; p < com.size(); ++p)
    if (mass[p] > 0 && com[p].z() >= z0 && com[p].z() <= z0 + height &&
        std::hypot(com[p].x(), com[p].y()) <= radius)
      m += mass[p];
  return m / (std::numbers::pi * radius * radius * height);
}

namespace {

struct Pour {
  PelletSample sample;
  std::size_t pellets = 0;
  double topZ = 0;
  bool cancelled = false;  ///< *cancel became true during the pour (set-up ends there)
};

/// Every this many pellets placed, a set-up looks at its cancel flag.
constexpr std::size_t kSetupCancelEvery = 4096;

/// Plans `mass` kg of pellets and places them on a lattice column over the footprint
/// (`inside(x, y)` with the lattice spacing as margin), from z0 upwards. Returns the column top.
Pour pourColumn(Simulation& sim, const ScenarioSpec& spec, MaterialId pellet, double mass,
                const Vec3& lo, const Vec3& hi, const std::function<bool(const Vec3&)>& blocked,
                std::mt19937_64& rng, const std::atomic<bool>* cancel) {
  Pour p;
  p.sample = planSample(sim, makePelletModel(spec.pelletModel), pellet, spec.bond, mass, rng);
  const double rb = p.sample.boundingRadius + 0.0005;
  const std::size_t need = p.sample.order.size();
  // enough layers: extend the column upwards until the slots suffice
  Vec3 top = hi;
  std::vector<Vec3> slots;
  for (int tries = 0; tries < 64; ++tries) {
    if (cancel && cancel->load(std::memory_order_relaxed)) {
      p.cancelled = true;
      return p;
    }
    slots = latticeSlots(lo, top, 2 * rb, rb + 0.0005, blocked);
    if (slots.size() >= need) break;
    top.z() += 0.1;
  }
  if (slots.size() < need) throw SetupError("scenario: the pour does not fit its column");
  // Each pellet off its slot by a random horizontal shift of at most 0.4 mm a direction (the
  // slots' bounding spheres are 1 mm apart, and 1 mm from a box's walls: no overlap): a column of
  // identical spheres poured from an exact lattice stays a crystal, and only the roundings of the
  // contact geometry broke it before (a ledge bed that never slumped when those roundings
  // changed).
  std::uniform_real_distribution<double> jitter(-0.0004, 0.0004);  // m
  for (std::size_t k = 0; k < need; ++k) {
    if (k % kSetupCancelEvery == 0 && cancel && cancel->load(std::memory_order_relaxed)) {
      p.cancelled = true;
      return p;
    }
    const double dx = jitter(rng), dy = jitter(rng);
    const Vec3 at = slots[k] + Vec3(dx, dy, 0);
    addPellet(sim, p.sample, p.sample.order[k], at, randomOrientation(rng));
    p.topZ = std::max(p.topZ, at.z() + rb);
  }
  p.pellets = need;
  return p;
}

/// The result's header once the pour is in place: counts, mass, time-step warnings.
ScenarioResult startResult(const Simulation& sim, const Pour& pour) {
  ScenarioResult r;
  r.pellets = static_cast<std::uint32_t>(pour.pellets);
  r.spheres = static_cast<std::uint32_t>(sim.spheres().size());
  r.sampleMassKg = pour.sample.totalMass;
  r.warnings = sim.checkTimeStep(3.0).warnings;
  return r;
}

SimulationConfig configFor(const ScenarioSpec& spec, const Vec3& lo, const Vec3& hi) {
  SimulationConfig cfg;
  cfg.timeStep = spec.timeStep;
  cfg.threads = spec.threads;
  cfg.threadBudget = spec.threadBudget;
  cfg.reorderEveryRebuilds = kReorderEveryRebuilds;
  cfg.pointSphereOrientations = spec.snapshotInterval > 0;  // only snapshots report them
  cfg.domainMin = lo;
  cfg.domainMax = hi;
  cfg.escape = SimulationConfig::EscapePolicy::Remove;  // spilled pellets leave the domain
  return cfg;
}

/// Column height needed for `mass` kg at a loose packing over `area` m^2 (sizes the domain).
double columnHeight(double mass, double area) { return mass / (450.0 * area) + 0.1; }

void finish(ScenarioResult& r, Simulation& sim) {
  sim.removeEscapedBodies();  // (those that left since the last rebuild: not in the counts)
  r.steps = sim.stepCount();
  auto extras = std::move(r.summary.extras);
  r.summary = summarizeSamples(r.samples, 0.0);
  r.summary.extras = std::move(extras);
  std::vector<Vec3> com;
  std::vector<double> mass;
  pelletCentres(sim, com, mass);
  double n = 0;
  for (double m : mass) n += m > 0 ? 1 : 0;
  r.summary.extras["pellets_left"] = n;
  r.summary.extras["bodies_removed"] = static_cast<double>(sim.removedBodies());
}

}  // namespace

ScenarioResult runLedgeTest(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel) {
  const LedgeTestSpec& L = spec.ledgeTest;
  if (!(L.width > 0.05 && L.depth > 0.03 && L.height > 0.05))
    throw SetupError("scenario.ledge_test dimensions must be > 0.05 m (depth > 0.03 m)");
  if (!(L.doorHeight > 0 && L.doorHeight <= L.height))
    throw SetupError("scenario.ledge_test.door_height must be in (0, height]");
  if (!(L.fillHeight > 0.02 && L.fillHeight <= L.height))
    throw SetupError("scenario.ledge_test.fill_height must be in (0.02, height] m");
  if (!(L.doorSpeed > 0)) throw SetupError("scenario.ledge_test.door_speed must be > 0 rad/s");
  if (!(L.flowTime > 0)) throw SetupError("scenario.ledge_test.flow_time must be > 0 s");
  const double area = L.width * L.depth;
  const double fillMass = 1.2 * 650.0 * area * L.fillHeight;
  const double colTop = std::max(L.height, columnHeight(fillMass, area));
  Simulation sim(configFor(spec, Vec3(-L.width / 2 - 0.02, -L.depth / 2 - 0.02, -0.3),
                           Vec3(L.width / 2 + 0.6, L.depth / 2 + 0.02, colTop + 0.7)));
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId wood = materialByName(sim, L.woodMaterial, "scenario.ledge_test.wood_material");
  const MaterialId acrylic = materialByName(sim, L.acrylicMaterial, "scenario.ledge_test.acrylic_material");
  LedgeBoxMeshes m = ledgeTestMeshes(L);
  sim.addWall("floor", m.floor, acrylic);
  sim.addWall("sides", m.sides, acrylic);
  sim.addWall("back", m.back, wood);
  sim.addWall("front_strip", m.frontStrip, wood);
  const WallId door = sim.addWall("door", m.door, wood);
  // the viewing walls extend upwards while filling so the column stays in the box
  TriangleMesh guide;
  const double X = L.width / 2, Y = L.depth / 2;
  guide.addQuad({-X, -Y, L.height}, {X, -Y, L.height}, {X, -Y, colTop + 0.5}, {-X, -Y, colTop + 0.5});
  guide.addQuad({-X, Y, L.height}, {-X, Y, colTop + 0.5}, {X, Y, colTop + 0.5}, {X, Y, L.height});
  guide.addQuad({-X, -Y, L.height}, {-X, -Y, colTop + 0.5}, {-X, Y, colTop + 0.5}, {-X, Y, L.height});
  guide.addQuad({X, -Y, L.height}, {X, Y, L.height}, {X, Y, colTop + 0.5}, {X, -Y, colTop + 0.5});
  const WallId guides = sim.addWall("fill_guide", guide, acrylic);

  std::mt19937_64 rng(spec.seed);
  Pour pour = pourColumn(sim, spec, pellet, fillMass, Vec3(-X, -Y, 0), Vec3(X, Y, colTop), {}, rng, cancel);
  ScenarioResult r = startResult(sim, pour);
  if (pour.cancelled) { r.cancelled = true; return r; }
  if (out) out->onPhase("fill");
  if (!settle(sim, 0.5, 1.5, 2e-6, out, 0.0, 0.4, cancel)) { r.cancelled = true; return r; }
  // strike off at the fill height, let the bed relax, then move the fill guide away
  removePelletsWhere(sim, [&](const Vec3& c) { return c.z() > L.fillHeight - 0.006; });
  WallMotion away;
  away.kind = WallMotion::Kind::Translation;
  away.velocity = Vec3(0, 0, 50.0);  // gone in one step's worth of rebuilds; touches nothing
  away.startTime = sim.time();
  away.stopTime = sim.time() + 0.02;
  sim.setWallMotion(guides, away);
  if (!settle(sim, 0.1, 0.3, 2e-6, out, 0.4, 0.5, cancel)) { r.cancelled = true; return r; }
  r.summary.extras["fill_height_m"] = L.fillHeight;
  r.summary.extras["pellets_filled"] = sim.pelletCount();

  if (out) out->onPhase("open_door");
  WallMotion hinge;
  hinge.kind = WallMotion::Kind::Hinge;
  hinge.axis = Vec3::UnitY();
  hinge.origin = Vec3(X, 0, L.doorHeight);
  hinge.angularVelocity = -L.doorSpeed;  // about +y, negative: the door's bottom swings to +x
  hinge.maxAngle = std::numbers::pi / 2;
  hinge.startTime = sim.time();
  sim.setWallMotion(door, hinge);
  const double t0 = sim.time();
  SeriesObserver obs(r, out, Region{}, t0, t0 + L.flowTime, 0.5, 1.0, spec.snapshotInterval);
  const RunResult rr = sim.run(t0 + L.flowTime, spec.outputInterval * 5, &obs, cancel);
  r.cancelled = rr.cancelled;
  finish(r, sim);
  const SlopeFit fit = fitSlopeAlongX(surfaceSpheres(sim), -X, X, 0.012, -Y, Y);
  r.summary.extras["angle_of_repose_deg"] = fit.valid ? fit.angleDeg : std::nan("");
  r.summary.extras["angle_fit_bins"] = fit.binsUsed;
  r.summary.extras["angle_fit_rms_m"] = fit.rms;
  return r;
}

ScenarioResult runLiftingCan(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel) {
  const LiftingCanSpec& C = spec.liftingCan;
  if (!(C.diameter > 0.05 && C.height > 0.05))
    throw SetupError("scenario.lifting_can dimensions must be > 0.05 m");
  if (!(C.fillHeight > 0.02 && C.fillHeight <= C.height))
    throw SetupError("scenario.lifting_can.fill_height must be in (0.02, height] m");
  if (!(C.liftSpeed > 0 && C.liftSpeed <= 10)) throw SetupError("scenario.lifting_can.lift_speed must be in (0, 10] m/s");
  if (!(C.liftHeight >= C.fillHeight + 0.01))  // else pellets stay in the can
    throw SetupError("scenario.lifting_can.lift_height must be >= fill_height + 0.01 m (" +
                     std::to_string(C.fillHeight + 0.01) + " m), got " + std::to_string(C.liftHeight) + " m");
  if (!(C.baseSize > C.diameter)) throw SetupError("scenario.lifting_can.base_size must exceed the diameter");
  if (C.directions < 1 || C.directions > 36) throw SetupError("scenario.lifting_can.directions must be in [1, 36]");
  const double R = C.diameter / 2;
  const double area = std::numbers::pi * R * R;
  const double fillMass = 1.2 * 650.0 * area * C.fillHeight;
  const double colTop = std::max(C.height, columnHeight(fillMass, area * 0.8));
  const double half = C.baseSize / 2 + 0.05;
  Simulation sim(configFor(spec, Vec3(-half, -half, -0.1), Vec3(half, half, colTop + C.liftHeight + 0.5)));
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId canMat = materialByName(sim, C.canMaterial, "scenario.lifting_can.can_material");
  const MaterialId baseMat = materialByName(sim, C.baseMaterial, "scenario.lifting_can.base_material");
  sim.addWall("base", plateMesh(C.baseSize, 0.0), baseMat);
  // the can, extended upwards while filling (the extension lifts with it)
  const WallId can = sim.addWall("can", cylinderMesh(R, 0.0, colTop + 0.3), canMat);

  std::mt19937_64 rng(spec.seed);
  Pour pour = pourColumn(sim, spec, pellet, fillMass, Vec3(-R, -R, 0), Vec3(R, R, colTop), [&](const Vec3& p) {
    return std::hypot(p.x(), p.y()) > R - 0.012;
  }, rng, cancel);
  ScenarioResult r = startResult(sim, pour);
  if (pour.cancelled) { r.cancelled = true; return r; }
  if (out) out->onPhase("fill");
  if (!settle(sim, 0.5, 1.5, 2e-6, out, 0.0, 0.35, cancel)) { r.cancelled = true; return r; }
  removePelletsWhere(sim, [&](const Vec3& c) { return c.z() > C.fillHeight - 0.006; });
  if (!settle(sim, 0.1, 0.3, 2e-6, out, 0.35, 0.45, cancel)) { r.cancelled = true; return r; }
  r.summary.extras["pellets_filled"] = sim.pelletCount();

  if (out) out->onPhase("lift");
  WallMotion lift;
  lift.kind = WallMotion::Kind::Translation;
  lift.velocity = Vec3(0, 0, C.liftSpeed);
  lift.startTime = sim.time();
  lift.stopTime = sim.time() + C.liftHeight / C.liftSpeed;
  sim.setWallMotion(can, lift);
  const double t0 = sim.time();
  const double tEnd = lift.stopTime + C.restTime;
  SeriesObserver obs(r, out, Region{}, t0, tEnd, 0.45, 1.0, spec.snapshotInterval);
  const RunResult rr = sim.run(tEnd, spec.outputInterval * 5, &obs, cancel);
  r.cancelled = rr.cancelled;
  finish(r, sim);
  const PileAngles pile = fitPileAngles(surfaceSpheres(sim), Vec3::Zero(), C.directions, C.baseSize / 2, 0.012, 0.03);
  r.summary.extras["angle_of_repose_deg"] = pile.anglesDeg.empty() ? std::nan("") : pile.meanDeg;
  r.summary.extras["angle_spread_deg"] = pile.spreadDeg;
  r.summary.extras["angle_directions"] = static_cast<double>(pile.anglesDeg.size());
  for (std::size_t k = 0; k < pile.anglesDeg.size(); ++k)
    r.summary.extras["angle_direction_" + std::to_string(k) + "_deg"] = pile.anglesDeg[k];
  return r;
}

ScenarioResult runBulkDensity(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel) {
  const BulkDensitySpec& B = spec.bulkDensity;
  if (!(B.diameter > 0.05 && B.height > 0.05)) throw SetupError("scenario.bulk_density dimensions must be > 0.05 m");
  if (!(B.overfill >= 1.0 && B.overfill <= 3.0)) throw SetupError("scenario.bulk_density.overfill must be in [1, 3]");
  if (!(B.expectedBulkDensity > 50 && B.expectedBulkDensity < 2000))
    throw SetupError("scenario.bulk_density.expected_bulk_density must be in (50, 2000) kg/m^3");
  const double R = B.diameter / 2, area = std::numbers::pi * R * R;
  const double fillMass = B.overfill * B.expectedBulkDensity * area * B.height;
  const double colTop = std::max(B.height, columnHeight(fillMass, area * 0.8));
  Simulation sim(configFor(spec, Vec3(-R - 0.05, -R - 0.05, -0.05), Vec3(R + 0.05, R + 0.05, colTop + 0.5)));
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId mat = materialByName(sim, B.containerMaterial, "scenario.bulk_density.container_material");
  sim.addWall("container", cylinderMesh(R, 0.0, B.height), mat);
  sim.addWall("bottom", discMesh(R, 0.0), mat);
  // a funnel-free pour: a guide tube above the rim keeps the column over the container
  sim.addWall("guide", cylinderMesh(R, B.height, colTop + 0.3 - B.height), mat);
  std::mt19937_64 rng(spec.seed);
  Pour pour = pourColumn(sim, spec, pellet, fillMass, Vec3(-R, -R, 0), Vec3(R, R, colTop), [&](const Vec3& p) {
    return std::hypot(p.x(), p.y()) > R - 0.012;
  }, rng, cancel);
  ScenarioResult r = startResult(sim, pour);
  if (pour.cancelled) { r.cancelled = true; return r; }
  if (out) out->onPhase("pour");
  const double t0 = sim.time();
  SeriesObserver obs(r, out, Region{}, t0, t0 + 2.0, 0.0, 0.9, spec.snapshotInterval);
  bool settled = false;
  while (!settled && sim.time() < t0 + 2.0 - 0.5 * spec.timeStep) {  // run() stops within dt/2
    const RunResult rr = sim.run(std::min(sim.time() + 0.05, t0 + 2.0), spec.outputInterval * 5, &obs, cancel);
    if (rr.cancelled) { r.cancelled = true; return r; }
    settled = sim.time() > t0 + 0.6 && sim.kineticEnergy() / std::max<std::uint32_t>(1, sim.pelletCount()) < 2e-6;
  }
  finish(r, sim);
  r.summary.extras["bulk_density_kg_m3"] = bulkDensityOf(sim, R, 0.0, B.height);
  r.summary.extras["container_volume_m3"] = area * B.height;
  return r;
}

}  // namespace pelletdem::solver::scenarios
