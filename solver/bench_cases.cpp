#include "solver/bench_cases.hpp"

#include "solver/pellet_models.hpp"

#include <chrono>
#include <cmath>
#include <numbers>
#include <random>

namespace pelletdem::solver::bench {

namespace {

constexpr double kSphereDensity = 1389.0;
constexpr double kSphereYoungs = 1e8;
constexpr double kSpherePoisson = 0.1;
constexpr double kSteelYoungs = 7e10;
constexpr double kSteelPoisson = 0.3;
constexpr double kSteelDensity = 7800.0;  // walls do not move under forces: unused

// Seeds of the random placements (any fixed values: the runs are reproducible).
constexpr std::uint64_t kDrumSeed = 32452843;
constexpr std::uint64_t kStreamSeed = 15485863;

struct Box {
  Vec3 min, max;
};

/// Adds the two materials and the three interactions; returns {sphere, steel}.
std::pair<MaterialId, MaterialId> addBenchMaterials(Simulation& sim) {
  const MaterialId p = sim.materials().add({"sphere", kSphereDensity, kSphereYoungs, kSpherePoisson});
  const MaterialId s = sim.materials().add({"steel", kSteelDensity, kSteelYoungs, kSteelPoisson});
  sim.materials().setInteraction(p, p, kBenchInteraction);
  sim.materials().setInteraction(p, s, kBenchInteraction);
  sim.materials().setInteraction(s, s, kBenchInteraction);
  return {p, s};
}

/// The six faces of an axis-aligned box centred at the origin (12 triangles).
TriangleMesh closedBox(double hx, double hy, double hz) {
  const double X = hx, Y = hy, Z = hz;
  TriangleMesh m;
  m.addQuad({-X, -Y, -Z}, {X, -Y, -Z}, {X, Y, -Z}, {-X, Y, -Z});  // z-
  m.addQuad({-X, -Y, Z}, {-X, Y, Z}, {X, Y, Z}, {X, -Y, Z});      // z+
  m.addQuad({-X, -Y, -Z}, {-X, Y, -Z}, {-X, Y, Z}, {-X, -Y, Z});  // x-
  m.addQuad({X, -Y, -Z}, {X, -Y, Z}, {X, Y, Z}, {X, Y, -Z});      // x+
  m.addQuad({-X, -Y, -Z}, {-X, -Y, Z}, {X, -Y, Z}, {X, -Y, -Z});  // y-
  m.addQuad({-X, Y, -Z}, {X, Y, -Z}, {X, Y, Z}, {-X, Y, Z});      // y+
  return m;
}

/// Random sequential placement of `count` spheres of radius r with centres in `box` shrunk by r
/// (LIGGGHTS' all_in), no overlap with each other nor with `existing` centres. Returns the
/// centres placed (fewer than `count` only if the box is too full).
std::vector<Vec3> placeWithoutOverlap(std::size_t count, double r, const Box& box,
                                      const std::vector<Vec3>& existing, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> ux(box.min.x() + r, box.max.x() - r);
  std::uniform_real_distribution<double> uy(box.min.y() + r, box.max.y() - r);
  std::uniform_real_distribution<double> uz(box.min.z() + r, box.max.z() - r);
  const double minDist2 = 4 * r * r;
  std::vector<Vec3> placed;
  placed.reserve(count);
  constexpr int kTries = 10000;
  for (std::size_t n = 0; n < count; ++n) {
    for (int t = 0; t < kTries; ++t) {
      const double x = ux(rng), y = uy(rng), z = uz(rng);
      const Vec3 c(x, y, z);
      bool ok = true;
      for (const Vec3& q : placed)
        if ((q - c).squaredNorm() < minDist2) {
          ok = false;
          break;
        }
      for (std::size_t k = 0; ok && k < existing.size(); ++k)
        if ((existing[k] - c).squaredNorm() < minDist2) ok = false;
      if (ok) {
        placed.push_back(c);
        break;
      }
    }
  }
  return placed;
}

/// The drums' world before its fill: the LIGGGHTS domain, the materials and the box (fixed until
/// the segment). `pointSpheres`: spheres without an orientation, as LIGGGHTS' (none is reported).
std::unique_ptr<Simulation> makeDrumBox(const BenchCaseSpec& spec, int threads, bool pointSpheres, MaterialId& sphere) {
  SimulationConfig cfg;
  cfg.timeStep = kBenchTimeStep;
  cfg.gravity = Vec3(0, 0, -9.81);
  // the LIGGGHTS domain: contains the rotating box (corner radius 0.212 m)
  cfg.domainMin = Vec3(-0.22, -0.07, -0.22);
  cfg.domainMax = Vec3(0.22, 0.07, 0.22);
  cfg.skin = spec.skin;
  cfg.threads = threads;
  if (pointSpheres) cfg.pointSphereOrientations = false;
  cfg.escape = SimulationConfig::EscapePolicy::Fail;
  cfg.reorderEveryRebuilds = kReorderEveryRebuilds;  // as scenario worlds (LIGGGHTS sorts too)
  auto sim = std::make_unique<Simulation>(cfg);
  const auto materials = addBenchMaterials(*sim);
  sphere = materials.first;
  sim->addWall("drum_box", closedBox(0.15, 0.0625, 0.15), materials.second);
  return sim;
}

std::unique_ptr<Simulation> makeDrum(const BenchCaseSpec& spec, int threads) {
  MaterialId sphere = 0;
  auto sim = makeDrumBox(spec, threads, true, sphere);
  std::mt19937_64 rng(kDrumSeed);
  const double r = spec.diameter / 2;
  const auto centres =
      placeWithoutOverlap(spec.spheres, r, {Vec3(-0.14, -0.055, -0.14), Vec3(0.14, 0.055, 0.0)}, {}, rng);
  if (centres.size() != spec.spheres)
    throw SetupError(std::string(benchCaseName(spec.which)) + ": could place only " +
                     std::to_string(centres.size()) + " of " + std::to_string(spec.spheres) + " spheres");
  for (const Vec3& c : centres) sim->addSphere(c, r, sphere);
  return sim;
}

/// drum-pellets: the drum's box and materials, its fill 500 simple pellets on a lattice.
std::unique_ptr<Simulation> makePelletDrum(const BenchCaseSpec& spec, int threads) {
  MaterialId sphere = 0;
  auto sim = makeDrumBox(spec, threads, false, sphere);
  const double length = 0.022;
  const TemplateId t =
      sim->addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(length, spec.diameter), kSphereDensity));
  // cells of the pellet's length and a millimetre: any orientation fits its cell
  const double cell = length + 0.001;
  const int nx = static_cast<int>(0.29 / cell), ny = static_cast<int>(0.115 / cell), nz = static_cast<int>(0.29 / cell);
  if (static_cast<std::uint32_t>(nx * ny * nz) < spec.pellets)
    throw SetupError("drum-pellets: the lattice holds " + std::to_string(nx * ny * nz) + " pellets, fewer than " +
                     std::to_string(spec.pellets));
  std::mt19937_64 rng(kDrumSeed);
  std::normal_distribution<double> g;
  std::uint32_t placed = 0;
  for (int k = 0; k < nz && placed < spec.pellets; ++k)
    for (int j = 0; j < ny && placed < spec.pellets; ++j)
      for (int i = 0; i < nx && placed < spec.pellets; ++i, ++placed) {
        const Vec3 c(-0.5 * (nx - 1) * cell + i * cell, -0.5 * (ny - 1) * cell + j * cell, -0.14 + 0.5 * cell + k * cell);
        // uniform random orientation: a normalised 4-d Gaussian
        Quat q(g(rng), g(rng), g(rng), g(rng));
        q.normalize();
        sim->addClump(t, c, q, sphere);
      }
  return sim;
}

