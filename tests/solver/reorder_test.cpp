// Spatial reordering (SimulationConfig::reorderEveryRebuilds): at a rebuild the bodies
// are renumbered in the order of their cells (layers across gravity, Morton in a layer), pellet
// by pellet. It must be invisible to the physics: every pellet keeps its state, every contact
// its history, the bonds stay with their spheres, a checkpoint goes on bit for bit and the
// thread count still changes nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "solver/clump_template.hpp"
#include "solver/pellet_models.hpp"
#include "solver/simulation.hpp"
#include "shaken_box.hpp"

using namespace pelletdem::solver;

namespace {

// A sphere's identity that survives renumbering: its pellet and its place within the pellet.
using SphereId = std::pair<std::uint32_t, std::uint32_t>;

std::vector<SphereId> sphereIds(const Simulation& sim) {
  const auto& pellet = sim.spheres().pellet;
  std::vector<SphereId> ids(pellet.size());
  for (std::size_t s = 0, k = 0; s < pellet.size(); ++s) {
    k = (s > 0 && pellet[s] == pellet[s - 1]) ? k + 1 : 0;
    ids[s] = {pellet[s], static_cast<std::uint32_t>(k)};
  }
  return ids;
}

struct ContactRecord {
  double fn, ft;
};
std::map<std::pair<SphereId, SphereId>, ContactRecord> contacts(const Simulation& sim) {
  const auto ids = sphereIds(sim);
  std::map<std::pair<SphereId, SphereId>, ContactRecord> out;
  sim.forEachPairContact([&](SphereIndex i, SphereIndex j, double fn, double ft) {
    const auto a = ids[i], b = ids[j];
    out[a < b ? std::pair(a, b) : std::pair(b, a)] = {fn, ft};
  });
  return out;
}

std::map<SphereId, Vec3> positions(const Simulation& sim) {
  const auto ids = sphereIds(sim);
  std::map<SphereId, Vec3> out;
  for (std::size_t s = 0; s < ids.size(); ++s) out[ids[s]] = sim.spheres().position[s];
  return out;
}

// A box of single spheres, 3-sphere clumps and bonded pellets, dropped in a random order (so
// that the creation order is far from the spatial one) and shaken by a rotating box.
void buildMixedBox(Simulation& sim) {
  const auto [m, clump] = test_worlds::addShakenBox(sim, 3.0);
  std::mt19937 rng(11);
  std::vector<Vec3> slots;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 5; ++k) slots.emplace_back(-0.035 + 0.014 * i, -0.035 + 0.014 * j, -0.035 + 0.014 * k);
  std::shuffle(slots.begin(), slots.end(), rng);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  BondParams bond;
  bond.radius = 0.002;
  bond.normalStiffness = bond.shearStiffness = 5e6;
  bond.criticalNormalStress = bond.criticalShearStress = 1e9;
  for (std::size_t s = 0; s < slots.size(); ++s) {
    const Vec3 v(u(rng), u(rng), u(rng));
    const Quat q = Quat(Eigen::AngleAxisd(3 * u(rng), Vec3(u(rng), u(rng), 1).normalized()));
    if (s % 3 == 0) sim.addSphere(slots[s], 0.004, m, v);
    else if (s % 3 == 1) sim.addClump(clump, slots[s], q, m, v);
    else sim.addBondedPellet(clump, slots[s], q, m, bond, v);
  }
}

SimulationConfig mixedBoxConfig(std::uint32_t reorderEvery, int threads = 1) {
  SimulationConfig cfg = test_worlds::shakenBoxConfig(threads);
  cfg.reorderEveryRebuilds = reorderEvery;
  return cfg;
}

// mean |i - j| over the touching sphere pairs: how far apart in memory contact partners are
double meanIndexGap(const Simulation& sim) {
  double sum = 0;
  int n = 0;
  sim.forEachPairContact([&](SphereIndex i, SphereIndex j, double, double) {
    sum += std::abs(static_cast<double>(i) - static_cast<double>(j));
    ++n;
  });
  return n ? sum / n : 0;
}

}  // namespace

