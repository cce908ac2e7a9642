// Periodic boundaries (a chute's belt slice with periodic sides): along a periodic direction the
// domain's extent is the period; contacts act across the boundary through the image nearest each
// sphere, pellets that leave one side come back through the other, whole.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "solver/clump_template.hpp"
#include "solver/pellet_models.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

MaterialId addGlass(Simulation& sim, const Interaction& i) {
  const MaterialId m = sim.materials().add({"glass", 2500, 5e7, 0.25});
  sim.materials().setInteraction(m, m, i);
  return m;
}

// An oblique, spinning collision of two spheres, run in `sim`, starting at centres a and b.
void collide(Simulation& sim, const Vec3& a, const Vec3& b) {
  const MaterialId m = addGlass(sim, {0.7, 0.4, 0.05});
  sim.addSphere(a, 0.005, m, Vec3(1.0, 0.0, 0.2), Vec3(0, 30, 0));
  sim.addSphere(b, 0.005, m, Vec3(-1.0, 0.0, -0.2), Vec3(0, 0, 10));
  for (int s = 0; s < 3000; ++s) sim.step();  // 3 ms: the spheres have met and parted
}

double minimumImage(double d, double period) { return d - period * std::round(d / period); }

}  // namespace

TEST(Periodic, ContactAcrossTheBoundaryEqualsTheSameContactInside) {
  SimulationConfig cfg;
  cfg.timeStep = 1e-6;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3(0, -0.05, -0.05);
  cfg.domainMax = Vec3(0.1, 0.05, 0.05);
  // inside: the spheres meet at x = 0.05
  Simulation inside(cfg);
  collide(inside, Vec3(0.044, 0, 0.001), Vec3(0.056, 0, -0.001));
  // periodic in x: the same pair 0.05 m further on, so that they meet at x = 0 = 0.1 across the boundary
  cfg.periodic = {true, false, false};
  Simulation across(cfg);
  collide(across, Vec3(0.094, 0, 0.001), Vec3(0.006, 0, -0.001));
  const auto& vi = inside.spheres().velocity;
  const auto& va = across.spheres().velocity;
  ASSERT_LT(vi[0].x(), 0.0) << "no collision took place inside";
  for (int s = 0; s < 2; ++s) {
    EXPECT_NEAR((va[s] - vi[s]).norm(), 0.0, 1e-9 * vi[s].norm()) << "sphere " << s;
    const Vec3 wi = inside.bodies().angularVelocity[s], wa = across.bodies().angularVelocity[s];
    EXPECT_NEAR((wa - wi).norm(), 0.0, 1e-8 * wi.norm()) << "sphere " << s;
    // same place, modulo the period
    const Vec3 d = across.spheres().position[s] - inside.spheres().position[s];
    EXPECT_NEAR(minimumImage(d.x() - 0.05, 0.1), 0.0, 1e-10);
    EXPECT_NEAR(d.z(), 0.0, 1e-10);
  }
}

