// The Verlet list's rebuild criterion (Simulation::rebuildDue): a pair outside the list can touch
// only after a relative displacement of more than the skin, bounded by twice the largest
// displacement and by the diagonal of the displacements' box. A stream that moves as a whole
// then needs no rebuild at all, and a stream hitting something at rest still touches it on time.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "solver/neighbour/cell_grid.hpp"

#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

constexpr double kRadius = 0.005;  // m
constexpr double kDt = 1e-5;       // s

SimulationConfig freeSpace() {
  SimulationConfig cfg;
  cfg.timeStep = kDt;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3::Constant(-1.0);
  cfg.domainMax = Vec3::Constant(1.0);
  cfg.threads = 1;
  return cfg;
}

MaterialId addGlass(Simulation& sim) {
  const MaterialId m = sim.materials().add({"glass", 2500, 5e7, 0.25});
  sim.materials().setInteraction(m, m, {0.5, 0.4, 0.04});
  return m;
}

// A 4 x 4 x 4 lattice of spheres 1 mm apart (no contact), all at velocity v, lowest corner at x0.
void addLattice(Simulation& sim, MaterialId m, const Vec3& x0, const Vec3& v) {
  const double pitch = 2 * kRadius + 0.001;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 4; ++k) sim.addSphere(x0 + pitch * Vec3(i, j, k), kRadius, m, v);
}

}  // namespace

// 64 spheres flying together 18 skins far: the displacements' box stays a point, so the list
// built at the start serves the whole flight (twice the largest displacement alone asked for a
// rebuild every ~35 steps here, ~57 in all).
TEST(NeighborList, AStreamMovingAsAWholeIsNotRebuilt) {
  Simulation sim(freeSpace());
  const MaterialId m = addGlass(sim);
  const Vec3 v(3.0, 0.0, -2.0);  // m/s
  addLattice(sim, m, Vec3(-0.3, -0.02, 0.2), v);
  sim.advance(1);
  const std::uint64_t first = sim.neighborRebuilds();
  sim.advance(2000);  // 0.02 s: 72 mm, the skin is 2.5 mm
  const double moved = 2000 * kDt * v.norm();
  std::printf("[neighbours] moved %.1f mm = %.0f skins, %llu rebuilds after the first\n", 1e3 * moved,
              moved / sim.skin(), static_cast<unsigned long long>(sim.neighborRebuilds() - first));
  ASSERT_GT(moved, 10 * sim.skin());
  EXPECT_EQ(sim.neighborRebuilds(), first);
  for (std::size_t b = 0; b < sim.bodies().size(); ++b)
    ASSERT_LT((sim.bodies().velocity[b] - v).norm(), 1e-12) << "body " << b << " touched something";
}

// The same lattice flying at a sphere at rest: the box grows with the flight, the lists are
// rebuilt in time, and the first contact comes at the step the free flight predicts.
TEST(NeighborList, AStreamHittingASphereAtRestTouchesItOnTime) {
  Simulation sim(freeSpace());
  const MaterialId m = addGlass(sim);
  const double v = 4.0;           // m/s along x
  const double gap = 0.04;        // m between the lattice's front and the target's surfaces
  const double pitch = 2 * kRadius + 0.001;
  addLattice(sim, m, Vec3(-3 * pitch - 2 * kRadius - gap, 0, 0), Vec3(v, 0, 0));
  const BodyIndex target = sim.addSphere(Vec3(0, 0, 0), kRadius, m);
  const auto expected = static_cast<long long>(std::ceil(gap / (v * kDt)));  // first step with overlap
  long long firstTouch = -1;
  for (long long s = 1; s <= expected + 50 && firstTouch < 0; ++s) {
    sim.step();
    if (sim.bodies().velocity[target].norm() > 0) firstTouch = s;
  }
  std::printf("[neighbours] first contact at step %lld (free flight: %lld), %llu rebuilds\n", firstTouch, expected,
              static_cast<unsigned long long>(sim.neighborRebuilds()));
  EXPECT_GT(sim.neighborRebuilds(), 5u);  // 40 mm of flight past a 2.5 mm skin
  // (the force of the step's overlap acts in that step's second half kick)
  EXPECT_NEAR(static_cast<double>(firstTouch), static_cast<double>(expected), 1.0);
}

