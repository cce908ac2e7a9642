// Parallel bonds (PHYSICS.md section 5) on a pair of bonded spheres pulled apart along their
// axis at constant speed (displacement control through Simulation::setBodyVelocity each step).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>

#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

struct BondedPair {
  Simulation sim;
  BondParams bond;
  double area = 0;
  double restLength = 0.012;  // m, centre distance (touching 6 mm spheres)

  explicit BondedPair(const BondParams& b) : sim(config()), bond(b) {
    const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    sim.materials().setInteraction(p, p, {0.5, 0.4, 0.0});
    const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres(
        "pair", {{Vec3(-0.006, 0, 0), 0.006}, {Vec3(0.006, 0, 0), 0.006}}, 1389));
    sim.addBondedPellet(t, Vec3::Zero(), Quat::Identity(), p, bond);
    area = std::numbers::pi * std::pow(std::min(bond.radius, 0.006), 2);
  }
  static SimulationConfig config() {
    SimulationConfig c;
    c.timeStep = 1e-6;
    c.gravity = Vec3::Zero();
    c.domainMin = Vec3::Constant(-0.1);
    c.domainMax = Vec3::Constant(0.1);
    return c;
  }
  /// Sphere 0 and 1 move apart along the bond axis at `speed` (m/s) relative to each other.
  void pull(double speed) {
    const std::size_t a = sim.spheres().position[0].x() < sim.spheres().position[1].x() ? 0 : 1;
    sim.setBodyVelocity(sim.spheres().body[a], Vec3(-speed / 2, 0, 0), Vec3::Zero());
    sim.setBodyVelocity(sim.spheres().body[1 - a], Vec3(speed / 2, 0, 0), Vec3::Zero());
    sim.step();
  }
  [[nodiscard]] double extension() const {
    return (sim.spheres().position[1] - sim.spheres().position[0]).norm() - restLength;
  }
};

}  // namespace

// A bonded pair under an axial load F deflects by F / (k_n A) (tension and compression).
// Tolerance: 1e-6 relative (the bond force grows with the same displacement the integrator
// applies, so the only error is round-off), checked from the very first steps.
TEST(Bonds, AxialStiffnessIsKnTimesArea) {
  BondParams b;
  b.normalStiffness = 1e10;  // N/m^3: k_n A = 1.13e6 N/m
  b.criticalNormalStress = 1e12;
  b.criticalShearStress = 1e12;
  for (double speed : {1e-3, -1e-3}) {  // tension, then compression
    BondedPair pair(b);
    ASSERT_EQ(pair.sim.bonds().size(), 1u);
    const double knA = b.normalStiffness * pair.area;
    for (int k = 1; k <= 200; ++k) {
      pair.pull(speed);
      const double f = pair.sim.bonds().normalForce[0];  // < 0: tension
      const double expected = -knA * pair.extension();
      if (k == 1 || k == 10 || k == 200)
        std::printf("[bond] speed %+g step %d F %.6g N, k_n A * extension %.6g N\n", speed, k, f,
                    expected);
      ASSERT_NEAR(f, expected, 1e-6 * std::abs(expected) + 1e-12) << "step " << k;
    }
    EXPECT_EQ(pair.sim.brokenBonds(), 0u);
  }
}