/// Inserts one batch of the stream: kStreamBatch spheres in the insertion box, 3 m/s down.
void insertStreamBatch(Simulation& sim, MaterialId material, double r, std::mt19937_64& rng) {
  const Box box{Vec3(-0.22, -0.13, 0.88), Vec3(-0.02, 0.13, 0.98)};
  // only spheres that can reach into the insertion box matter for the overlap check
  std::vector<Vec3> near;
  const auto& pos = sim.spheres().position;
  const auto& rad = sim.spheres().radius;
  for (std::size_t i = 0; i < pos.size(); ++i)
    if (pos[i].z() + rad[i] > box.min.z() - r) near.push_back(pos[i]);
  const auto centres = placeWithoutOverlap(kStreamBatch, r, box, near, rng);
  for (const Vec3& c : centres) sim.addSphere(c, r, material, Vec3(0, 0, -3.0));
}

std::unique_ptr<Simulation> makeStream(const BenchCaseSpec& spec, int threads) {
  SimulationConfig cfg;
  cfg.timeStep = kBenchTimeStep;
  cfg.gravity = Vec3(0, 0, -9.81);
  cfg.domainMin = Vec3(-0.31, -0.16, -0.01);
  cfg.domainMax = Vec3(0.31, 0.16, 1.0);
  cfg.skin = spec.skin;
  cfg.threads = threads;
  cfg.pointSphereOrientations = false;  // as LIGGGHTS' spheres: no orientation (none is reported)
  cfg.escape = SimulationConfig::EscapePolicy::Remove;  // LIGGGHTS: thermo_modify lost ignore
  cfg.reorderEveryRebuilds = kReorderEveryRebuilds;
  auto sim = std::make_unique<Simulation>(cfg);
  const auto [sphere, steel] = addBenchMaterials(*sim);
  // open bin: floor and four side walls, 0.6 x 0.3 x 1.0 m
  const double X = 0.3, Y = 0.15, H = 1.0;
  TriangleMesh bin;
  bin.addQuad({-X, -Y, 0}, {X, -Y, 0}, {X, Y, 0}, {-X, Y, 0});  // floor
  bin.addQuad({-X, -Y, 0}, {-X, Y, 0}, {-X, Y, H}, {-X, -Y, H});  // x-
  bin.addQuad({X, -Y, 0}, {X, -Y, H}, {X, Y, H}, {X, Y, 0});      // x+
  bin.addQuad({-X, -Y, 0}, {-X, -Y, H}, {X, -Y, H}, {X, -Y, 0});  // y-
  bin.addQuad({-X, Y, 0}, {X, Y, 0}, {X, Y, H}, {-X, Y, H});      // y+
  sim->addWall("bin", std::move(bin), steel);
  TriangleMesh plate;
  plate.addQuad({-0.25, -0.15, 0.75}, {0.10, -0.15, 0.40}, {0.10, 0.15, 0.40}, {-0.25, 0.15, 0.75});
  sim->addWall("plate", std::move(plate), steel);

  const double r = spec.diameter / 2;
  std::mt19937_64 rng(kStreamSeed);
  insertStreamBatch(*sim, sphere, r, rng);  // the batch of step 0
  // a timed hook (due at the next multiple of kStreamInsertEvery steps), so the steps between
  // two batches run batched, as in a chute
  const double dt = sim->config().timeStep;
  sim->setTimedHook(
      [material = sphere, r, rng, dt](Simulation& s) mutable {
        if (s.stepCount() % kStreamInsertEvery == 0) insertStreamBatch(s, material, r, rng);
        const std::uint64_t next = (s.stepCount() / kStreamInsertEvery + 1) * kStreamInsertEvery;
        return s.time() + static_cast<double>(next - s.stepCount()) * dt;
      },
      0.0);
  return sim;
}

}  // namespace

