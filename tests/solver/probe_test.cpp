// Rolling friction and restitution through the probes of solver/probe.hpp (the same code as
// `pelletdem probe roll|impact`), and the probes' input validation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "solver/probe.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;

namespace {
// The paper's pellet sphere (R 6 mm, 1389 kg/m^3, E 1e8 Pa, nu 0.1, mu 0.4) hitting steel
// (E 7e10 Pa) or a pellet sphere.
ImpactProbeSpec paperPelletImpact(double restitution, double speed,
                                  ImpactProbeSpec::Target target = ImpactProbeSpec::Target::Wall) {
  ImpactProbeSpec s;
  s.radius = 0.006;
  s.density = 1389;
  s.youngs = 1e8;
  s.poisson = 0.1;
  s.restitution = restitution;
  s.friction = 0.4;
  s.target = target;
  s.wallYoungs = 7e10;
  s.speed = speed;
  return s;
}
}  // namespace

// Constant directional torque (PHYSICS.md section 3): a sphere rolling without slip on a plane
// stops after s = v0^2 / (2 (5/7) mu_r g), at t = v0 / ((5/7) mu_r g).
// Tolerance: 5 % (the spec); measured errors are printed.
TEST(Probe, RollingFrictionStoppingDistance) {
  struct Case {
    double radius, density, youngs, poisson, mu_r, speed;
  };
  for (const Case& c : {Case{0.006, 1389, 1e8, 0.1, 0.04, 0.3},     // paper pellet sphere
                        Case{0.005, 2500, 5e9, 0.25, 0.1, 0.5}}) {  // stiffer, rougher
    RollProbeSpec s;
    s.radius = c.radius;
    s.density = c.density;
    s.youngs = c.youngs;
    s.poisson = c.poisson;
    s.rollingFriction = c.mu_r;
    s.speed = c.speed;
    const RollProbeResult r = runRollProbe(s);
    const double s0 = c.speed * c.speed / (2 * 5.0 / 7.0 * c.mu_r * 9.81);
    const double t0 = c.speed / (5.0 / 7.0 * c.mu_r * 9.81);
    std::printf("[roll] mu_r %.2f v0 %.2f: s %.6f m (closed %.6f, err %.2e), t %.5f s (closed %.5f, "
                "err %.2e), max slip %.2g m/s, %llu steps\n",
                c.mu_r, c.speed, r.stoppingDistance, s0, std::abs(r.stoppingDistance - s0) / s0,
                r.stoppingTime, t0, std::abs(r.stoppingTime - t0) / t0, r.maxSlipSpeed,
                static_cast<unsigned long long>(r.steps));
    EXPECT_NEAR(r.stoppingDistance, s0, 0.05 * s0);
    EXPECT_NEAR(r.stoppingTime, t0, 0.05 * t0);
    EXPECT_NEAR(r.theoryDistance, s0, 1e-12 * s0);
  }
}

// The coefficient of restitution that the solver produces does not depend on the impact speed
// (the damping scales with sqrt(S_n m*)), for pellets on steel at the paper's e = 0.02 and at
// e = 0.5, pellet-wall and pellet-pellet, from 0.1 to 20 m/s. Tolerance: 0.2 % of the 1 m/s value.
TEST(Probe, RestitutionIndependentOfImpactSpeed) {
  for (auto target : {ImpactProbeSpec::Target::Wall, ImpactProbeSpec::Target::Sphere}) {
    for (double e : {0.02, 0.5}) {
      ImpactProbeSpec s = paperPelletImpact(e, 1.0, target);
      const double ref = runImpactProbe(s).restitution;
      for (double v : {0.1, 0.5, 5.0, 20.0}) {
        s.speed = v;
        const double m = runImpactProbe(s).restitution;
        std::printf("[restitution] target %s e_in %.2f v %5.1f m/s: e %.5f (1 m/s: %.5f)\n",
                    target == ImpactProbeSpec::Target::Wall ? "wall" : "sphere", e, v, m, ref);
        EXPECT_NEAR(m, ref, 2e-3 * ref) << "e " << e << " v " << v;
      }
    }
  }
}

