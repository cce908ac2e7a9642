// Rigid clumps (PHYSICS.md section 6): torque-free rotation and a 3-sphere pellet at rest on a
// plane, run through Simulation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "solver/pellet_models.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

SimulationConfig freeSpace(double dt) {
  SimulationConfig c;
  c.timeStep = dt;
  c.gravity = Vec3::Zero();
  c.domainMin = Vec3::Constant(-0.2);
  c.domainMax = Vec3::Constant(0.2);
  return c;
}

MaterialId pelletMaterial(Simulation& sim) {
  const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  sim.materials().setInteraction(p, p, {0.02, 0.4, 0.04});
  return p;
}

}  // namespace

// An asymmetric clump (three different principal moments) tumbling freely: the world angular
// momentum is conserved exactly (no torque acts; tolerance 1e-12 relative), the kinetic energy
// within 1e-6 relative over 2 s (20 000 steps, several tumbles), and the quaternion stays
// normalised (1e-12). The body really tumbles: omega changes by more than 10 %.
TEST(Clumps, FreeRotationConservesAngularMomentumAndEnergy) {
  Simulation sim(freeSpace(1e-4));
  const MaterialId p = pelletMaterial(sim);
  const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres(
      "asym", {{Vec3(0, 0, 0), 0.006}, {Vec3(0.009, 0, 0), 0.005}, {Vec3(0, 0.007, 0), 0.004}},
      1389));
  const Vec3 i = sim.clumpTemplate(t).principalInertia;
  ASSERT_GT((i.maxCoeff() - i.minCoeff()) / i.maxCoeff(), 0.1);
  const Vec3 omega0(5, 20, 3);
  const BodyIndex b = sim.addClump(t, Vec3::Zero(), Quat::Identity(), p, Vec3::Zero(), omega0);
  const Vec3 l0 = sim.bodies().angularMomentum[b];
  const double e0 = sim.kineticEnergy();
  double maxDl = 0, maxDe = 0, maxDq = 0, maxDw = 0;
  for (int k = 0; k < 20000; ++k) {
    sim.step();
    maxDl = std::max(maxDl, (sim.bodies().angularMomentum[b] - l0).norm() / l0.norm());
    maxDe = std::max(maxDe, std::abs(sim.kineticEnergy() - e0) / e0);
    maxDq = std::max(maxDq, std::abs(sim.bodies().orientation[b].norm() - 1.0));
    maxDw = std::max(maxDw, (sim.bodies().angularVelocity[b] - omega0).norm() / omega0.norm());
  }
  std::printf("[clump] free rotation: dL %.3g, dE %.3g, |q|-1 %.3g, max d omega %.3g\n", maxDl,
              maxDe, maxDq, maxDw);
  EXPECT_LT(maxDl, 1e-12);
  EXPECT_LT(maxDe, 1e-6);
  EXPECT_LT(maxDq, 1e-12);
  EXPECT_GT(maxDw, 0.1);
}

