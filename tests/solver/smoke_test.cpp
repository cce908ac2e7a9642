#include <gtest/gtest.h>

#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {
TriangleMesh floorMesh(double half) {
  TriangleMesh m;
  m.addQuad(Vec3(-half, -half, 0), Vec3(half, -half, 0), Vec3(half, half, 0), Vec3(-half, half, 0));
  return m;
}
}  // namespace

// A sphere dropped on a plane comes to rest carrying its weight on the floor.
TEST(Smoke, SphereSettlesOnFloorWithItsWeight) {
  SimulationConfig cfg;
  cfg.domainMin = Vec3(-0.2, -0.2, -0.05);
  cfg.domainMax = Vec3(0.2, 0.2, 0.3);
  Simulation sim(cfg);
  const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  const MaterialId s = sim.materials().add({"steel", 7800, 7e10, 0.3});
  sim.materials().setInteraction(p, p, {0.5, 0.4, 0.04});
  sim.materials().setInteraction(p, s, {0.5, 0.4, 0.04});
  sim.materials().setInteraction(s, s, {0.5, 0.4, 0.04});
  const BodyIndex b = sim.addSphere(Vec3(0, 0, 0.05), 0.006, p);
  sim.addWall("floor", floorMesh(0.15), s);
  sim.run(1.0, 0);
  const double weight = sim.bodies().mass[b] * 9.81;
  EXPECT_NEAR(sim.bodies().position[b].z(), 0.006, 1e-4);
  EXPECT_NEAR(sim.forceOnWall(0).z(), -weight, 0.01 * weight);
  EXPECT_LT(sim.bodies().velocity[b].norm(), 1e-3);
}

// Two spheres pressed together at rest carry the Hertz force of their pair's effective modulus,
// 4/3 E* sqrt(R*) d^3/2 with 1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2: one material for every
// sphere (its pair parameters are put into the contact batch once) and two (per contact).
TEST(Smoke, PairForceIsHertzForOneAndForTwoMaterials) {
  auto hertzForce = [](bool twoMaterials) {
    SimulationConfig cfg;
    cfg.gravity = Vec3::Zero();
    cfg.domainMin = Vec3::Constant(-0.1);
    cfg.domainMax = Vec3::Constant(0.1);
    Simulation sim(cfg);
    const MaterialId soft = sim.materials().add({"soft", 1389, 1e7, 0.1});
    const MaterialId hard = sim.materials().add({"hard", 1389, 1e9, 0.3});
    for (MaterialId a : {soft, hard})
      for (MaterialId b : {soft, hard}) sim.materials().setInteraction(a, b, {0.5, 0.4, 0.04});
    const double r = 0.006, overlap = 1e-4;
    sim.addSphere(Vec3(0, 0, 0), r, soft);
    sim.addSphere(Vec3(2 * r - overlap, 0, 0), r, twoMaterials ? hard : soft);
    sim.advance(0);  // the set-up evaluation only
    int contacts = 0;
    double fn = 0;
    sim.forEachPairContact([&](SphereIndex, SphereIndex, double n, double) {
      ++contacts;
      fn = n;
    });
    EXPECT_EQ(contacts, 1);
    const double e1 = 1e7, nu1 = 0.1, e2 = twoMaterials ? 1e9 : 1e7, nu2 = twoMaterials ? 0.3 : 0.1;
    const double eStar = 1.0 / ((1 - nu1 * nu1) / e1 + (1 - nu2 * nu2) / e2), rStar = r / 2;
    EXPECT_NEAR(fn, 4.0 / 3.0 * eStar * std::sqrt(rStar) * std::pow(overlap, 1.5), 1e-9 * fn) << twoMaterials;
    EXPECT_NEAR(sim.spheres().force[0].x(), -fn, 1e-9 * fn);
    return fn;
  };
  const double one = hertzForce(false), two = hertzForce(true);
  EXPECT_GT(two, 1.5 * one);  // the harder partner presses harder
}