// The restitution asked for is the one measured (PHYSICS.md section 2): the paper's pellet on
// steel and on a pellet, e = 0.02, 0.5, 0.9 at 0.5 and 15 m/s, under EDEM's law (no clamp) and
// the clamped one (damping solved at set-up), within 2 % of the input (the probe's time step:
// 1/1000 of the contact).
TEST(Probe, MeasuredRestitutionEqualsTheInputForBothNormalLaws) {
  for (NormalLaw law : {NormalLaw::HertzTsuji, NormalLaw::HertzTsujiClamped})
    for (auto target : {ImpactProbeSpec::Target::Wall, ImpactProbeSpec::Target::Sphere})
      for (double e : {0.02, 0.5, 0.9})
        for (double v : {0.5, 15.0}) {
          ImpactProbeSpec s = paperPelletImpact(e, v, target);
          s.normalLaw = law;
          const double m = runImpactProbe(s).restitution;
          std::printf("[restitution] %s %s e_in %.2f v %4.1f m/s: measured %.5f\n", normalLawName(law),
                      target == ImpactProbeSpec::Target::Wall ? "wall" : "sphere", e, v, m);
          EXPECT_NEAR(m / e, 1.0, 0.02) << normalLawName(law) << " e " << e << " v " << v;
        }
}

// The linear spring-dashpot through the probe (`probe impact --normal-law linear_spring_dashpot
// --normal-stiffness K`): the measured restitution and contact time are the closed form's
// (LinearSpringDashpot: t_c = pi / sqrt(k/m* - (c/2m*)^2), e the input) at any speed, within
// 1 % (e = 0.02: 3 %, the heavily damped rebound is the integrator's residual at t_c / 1000).
TEST(Probe, LinearSpringDashpotImpactMatchesItsClosedForm) {
  for (auto target : {ImpactProbeSpec::Target::Wall, ImpactProbeSpec::Target::Sphere})
    for (double e : {0.02, 0.5, 0.9})
      for (double v : {0.5, 15.0}) {
        ImpactProbeSpec s = paperPelletImpact(e, v, target);
        s.normalLaw = NormalLaw::LinearSpringDashpot;
        s.normalStiffness = 1e5;
        const ImpactProbeResult r = runImpactProbe(s);
        std::printf("[linear] %s e_in %.2f v %4.1f m/s: e %.5f, t_c %.6g s (closed form %.6g s)\n",
                    target == ImpactProbeSpec::Target::Wall ? "wall" : "sphere", e, v, r.restitution,
                    r.record.contactDuration, r.hertz.contactDuration);
        EXPECT_NEAR(r.restitution / e, 1.0, e < 0.1 ? 0.03 : 0.01) << "e " << e << " v " << v;
        EXPECT_NEAR(r.record.contactDuration / r.hertz.contactDuration, 1.0, 0.01) << "e " << e << " v " << v;
      }
  // the stiffness is the law's own field: required with it, refused without it
  ImpactProbeSpec s = paperPelletImpact(0.5, 3);
  s.normalLaw = NormalLaw::LinearSpringDashpot;
  EXPECT_THROW(runImpactProbe(s), SetupError);
  s.normalLaw = NormalLaw::HertzTsuji;
  s.normalStiffness = 1e5;
  EXPECT_THROW(runImpactProbe(s), SetupError);
}

// The time-step check's contact duration is the damped one the solver produces: a pellet
// sphere on steel at e = 0.02 and 3 m/s lasts what the probe measures (within 2 %), 2.2 times
// the elastic Hertz time; the paper's 1.73e-5 s resolves it in >= 20 steps (36), a step of 1/18
// of it does not and is warned about.
TEST(Probe, TimeStepCheckUsesTheDampedContactDuration) {
  const ImpactProbeResult probe = runImpactProbe(paperPelletImpact(0.02, 3.0));
  for (const double dt : {1.73e-5, probe.record.contactDuration / 18}) {
    SimulationConfig c;
    c.timeStep = dt;
    Simulation sim(c);
    const MaterialId pellet = sim.materials().add({"pellet", 1389, 1e8, 0.1});
    const MaterialId steel = sim.materials().add({"steel", 7800, 7e10, 0.3});
    const Interaction in{0.02, 0.4, 0.0};
    sim.materials().setInteraction(pellet, pellet, in);
    sim.materials().setInteraction(pellet, steel, in);
    sim.materials().setInteraction(steel, steel, in);
    TriangleMesh floor;
    floor.addQuad(Vec3(-1, -1, 0), Vec3(1, -1, 0), Vec3(1, 1, 0), Vec3(-1, 1, 0));
    sim.addWall("floor", floor, steel);
    sim.addSphere(Vec3(0, 0, 0.5), 0.006, pellet);
    const TimeStepReport r = sim.checkTimeStep(3.0);
    std::printf("[time step] dt %.3g s: contact %.4g s (probe %.4g s, elastic %.4g s), %.1f steps, %zu warnings\n", dt,
                r.hertzContactTime, probe.record.contactDuration, probe.hertz.contactDuration, r.stepsPerContact,
                r.warnings.size());
    EXPECT_NEAR(r.hertzContactTime / probe.record.contactDuration, 1.0, 0.02);
    EXPECT_GT(r.hertzContactTime / probe.hertz.contactDuration, 2.0);
    EXPECT_EQ(r.warnings.size(), (r.stepsPerContact < 20 ? 1u : 0u) + (r.dampingPerStep > kMaxDampingPerStep ? 1u : 0u));
    EXPECT_EQ(r.stepsPerContact < 20, dt > 1.73e-5);
  }
}