// Torque-free symmetric top (the 3-sphere pellet, I_axis < I_perp): its axis precesses about
// the fixed angular momentum L at the rate |L| / I_perp (closed form), keeping its angle to L,
// and the body spins about its axis at (1/I_axis - 1/I_perp) L.axis. The drift turns a
// symmetric top in closed form, so after 1 s (10 000 steps, about two and a half turns) the
// whole orientation matches the closed form to rounding: tolerance 1e-9 rad on the axis and on
// the orientation (the midpoint rule would be 1.4e-5 rad off),
// cone angle 1e-12 rad.
TEST(Clumps, SymmetricTopPrecessesAtClosedFormRate) {
  const double dt = 1e-4;
  Simulation sim(freeSpace(dt));
  const MaterialId p = pelletMaterial(sim);
  const TemplateId t =
      sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
  const Vec3 in = sim.clumpTemplate(t).principalInertia;  // ascending: axis first
  const double iPerp = in.z();
  ASSERT_NEAR(in.y(), in.z(), 1e-6 * in.z());
  // pellet axis along world z; spin 30 rad/s about it plus 10 rad/s across it
  const BodyIndex b = sim.addClump(t, Vec3::Zero(), Quat::Identity(), p, Vec3::Zero(),
                                   Vec3(10, 0, 30));
  auto axis = [&] {
    const auto first = sim.bodies().firstSphere[b];
    return Vec3((sim.spheres().position[first + 2] - sim.spheres().position[first]).normalized());
  };
  const Vec3 a0 = axis();
  ASSERT_GT(std::abs(a0.z()), 0.999);
  const Vec3 l = sim.bodies().angularMomentum[b];
  const Vec3 lh = l.normalized();
  const double rate = l.norm() / iPerp;
  const Quat q0 = sim.bodies().orientation[b];
  const double spinRate = (1 / in.x() - 1 / iPerp) * l.dot(q0 * Vec3::UnitX());  // body axis x
  const double cone0 = std::acos(a0.dot(lh));
  const int steps = 10000;
  double maxCone = 0;
  for (int k = 0; k < steps; ++k) {
    sim.step();
    maxCone = std::max(maxCone, std::abs(std::acos(std::clamp(axis().dot(lh), -1.0, 1.0)) - cone0));
  }
  // expected axis: a0 turned about L by rate * t
  const double elapsed = steps * dt;
  const Vec3 expected = Eigen::AngleAxisd(rate * elapsed, lh) * a0;
  const double err = std::asin(std::min(1.0, axis().cross(expected).norm()));
  const Quat qExpected = Quat(Eigen::AngleAxisd(rate * elapsed, lh)) * q0 *
                         Quat(Eigen::AngleAxisd(spinRate * elapsed, Vec3::UnitX()));
  const double qErr =
      2 * std::asin(std::min(1.0, (qExpected.conjugate() * sim.bodies().orientation[b]).vec().norm()));
  std::printf("[clump] precession: rate %.5f rad/s, %.3f turns, spin %.3f rad/s, axis error %.3g rad, "
              "orientation error %.3g rad, cone drift %.3g rad\n",
              rate, rate * elapsed / (2 * M_PI), spinRate, err, qErr, maxCone);
  EXPECT_GT(std::abs(spinRate * elapsed), 1.0);  // the spin is exercised
  EXPECT_LT(err, 1e-9);
  EXPECT_LT(qErr, 1e-9);
  EXPECT_LT(maxCone, 1e-12);
}

// Every pellet model's clumps are symmetric tops with two *exactly* equal moments (so that the
// drift takes the closed form): the 3-sphere pellets come out of the integration equal to
// ~1e-14, the 35-sphere one 1.2e-6 apart (grid artefact; its six-fold symmetry makes them equal),
// and fromSpheres makes moments within kEqualMomentsTolerance equal. The axis moment stays
// distinct (> 10 %).
TEST(Clumps, EveryPelletModelIsAnExactSymmetricTop) {
  int clumps = 0;
  for (const auto& name : pelletModelNames()) {
    const PelletModel m = makePelletModel(name);
    for (const auto& v : m.variants) {
      if (v.spheres.size() < 2) continue;  // the sphere-equivalent: isotropic
      const ClumpTemplate t = ClumpTemplate::fromSpheres(name, v.spheres, 1389);
      const Vec3 in = t.principalInertia;
      EXPECT_EQ(in.y(), in.z()) << name;
      EXPECT_GT((in.y() - in.x()) / in.y(), 0.1) << name;
      ++clumps;
    }
  }
  EXPECT_GE(clumps, 5);
}