// The skin's width (SimulationConfig::skinPerRadius, the chutes' 0.6) changes when the lists
// are rebuilt, never a force: the same stream hitting the same sphere gives the same velocities
// to the bit at 0.5 and 1.0 radii, with fewer rebuilds at 1.0. Out of range is a SetupError.
TEST(NeighborList, AWiderSkinRebuildsLessAndChangesNoForce) {
  struct Outcome {
    std::uint64_t rebuilds;
    double skin;
    std::vector<Vec3> velocity;
  };
  auto hit = [](double skinPerRadius) {
    SimulationConfig cfg = freeSpace();
    cfg.skinPerRadius = skinPerRadius;
    Simulation sim(cfg);
    const MaterialId m = addGlass(sim);
    const double pitch = 2 * kRadius + 0.001;
    addLattice(sim, m, Vec3(-3 * pitch - 2 * kRadius - 0.04, 0, 0), Vec3(4.0, 0, 0));
    sim.addSphere(Vec3(0, 0, 0), kRadius, m);
    sim.advance(1400);  // 40 mm of flight, then ~30 steps of collision
    return Outcome{sim.neighborRebuilds(), sim.skin(), sim.bodies().velocity};
  };
  const Outcome narrow = hit(0.5), wide = hit(1.0);
  std::printf("[neighbours] skin %.2f mm: %llu rebuilds; %.2f mm: %llu\n", 1e3 * narrow.skin,
              static_cast<unsigned long long>(narrow.rebuilds), 1e3 * wide.skin,
              static_cast<unsigned long long>(wide.rebuilds));
  EXPECT_DOUBLE_EQ(narrow.skin, 0.5 * kRadius);
  EXPECT_DOUBLE_EQ(wide.skin, 1.0 * kRadius);
  EXPECT_LT(wide.rebuilds, narrow.rebuilds * 3 / 4);
  ASSERT_EQ(narrow.velocity.size(), wide.velocity.size());
  ASSERT_GT(narrow.velocity.back().norm(), 0) << "the target was never hit";
  for (std::size_t b = 0; b < narrow.velocity.size(); ++b)
    for (int d = 0; d < 3; ++d) ASSERT_EQ(narrow.velocity[b][d], wide.velocity[b][d]) << "body " << b;
  for (const double bad : {0.0, -0.5, 5.0, std::nan("")}) {
    SimulationConfig cfg = freeSpace();
    cfg.skinPerRadius = bad;
    EXPECT_THROW(Simulation sim(cfg), SetupError) << bad;
  }
}

// Bodies leaving the domain under EscapePolicy::Remove: each is taken out at the next rebuild
// the displacements ask for, not with a rebuild of its own (a chute loses a pellet at its belt's
// end every few steps: removal rebuilds had been two thirds of a dense chute's rebuilds). Under
// Fail the first escape stops the run.
namespace {
constexpr int kEscapees = 20;
// the lattice at rest in the middle, and kEscapees spheres at 2 m/s along +x, leaving x = 1 m
// one every 10 steps (0.2 mm apart in x, on separate y-z positions)
void addEscapees(Simulation& sim, MaterialId m) {
  addLattice(sim, m, Vec3(-0.02, -0.02, -0.02), Vec3::Zero());
  for (int k = 0; k < kEscapees; ++k)
    sim.addSphere(Vec3(0.99 - 2e-4 * k, -0.5 + 0.05 * (k % 10), 0.3 + 0.05 * (k / 10)), kRadius, m, Vec3(2.0, 0, 0));
}
}  // namespace

TEST(NeighborList, EscapedBodiesAreRemovedAtTheNextRebuildWithoutOneOfTheirOwn) {
  SimulationConfig cfg = freeSpace();
  cfg.escape = SimulationConfig::EscapePolicy::Remove;
  Simulation sim(cfg);
  const MaterialId m = addGlass(sim);
  addEscapees(sim, m);
  sim.advance(1);
  const std::uint64_t first = sim.neighborRebuilds();
  // the first centre passes x = 1 m at step ~500 (10 mm at 2 m/s): after its step it is still
  // there, outside, waiting for the next rebuild
  long long firstOut = -1;
  for (long long s = 1; s <= 600 && firstOut < 0; ++s) {
    sim.step();
    for (std::size_t b = 0; b < sim.bodies().size(); ++b)
      if (sim.bodies().position[b].x() > 1.0) firstOut = s;
  }
  ASSERT_GT(firstOut, 0) << "no escaped body was ever seen outside: removed at once";
  // all leave within ~200 more steps; the displacements (the lattice at rest, the escapees at
  // 2 m/s: the box's diagonal passes the 2.5 mm skin every ~125 steps) ask for a rebuild now and
  // then, and the removals ride on those (one rebuild each would make 20)
  const std::uint64_t beforeDeparture = sim.neighborRebuilds();
  sim.advance(400);
  const std::uint64_t during = sim.neighborRebuilds() - beforeDeparture;
  std::printf("[escapes] %d escapes, %llu rebuilds while they left, %llu before\n", kEscapees,
              static_cast<unsigned long long>(during), static_cast<unsigned long long>(beforeDeparture - first));
  EXPECT_LT(during, static_cast<std::uint64_t>(kEscapees / 2));
  EXPECT_EQ(sim.removedBodies(), static_cast<std::uint64_t>(kEscapees));
  EXPECT_EQ(sim.bodies().size(), 64u);
  for (std::size_t b = 0; b < sim.bodies().size(); ++b) ASSERT_EQ(sim.bodies().velocity[b].norm(), 0.0);
  EXPECT_FALSE(sim.removeEscapedBodies());  // none left outside
}