const std::vector<std::string>& benchCaseNames() {
  static const std::vector<std::string> names = {"drum-179", "drum-6000", "stream", "drum-pellets"};
  return names;
}

const char* benchCaseName(BenchCase c) {
  switch (c) {
    case BenchCase::Drum179: return "drum-179";
    case BenchCase::Drum6000: return "drum-6000";
    case BenchCase::Stream: return "stream";
    case BenchCase::DrumPellets: return "drum-pellets";
  }
  return "?";
}

BenchCase parseBenchCase(const std::string& name) {
  if (name == "drum-179") return BenchCase::Drum179;
  if (name == "drum-6000") return BenchCase::Drum6000;
  if (name == "stream") return BenchCase::Stream;
  if (name == "drum-pellets") return BenchCase::DrumPellets;
  throw SetupError("unknown bench case '" + name + "' (want drum-179, drum-6000, stream or drum-pellets)");
}

BenchCaseSpec benchCaseSpec(BenchCase c) {
  BenchCaseSpec s;
  s.which = c;
  switch (c) {
    case BenchCase::Drum179:
      s.prepSteps = 20'000;
      s.timedSteps = 100'000;
      s.diameter = 0.015568;
      s.skin = 0.0039;
      s.spheres = 179;
      break;
    case BenchCase::Drum6000:
      s.prepSteps = 20'000;
      s.timedSteps = 20'000;
      s.diameter = 0.006;
      s.skin = 0.0015;
      s.spheres = 6000;
      break;
    case BenchCase::Stream:
      s.prepSteps = 57'804;
      s.timedSteps = 20'000;
      s.diameter = 0.012;
      s.skin = 0.003;
      s.spheres = 0;
      break;
    case BenchCase::DrumPellets:
      s.prepSteps = 34'700;
      s.timedSteps = 20'000;
      s.diameter = 0.012;
      s.skin = 0.003;
      s.pellets = 500;
      s.spheres = 1500;
      break;
  }
  return s;
}

