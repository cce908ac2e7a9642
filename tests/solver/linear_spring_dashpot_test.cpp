// linear_spring_dashpot (solver/contact/laws/linear_spring_dashpot/): its lane kernel against its
// scalar reference, to the bit on every code path, and a head-on impact of two spheres against
// the law's closed form: t_c = pi / sqrt(k_n/m* - (c/2m*)^2), e = exp(-c t_c / (2 m*)).
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <numbers>
#include <random>

#include "solver/contact/laws/linear_spring_dashpot/linear_spring_dashpot.hpp"
#include "solver/contact/pair_contact_batch.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {

bool same(double a, double b) { return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b); }

TEST(LinearSpringDashpot, LaneKernelMatchesTheScalarReferenceBitForBit) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Interaction in;
  in.restitution = 0.4;
  in.staticFriction = 0.3;
  in.rollingFriction = 0;
  for (const bool baseline : {false, true}) {
    const PairContactKernel kernel = pairContactKernel(NormalLaw::LinearSpringDashpot, baseline);
    PairContactBatch b{};
    constexpr int n = PairContactBatch::kLanes;
    Vec3 d[n], v[n], s[n];
    const ContactParams p = LinearSpringDashpot::params(2e5, in);
    for (int l = 0; l < n; ++l) {
      d[l] = Vec3(u(rng), u(rng), u(rng)).normalized() * 0.0095;  // radii 0.005: 0.5 mm overlap
      v[l] = Vec3(u(rng), u(rng), u(rng));
      // no history, a small one (sticking) and a large one (sliding)
      s[l] = l % 3 == 0 ? Vec3(Vec3::Zero()) : Vec3(Vec3(u(rng), u(rng), u(rng)) * (l % 3 == 1 ? 1e-6 : 1e-3));
      b.dx[l] = d[l].x(), b.dy[l] = d[l].y(), b.dz[l] = d[l].z();
      b.dist2[l] = d[l].squaredNorm();
      b.ri[l] = b.rj[l] = 0.005;
      b.vix[l] = v[l].x(), b.viy[l] = v[l].y(), b.viz[l] = v[l].z();
      b.sx[l] = s[l].x(), b.sy[l] = s[l].y(), b.sz[l] = s[l].z();
      b.effRadius[l] = 0.0025;
      b.effMass[l] = 1e-4;
      b.rollCapRate[l] = 1.0;
      putContactParams(b, l, p);
    }
    const double hdt = 1e-5;
    kernel(b, n, hdt);
    for (int l = 0; l < n; ++l) {
      const double dist = std::sqrt(d[l].squaredNorm());
      ContactKinematics k;
      k.normal = d[l] * (1.0 / dist);
      k.overlap = 0.01 - dist;
      k.relVelocity = v[l];
      k.relOmega = Vec3::Zero();
      k.effRadius = 0.0025;
      k.effMass = 1e-4;
      Vec3 spring = s[l];
      const ContactForce f = LinearSpringDashpot::evaluate(k, p, hdt, spring);
      EXPECT_TRUE(same(b.fn[l], f.normalMagnitude)) << "lane " << l << " baseline " << baseline;
      EXPECT_TRUE(same(b.ft2[l], f.tangentialSquared)) << "lane " << l;
      EXPECT_TRUE(same(b.ftx[l], f.tangentialForce.x()) && same(b.fty[l], f.tangentialForce.y()) &&
                  same(b.ftz[l], f.tangentialForce.z()))
          << "lane " << l;
      EXPECT_TRUE(same(b.sx[l], spring.x()) && same(b.sy[l], spring.y()) && same(b.sz[l], spring.z())) << "lane " << l;
      const Vec3 total = f.normalForce * k.normal + f.tangentialForce;
      EXPECT_TRUE(same(b.fx[l], total.x()) && same(b.fy[l], total.y()) && same(b.fz[l], total.z())) << "lane " << l;
    }
  }
}

TEST(LinearSpringDashpot, HeadOnImpactMatchesTheClosedForm) {
  const double kn = 2e4, e = 0.5, radius = 0.005, density = 1200, speed = 1.0;
  const double mass = density * 4.0 / 3.0 * std::numbers::pi * radius * radius * radius;
  const double mstar = mass / 2;
  const double c = LinearSpringDashpot::dampingFactor(e) * std::sqrt(kn * mstar);
  const double tc = std::numbers::pi / std::sqrt(kn / mstar - (c / (2 * mstar)) * (c / (2 * mstar)));
  ASSERT_NEAR(std::exp(-c * tc / (2 * mstar)), e, 1e-12);  // the dashpot is the restitution's

  SimulationConfig cfg;
  cfg.gravity = Vec3::Zero();
  cfg.timeStep = tc / 400;
  Simulation sim(cfg);
  Material m;
  m.name = "m";
  m.density = density;
  const MaterialId id = sim.materials().add(m);
  Interaction in;
  in.restitution = e;
  in.staticFriction = 0.3;
  in.rollingFriction = 0;
  sim.materials().setInteraction(id, id, in);
  sim.materials().setNormalLaw(NormalLaw::LinearSpringDashpot, kn);
  const double gap = 0.2 * speed * tc;  // closing in a fifth of a contact time
  sim.addSphere(Vec3(-radius - gap / 2, 0, 0), radius, id, Vec3(speed / 2, 0, 0));
  sim.addSphere(Vec3(radius + gap / 2, 0, 0), radius, id, Vec3(-speed / 2, 0, 0));
  std::uint64_t touching = 0;
  bool parted = false;
  for (int s = 0; s < 2000 && !parted; ++s) {
    sim.step();
    int now = 0;
    sim.forEachPairContact([&](SphereIndex, SphereIndex, double, double) { ++now; });
    if (now > 0) ++touching;
    else if (touching > 0) parted = true;
  }
  ASSERT_TRUE(parted);
  const double duration = static_cast<double>(touching) * cfg.timeStep;
  const double rebound = sim.bodies().velocity[1].x() - sim.bodies().velocity[0].x();
  EXPECT_NEAR(duration / tc, 1.0, 0.01) << "contact " << duration << " s, closed form " << tc << " s";
  EXPECT_NEAR(rebound / speed / e, 1.0, 0.01) << "restitution " << rebound / speed;
}

TEST(LinearSpringDashpot, NeedsAStiffness) {
  MaterialTable t;
  const MaterialId a = t.add(Material{});
  t.setInteraction(a, a, Interaction{});
  t.setNormalLaw(NormalLaw::LinearSpringDashpot);
  EXPECT_THROW(t.finalize(), SetupError);
  EXPECT_EQ(normalLawFromName("linear_spring_dashpot"), NormalLaw::LinearSpringDashpot);
  EXPECT_THROW(normalLawFromName("linear"), SetupError);
}

}  // namespace