// The bond breaks in tension when its force reaches sigma_c A (sigma = -Fn / A, no moment),
// and never in compression. The pair is launched apart at relative speed v and stretches the
// (undamped) bond until all kinetic energy is stored: the peak tension is v sqrt(k_n A m / 2)
// (energy balance, m the mass of one sphere). Launched 2 % below the critical speed
// v_c = sigma_c A / sqrt(k_n A m / 2) the bond holds and its peak force is 0.98 sigma_c A (1 %);
// 2 % above it breaks, and the last force it carried is within (0.99, 1] x sigma_c A (the
// load grows by ~0.3 % a step there). Thrown together at 3 v_c it carries 3 sigma_c A in
// compression and holds (an undamped bond swings back into tension afterwards: the run stops
// when the load returns to zero).
TEST(Bonds, BreaksInTensionAtSigmaCTimesArea) {
  BondParams b;
  b.normalStiffness = 1e10;      // N/m^3: k_n A = 1.13e6 N/m
  b.criticalNormalStress = 1e6;  // Pa: sigma_c A = 113 N, at 1e-4 m of extension
  b.criticalShearStress = 1e12;
  auto launch = [&](double relSpeed, double& peak) {
    BondedPair pair(b);
    const BodyIndex left = pair.sim.spheres().body[0], right = pair.sim.spheres().body[1];
    pair.sim.setBodyVelocity(left, Vec3(-relSpeed / 2, 0, 0), Vec3::Zero());
    pair.sim.setBodyVelocity(right, Vec3(relSpeed / 2, 0, 0), Vec3::Zero());
    peak = 0;
    double last = 0;
    // until the break, or until the bond has been through its first load peak and back to zero
    // (an undamped bond then swings the other way: compression turns into tension)
    for (int k = 0; k < 5000 && pair.sim.brokenBonds() == 0; ++k) {
      last = pair.sim.bonds().normalForce[0];
      pair.sim.step();
      if (pair.sim.brokenBonds() != 0) break;
      const double f = pair.sim.bonds().normalForce[0];
      peak = std::max(peak, std::abs(f));
      if (peak > 0 && f * last <= 0 && k > 0) break;
    }
    return std::make_pair(pair.sim.brokenBonds(), -last);
  };
  BondedPair probe(b);
  const double limit = b.criticalNormalStress * probe.area;
  const double m = probe.sim.bodies().mass[0];
  const double vc = limit / std::sqrt(b.normalStiffness * probe.area * m / 2);
  double peak = 0;
  const auto below = launch(0.98 * vc, peak);
  std::printf("[bond] 0.98 v_c: broken %zu, peak tension %.6g N (expected %.6g N)\n", below.first,
              peak, 0.98 * limit);
  EXPECT_EQ(below.first, 0u);
  EXPECT_NEAR(peak, 0.98 * limit, 0.01 * limit);
  const auto above = launch(1.02 * vc, peak);
  std::printf("[bond] 1.02 v_c: broken %zu, last tension %.6g N (sigma_c A %.6g N)\n", above.first,
              above.second, limit);
  EXPECT_EQ(above.first, 1u);
  EXPECT_LE(above.second, limit);
  EXPECT_GT(above.second, limit * 0.99);
  const auto compressed = launch(-3 * vc, peak);
  std::printf("[bond] -3 v_c (compression): broken %zu, peak %.6g N\n", compressed.first, peak);
  EXPECT_EQ(compressed.first, 0u);
  EXPECT_GT(peak, 2.9 * limit);
}

// Shear: the pair is sheared across its axis at a small constant relative speed v. The shear
// force grows as k_t A times the transverse displacement (dFt = -k_t A vt dt, PHYSICS.md
// section 5); the force on the moved sphere, read from the solver's force pass, must follow it.
// Tolerance 1e-3 relative: the axis turns by delta / L (< 1e-3 rad here), which moves a
// little of the displacement into the normal direction.
TEST(Bonds, ShearStiffnessIsKtTimesArea) {
  BondParams b;
  // soft enough that the half kicks between the imposed velocities (a force spins the spheres
  // and so moves the bond centre) stay below 1e-4 of the imposed motion
  b.shearStiffness = 1e6;  // N/m^3
  b.criticalNormalStress = 1e12;
  b.criticalShearStress = 1e12;
  BondedPair pair(b);
  const double ktA = b.shearStiffness * pair.area;
  const double v = 1e-3;  // m/s, relative, along +y
  const std::size_t right = pair.sim.spheres().position[0].x() > 0 ? 0 : 1;
  for (int k = 1; k <= 500; ++k) {
    pair.sim.setBodyVelocity(pair.sim.spheres().body[right], Vec3(0, v / 2, 0), Vec3::Zero());
    pair.sim.setBodyVelocity(pair.sim.spheres().body[1 - right], Vec3(0, -v / 2, 0), Vec3::Zero());
    pair.sim.step();
  }
  const Vec3 d = pair.sim.spheres().position[right] - pair.sim.spheres().position[1 - right];
  const double dy = d.y();
  const double fy = pair.sim.spheres().force[right].y();
  std::printf("[bond] shear displacement %.4g m: F_y %.6g N, -k_t A dy %.6g N\n", dy, fy, -ktA * dy);
  EXPECT_GT(dy, 4e-7);
  EXPECT_NEAR(fy, -ktA * dy, 1e-3 * ktA * dy);
}

