// Particle snapshots' force network (ParticleSnapshot::contact*): every touching contact between
// two pellets and between a pellet and a wall, with the solver's own forces; its ends on the
// spheres' centres (across a periodic side: the image nearest the first sphere) and on the wall.
#include <gtest/gtest.h>

#include <cmath>

#include "solver/scenarios/scenario_run.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;
using pelletdem::solver::scenarios::ParticleSnapshot;
using pelletdem::solver::scenarios::takeSnapshot;

namespace {

constexpr double kR = 0.005;  // m

struct World {
  Simulation sim;
  MaterialId m = 0;
  explicit World(SimulationConfig cfg) : sim(cfg) {
    m = sim.materials().add({"wood", 1200, 1e8, 0.3});
    sim.materials().setInteraction(m, m, {0.5, 0.4, 0.0});
  }
  static SimulationConfig config() {
    SimulationConfig c;
    c.timeStep = 1e-6;
    c.gravity = Vec3::Zero();
    c.domainMin = Vec3(-0.05, -0.05, -0.05);
    c.domainMax = Vec3(0.05, 0.05, 0.05);
    return c;
  }
};

TriangleMesh floorAt(double z) {
  TriangleMesh m;
  m.addQuad(Vec3(-0.04, -0.04, z), Vec3(0.04, -0.04, z), Vec3(0.04, 0.04, z), Vec3(-0.04, 0.04, z));
  return m;
}

}  // namespace

TEST(SnapshotContacts, PairAndWallContactsCarryTheSolversForces) {
  World w(World::config());
  w.sim.addWall("floor", floorAt(0.0), w.m);
  // two spheres pressed together, sliding past each other; a third pressed into the floor
  w.sim.addSphere(Vec3(0, 0, 0.02), kR, w.m, Vec3(0, 0.05, 0));
  w.sim.addSphere(Vec3(1.9 * kR, 0, 0.02), kR, w.m, Vec3(0, -0.05, 0));
  w.sim.addSphere(Vec3(0.02, 0.02, 0.95 * kR), kR, w.m, Vec3(0.05, 0, 0));
  w.sim.setRecordContactVectors(true);
  for (int s = 0; s < 5; ++s) w.sim.step();
  const ParticleSnapshot snap = takeSnapshot(w.sim, 0.0);
  EXPECT_EQ(snap.wallNames, (std::vector<std::string>{"floor"}));
  ASSERT_EQ(snap.contactNormalForce.size(), 2u);
  ASSERT_EQ(snap.contactEnds.size(), 4u);
  const auto& x = w.sim.spheres().position;
  // the pair: centre to centre, the solver's |Fn| and its tangential force on the first sphere
  int pairs = 0;
  w.sim.forEachPairContactVector([&](SphereIndex i, SphereIndex j, double fn, const Vec3& ft) {
    ++pairs;
    EXPECT_EQ(snap.contactSpheres[0], (std::array<std::int32_t, 2>{static_cast<std::int32_t>(i), static_cast<std::int32_t>(j)}));
    EXPECT_EQ(snap.contactWall[0], -1);
    EXPECT_EQ(snap.contactNormalForce[0], fn);
    EXPECT_EQ(snap.contactTangentialForce[0], ft);
    EXPECT_EQ(snap.contactEnds[0], x[i]);
    EXPECT_EQ(snap.contactEnds[1], x[j]);
  });
  EXPECT_EQ(pairs, 1);
  EXPECT_GT(snap.contactNormalForce[0], 0.0);
  EXPECT_GT(snap.contactTangentialForce[0].norm(), 0.0) << "the spheres slide: a tangential force";
  // the wall contact: from the sphere's centre to the contact point on the floor
  ASSERT_EQ(w.sim.wallContactCount(2), 1);
  const WallContact& c = w.sim.wallContact(2, 0);
  EXPECT_EQ(snap.contactSpheres[1], (std::array<std::int32_t, 2>{2, -1}));
  EXPECT_EQ(snap.contactWall[1], 0);
  EXPECT_EQ(snap.contactNormalForce[1], c.normalForce);
  EXPECT_EQ(snap.contactEnds[2], x[2]);
  EXPECT_EQ(snap.contactEnds[3], c.point);
  EXPECT_NEAR(snap.contactEnds[3].z(), 0.0, 0.05 * kR) << "the wall end at the floor (within the overlap)";
  EXPECT_NEAR(snap.contactTangentialForce[1].dot(c.normal), 0.0, 1e-12 * c.force.norm());
  EXPECT_NEAR((snap.contactTangentialForce[1] + c.normalForce * c.normal - c.force).norm(), 0.0, 1e-9 * c.force.norm())
      << "normal and tangential parts make the contact's force";
}

TEST(SnapshotContacts, AContactAcrossAPeriodicSideEndsAtTheNearestImage) {
  SimulationConfig cfg = World::config();
  cfg.periodic = {true, false, false};
  World w(cfg);
  // touching across x = -0.05 = 0.05
  w.sim.addSphere(Vec3(-0.05 + 0.95 * kR, 0, 0), kR, w.m);
  w.sim.addSphere(Vec3(0.05 - 0.95 * kR, 0, 0), kR, w.m);
  w.sim.step();
  const ParticleSnapshot snap = takeSnapshot(w.sim, 0.0);
  ASSERT_EQ(snap.contactNormalForce.size(), 1u);
  EXPECT_NEAR((snap.contactEnds[1] - snap.contactEnds[0]).norm(), 1.9 * kR, 1e-6) << "not a line across the domain";
}

TEST(SnapshotContacts, ContactsInsideOnePelletAreLeftOut) {
  World w(World::config());
  // two spheres of one pellet (as a bonded pellet's, after a bond broke) and a second pellet
  const BodyIndex a = w.sim.addSphere(Vec3(0, 0, 0), kR, w.m, Vec3::Zero(), Vec3::Zero());
  w.sim.addSphere(Vec3(1.9 * kR, 0, 0), kR, w.m, Vec3::Zero(), Vec3::Zero(), w.sim.spheres().pellet[a]);
  w.sim.addSphere(Vec3(3.8 * kR, 0, 0), kR, w.m);
  w.sim.step();
  int touching = 0;
  w.sim.forEachPairContact([&](SphereIndex, SphereIndex, double, double) { ++touching; });
  ASSERT_EQ(touching, 2);
  const ParticleSnapshot snap = takeSnapshot(w.sim, 0.0);
  ASSERT_EQ(snap.contactNormalForce.size(), 1u);
  EXPECT_EQ(snap.contactSpheres[0], (std::array<std::int32_t, 2>{1, 2}));
}