// A 3-sphere pellet ("simple") dropped tilted by 30 deg onto a steel plane settles lying down:
// axis horizontal (|axis . z| < 1e-3), all three spheres on the plane, the wall contact forces
// summing to the pellet's weight (1 %), the two outer spheres carrying equal loads (1 %), and
// at rest (speed < 1e-3 m/s). Paper materials (PHYSICS.md Table 2), 1 s of simulated time.
TEST(Clumps, ThreeSpherePelletSettlesLyingDownWithItsWeightOnTheWall) {
  SimulationConfig cfg;
  cfg.domainMin = Vec3(-0.1, -0.1, -0.02);
  cfg.domainMax = Vec3(0.1, 0.1, 0.1);
  Simulation sim(cfg);
  const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  const MaterialId s = sim.materials().add({"steel", 7800, 7e10, 0.3});
  sim.materials().setInteraction(p, p, {0.02, 0.4, 0.04});
  sim.materials().setInteraction(p, s, {0.02, 0.4, 0.04});
  sim.materials().setInteraction(s, s, {0.02, 0.4, 0.04});
  const PelletModel model = makePelletModel("simple");
  const TemplateId t =
      sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", model.variants[0].spheres, 1389));
  const Quat tilt(Eigen::AngleAxisd(30.0 * M_PI / 180.0, Vec3::UnitX()));
  const BodyIndex b = sim.addClump(t, Vec3(0, 0, 0.015), tilt, p);
  TriangleMesh floor;
  floor.addQuad(Vec3(-0.08, -0.08, 0), Vec3(0.08, -0.08, 0), Vec3(0.08, 0.08, 0),
                Vec3(-0.08, 0.08, 0));
  const WallId w = sim.addWall("floor", floor, s);
  sim.run(1.0, 0);

  const auto first = sim.bodies().firstSphere[b];
  const Vec3 axis = (sim.spheres().position[first + 2] - sim.spheres().position[first]).normalized();
  const double weight = sim.bodies().mass[b] * 9.81;
  const double floorLoad = -sim.forceOnWall(w).z();
  double fOuter[2] = {0, 0};
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(sim.wallContactCount(first + k), 1) << "sphere " << k;
    if (k != 1) fOuter[k / 2] = sim.wallContact(first + k, 0).normalForce;
  }
  std::printf("[clump] pellet at rest: |axis.z| %.2g, height %.6f m, floor load %.6g N (weight %.6g N), "
              "outer %.5g / %.5g N, middle %.5g N, speed %.2g m/s\n",
              std::abs(axis.z()), sim.bodies().position[b].z(), floorLoad, weight, fOuter[0],
              fOuter[1], sim.wallContact(first + 1, 0).normalForce, sim.bodies().velocity[b].norm());
  EXPECT_LT(std::abs(axis.z()), 1e-3);
  EXPECT_NEAR(sim.bodies().position[b].z(), 0.006, 1e-4);
  EXPECT_NEAR(floorLoad, weight, 0.01 * weight);
  EXPECT_NEAR(fOuter[0], fOuter[1], 0.01 * weight);
  EXPECT_LT(sim.bodies().velocity[b].norm(), 1e-3);
}

// A single sphere is a point sphere (BodyStore::kPointSphere: the kick-drift fast path) and a
// 3-sphere pellet a symmetric top, side by side in one world with gravity and no contact. The
// sphere flies the closed-form parabola (leapfrog is exact for a constant force: 1e-10 m and
// m/s, the rounding of 15 000 steps), its one sphere sits on it to the bit, and its orientation
// turns at its spin about the spin's fixed axis (the exponential map per step: 1e-9 rad over
// 100 rad); the pellet falls the same parabola from its own start. The world is renumbered in
// space at every second list rebuild (the classes follow their bodies), and a checkpoint round
// trip keeps the classes and goes on to the bit.
TEST(Clumps, PointSphereFliesAndSpinsInClosedForm) {
  const double dt = 1e-4;
  SimulationConfig cfg = freeSpace(dt);
  cfg.gravity = Vec3(0, 0, -9.81);
  cfg.domainMin = Vec3::Constant(-5);
  cfg.domainMax = Vec3::Constant(5);
  cfg.reorderEveryRebuilds = 2;
  Simulation sim(cfg);
  const MaterialId p = pelletMaterial(sim);
  const TemplateId t =
      sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
  const Vec3 x0(0.5, 0, 1), v0(0.3, -0.2, 5.0), spin(0, 0, 100);  // rad/s about z
  const Vec3 c0(-0.5, 0, 1);
  sim.addClump(t, c0, Quat::Identity(), p, v0, Vec3(5, 0, 0));
  const BodyIndex s = sim.addSphere(x0, 0.006, p, v0, spin);
  EXPECT_EQ(sim.bodies().motion[s], BodyStore::kPointSphere);
  EXPECT_GE(sim.bodies().motion[0], BodyStore::kSymmetricTop);
  auto check = [&](int steps) {
    const double time = steps * dt;
    const Vec3 g = cfg.gravity;
    for (BodyIndex b = 0; b < 2; ++b) {
      const bool sphere = sim.bodies().motion[b] == BodyStore::kPointSphere;
      const Vec3 start = sphere ? x0 : c0;
      const Vec3 expected = start + v0 * time + 0.5 * g * time * time;
      EXPECT_LT((sim.bodies().position[b] - expected).norm(), 1e-10) << "body " << b << " at " << steps;
      EXPECT_LT((sim.bodies().velocity[b] - (v0 + g * time)).norm(), 1e-10);
      if (!sphere) continue;
      const std::uint32_t first = sim.bodies().firstSphere[b];
      EXPECT_EQ(sim.spheres().position[first], sim.bodies().position[b]);  // its one sphere, to the bit
      EXPECT_EQ(sim.spheres().velocity[first], sim.bodies().velocity[b]);
      EXPECT_LT((sim.bodies().angularVelocity[b] - spin).norm(), 1e-12);
      const Quat expectedTurn(Eigen::AngleAxisd(spin.norm() * time, spin.normalized()));
      EXPECT_LT(sim.bodies().orientation[b].angularDistance(expectedTurn), 1e-9) << steps;
    }
  };
  sim.advance(10000);  // 1 s, 100 rad of spin
  check(10000);
  StateWriter w;
  sim.saveState(w);
  const std::string saved = w.take();
  Simulation resumed(cfg);
  const MaterialId p2 = pelletMaterial(resumed);
  ASSERT_EQ(p2, p);
  resumed.addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
  StateReader r(saved);
  resumed.loadState(r);
  for (BodyIndex b = 0; b < 2; ++b) EXPECT_EQ(resumed.bodies().motion[b], sim.bodies().motion[b]);
  resumed.advance(5000);
  sim.advance(5000);
  check(15000);
  for (BodyIndex b = 0; b < 2; ++b) EXPECT_EQ(resumed.bodies().position[b], sim.bodies().position[b]);
}