// Bending: the two spheres spin in opposite senses about an axis across the bond, so the bond
// centre does not move (no shear) and the bending moment grows as k_n (J/2) times the relative
// rotation angle (dMt = -k_n J/2 wt dt). The torque on each sphere equals that moment.
// Tolerance 1e-4 relative (the moment is the sum of the increments the integrator applies; the
// half kicks disturb the imposed spin by less than that).
TEST(Bonds, BendingStiffnessIsKnTimesHalfPolarMoment) {
  BondParams b;
  b.normalStiffness = 1e6;  // soft: the imposed spin is not disturbed by the half kicks
  b.criticalNormalStress = 1e12;
  b.criticalShearStress = 1e12;
  BondedPair pair(b);
  const double R = std::min(b.radius, 0.006);
  const double J = std::numbers::pi * std::pow(R, 4) / 2;
  const double w = 1e-2;  // rad/s, relative, about y
  const std::size_t right = pair.sim.spheres().position[0].x() > 0 ? 0 : 1;
  double theta = 0;
  for (int k = 1; k <= 300; ++k) {
    pair.sim.setBodyVelocity(pair.sim.spheres().body[right], Vec3::Zero(), Vec3(0, w / 2, 0));
    pair.sim.setBodyVelocity(pair.sim.spheres().body[1 - right], Vec3::Zero(), Vec3(0, -w / 2, 0));
    pair.sim.step();
    theta += w * pair.sim.config().timeStep;
  }
  const double my = pair.sim.spheres().torque[right].y();
  const double expected = -b.normalStiffness * (J / 2) * theta;
  std::printf("[bond] bending %.4g rad: M_y %.6g N m, -k_n J/2 theta %.6g N m\n", theta, my, expected);
  EXPECT_NEAR(my, expected, 1e-4 * std::abs(expected));
  EXPECT_NEAR(pair.sim.spheres().torque[1 - right].y(), -expected, 1e-4 * std::abs(expected));
  EXPECT_NEAR(pair.sim.spheres().force[right].norm(), 0, 1e-9 * std::abs(expected) / 0.006);
}

// Bonded pellets dropped in a heap on a floor: 1 and 2 threads give bit-identical states (the
// bond forces are summed per pellet in bond order, whatever the thread count).
TEST(Bonds, BondedPelletsIdenticalForOneAndTwoThreads) {
  auto make = [](int threads) {
    SimulationConfig c;
    c.timeStep = 2e-6;
    c.threads = threads;
    c.minSpheresPerThread = 1;  // 120 spheres on both threads
    c.trialTeams = false;
    c.domainMin = Vec3(-0.1, -0.1, -0.05);
    c.domainMax = Vec3(0.1, 0.1, 0.2);
    auto sim = std::make_unique<Simulation>(c);
    const MaterialId p = sim->materials().add({"pellet", 1389, 1e8, 0.1});
    sim->materials().setInteraction(p, p, {0.3, 0.4, 0.04});
    TriangleMesh f;
    f.addQuad(Vec3(-0.1, -0.1, 0), Vec3(0.1, -0.1, 0), Vec3(0.1, 0.1, 0), Vec3(-0.1, 0.1, 0));
    sim->addWall("floor", f, p);
    const TemplateId t = sim->addClumpTemplate(ClumpTemplate::fromSpheres(
        "pellet", {{Vec3(-0.005, 0, 0), 0.006}, {Vec3(0, 0, 0), 0.006}, {Vec3(0.005, 0, 0), 0.006}},
        1389));
    for (int i = 0; i < 40; ++i) {
      const Vec3 x(0.025 * (i % 4) - 0.04, 0.02 * ((i / 4) % 3) - 0.02, 0.015 + 0.014 * (i / 12));
      const Quat q(Eigen::AngleAxisd(0.7 * i, Vec3(std::sin(i), std::cos(i), 0.5).normalized()));
      sim->addBondedPellet(t, x, q, p, BondParams{}, Vec3(0.3 * std::sin(3.0 * i), 0.2, -0.5),
                           Vec3(5 * std::cos(i), 0, 7));
    }
    return sim;
  };
  auto one = make(1), two = make(2);
  ASSERT_EQ(two->threadsPerStep(), 2);
  for (int k = 0; k < 3000; ++k) {
    one->step();
    two->step();
  }
  ASSERT_GT(one->bonds().size(), 0u);
  int differ = 0;
  for (std::size_t i = 0; i < one->spheres().size(); ++i)
    if (one->spheres().position[i] != two->spheres().position[i] ||
        one->spheres().velocity[i] != two->spheres().velocity[i])
      ++differ;
  EXPECT_EQ(differ, 0);
  for (std::size_t k = 0; k < one->bonds().size(); ++k)
    ASSERT_EQ(one->bonds().normalForce[k], two->bonds().normalForce[k]) << "bond " << k;
}

