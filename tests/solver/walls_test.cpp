// Triangle-mesh walls: a sphere on or across the shared edge (and shared vertex) of coplanar
// triangles of one mesh feels one contact, carries its weight once, and keeps its tangential
// history from one triangle to the next (VERIFICATION.md, "Walls").
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

constexpr double kR = 0.006;  // m

struct Floor {
  Simulation sim;
  MaterialId pellet = 0, steel = 0;
  explicit Floor(const TriangleMesh& mesh, double rollingFriction = 0.04) : sim(config()) {
    pellet = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    steel = sim.materials().add({"steel", 7800, 7e10, 0.3});
    const Interaction in{0.5, 0.4, rollingFriction};
    sim.materials().setInteraction(pellet, pellet, in);
    sim.materials().setInteraction(pellet, steel, in);
    sim.materials().setInteraction(steel, steel, in);
    sim.addWall("floor", mesh, steel);
  }
  static SimulationConfig config() {
    SimulationConfig c;
    c.timeStep = 1e-5;
    c.domainMin = Vec3(-0.06, -0.06, -0.02);
    c.domainMax = Vec3(0.06, 0.06, 0.06);
    return c;
  }
  /// Resting overlap of a 6 mm pellet sphere on steel under gravity.
  [[nodiscard]] double restingOverlap() const {
    const double m = 1389 * 4.0 / 3.0 * M_PI * kR * kR * kR;
    const double estar = 1.0 / ((1 - 0.01) / 1e8 + (1 - 0.09) / 7e10);
    return std::pow(3 * m * 9.81 / (4 * estar * std::sqrt(kR)), 2.0 / 3.0);
  }
};

/// Square floor [-h, h]^2 of two triangles; their shared edge is the diagonal y = x.
TriangleMesh twoTriangles(double h) {
  TriangleMesh m;
  m.addQuad(Vec3(-h, -h, 0), Vec3(h, -h, 0), Vec3(h, h, 0), Vec3(-h, h, 0));
  return m;
}

/// 2 x 2 quads (8 triangles, unwelded input: addWall welds them); the centre vertex is shared.
TriangleMesh fourQuads(double h) {
  TriangleMesh m;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) {
      const double x0 = -h + i * h, y0 = -h + j * h;
      m.addQuad(Vec3(x0, y0, 0), Vec3(x0 + h, y0, 0), Vec3(x0 + h, y0 + h, 0), Vec3(x0, y0 + h, 0));
    }
  return m;
}

}  // namespace

// A sphere resting exactly on the shared edge, or on a vertex shared by six triangles, has one
// wall contact and the floor carries its weight once. Tolerance: 1 % of the weight.
TEST(Walls, SphereOnSharedEdgeOrVertexHasOneContact) {
  for (int geometry = 0; geometry < 2; ++geometry) {
    Floor f(geometry == 0 ? twoTriangles(0.05) : fourQuads(0.05));
    const Vec3 at = geometry == 0 ? Vec3(0.01, 0.01, 0) : Vec3(0, 0, 0);  // on the edge / vertex
    const BodyIndex b = f.sim.addSphere(at + Vec3(0, 0, kR - f.restingOverlap()), kR, f.pellet);
    const double weight = f.sim.bodies().mass[b] * 9.81;
    for (int k = 0; k < 20000; ++k) {
      f.sim.step();
      ASSERT_EQ(f.sim.wallContactCount(0), 1) << "geometry " << geometry << " step " << k;
    }
    std::printf("[walls] geometry %d: floor load %.6g N, weight %.6g N\n", geometry,
                -f.sim.forceOnWall(0).z(), weight);
    EXPECT_NEAR(-f.sim.forceOnWall(0).z(), weight, 0.01 * weight) << "geometry " << geometry;
  }
}

