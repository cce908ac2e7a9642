// Bulk checks (VERIFICATION.md "Bulk"; ARCHITECTURE.md "Threads"): a packing settled in a box
// puts its weight on the floor, and the step loop gives bit-identical results for 1 and 2
// OpenMP threads.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

struct Box {
  Simulation sim;
  WallId floor = 0, sides = 0;

  /// 0.1 x 0.1 m box: a steel floor and four side walls of a frictionless material; `n` x `n` x
  /// `layers` pellet spheres (R 5 mm) on a lattice with small random velocities.
  Box(int threads, int n, int layers, double sideFriction) : sim(config(threads)) {
    const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    const MaterialId s = sim.materials().add({"steel", 7800, 7e10, 0.3});
    const MaterialId w = sim.materials().add({"side", 7800, 7e10, 0.3});
    sim.materials().setInteraction(p, p, {0.3, 0.4, 0.04});
    sim.materials().setInteraction(p, s, {0.3, 0.4, 0.04});
    sim.materials().setInteraction(p, w, {0.3, sideFriction, 0.0});
    sim.materials().setInteraction(s, s, {0.3, 0.4, 0.04});
    sim.materials().setInteraction(w, w, {0.3, 0.4, 0.04});
    sim.materials().setInteraction(s, w, {0.3, 0.4, 0.04});
    constexpr double L = 0.1, H = 0.1;
    TriangleMesh f;
    f.addQuad(Vec3(0, 0, 0), Vec3(L, 0, 0), Vec3(L, L, 0), Vec3(0, L, 0));
    TriangleMesh side;
    side.addQuad(Vec3(0, 0, 0), Vec3(L, 0, 0), Vec3(L, 0, H), Vec3(0, 0, H));
    side.addQuad(Vec3(L, 0, 0), Vec3(L, L, 0), Vec3(L, L, H), Vec3(L, 0, H));
    side.addQuad(Vec3(L, L, 0), Vec3(0, L, 0), Vec3(0, L, H), Vec3(L, L, H));
    side.addQuad(Vec3(0, L, 0), Vec3(0, 0, 0), Vec3(0, 0, H), Vec3(0, L, H));
    floor = sim.addWall("floor", f, s);
    sides = sim.addWall("sides", side, w);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    const double pitch = L / n;
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        for (int k = 0; k < layers; ++k)
          sim.addSphere(Vec3((i + 0.5) * pitch, (j + 0.5) * pitch, 0.006 + k * 0.011), 0.005, p,
                        0.2 * Vec3(u(rng), u(rng), u(rng)));
  }
  static SimulationConfig config(int threads) {
    SimulationConfig c;
    c.timeStep = 1e-5;
    c.threads = threads;
    c.minSpheresPerThread = 1;  // a small world on all its threads (the thread tests)
    c.trialTeams = false;
    c.domainMin = Vec3(-0.01, -0.01, -0.01);
    c.domainMax = Vec3(0.11, 0.11, 0.12);
    return c;
  }
  [[nodiscard]] double weight() const {
    double m = 0;
    for (double x : sim.bodies().mass) m += x;
    return m * 9.81;
  }
};

}  // namespace

// 100 spheres (4 layers) settle for 1 s; with frictionless side walls the floor carries the
// whole weight. Tolerance: 1 % (VERIFICATION.md), packing at rest (max speed < 1e-3 m/s).
// With friction 0.4 on the side walls too, all walls together carry the weight (1 %).
TEST(Bulk, SettledPackingPutsItsWeightOnTheFloor) {
  for (double sideFriction : {0.0, 0.4}) {
    Box box(1, 5, 4, sideFriction);
    box.sim.run(1.0, 0);
    const double w = box.weight();
    const double floorLoad = -box.sim.forceOnWall(box.floor).z();
    const double sideLoad = -box.sim.forceOnWall(box.sides).z();
    std::printf("[bulk] side friction %.1f: floor %.6g N, sides %.3g N, weight %.6g N, max speed %.2g m/s\n",
                sideFriction, floorLoad, sideLoad, w, box.sim.maxSphereSpeed());
    EXPECT_LT(box.sim.maxSphereSpeed(), 1e-3);
    if (sideFriction == 0) {
      EXPECT_NEAR(floorLoad, w, 0.01 * w);
    }
    EXPECT_NEAR(floorLoad + sideLoad, w, 0.01 * w);
  }
}

// One thread adds the pair forces straight into the spheres' sums, several write per-contact
// slots and gather them: in the same order, so 1 and 2 threads give bit-identical states
// (tolerance: exact) after 3000 steps of a colliding packing - 10 x 10 x 4 spheres, neighbours
// touching from the start, so that the sums have several terms and their order shows.
TEST(Bulk, OneAndTwoThreadsGiveIdenticalResults) {
  Box one(1, 10, 4, 0.4), two(2, 10, 4, 0.4);
  ASSERT_EQ(two.sim.threadsPerStep(), 2);  // really split between two threads
  int maxContacts = 0;
  for (int k = 0; k < 3000; ++k) {
    one.sim.step();
    two.sim.step();
    if (k % 500 == 0) {
      std::vector<int> perSphere(one.sim.spheres().size(), 0);
      one.sim.forEachPairContact([&](SphereIndex i, SphereIndex j, double, double) {
        ++perSphere[i];
        ++perSphere[j];
      });
      maxContacts = std::max(maxContacts, *std::max_element(perSphere.begin(), perSphere.end()));
    }
  }
  EXPECT_GE(maxContacts, 3);
  ASSERT_EQ(one.sim.bodies().size(), two.sim.bodies().size());
  int differ = 0;
  for (std::size_t b = 0; b < one.sim.bodies().size(); ++b)
    if (one.sim.bodies().position[b] != two.sim.bodies().position[b] ||
        one.sim.bodies().angularVelocity[b] != two.sim.bodies().angularVelocity[b])
      ++differ;
  EXPECT_EQ(differ, 0);
  EXPECT_EQ(one.sim.forceOnWall(one.floor), two.sim.forceOnWall(two.floor));
}