TEST(Reorder, PelletsKeepTheirStateAndContactsTheirHistory) {
  // A world without reordering runs on; at several points its state is loaded into a plain copy
  // and into one that reorders at every rebuild, and both step until the latter has reordered.
  // Then the two must agree on every contact's forces (tangential history included) and every
  // sphere's position: only the summation order of the forces differs, by rounding. (Compared
  // right after the reorder: over longer runs a granular flow amplifies rounding by itself.)
  Simulation world(mixedBoxConfig(0));
  buildMixedBox(world);
  int checks = 0, compared = 0;
  double gapPlain = 0, gapSorted = 0;
  for (int block = 0; block < 6; ++block) {
    for (int s = 0; s < 5000; ++s) world.step();
    StateWriter w;
    world.saveState(w);
    const std::string saved = w.take();
    Simulation plain(mixedBoxConfig(0)), sorted(mixedBoxConfig(1));
    buildMixedBox(plain);
    buildMixedBox(sorted);
    StateReader r1(saved), r2(saved);
    plain.loadState(r1);
    sorted.loadState(r2);
    const std::uint64_t rebuilds = sorted.neighborRebuilds();
    for (int s = 0; s < 2000 && sorted.neighborRebuilds() == rebuilds; ++s) {
      plain.step();
      sorted.step();
    }
    ASSERT_GT(sorted.neighborRebuilds(), rebuilds) << "no rebuild within 2000 steps";
    ++checks;
    const auto a = contacts(plain), b = contacts(sorted);
    ASSERT_EQ(a.size(), b.size()) << "block " << block;
    for (const auto& [key, ca] : a) {
      const auto it = b.find(key);
      ASSERT_NE(it, b.end()) << "block " << block << ": a contact lost in the reorder";
      ASSERT_NEAR(it->second.fn, ca.fn, 1e-9 * (1 + ca.fn)) << "block " << block;
      ASSERT_NEAR(it->second.ft, ca.ft, 1e-9 * (1 + ca.ft)) << "block " << block << ": tangential history lost";
      ++compared;
    }
    const auto pa = positions(plain), pb = positions(sorted);
    for (const auto& [id, x] : pa) ASSERT_LT((pb.at(id) - x).norm(), 1e-12) << "block " << block;
    EXPECT_EQ(plain.brokenBonds(), sorted.brokenBonds());
    EXPECT_EQ(plain.bonds().size(), sorted.bonds().size());
    // the renumbering did happen: the pellets are no longer in creation order
    const auto& pellet = sorted.spheres().pellet;
    EXPECT_FALSE(std::is_sorted(pellet.begin(), pellet.end())) << "block " << block;
    gapPlain += meanIndexGap(plain);
    gapSorted += meanIndexGap(sorted);
  }
  EXPECT_EQ(checks, 6);
  EXPECT_GT(compared, 500) << "too few contacts compared";
  // the point of it: contact partners are close in memory
  EXPECT_LT(gapSorted, 0.5 * gapPlain);
}