TEST(Periodic, GasInAFullyPeriodicBoxMissesNoContactAndConservesMomentum) {
  constexpr double kL = 0.06, kR = 0.003;
  SimulationConfig cfg;
  cfg.timeStep = 2e-6;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3::Zero();
  cfg.domainMax = Vec3::Constant(kL);
  cfg.periodic = {true, true, true};
  cfg.escape = SimulationConfig::EscapePolicy::Fail;  // nothing may leave a periodic box
  Simulation sim(cfg);
  const MaterialId m = addGlass(sim, {0.9, 0.3, 0.02});
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double pitch = kL / 6;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k)
        sim.addSphere(Vec3((i + 0.5 + 0.2 * u(rng)) * pitch, (j + 0.5 + 0.2 * u(rng)) * pitch, (k + 0.5 + 0.2 * u(rng)) * pitch),
                      kR * (1 + 0.1 * u(rng)), m, 2.0 * Vec3(u(rng), u(rng), u(rng)), 50.0 * Vec3(u(rng), u(rng), u(rng)));
  auto momentum = [&] {
    Vec3 p = Vec3::Zero();
    for (std::size_t b = 0; b < sim.bodies().size(); ++b) p += sim.bodies().mass[b] * sim.bodies().velocity[b];
    return p;
  };
  auto speedScale = [&] {
    double s = 0;
    for (std::size_t b = 0; b < sim.bodies().size(); ++b) s += sim.bodies().mass[b] * sim.bodies().velocity[b].norm();
    return s;
  };
  sim.step();
  const Vec3 p0 = momentum();
  const double scale = speedScale();
  std::vector<Vec3> last = sim.spheres().position;
  int wraps = 0, contactsSeen = 0, acrossSeen = 0;
  for (int block = 0; block < 50; ++block) {
    for (int s = 0; s < 100; ++s) sim.step();
    const auto& x = sim.spheres().position;
    const auto& r = sim.spheres().radius;
    for (std::size_t i = 0; i < x.size(); ++i)
      if ((x[i] - last[i]).cwiseAbs().maxCoeff() > kL / 2) ++wraps;  // came back through the other side
    last = x;
    // brute force over all pairs with the minimum image against the solver's touching contacts
    int brute = 0, across = 0;
    for (std::size_t i = 0; i < x.size(); ++i)
      for (std::size_t j = i + 1; j < x.size(); ++j) {
        Vec3 d = x[j] - x[i];
        const Vec3 raw = d;
        for (int a = 0; a < 3; ++a) d[a] = minimumImage(d[a], kL);
        if (d.norm() < r[i] + r[j]) {
          ++brute;
          if ((raw - d).norm() > 0) ++across;
        }
      }
    int solver = 0;
    sim.forEachPairContact([&](SphereIndex, SphereIndex, double, double) { ++solver; });
    ASSERT_EQ(solver, brute) << "after " << sim.stepCount() << " steps";
    contactsSeen += brute;
    acrossSeen += across;
    // pair forces are equal and opposite, across the boundary too
    ASSERT_LT((momentum() - p0).norm(), 1e-12 * scale) << "after " << sim.stepCount() << " steps";
  }
  EXPECT_GT(wraps, 20);
  EXPECT_GT(contactsSeen, 20);
  EXPECT_GT(acrossSeen, 0) << "no contact across the boundary was sampled";
}

TEST(Periodic, ClumpAndBondedPelletCrossTheBoundaryWhole) {
  SimulationConfig cfg;
  cfg.timeStep = 1e-5;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3(-0.05, -0.05, -0.05);
  cfg.domainMax = Vec3(0.05, 0.05, 0.05);
  cfg.periodic = {false, true, false};
  cfg.escape = SimulationConfig::EscapePolicy::Fail;
  Simulation sim(cfg);
  const MaterialId m = sim.materials().add({"pellet", 1200, 1e8, 0.3});
  sim.materials().setInteraction(m, m, {0.5, 0.4, 0.04});
  const auto spheres = makePelletModel("simple").variants[0].spheres;
  const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", spheres, 1200));
  const Quat q(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()));
  const Vec3 v(0.0, 2.0, 0.0);  // 0.2 s: four times around the 0.1 m period
  sim.addClump(t, Vec3(-0.02, 0.04, 0), q, m, v, Vec3(0, 3, 0));
  sim.addBondedPellet(t, Vec3(0.02, 0.045, 0), q, m, BondParams{}, v);
  const std::size_t n = sim.spheres().size();
  auto gaps = [&] {
    std::vector<double> g;
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = i + 1; j < n; ++j)
        if (sim.spheres().pellet[i] == sim.spheres().pellet[j])
          g.push_back((sim.spheres().position[i] - sim.spheres().position[j]).norm());
    return g;
  };
  sim.step();
  const std::vector<double> g0 = gaps();
  double yTravel = 0, lastY = sim.bodies().position[0].y();
  for (int s = 0; s < 20000; ++s) {
    sim.step();
    const double y = sim.bodies().position[0].y();
    yTravel += minimumImage(y - lastY, 0.1);
    lastY = y;
    if (s % 500 == 0) {
      const std::vector<double> g = gaps();  // spheres of one pellet are never split by the period
      for (std::size_t k = 0; k < g.size(); ++k) ASSERT_NEAR(g[k], g0[k], 1e-7) << "step " << s;
      for (std::size_t b = 0; b < sim.bodies().size(); ++b)
        ASSERT_LT(std::abs(sim.bodies().position[b].y()), 0.05 + 0.03) << "body " << b << " step " << s;
    }
  }
  EXPECT_NEAR(yTravel, 0.4, 1e-6);
  EXPECT_EQ(sim.brokenBonds(), 0u);
  for (std::size_t b = 0; b < sim.bodies().size(); ++b)
    EXPECT_NEAR((sim.bodies().velocity[b] - v).norm(), 0.0, 1e-6) << "body " << b;
  for (std::size_t k = 0; k < sim.bonds().size(); ++k) EXPECT_LT(std::abs(sim.bonds().normalForce[k]), 1e-6);
}