TEST(NeighborList, UnderFailTheFirstEscapeStopsTheRun) {
  Simulation sim(freeSpace());  // EscapePolicy::Fail
  const MaterialId m = addGlass(sim);
  addEscapees(sim, m);
  EXPECT_THROW(sim.advance(600), SimulationError);
  EXPECT_GT(sim.time(), 4.9e-3);  // (the first leaves after ~500 steps)
  EXPECT_LT(sim.time(), 5.2e-3);
}

// The radix-sorted bins (entries in ascending value order, as the spheres' are) equal the
// comparison-sorted ones, for keys of a few bits up to 40 (several digits, empty digits
// between).
TEST(NeighborList, CellBinsRadixSortedEqualThoseComparisonSorted) {
  std::mt19937_64 rng(5);
  for (std::uint64_t maxKey : {0ull, 1ull, 2047ull, 2048ull, 5000ull, (1ull << 23) + 17, (1ull << 40) - 3}) {
    std::uniform_int_distribution<std::uint64_t> key(0, maxKey);
    std::vector<std::pair<std::uint64_t, std::uint32_t>> entries(30000);
    for (std::uint32_t i = 0; i < entries.size(); ++i) entries[i] = {key(rng), i};
    if (maxKey > 5000)  // a few equal keys far apart, too
      for (std::uint32_t i = 0; i < entries.size(); i += 97) entries[i].first = maxKey / 3;
    KeyedBins<std::uint32_t> sorted;
    auto e1 = entries;
    sorted.build(e1);
    // on one to three threads (each counts its own run of entries), hashed or not
    for (const int threads : {1, 2, 3})
      for (const bool hashed : {true, false}) {
        KeyedBins<std::uint32_t> radix;
        auto e2 = entries;
        std::vector<std::pair<std::uint64_t, std::uint32_t>> scratch;
        radix.buildFromAscendingValues(e2, scratch, threads, hashed);
        ASSERT_EQ(e2, e1) << maxKey << " " << threads;
        ASSERT_EQ(radix.values(), sorted.values()) << maxKey;
        ASSERT_EQ(radix.cells(), sorted.cells()) << maxKey;
        for (std::uint32_t u = 0; u < sorted.cells(); ++u) {
          ASSERT_EQ(radix.key(u), sorted.key(u));
          ASSERT_EQ(radix.begin(u), sorted.begin(u));
          ASSERT_EQ(radix.end(u), sorted.end(u));
          ASSERT_EQ(radix.find(sorted.key(u)), u);
        }
        if (maxKey > 5000) {  // keys between the occupied cells are found empty
          ASSERT_EQ(radix.find(maxKey + 1), radix.kEmpty);
          for (std::uint32_t u = 0; u + 1 < sorted.cells(); u += 101)
            if (sorted.key(u) + 1 < sorted.key(u + 1)) {
              ASSERT_EQ(radix.find(sorted.key(u) + 1), radix.kEmpty);
            }
        }
      }
  }
}

// lowerBoundFrom (a walk over ascending keys, each search starting from the last one's answer)
// answers as lowerBound does: keys in and between the cells, runs of equal queries, gaps of
// every size (the gallop's steps), the end.
TEST(NeighborList, CellBinsGallopingLowerBoundEqualsTheBinarySearch) {
  std::mt19937_64 rng(8);
  std::vector<std::pair<std::uint64_t, std::uint32_t>> entries;
  std::uint64_t k = 3;
  for (std::uint32_t i = 0; i < 20000; ++i) {
    entries.push_back({k, i});
    k += std::uniform_int_distribution<std::uint64_t>(0, i % 50 == 0 ? 100000 : 6)(rng);
  }
  KeyedBins<std::uint32_t> bins;
  bins.build(entries);
  std::vector<std::uint64_t> queries;
  for (int q = 0; q < 30000; ++q) queries.push_back(std::uniform_int_distribution<std::uint64_t>(0, k + 10)(rng));
  std::sort(queries.begin(), queries.end());
  for (std::size_t stride : {1u, 7u, 300u}) {
    std::uint32_t cursor = bins.lowerBound(queries[0]);
    for (std::size_t q = 0; q < queries.size(); q += stride) {
      cursor = bins.lowerBoundFrom(cursor, queries[q]);
      ASSERT_EQ(cursor, bins.lowerBound(queries[q])) << "query " << q << " stride " << stride;
    }
    EXPECT_EQ(bins.lowerBoundFrom(cursor, k + 1000), bins.cells());
  }
}