TEST(Reorder, CheckpointedWorldGoesOnBitForBit) {
  Simulation a(mixedBoxConfig(2)), b(mixedBoxConfig(2));
  buildMixedBox(a);
  buildMixedBox(b);
  for (int s = 0; s < 3000; ++s) a.step();
  StateWriter w;
  a.saveState(w);
  const std::string saved = w.take();
  for (int s = 0; s < 3000; ++s) a.step();
  StateReader r(saved);
  b.loadState(r);
  for (int s = 0; s < 3000; ++s) b.step();
  ASSERT_EQ(a.spheres().size(), b.spheres().size());
  for (std::size_t i = 0; i < a.spheres().size(); ++i) {
    ASSERT_EQ(a.spheres().pellet[i], b.spheres().pellet[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().position[i], b.spheres().position[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().velocity[i], b.spheres().velocity[i]) << "sphere " << i;
  }
}

TEST(Reorder, ThreadCountStillChangesNothing) {
  Simulation one(mixedBoxConfig(1, 1)), two(mixedBoxConfig(1, 2));
  buildMixedBox(one);
  buildMixedBox(two);
  ASSERT_EQ(two.threadsPerStep(), 2);
  for (int s = 0; s < 4000; ++s) {
    one.step();
    two.step();
  }
  ASSERT_EQ(one.neighborRebuilds(), two.neighborRebuilds());
  for (std::size_t i = 0; i < one.spheres().size(); ++i) {
    ASSERT_EQ(one.spheres().pellet[i], two.spheres().pellet[i]) << "sphere " << i;
    ASSERT_EQ(one.spheres().position[i], two.spheres().position[i]) << "sphere " << i;
  }
}

TEST(Reorder, PelletsInsertedBetweenRebuildsAreKeptWhole) {
  // a chute's insertion: pellets arrive in the step hook, so a reorder can meet spheres that no
  // neighbour list has seen yet (they have no history and no place in the old lists)
  Simulation sim(mixedBoxConfig(1));
  buildMixedBox(sim);
  const TemplateId clump = 0;
  const MaterialId m = 0;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.03, 0.03);
  int added = 0;
  sim.setStepHook([&](Simulation& s) {
    if (s.stepCount() % 40 == 0 && added < 60) {
      s.addClump(clump, Vec3(u(rng), u(rng), 0.04), Quat::Identity(), m, Vec3(0, 0, -0.5));
      ++added;
    }
  });
  const std::size_t spheres0 = sim.spheres().size();
  for (int s = 0; s < 3000; ++s) sim.step();
  EXPECT_EQ(added, 60);
  EXPECT_EQ(sim.spheres().size(), spheres0 + 3 * 60);
  // every sphere once, every pellet's spheres together
  const auto ids = sphereIds(sim);
  std::set<SphereId> unique(ids.begin(), ids.end());
  EXPECT_EQ(unique.size(), ids.size());
  std::set<std::uint32_t> seen;
  for (std::size_t s = 0; s < ids.size(); ++s)
    if (s == 0 || ids[s].first != ids[s - 1].first) {
      EXPECT_TRUE(seen.insert(ids[s].first).second) << "pellet split";
    }
  EXPECT_GT(sim.neighborRebuilds(), 20u);
}

TEST(Reorder, ARemovalKeepsTheOtherContactsAndTheirHistory) {
  // Bodies taken out (EscapePolicy::Remove) renumber the others in their old order, and the
  // rebuild then carries the history by walking each sphere's old and new lists side by side
  // (as without a renumbering). Two copies of a shaken world: in one, single spheres are moved
  // out of the domain, and the next step's rebuild removes them. The step's drift moves every
  // other sphere alike in both (the forces before it are the same), so every contact of the step
  // that does not involve a removed sphere must be the other copy's, tangential history
  // included: the forces of a step depend on the positions and the histories alone.
  SimulationConfig cfg = mixedBoxConfig(0);
  cfg.escape = SimulationConfig::EscapePolicy::Remove;
  Simulation world(cfg);
  buildMixedBox(world);
  for (int s = 0; s < 20000; ++s) world.step();  // (0.2 s: the pellets lie in the turning box)
  StateWriter w;
  world.saveState(w);
  const std::string saved = w.take();
  Simulation keep(cfg), drop(cfg);
  buildMixedBox(keep);
  buildMixedBox(drop);
  StateReader r1(saved), r2(saved);
  keep.loadState(r1);
  drop.loadState(r2);
  const auto ids = sphereIds(keep);
  std::set<SphereId> moved;
  for (BodyIndex b = 0; b < keep.bodies().size(); ++b) {
    const std::uint32_t s = keep.bodies().firstSphere[b];
    // every other pellet of one sphere (not one of a bonded pellet's: its bonds hold it)
    const bool alone = ids[s].second == 0 && (s + 1 == ids.size() || ids[s + 1].first != ids[s].first);
    if (!alone || ids[s].first % 2 == 1) continue;
    drop.setBodyPose(b, Vec3(0, 0, 1.0), Quat::Identity());  // (the domain ends at 0.08 m)
    moved.insert(ids[s]);
  }
  ASSERT_GE(moved.size(), 10u);
  keep.step();
  drop.step();
  ASSERT_EQ(drop.removedBodies(), moved.size());
  ASSERT_EQ(drop.spheres().size(), keep.spheres().size() - moved.size());
  const auto a = contacts(keep), b = contacts(drop);
  int compared = 0, sliding = 0;
  for (const auto& [key, ca] : a) {
    if (moved.count(key.first) || moved.count(key.second)) continue;
    const auto it = b.find(key);
    ASSERT_NE(it, b.end()) << "a contact lost in the removal";
    ASSERT_NEAR(it->second.fn, ca.fn, 1e-12 * (1 + ca.fn));
    ASSERT_NEAR(it->second.ft, ca.ft, 1e-12 * (1 + ca.ft)) << "tangential history lost in the removal";
    ++compared;
    sliding += ca.ft > 0;
  }
  EXPECT_EQ(compared, static_cast<int>(b.size()));  // and none gained
  EXPECT_GT(compared, 100) << "too few contacts compared";
  std::printf("[removal] %zu spheres removed, %d contacts compared, %d with a tangential force\n", moved.size(), compared, sliding);
  EXPECT_GT(sliding, 50) << "too few contacts with a tangential history to compare";
  const auto pa = positions(keep), pb = positions(drop);
  for (const auto& [id, x] : pb) ASSERT_EQ(pa.at(id), x);
}

TEST(PairConstants, OneShapeInEveryLaneEqualsEachPairsOwn) {
  // A world of one rigid shape keeps its pairs' constants (R*, m*, the rolling cap) once, in
  // every lane of the contact batch, instead of one set a candidate pair. Two copies of a box of
  // 3-sphere rods from one saved state: in one, a sphere of another size is added far from the
  // others (outside the box, where it touches nothing in one step), so that its rebuild computes
  // every pair's constants; every contact of the step must be the same in both, the tangential
  // history included (a wrong R* or m* changes the normal force, a wrong cap the rolling torque
  // and so the sliding).
  SimulationConfig cfg = test_worlds::shakenBoxConfig(1);
  auto buildRodBox = [](Simulation& sim) {
    const auto [m, rod] = test_worlds::addShakenBox(sim, 3.0);
    sim.materials().setInteraction(m, m, {0.3, 0.4, 1.0});  // (rolling held by the cap more often)
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j)
        for (int k = 0; k < 5; ++k) {
          const Quat q = Quat(Eigen::AngleAxisd(3 * u(rng), Vec3(u(rng), u(rng), 1).normalized()));
          sim.addClump(rod, Vec3(-0.035 + 0.014 * i, -0.035 + 0.014 * j, -0.035 + 0.014 * k), q, m,
                       Vec3(u(rng), u(rng), u(rng)));
        }
    return m;
  };
  Simulation world(cfg);
  buildRodBox(world);
  for (int s = 0; s < 15000; ++s) world.step();  // (0.15 s: the rods lie in the turning box)
  StateWriter w;
  world.saveState(w);
  const std::string saved = w.take();
  Simulation one(cfg), two(cfg);
  buildRodBox(one);
  const MaterialId m = buildRodBox(two);
  StateReader r1(saved), r2(saved);
  one.loadState(r1);
  two.loadState(r2);
  two.addSphere(Vec3(0.07, 0.07, 0.07), 0.002, m);  // (the box's walls end at 0.05 m)
  one.step();
  two.step();
  const auto a = contacts(one), b = contacts(two);
  int sliding = 0;
  for (const auto& [key, ca] : a) {
    const auto it = b.find(key);
    ASSERT_NE(it, b.end()) << "a contact lost";
    ASSERT_NEAR(it->second.fn, ca.fn, 1e-12 * (1 + ca.fn));
    ASSERT_NEAR(it->second.ft, ca.ft, 1e-12 * (1 + ca.ft));
    sliding += ca.ft > 0;
  }
  EXPECT_EQ(a.size(), b.size());
  EXPECT_GT(a.size(), 40u) << "too few contacts compared";
  EXPECT_GT(sliding, 30) << "too few contacts with a tangential history to compare";
  // and every rod's spin after the step (the rolling torque, capped by m* and I*)
  std::map<std::uint32_t, Vec3> spinOne;
  for (BodyIndex k = 0; k < one.bodies().size(); ++k)
    spinOne[one.spheres().pellet[one.bodies().firstSphere[k]]] = one.bodies().angularVelocity[k];
  int spinning = 0;
  for (BodyIndex k = 0; k < two.bodies().size(); ++k) {
    const auto it = spinOne.find(two.spheres().pellet[two.bodies().firstSphere[k]]);
    if (it == spinOne.end()) continue;  // (the added sphere)
    const Vec3 w = two.bodies().angularVelocity[k];
    ASSERT_LE((w - it->second).norm(), 1e-10 * it->second.norm() + 1e-300) << "rod " << k;
    spinning += it->second.norm() > 0;
  }
  EXPECT_GT(spinning, 100);
  std::printf("[one shape] %zu contacts compared, %d with a tangential force, %d rods' spins\n", a.size(), sliding, spinning);
}