TEST(Periodic, TooNarrowDirectionIsRefused) {
  SimulationConfig cfg;
  cfg.domainMin = Vec3(0, 0, 0);
  cfg.domainMax = Vec3(0.02, 0.1, 0.1);  // 2 cells of 0.0125 m for 5 mm spheres
  cfg.periodic = {true, false, false};
  Simulation sim(cfg);
  const MaterialId m = addGlass(sim, {0.5, 0.4, 0.0});
  sim.addSphere(Vec3(0.01, 0.05, 0.05), 0.005, m);
  try {
    sim.step();
    FAIL() << "a 2-cell periodic direction was accepted";
  } catch (const SetupError& e) {
    EXPECT_NE(std::string(e.what()).find("periodic direction x"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("at least 3 cells"), std::string::npos) << e.what();
  }
}

TEST(Periodic, CheckpointedWorldGoesOnBitForBit) {
  SimulationConfig cfg;
  cfg.timeStep = 2e-6;
  cfg.domainMin = Vec3(0, 0, 0);
  cfg.domainMax = Vec3(0.05, 0.05, 0.2);
  cfg.periodic = {true, true, false};
  auto build = [&](Simulation& sim) {
    const MaterialId m = addGlass(sim, {0.5, 0.4, 0.05});
    TriangleMesh floor;  // spans the period with a margin
    floor.addQuad(Vec3(-0.02, -0.02, 0), Vec3(0.07, -0.02, 0), Vec3(0.07, 0.07, 0), Vec3(-0.02, 0.07, 0));
    sim.addWall("floor", floor, m);
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < 5; ++i)
      for (int j = 0; j < 5; ++j)
        for (int k = 0; k < 4; ++k)
          sim.addSphere(Vec3(0.01 * i + 0.005, 0.01 * j + 0.005, 0.006 + 0.011 * k), 0.004, m,
                        Vec3(3 * u(rng), 3 * u(rng), u(rng)));
  };
  Simulation a(cfg), b(cfg);
  build(a);
  build(b);
  for (int s = 0; s < 4000; ++s) a.step();
  StateWriter w;
  a.saveState(w);
  const std::string saved = w.take();
  for (int s = 0; s < 4000; ++s) a.step();
  StateReader r(saved);
  b.loadState(r);
  for (int s = 0; s < 4000; ++s) b.step();
  ASSERT_EQ(a.spheres().size(), b.spheres().size());
  for (std::size_t i = 0; i < a.spheres().size(); ++i) {
    ASSERT_EQ(a.spheres().position[i], b.spheres().position[i]) << "sphere " << i;
    ASSERT_EQ(a.spheres().velocity[i], b.spheres().velocity[i]) << "sphere " << i;
  }
}