std::uint64_t streamSpheresInsertedBy(std::uint64_t stepCount) {
  return (stepCount / kStreamInsertEvery + 1) * kStreamBatch;
}

std::unique_ptr<Simulation> makeBenchWorld(BenchCase c, int threads) {
  const BenchCaseSpec spec = benchCaseSpec(c);
  if (c == BenchCase::DrumPellets) return makePelletDrum(spec, threads);
  return c == BenchCase::Stream ? makeStream(spec, threads) : makeDrum(spec, threads);
}

void startBenchSegment(BenchCase c, Simulation& sim) {
  if (c == BenchCase::Stream) return;
  WallMotion m;
  m.kind = WallMotion::Kind::Rotation;
  m.origin = Vec3::Zero();
  m.axis = Vec3::UnitY();
  m.angularVelocity = 2 * std::numbers::pi / kBenchDrumPeriod;
  m.startTime = sim.time();
  sim.setWallMotion(0, m);
}

BenchResult runBench(BenchCase c, const BenchOptions& options,
                     const std::function<void(const char*, double)>& progress) {
  using Clock = std::chrono::steady_clock;
  const BenchCaseSpec spec = benchCaseSpec(c);
  BenchResult res;
  res.caseName = benchCaseName(c);
  res.threads = options.threads;
  res.prepSteps = options.prepSteps.value_or(spec.prepSteps);
  res.steps = options.timedSteps.value_or(spec.timedSteps);

  auto sim = makeBenchWorld(c, options.threads);
  auto runPhase = [&](const char* phase, std::uint64_t steps, double* sphereSum) {
    const std::uint64_t every = std::max<std::uint64_t>(1, steps / 100);
    if (c == BenchCase::Stream) {  // spheres arrive every step (a step hook): step by step
      for (std::uint64_t s = 1; s <= steps; ++s) {
        sim->step();
        if (sphereSum) *sphereSum += static_cast<double>(sim->spheres().size());
        if (progress && s % every == 0) progress(phase, static_cast<double>(s) / steps);
      }
      return;
    }
    // the drums keep their spheres: whole stretches of steps at a time, as a run does
    for (std::uint64_t s = 0; s < steps;) {
      const std::uint64_t n = std::min(every, steps - s);
      sim->advance(n);
      s += n;
      if (sphereSum) *sphereSum += static_cast<double>(sim->spheres().size()) * static_cast<double>(n);
      if (progress) progress(phase, static_cast<double>(s) / steps);
    }
  };

  const auto p0 = Clock::now();
  runPhase("prep", res.prepSteps, nullptr);
  res.prepSeconds = std::chrono::duration<double>(Clock::now() - p0).count();

  startBenchSegment(c, *sim);
  res.spheresAtStart = static_cast<std::uint32_t>(sim->spheres().size());
  const std::uint64_t rebuilds0 = sim->neighborRebuilds();
  double sphereSum = 0;
  const auto t0 = Clock::now();
  runPhase("timed", res.steps, &sphereSum);
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  res.spheresAtEnd = static_cast<std::uint32_t>(sim->spheres().size());
  res.neighborRebuilds = sim->neighborRebuilds() - rebuilds0;
  res.spheres = res.steps > 0 ? sphereSum / static_cast<double>(res.steps) : res.spheresAtStart;
  res.sphereStepsPerSecond = res.seconds > 0 ? sphereSum / res.seconds : 0;
  return res;
}