// SimulationConfig::pointSphereOrientations: a point sphere's orientation is only reported. With
// it off, 24 spheres and a 3-sphere clump bouncing and rolling on a tilted floor (wall and pair
// contacts, rolling friction) move exactly as with it on - every position, velocity, angular
// velocity and the clump's orientation to the bit - while the spheres' orientations stay at the
// identity; with it on they have turned.
TEST(Clumps, PointSphereOrientationIsOnlyReported) {
  auto world = [](bool orientations) {
    SimulationConfig cfg = freeSpace(2e-5);
    cfg.gravity = Vec3(0, 0, -9.81);
    cfg.pointSphereOrientations = orientations;
    auto sim = std::make_unique<Simulation>(cfg);
    const MaterialId p = pelletMaterial(*sim);
    TriangleMesh floor;
    floor.addQuad(Vec3(-0.15, -0.15, -0.02), Vec3(0.15, -0.15, 0.02), Vec3(0.15, 0.15, 0.02),
                  Vec3(-0.15, 0.15, -0.02));
    sim->addWall("floor", floor, p);
    const TemplateId t =
        sim->addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
    sim->addClump(t, Vec3(0, 0, 0.05), Quat::Identity(), p, Vec3(0.1, 0, 0), Vec3(0, 3, 0));
    for (int i = 0; i < 24; ++i)
      sim->addSphere(Vec3(0.02 * (i % 6) - 0.05, 0.03 * (i / 6) - 0.045, 0.03 + 0.004 * (i % 3)), 0.006, p,
                     Vec3(0.2 * std::sin(i), 0.1 * std::cos(i), -0.3), Vec3(10 * std::cos(i), 5, 0));
    return sim;
  };
  auto on = world(true), off = world(false);
  on->advance(5000);
  off->advance(5000);
  const BodyStore &a = on->bodies(), &b = off->bodies();
  ASSERT_EQ(a.size(), b.size());
  int turned = 0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_EQ(a.position[k], b.position[k]) << k;
    EXPECT_EQ(a.velocity[k], b.velocity[k]) << k;
    EXPECT_EQ(a.angularVelocity[k], b.angularVelocity[k]) << k;
    if (a.motion[k] != BodyStore::kPointSphere) {
      EXPECT_EQ(a.orientation[k].coeffs(), b.orientation[k].coeffs()) << k;
      continue;
    }
    EXPECT_EQ(b.orientation[k].coeffs(), Quat::Identity().coeffs()) << k;
    if (a.orientation[k].angularDistance(Quat::Identity()) > 0.1) ++turned;
  }
  EXPECT_GT(turned, 12);  // the spheres on the floor rolled
  EXPECT_EQ(on->spheres().force, off->spheres().force);
}
