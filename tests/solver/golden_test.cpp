// Golden results: five small worlds, each run a fixed number of steps on 1 and on 2 threads,
// compared item by item with a committed digest of the whole state (Simulation::stateDigest:
// positions, velocities, orientations, contact and bond history, ... as saveState archives them)
// and a few physical figures. Any changed bit fails, naming the array that moved.
//
// The digests are those of this build on x86-64 (the SIMD paths are bit-equal to the scalar
// kernels: PairContactBatch.* and BodyDriftBatch.*). A change that is meant to move results
// rewrites the file, and the commit says why:
//   PELLETDEM_GOLDEN_WRITE=1 build/tests/solver_tests --gtest_filter='Golden.*'
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <map>
#include <random>
#include <sstream>
#include <string>

#include "solver/pellet_models.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/scenarios/tumbling_can.hpp"
#include "solver/scenarios/world_setup.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::scenarios;

namespace {

const char* kGoldenFile = PELLETDEM_TEST_SOURCE_DIR "/solver/golden/state_digests.txt";

SimulationConfig smallWorldConfig(int threads) {
  SimulationConfig c;
  c.threads = threads;
  c.minSpheresPerThread = 8;  // (small worlds: really share them)
  c.trialTeams = false;
  c.reorderEveryRebuilds = kReorderEveryRebuilds;
  return c;
}

MaterialId addGlass(Simulation& sim) {
  const MaterialId m = sim.materials().add({"glass", 2500, 5e7, 0.25});
  sim.materials().setInteraction(m, m, {0.5, 0.4, 0.05});
  return m;
}

WallMotion canRotation(double t0) {
  WallMotion rot;
  rot.kind = WallMotion::Kind::Rotation;
  rot.axis = Vec3::UnitY();
  rot.origin = Vec3::Zero();
  rot.angularVelocity = tumblingCanOmega(TumblingCanSpec{});
  rot.startTime = t0;
  return rot;
}

// The EN 15210 can (box and baffle, Table 2 materials) with `mass` kg of `model` pellets on a
// lattice, settled `settle` steps, then rotating at 50 rpm for `turn` steps.
void tumblingCan(Simulation& sim, const std::string& model, double mass, int settle, int turn) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::TumblingCan);
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "pellet");
  const MaterialId steel = materialByName(sim, spec.tumblingCan.wallMaterial, "steel");
  const WallId box = sim.addWall("can", tumblingCanBox(spec.tumblingCan), steel);
  const WallId baffle = sim.addWall("baffle", tumblingCanBaffle(spec.tumblingCan), steel);
  std::mt19937_64 rng(11);
  const PelletSample sample = planSample(sim, makePelletModel(model), pellet, spec.bond, mass, rng);
  const double rb = sample.boundingRadius + 0.0005;
  const auto slots = latticeSlots(Vec3(-0.15, -0.0625, -0.15), Vec3(0.15, 0.0625, 0.15), 2 * rb, rb + 0.0005,
                                  [&](const Vec3& p) { return distanceToWall(sim.walls()[baffle], p) < rb; });
  for (std::size_t k = 0; k < sample.order.size(); ++k)
    addPellet(sim, sample, sample.order[k], slots[k], randomOrientation(rng));
  sim.advance(static_cast<std::uint64_t>(settle));
  sim.setWallMotion(box, canRotation(sim.time()));
  sim.setWallMotion(baffle, canRotation(sim.time()));
  sim.advance(static_cast<std::uint64_t>(turn));
}

// 1. a drum of glass spheres: 216 spheres of 5.5-6.5 mm in a block on the can's floor (no
// baffle), settled, then 50 rpm
void drum(int threads, std::unique_ptr<Simulation>& sim) {
  sim = std::make_unique<Simulation>(smallWorldConfig(threads));
  const MaterialId m = addGlass(*sim);
  const WallId box = sim->addWall("can", tumblingCanBox(TumblingCanSpec{}), m);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k)
        sim->addSphere(Vec3(-0.04 + 0.0135 * i, -0.035 + 0.0135 * j, -0.142 + 0.0135 * k), 0.006 + 0.001 * u(rng), m,
                       Vec3(u(rng), u(rng), u(rng)));
  sim->advance(6000);
  sim->setWallMotion(box, canRotation(sim->time()));
  sim->advance(6000);
}