// A free bonded pair spinning end over end (2000 rad/s, stiff bond, no gravity or contacts)
// keeps its energy: kinetic + the bond's elastic energy (Fn^2 / 2 k_n A + |Ft|^2 / 2 k_t A +
// twist^2 / 2 k_t J + |bend|^2 / k_n J) stays within 1e-5 of its start over 40000 steps (measured
// 6e-7), and the tension stays below 2.2 times the steady centripetal load m w^2 L / 2 (the pair
// starts unstretched and breathes about that load). Splitting the half-step velocity along the
// end-of-step axis, with an incremental normal force, gains 11 % of energy here (3e-3 with the
// normal force exact but the shear split along the end-of-step axis): the bonded-pellet blow-ups
// of the 30 s can runs.
TEST(Bonds, SpinningPairKeepsItsEnergy) {
  BondParams b;
  b.normalStiffness = 5e8;  // N/m^3: k_n A = 5.65e4 N/m
  b.shearStiffness = 5e8;
  b.criticalNormalStress = 1e12;
  b.criticalShearStress = 1e12;
  BondedPair pair(b);
  Simulation& sim = pair.sim;
  const double w = 2000;  // rad/s about z
  for (std::size_t i = 0; i < 2; ++i) {
    const Vec3 x = sim.spheres().position[i];
    sim.setBodyVelocity(sim.spheres().body[i], Vec3(0, 0, w).cross(x), Vec3(0, 0, w));
  }
  const double R = std::min(b.radius, 0.006);
  const double A = std::numbers::pi * R * R, J = std::numbers::pi * std::pow(R, 4) / 2;
  auto energy = [&] {
    const BondStore& s = sim.bonds();
    return sim.kineticEnergy() + s.normalForce[0] * s.normalForce[0] / (2 * b.normalStiffness * A) +
           s.shearForce[0].squaredNorm() / (2 * b.shearStiffness * A) +
           s.twistMoment[0] * s.twistMoment[0] / (2 * b.shearStiffness * J) +
           s.bendMoment[0].squaredNorm() / (b.normalStiffness * J);
  };
  const double e0 = energy();
  const double m = sim.bodies().mass[0];
  const double steady = m * w * w * pair.restLength / 2;
  double maxTension = 0, maxDrift = 0;
  for (int k = 0; k < 40000; ++k) {
    sim.step();
    maxTension = std::max(maxTension, -sim.bonds().normalForce[0]);
    maxDrift = std::max(maxDrift, std::abs(energy() - e0) / e0);
  }
  std::printf("[bond] spinning pair: energy drift %.3g, max tension %.4g N (steady %.4g N)\n",
              maxDrift, maxTension, steady);
  EXPECT_LT(maxDrift, 1e-5);
  EXPECT_LT(maxTension, 2.2 * steady);
  EXPECT_GT(maxTension, 1.5 * steady);
}