// Bad probe input fails with one line naming the field and its allowed range; nothing runs.
TEST(Probe, BadInputNamesTheFieldAndRange) {
  ImpactProbeSpec good;
  good.radius = 0.01;
  good.density = 2500;
  good.youngs = 1e9;
  good.poisson = 0.3;
  good.restitution = 0.5;
  good.friction = 0.3;
  good.speed = 1;
  EXPECT_NO_THROW(validateImpactProbe(good));
  struct Bad {
    void (*edit)(ImpactProbeSpec&);
    const char* expect;
  };
  const Bad bad[] = {
      {[](ImpactProbeSpec& s) { s.radius = -0.01; }, "radius must be > 0 m, got -0.01"},
      {[](ImpactProbeSpec& s) { s.density = 0; }, "density must be > 0 kg/m^3, got 0"},
      {[](ImpactProbeSpec& s) { s.youngs = -1; }, "youngs must be in (0, 1e20) Pa"},
      {[](ImpactProbeSpec& s) { s.poisson = 0.5; }, "poisson must be in (-1, 0.5), got 0.5"},
      {[](ImpactProbeSpec& s) { s.restitution = 1.2; }, "restitution must be in (0, 1], got 1.2"},
      {[](ImpactProbeSpec& s) { s.restitution = 0; }, "restitution must be in (0, 1], got 0"},
      {[](ImpactProbeSpec& s) { s.friction = -0.1; }, "friction must be in [0, 10]"},
      {[](ImpactProbeSpec& s) { s.speed = 0; }, "speed must be > 0 m/s, got 0"},
      {[](ImpactProbeSpec& s) { s.angleDeg = 90; }, "angle must be in [0, 90) deg"},
      {[](ImpactProbeSpec& s) { s.spin = NAN; }, "spin must be a finite number"},
      {[](ImpactProbeSpec& s) { s.wallPoisson = 0.7; }, "wall_poisson must be in (-1, 0.5)"},
      {[](ImpactProbeSpec& s) { s.timeStep = 1.0; }, "dt must be in ["},
  };
  for (const Bad& b : bad) {
    ImpactProbeSpec s = good;
    b.edit(s);
    try {
      runImpactProbe(s);
      ADD_FAILURE() << "no error for: " << b.expect;
    } catch (const SetupError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(b.expect), std::string::npos) << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
  }
  // the CLI's spelling of the field names
  ImpactProbeSpec s = good;
  s.rollingFriction = -1;
  try {
    validateImpactProbe(s, [](std::string_view f) {
      std::string o = "--";
      for (char c : f) o += c == '_' ? '-' : c;
      return o;
    });
    ADD_FAILURE() << "no error";
  } catch (const SetupError& e) {
    EXPECT_NE(std::string(e.what()).find("--rolling-friction must be in [0, 10], got -1"),
              std::string::npos)
        << e.what();
  }
  RollProbeSpec r;
  r.radius = 0.006;
  r.density = 1389;
  r.youngs = 1e8;
  r.poisson = 0.1;
  r.speed = 0.3;
  r.rollingFriction = 0;
  EXPECT_THROW(runRollProbe(r), SetupError);
}