// 4. a chute slice: a 40 degree steel plate, periodic across the flow (y), rigid pellets fed in
// rows at its top every 300 steps; those that leave its end fall out of the domain and are removed
void chuteSlice(int threads, std::unique_ptr<Simulation>& sim) {
  SimulationConfig c = smallWorldConfig(threads);
  c.domainMin = Vec3(-0.05, 0, -0.3);
  c.domainMax = Vec3(0.45, 0.08, 0.3);
  c.periodic = {false, true, false};
  c.escape = SimulationConfig::EscapePolicy::Remove;
  c.skinPerRadius = 0.6;
  sim = std::make_unique<Simulation>(c);
  ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
  addMaterials(*sim, spec);
  const MaterialId pellet = materialByName(*sim, spec.pelletMaterial, "pellet");
  const MaterialId steel = materialByName(*sim, "steel", "steel");
  const double slope = 40.0 * std::numbers::pi / 180.0, length = 0.4;
  const Vec3 top(0, 0, 0.2), end = top + length * Vec3(std::cos(slope), 0, -std::sin(slope));
  TriangleMesh plate;  // spans the period with a margin
  plate.addQuad(top + Vec3(0, -0.03, 0), end + Vec3(0, -0.03, 0), end + Vec3(0, 0.11, 0), top + Vec3(0, 0.11, 0));
  sim->addWall("plate", plate, steel);
  auto sample = std::make_shared<PelletSample>(
      registerModel(*sim, makePelletModel("simple"), pellet, spec.bond));
  auto rng = std::make_shared<std::mt19937_64>(17);
  auto feed = [sample, rng, top](Simulation& s) {
    if (s.stepCount() % 300 != 1) return;
    for (int k = 0; k < 3; ++k)
      addPellet(s, *sample, 0, top + Vec3(0.03, 0.013 + 0.027 * k, 0.03), randomOrientation(*rng), Vec3(0.5, 0, 0));
  };
  sim->setStepHook(feed);
  for (int s = 0; s < 36000; ++s) sim->step();
}

// 5. a periodic box (x and y) of glass spheres with random velocities over a floor
void periodicBox(int threads, std::unique_ptr<Simulation>& sim) {
  SimulationConfig c = smallWorldConfig(threads);
  c.timeStep = 2e-6;
  c.domainMin = Vec3(0, 0, 0);
  c.domainMax = Vec3(0.05, 0.05, 0.2);
  c.periodic = {true, true, false};
  sim = std::make_unique<Simulation>(c);
  const MaterialId m = addGlass(*sim);
  TriangleMesh floor;
  floor.addQuad(Vec3(-0.02, -0.02, 0), Vec3(0.07, -0.02, 0), Vec3(0.07, 0.07, 0), Vec3(-0.02, 0.07, 0));
  sim->addWall("floor", floor, m);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 4; ++k)
        sim->addSphere(Vec3(0.01 * i + 0.005, 0.01 * j + 0.005, 0.006 + 0.011 * k), 0.004, m,
                       Vec3(3 * u(rng), 3 * u(rng), u(rng)), Vec3(50 * u(rng), 50 * u(rng), 50 * u(rng)));
  sim->advance(6000);
}

std::unique_ptr<Simulation> runCase(const std::string& name, int threads) {
  std::unique_ptr<Simulation> sim;
  if (name == "drum") {
    drum(threads, sim);
  } else if (name == "can_rigid" || name == "can_bonded") {
    sim = std::make_unique<Simulation>(smallWorldConfig(threads));
    tumblingCan(*sim, name == "can_rigid" ? "simple" : "simple_bonded", 0.15, 12000, 6000);
  } else if (name == "chute_slice") {
    chuteSlice(threads, sim);
  } else {
    periodicBox(threads, sim);
  }
  return sim;
}

const std::vector<std::string>& caseNames() {
  static const std::vector<std::string> names = {"drum", "can_rigid", "can_bonded", "chute_slice", "periodic_box"};
  return names;
}

std::string hex(std::uint64_t h) {
  char b[17];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(h));
  return b;
}
std::string exact(double x) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", x);
  return b;
}