const char* scalingCaseName(ScalingCase c) { return c == ScalingCase::Dense ? "scale-dense" : "scale-flow"; }

ScalingResult runScaling(ScalingCase c, std::uint32_t spheres, int threads, std::uint64_t prepSteps,
                         std::uint64_t steps) {
  if (spheres < 100 || spheres > 20'000'000)
    throw SetupError("scaling: spheres must be in [100, 20000000], got " + std::to_string(spheres));
  const BenchCaseSpec drum = benchCaseSpec(BenchCase::Drum6000);
  const double d = drum.diameter, r = d / 2;
  const double scale = std::cbrt(spheres / 6000.0);
  const Vec3 half = scale * Vec3(0.15, 0.0625, 0.15);
  const bool dense = c == ScalingCase::Dense;
  SimulationConfig cfg;
  cfg.timeStep = kBenchTimeStep;
  cfg.gravity = dense ? Vec3(0, 0, -9.81) : Vec3::Zero();
  cfg.domainMin = -half - Vec3::Constant(0.01);
  cfg.domainMax = half + Vec3::Constant(0.01);
  cfg.skin = drum.skin;
  cfg.threads = threads;
  cfg.pointSphereOrientations = false;  // as LIGGGHTS' spheres: no orientation (none is reported)
  cfg.escape = SimulationConfig::EscapePolicy::Fail;
  Simulation sim(cfg);
  const auto [sphere, steel] = addBenchMaterials(sim);
  sim.addWall("box", closedBox(half.x(), half.y(), half.z()), steel);
  // lattice sites, filled from the floor up, x fastest
  const double a = dense ? 0.9995 * d : 1.5 * d;  // dense: 3 um overlaps, every sphere touches 6
  const auto nx = static_cast<std::uint32_t>((2 * half.x() - d) / a) + 1;
  const auto ny = static_cast<std::uint32_t>((2 * half.y() - d) / a) + 1;
  const auto nz = static_cast<std::uint32_t>((2 * half.z() - d) / a) + 1;
  if (static_cast<std::uint64_t>(nx) * ny * nz < spheres)
    throw SetupError("scaling: the lattice holds only " + std::to_string(std::uint64_t(nx) * ny * nz) + " spheres");
  std::mt19937_64 rng(kDrumSeed);
  std::uniform_real_distribution<double> uv(-1.0, 1.0);
  for (std::uint32_t k = 0; k < spheres; ++k) {
    const std::uint32_t ix = k % nx, iy = (k / nx) % ny, iz = k / (nx * ny);
    const Vec3 x = -half + Vec3::Constant(r + 1e-6) + a * Vec3(ix, iy, iz);
    sim.addSphere(x, r, sphere, dense ? Vec3::Zero() : Vec3(uv(rng), uv(rng), uv(rng)));
  }
  using Clock = std::chrono::steady_clock;
  sim.advance(prepSteps);
  const std::uint64_t rebuilds0 = sim.neighborRebuilds();
  const auto t0 = Clock::now();
  sim.advance(steps);
  ScalingResult res;
  res.caseName = scalingCaseName(c);
  res.spheres = spheres;
  res.steps = steps;
  res.threads = threads;
  res.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  res.secondsPerStep = steps > 0 ? res.seconds / static_cast<double>(steps) : 0;
  res.nanosecondsPerSphereStep = 1e9 * res.secondsPerStep / spheres;
  std::size_t contacts = 0;
  sim.forEachPairContact([&](SphereIndex, SphereIndex, double, double) { ++contacts; });
  res.contactsPerSphere = static_cast<double>(contacts) / spheres;
  res.neighborRebuilds = sim.neighborRebuilds() - rebuilds0;
  return res;
}

}  // namespace pelletdem::solver::bench