// A sphere rolling (no slip, rolling friction 0.04 so that a steady tangential force
// F_t = m (5/7) mu_r g holds its spring) across the shared edge of two coplanar triangles:
// exactly one contact at every step, the contact moves to the other triangle, and the tangential
// spring (history) is carried over: its length changes by less than 1 % across the switch (it
// is not reset) and the tangential force stays within 5 % of m (5/7) mu_r g while crossing.
TEST(Walls, RollingAcrossSharedEdgeKeepsOneContactAndItsHistory) {
  Floor f(twoTriangles(0.05));
  const double d0 = f.restingOverlap();
  const Vec3 dir = Vec3(1, -1, 0).normalized();  // across the diagonal y = x
  const Vec3 start = -0.02 * dir;
  const double v = 0.2;
  const Vec3 omega = Vec3::UnitZ().cross(dir) * (v / (kR - 0.5 * d0));  // rolling: v = w x (R n)
  const BodyIndex b = f.sim.addSphere(start + Vec3(0, 0, kR - d0), kR, f.pellet, v * dir, omega);
  const double ft = f.sim.bodies().mass[b] * 5.0 / 7.0 * 0.04 * 9.81;
  int switches = 0;
  std::uint32_t tri = kInvalidIndex;
  double springBefore = 0, maxJump = 0, maxFtErr = 0;
  for (int k = 0; k < 20000; ++k) {
    f.sim.step();
    ASSERT_EQ(f.sim.wallContactCount(0), 1) << "step " << k;
    const WallContact& c = f.sim.wallContact(0, 0);
    const double along = (f.sim.bodies().position[b] - start).dot(dir);
    if (tri != kInvalidIndex && c.triangle != tri) {
      ++switches;
      maxJump = std::max(maxJump, std::abs(c.spring.norm() - springBefore) / springBefore);
    }
    // while crossing (centre within 2 R of the edge), after the start-up has settled
    if (std::abs(along - 0.02) < 2 * kR) maxFtErr = std::max(maxFtErr, std::abs(c.tangentialForce - ft) / ft);
    tri = c.triangle;
    springBefore = c.spring.norm();
  }
  std::printf("[walls] rolling across the edge: %d switch(es), spring jump %.3g, Ft error %.3g "
              "(Ft %.4g N expected %.4g N)\n",
              switches, maxJump, maxFtErr, f.sim.wallContact(0, 0).tangentialForce, ft);
  EXPECT_GE(switches, 1);
  EXPECT_LT(maxJump, 0.01);
  EXPECT_GT(springBefore, 0);
  EXPECT_LT(maxFtErr, 0.05);
}

// A sphere at rest over the inside of a face takes the face's plane normal exactly, not the
// direction to a closest point computed with roundings: on a level floor whose corners lie at
// arbitrary x, y the normal is exactly +z, the tangential force exactly zero, and the sphere
// does not creep sideways by a single bit in 5000 steps (with a closest point a + v ab + w ac the
// normal tilted by ~1e-16 and the sphere drifted).
TEST(Walls, FaceContactTakesThePlanesExactNormal) {
  TriangleMesh m;
  m.addQuad(Vec3(-0.0493, -0.0517, 0), Vec3(0.0511, -0.0489, 0), Vec3(0.0487, 0.0503, 0), Vec3(-0.0509, 0.0496, 0));
  Floor f(m);
  const Vec3 at(0.0137, -0.0219, kR - f.restingOverlap());
  const BodyIndex b = f.sim.addSphere(at, kR, f.pellet);
  for (int k = 0; k < 5000; ++k) {
    f.sim.step();
    ASSERT_EQ(f.sim.wallContactCount(0), 1) << "step " << k;
    const WallContact& c = f.sim.wallContact(0, 0);
    ASSERT_EQ(c.normal, Vec3::UnitZ()) << "step " << k;
    ASSERT_EQ(c.tangentialForce, 0.0) << "step " << k;
  }
  EXPECT_EQ(f.sim.bodies().position[b].x(), at.x());
  EXPECT_EQ(f.sim.bodies().position[b].y(), at.y());
  const double weight = f.sim.bodies().mass[b] * 9.81;
  EXPECT_NEAR(-f.sim.forceOnWall(0).z(), weight, 0.01 * weight);
}

// A sphere driven into a thin plate so hard that its centre crosses the plate's plane is pushed
// back to the side it came from, not through (two-sided walls would let it pass).
TEST(Walls, DeepImpactDoesNotTunnelThroughAThinPlate) {
  using namespace pelletdem::solver;
  SimulationConfig cfg;
  cfg.timeStep = 2e-6;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3(-1, -1, -1);
  cfg.domainMax = Vec3(1, 1, 1);
  Simulation sim(cfg);
  const MaterialId soft = sim.materials().add({"soft", 1389, 2e5, 0.3});  // very soft: deep overlap
  sim.materials().setInteraction(soft, soft, {0.9, 0.0, 0.0});
  TriangleMesh plate;
  plate.addQuad(Vec3(-0.2, -0.2, 0), Vec3(0.2, -0.2, 0), Vec3(0.2, 0.2, 0), Vec3(-0.2, 0.2, 0));
  sim.addWall("plate", plate, soft);
  const BodyIndex b = sim.addSphere(Vec3(0, 0, 0.0065), 0.006, soft, Vec3(0, 0, -6.0));
  double minZ = 1;
  for (int k = 0; k < 400; ++k) {
    sim.run(sim.time() + 2.5e-5, 0);
    minZ = std::min(minZ, sim.bodies().position[b].z());
  }
  EXPECT_LT(minZ, 0.0);                              // the centre did cross the plane...
  EXPECT_GT(sim.bodies().position[b].z(), 0.006);    // ...and was pushed back out, above the plate
  EXPECT_GT(sim.bodies().velocity[b].z(), 0.0);      // moving away, upwards
}