// "item <name> <count> <hash>" per digested item, then "figure <name> <value>" lines: bodies,
// spheres, touching sphere pairs, their mean |Fn| (N), the kinetic energy (J), time (s), steps.
std::vector<std::string> goldenLines(const Simulation& sim) {
  std::vector<std::string> out;
  for (const auto& it : sim.stateDigest())
    if (it.digested) out.push_back("item " + it.name + " " + std::to_string(it.count) + " " + hex(it.hash));
  std::size_t contacts = 0;
  double fn = 0;
  sim.forEachPairContact([&](SphereIndex, SphereIndex, double n, double) {
    ++contacts;
    fn += n;
  });
  double ke = 0;
  const auto& b = sim.bodies();
  for (std::size_t i = 0; i < b.size(); ++i) {
    ke += 0.5 * b.mass[i] * b.velocity[i].squaredNorm();
    ke += 0.5 * b.angularMomentum[i].dot(b.angularVelocity[i]);
  }
  out.push_back("figure bodies " + std::to_string(b.size()));
  out.push_back("figure spheres " + std::to_string(sim.spheres().size()));
  out.push_back("figure touching_pairs " + std::to_string(contacts));
  out.push_back("figure mean_pair_normal_force " + exact(contacts ? fn / static_cast<double>(contacts) : 0.0));
  out.push_back("figure kinetic_energy " + exact(ke));
  out.push_back("figure time " + exact(sim.time()));
  out.push_back("figure steps " + std::to_string(sim.stepCount()));
  return out;
}

std::map<std::string, std::vector<std::string>> readGolden() {
  std::map<std::string, std::vector<std::string>> g;
  std::ifstream in(kGoldenFile);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const auto sp = line.find(' ');
    g[line.substr(0, sp)].push_back(line.substr(sp + 1));
  }
  return g;
}

// What differs between two digests, one line per item or figure ("spheres.velocity: ...").
std::vector<std::string> differences(const std::vector<std::string>& want, const std::vector<std::string>& got) {
  std::map<std::string, std::string> w, g;
  auto key = [](const std::string& l) {
    const auto a = l.find(' '), b = l.find(' ', a + 1);
    return l.substr(a + 1, b - a - 1);
  };
  for (const auto& l : want) w[key(l)] = l;
  for (const auto& l : got) g[key(l)] = l;
  std::vector<std::string> out;
  for (const auto& [k, l] : w)
    if (!g.count(k)) out.push_back(k + ": missing (golden: " + l + ")");
    else if (g[k] != l) out.push_back(k + ": " + g[k] + " (golden: " + l + ")");
  for (const auto& [k, l] : g)
    if (!w.count(k)) out.push_back(k + ": new (" + l + ")");
  return out;
}

}  // namespace

// Each case on 1 and on 2 threads against the committed digest (the thread count never changes
// a result); PELLETDEM_GOLDEN_WRITE=1 writes the file from the 1-thread runs instead.
TEST(Golden, StateDigestsMatchTheCommittedOnes) {
  const bool write = std::getenv("PELLETDEM_GOLDEN_WRITE") != nullptr;
  const auto golden = readGolden();
  std::ostringstream file;
  file << "# Golden state digests (tests/solver/golden_test.cpp): per case, each archived item's\n"
          "# element count and FNV-1a hash, then physical figures. Written by\n"
          "#   PELLETDEM_GOLDEN_WRITE=1 build/tests/solver_tests --gtest_filter='Golden.*'\n";
  for (const std::string& name : caseNames()) {
    for (const int threads : {1, 2}) {
      const auto sim = runCase(name, threads);
      const std::vector<std::string> lines = goldenLines(*sim);
      if (write) {
        if (threads == 1)
          for (const auto& l : lines) file << name << " " << l << "\n";
        continue;
      }
      const auto it = golden.find(name);
      ASSERT_NE(it, golden.end()) << "no golden digest for " << name << " in " << kGoldenFile;
      const auto diff = differences(it->second, lines);
      std::string text;
      for (const auto& d : diff) text += "\n  " + d;
      EXPECT_TRUE(diff.empty()) << name << " on " << threads << " thread(s) moved:" << text;
    }
  }
  if (write) {
    std::ofstream(kGoldenFile) << file.str();
    std::printf("wrote %s\n", kGoldenFile);
  }
}

// The digest names the array that moved: the last mantissa bit of one body's velocity, changed
// in place, changes that item's hash and nothing else (the kinetic energy's sum rounds it away).
TEST(Golden, OneChangedBitIsNamed) {
  auto sim = runCase("periodic_box", 1);
  const std::vector<std::string> before = goldenLines(*sim);
  auto& v = const_cast<Vec3&>(sim->bodies().velocity[7]);  // (a test's way to flip one bit)
  v.x() = std::nextafter(v.x(), 1e300);
  const auto diff = differences(before, goldenLines(*sim));
  std::string text;
  for (const auto& d : diff) text += "\n  " + d;
  ASSERT_EQ(diff.size(), 1u) << text;
  EXPECT_EQ(diff[0].rfind("bodies.velocity: ", 0), 0u) << text;
}
