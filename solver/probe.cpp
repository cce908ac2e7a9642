#include "solver/probe.hpp"

#include "solver/contact/laws/linear_spring_dashpot/linear_spring_dashpot.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "solver/normal_impact.hpp"
#include "solver/number_text.hpp"
#include "solver/simulation.hpp"

namespace pelletdem::solver {

namespace {


std::string fieldName(const FieldNamer& name, std::string_view field) {
  return name ? name(field) : std::string(field);
}

// Throws "<field> must be <range>, got <v>" unless ok.
void require(bool ok, const FieldNamer& name, std::string_view field, const std::string& range,
             double v) {
  if (!ok) throw SetupError(fieldName(name, field) + " must be " + range + ", got " + numberText(v));
}

bool finite(double v) { return std::isfinite(v); }

/// E*, G* ... of the pair as the solver's own material table computes them.
ContactParams pairParams(const Material& a, const Material& b, const Interaction& in, NormalLaw law,
                         double linearStiffness = 0) {
  MaterialTable t;
  t.setNormalLaw(law, linearStiffness);
  const MaterialId ia = t.add(a), ib = t.add(b);
  t.setInteraction(ia, ia, in);
  t.setInteraction(ia, ib, in);
  t.setInteraction(ib, ib, in);
  t.finalize();
  return t.params(ia, ib);
}

double sphereMass(const ImpactSphere& s) {
  return s.material.density * 4.0 / 3.0 * std::numbers::pi * s.radius * s.radius * s.radius;
}

/// One triangle that covers the rectangle [lo, hi] of the plane z = 0 with a wide margin, so that
/// no edge of the wall comes near the probe (edges are tested elsewhere).
TriangleMesh coveringFloor(double xlo, double ylo, double xhi, double yhi) {
  const double l = 2.0 * ((xhi - xlo) + (yhi - ylo));
  TriangleMesh m;
  m.addTriangle(Vec3(xlo - l, ylo - l, 0), Vec3(xlo + 3 * l, ylo - l, 0),
                Vec3(xlo - l, ylo + 3 * l, 0));
  return m;
}

}  // namespace

HertzImpact hertzImpact(double normalStiffness, double effectiveRadius, double effectiveMass,
                        double vn) {
  HertzImpact h;
  const double es = normalStiffness, rs = effectiveRadius, ms = effectiveMass;
  h.maxOverlap = std::pow(15.0 * ms * vn * vn / (16.0 * es * std::sqrt(rs)), 0.4);
  h.maxNormalForce = 4.0 / 3.0 * es * std::sqrt(rs) * std::pow(h.maxOverlap, 1.5);
  h.contactDuration = 2.868 * std::pow(ms * ms / (rs * es * es * vn), 0.2);
  return h;
}

HertzImpact linearImpact(const ContactParams& pair, double effectiveMass, double vn) {
  HertzImpact h;
  h.maxOverlap = vn * std::sqrt(effectiveMass / pair.normalStiffness);
  h.maxNormalForce = pair.normalStiffness * h.maxOverlap;
  h.contactDuration = LinearSpringDashpot::contactTime(pair, effectiveMass);
  return h;
}

namespace {
// The impact's closed form under the pair's law: Hertz's, or the linear spring-dashpot's.
HertzImpact closedFormImpact(const ContactParams& p, NormalLaw law, double effectiveRadius, double effectiveMass,
                             double vn) {
  return law == NormalLaw::LinearSpringDashpot ? linearImpact(p, effectiveMass, vn)
                                               : hertzImpact(p.normalStiffness, effectiveRadius, effectiveMass, vn);
}
}  // namespace

ImpactRecord simulateImpact(const ImpactSetup& s) {
  const bool sphereTarget = s.b.has_value();
  validateMaterial(s.a.material, "impact sphere a");
  if (sphereTarget) validateMaterial(s.b->material, "impact sphere b");
  else validateMaterial(s.wall, "impact wall");
  validateInteraction(s.interaction, "impact interaction");
  if (!(s.a.radius > 0) || (sphereTarget && !(s.b->radius > 0)))
    throw SetupError("impact sphere radius must be > 0 m");
  if (!(s.timeStep >= 0) || !finite(s.timeStep)) throw SetupError("impact time step must be >= 0 s");

  ImpactRecord r;
  const bool linear = s.normalLaw == NormalLaw::LinearSpringDashpot;
  if (linear && !(s.linearStiffness > 0 && finite(s.linearStiffness)))
    throw SetupError("impact: linear_spring_dashpot needs a stiffness k_n > 0 N/m");
  const ContactParams p = pairParams(s.a.material, sphereTarget ? s.b->material : s.wall, s.interaction, s.normalLaw,
                                     s.linearStiffness);
  r.massA = sphereMass(s.a);
  r.massB = sphereTarget ? sphereMass(*s.b) : 0.0;
  const double ra = s.a.radius, rb = sphereTarget ? s.b->radius : 0.0;
  r.normalStiffness = p.normalStiffness;
  r.effectiveRadius = sphereTarget ? ra * rb / (ra + rb) : ra;
  r.effectiveMass = sphereTarget ? r.massA * r.massB / (r.massA + r.massB) : r.massA;
  const Vec3 vb0 = sphereTarget ? s.b->velocity : Vec3::Zero();
  const double vn = -(s.a.velocity - vb0).z();
  if (!(vn > 0))
    throw SetupError("impact: sphere a must approach its target along -z (relative normal speed " +
                     numberText(vn) + " m/s)");
  const HertzImpact h = closedFormImpact(p, s.normalLaw, r.effectiveRadius, r.effectiveMass, vn);
  const double dt = s.timeStep > 0 ? s.timeStep : h.contactDuration / 1000.0;
  r.timeStep = dt;

  // start a few steps before the touch; run at most 20 contact times (the damped contact's:
  // a heavily damped one lasts a few elastic ones)
  constexpr int kApproachSteps = 5;
  const double gap = vn * dt * kApproachSteps;
  // (the linear closed form is the damped contact's already)
  const double contactTime =
      linear ? h.contactDuration
             : h.contactDuration * std::max(1.0, scaleFreeImpact(p.dampingFactor, s.normalLaw).durationRatio);
  const double tMax = gap / vn + 20.0 * contactTime;
  const auto maxSteps = static_cast<std::uint64_t>(std::ceil(tMax / dt)) + 10;
  const double vmax = std::max(s.a.velocity.norm(), vb0.norm());
  const double travel = vmax * tMax;
  const double half = 4.0 * (ra + rb) + 2.0 * travel + 2.0 * ra;

  SimulationConfig cfg;
  cfg.timeStep = dt;
  cfg.gravity = Vec3::Zero();
  cfg.domainMin = Vec3::Constant(-half);
  cfg.domainMax = Vec3::Constant(half);
  cfg.threads = 1;
  Simulation sim(cfg);
  sim.materials().setNormalLaw(s.normalLaw, s.linearStiffness);
  const MaterialId ma = sim.materials().add(s.a.material);
  const MaterialId mo = sim.materials().add(sphereTarget ? s.b->material : s.wall);
  sim.materials().setInteraction(ma, ma, s.interaction);
  sim.materials().setInteraction(ma, mo, s.interaction);
  sim.materials().setInteraction(mo, mo, s.interaction);
  const Vec3 xa(0, 0, ra + rb + gap);
  const BodyIndex ba = sim.addSphere(xa, ra, ma, s.a.velocity, s.a.omega);
  BodyIndex bb = kInvalidIndex;
  if (sphereTarget) bb = sim.addSphere(Vec3::Zero(), rb, mo, s.b->velocity, s.b->omega);
  else sim.addWall("wall", coveringFloor(-half, -half, half, half), mo);

  bool started = false, ended = false;
  for (std::uint64_t k = 0; k < maxSteps; ++k) {
    sim.step();
    ++r.steps;
    double fn = 0, overlap = 0;
    int contacts = 0;
    if (sphereTarget) {
      sim.forEachPairContact([&](SphereIndex, SphereIndex, double f, double) {
        fn += f;
        ++contacts;
      });
      overlap = ra + rb - (sim.bodies().position[ba] - sim.bodies().position[bb]).norm();
    } else {
      contacts = sim.wallContactCount(0);
      for (int c = 0; c < contacts; ++c) fn += sim.wallContact(0, c).normalForce;
      overlap = ra - sim.bodies().position[ba].z();
    }
    r.maxContacts = std::max(r.maxContacts, contacts);
    r.maxOverlap = std::max(r.maxOverlap, overlap);
    if (fn > 0) {
      started = true;
      ++r.contactSteps;
      r.maxNormalForce = std::max(r.maxNormalForce, fn);
    }
    if (started && contacts == 0) {
      ended = true;  // apart: with no gravity the bodies now fly on unchanged
      break;
    }
  }
  if (!ended)
    throw SimulationError("impact: the contact had not ended after 20 contact times (" +
                          numberText(20.0 * contactTime) + " s)");
  r.contactDuration = static_cast<double>(r.contactSteps) * dt;
  r.velocityA = sim.bodies().velocity[ba];
  r.omegaA = sim.bodies().angularVelocity[ba];
  if (sphereTarget) {
    r.velocityB = sim.bodies().velocity[bb];
    r.omegaB = sim.bodies().angularVelocity[bb];
  }
  return r;
}

void validateImpactProbe(const ImpactProbeSpec& s, const FieldNamer& name) {
  require(s.radius > 0 && finite(s.radius), name, "radius", "> 0 m", s.radius);
  require(s.density > 0 && finite(s.density), name, "density", "> 0 kg/m^3", s.density);
  require(s.youngs > 0 && s.youngs < 1e20, name, "youngs", "in (0, 1e20) Pa", s.youngs);
  require(s.poisson > -1 && s.poisson < 0.5, name, "poisson", "in (-1, 0.5)", s.poisson);
  require(s.restitution > 0 && s.restitution <= 1, name, "restitution", "in (0, 1]",
          s.restitution);
  require(s.friction >= 0 && s.friction <= 10, name, "friction", "in [0, 10]", s.friction);
  require(s.rollingFriction >= 0 && s.rollingFriction <= 10, name, "rolling_friction",
          "in [0, 10]", s.rollingFriction);
  require(s.speed > 0 && finite(s.speed), name, "speed", "> 0 m/s", s.speed);
  require(s.angleDeg >= 0 && s.angleDeg < 90, name, "angle", "in [0, 90) deg from the normal",
          s.angleDeg);
  require(finite(s.spin), name, "spin", "a finite number of rad/s", s.spin);
  if (s.wallYoungs)
    require(*s.wallYoungs > 0 && *s.wallYoungs < 1e20, name, "wall_youngs", "in (0, 1e20) Pa",
            *s.wallYoungs);
  require(s.wallPoisson > -1 && s.wallPoisson < 0.5, name, "wall_poisson", "in (-1, 0.5)",
          s.wallPoisson);
  if (s.timeStep) require(*s.timeStep > 0 && finite(*s.timeStep), name, "dt", "> 0 s", *s.timeStep);
  if (s.normalLaw == NormalLaw::LinearSpringDashpot) {
    if (!s.normalStiffness)
      throw SetupError(fieldName(name, "normal_stiffness") + " is required with normal law linear_spring_dashpot (k_n, N/m, > 0)");
    require(*s.normalStiffness > 0 && *s.normalStiffness < 1e20, name, "normal_stiffness", "in (0, 1e20) N/m",
            *s.normalStiffness);
  } else if (s.normalStiffness) {
    throw SetupError(fieldName(name, "normal_stiffness") + " applies to normal law linear_spring_dashpot only");
  }
}

ImpactProbeResult runImpactProbe(const ImpactProbeSpec& s, const FieldNamer& name) {
  validateImpactProbe(s, name);
  const double theta = s.angleDeg * std::numbers::pi / 180.0;
  ImpactProbeResult out;
  out.incidentNormalSpeed = s.speed * std::cos(theta);
  out.incidentTangentialSpeed = s.speed * std::sin(theta);

  ImpactSetup setup;
  const Material sphere{"probe_sphere", s.density, s.youngs, s.poisson};
  setup.a = ImpactSphere{s.radius, sphere, Vec3(out.incidentTangentialSpeed, 0, -out.incidentNormalSpeed),
                         Vec3(0, s.spin, 0)};
  if (s.target == ImpactProbeSpec::Target::Sphere)
    setup.b = ImpactSphere{s.radius, sphere, Vec3::Zero(), Vec3::Zero()};
  setup.wall = Material{"probe_wall", 7800.0, s.wallYoungs.value_or(kRigidYoungs), s.wallPoisson};
  setup.interaction = Interaction{s.restitution, s.friction, s.rollingFriction};
  setup.normalLaw = s.normalLaw;
  setup.linearStiffness = s.normalStiffness.value_or(0.0);

  // the time step must resolve the contact (>= 20 steps) and keep the run short (<= 1e6 steps)
  const ContactParams p =
      pairParams(sphere, setup.b ? sphere : setup.wall, setup.interaction, s.normalLaw, setup.linearStiffness);
  const double m = sphereMass(setup.a);
  const double rs = setup.b ? s.radius / 2 : s.radius, ms = setup.b ? m / 2 : m;
  const HertzImpact h = closedFormImpact(p, s.normalLaw, rs, ms, out.incidentNormalSpeed);
  if (s.timeStep) {
    const double hi = h.contactDuration / 20.0, lo = h.contactDuration / 5e4;
    require(*s.timeStep <= hi && *s.timeStep >= lo, name, "dt",
            "in [" + numberText(lo) + ", " + numberText(hi) + "] s (1/50000 to 1/20 of the closed-form contact time " +
                numberText(h.contactDuration) + " s)",
            *s.timeStep);
    setup.timeStep = *s.timeStep;
  }
  out.record = simulateImpact(setup);
  out.hertz = closedFormImpact(p, s.normalLaw, out.record.effectiveRadius, out.record.effectiveMass,
                               out.incidentNormalSpeed);
  const ImpactRecord& r = out.record;
  const Vec3 rel = r.velocityA - r.velocityB;
  out.reboundNormalSpeed = rel.z();
  out.reboundTangentialSpeed = rel.x();
  out.reboundAngularSpeed = r.omegaA.y();
  // contact point of a at -R z (wall) / of b at +R z: v + w x arm, along x
  out.reboundContactTangentialSpeed =
      r.velocityA.x() - r.omegaA.y() * s.radius -
      (setup.b ? r.velocityB.x() + r.omegaB.y() * s.radius : 0.0);
  out.restitution = out.reboundNormalSpeed / out.incidentNormalSpeed;
  return out;
}

void validateRollProbe(const RollProbeSpec& s, const FieldNamer& name) {
  require(s.radius > 0 && finite(s.radius), name, "radius", "> 0 m", s.radius);
  require(s.density > 0 && finite(s.density), name, "density", "> 0 kg/m^3", s.density);
  require(s.youngs > 0 && s.youngs < 1e20, name, "youngs", "in (0, 1e20) Pa", s.youngs);
  require(s.poisson > -1 && s.poisson < 0.5, name, "poisson", "in (-1, 0.5)", s.poisson);
  require(s.rollingFriction > 0 && s.rollingFriction <= 10, name, "rolling_friction",
          "in (0, 10] (with 0 the sphere never stops)", s.rollingFriction);
  require(s.speed > 0 && finite(s.speed), name, "speed", "> 0 m/s", s.speed);
  require(s.friction >= 0 && s.friction <= 10, name, "friction", "in [0, 10]", s.friction);
  require(s.restitution > 0 && s.restitution <= 1, name, "restitution", "in (0, 1]",
          s.restitution);
  require(s.gravity > 0 && finite(s.gravity), name, "gravity", "> 0 m/s^2", s.gravity);
  if (s.wallYoungs)
    require(*s.wallYoungs > 0 && *s.wallYoungs < 1e20, name, "wall_youngs", "in (0, 1e20) Pa",
            *s.wallYoungs);
  require(s.wallPoisson > -1 && s.wallPoisson < 0.5, name, "wall_poisson", "in (-1, 0.5)",
          s.wallPoisson);
  if (s.timeStep) require(*s.timeStep > 0 && finite(*s.timeStep), name, "dt", "> 0 s", *s.timeStep);
}

RollProbeResult runRollProbe(const RollProbeSpec& s, const FieldNamer& name) {
  validateRollProbe(s, name);
  RollProbeResult out;
  const Material sphere{"probe_sphere", s.density, s.youngs, s.poisson};
  const Material wall{"probe_wall", 7800.0, s.wallYoungs.value_or(kRigidYoungs), s.wallPoisson};
  const Interaction in{s.restitution, s.friction, s.rollingFriction};
  const ContactParams p = pairParams(sphere, wall, in, NormalLaw::HertzTsuji);
  const double r = s.radius;
  const double m = s.density * 4.0 / 3.0 * std::numbers::pi * r * r * r;
  const double decel = 5.0 / 7.0 * s.rollingFriction * s.gravity;
  out.theoryTime = s.speed / decel;
  out.theoryDistance = s.speed * s.speed / (2.0 * decel);
  const double tr = rayleighTime(r, s.density, s.youngs, s.poisson);
  const double dt = s.timeStep.value_or(0.1 * tr);
  if (s.timeStep)
    require(*s.timeStep <= 0.4 * tr, name, "dt",
            "<= 40 % of the Rayleigh time (" + numberText(0.4 * tr) + " s)", *s.timeStep);
  out.timeStep = dt;
  const double tMax = 1.5 * out.theoryTime + 0.01;
  const double steps = std::ceil(tMax / dt);
  if (steps > 5e7)
    throw SetupError("probe roll would need " + numberText(steps) + " steps (> 5e7): raise " +
                     fieldName(name, "rolling_friction") + " or " + fieldName(name, "dt") +
                     ", or lower " + fieldName(name, "speed"));

  // resting overlap under the weight: no bounce at the start
  const double d0 = std::pow(3.0 * m * s.gravity / (4.0 * p.normalStiffness * std::sqrt(r)), 2.0 / 3.0);
  const double xhi = 1.5 * out.theoryDistance + 20 * r, lo = -20 * r, yz = 20 * r;
  SimulationConfig cfg;
  cfg.timeStep = dt;
  cfg.gravity = Vec3(0, 0, -s.gravity);
  cfg.domainMin = Vec3(lo, -yz, -yz);
  cfg.domainMax = Vec3(xhi, yz, yz);
  cfg.threads = 1;
  Simulation sim(cfg);
  const MaterialId ms = sim.materials().add(sphere);
  const MaterialId mw = sim.materials().add(wall);
  sim.materials().setInteraction(ms, ms, in);
  sim.materials().setInteraction(ms, mw, in);
  sim.materials().setInteraction(mw, mw, in);
  // rolling without slip: the contact point (at R - d/2 below the centre) is at rest
  const BodyIndex b = sim.addSphere(Vec3(0, 0, r - d0), r, ms, Vec3(s.speed, 0, 0),
                                    Vec3(0, s.speed / (r - 0.5 * d0), 0));
  sim.addWall("floor", coveringFloor(lo, -yz, xhi, yz), mw);

  double xPrev = 0, vPrev = s.speed, tPrev = 0;
  const auto maxSteps = static_cast<std::uint64_t>(steps);
  for (std::uint64_t k = 0; k < maxSteps; ++k) {
    sim.step();
    ++out.steps;
    const Vec3& v = sim.bodies().velocity[b];
    const double x = sim.bodies().position[b].x();
    const double lever = r - 0.5 * (r - sim.bodies().position[b].z());
    out.maxSlipSpeed = std::max(out.maxSlipSpeed,
                                std::abs(v.x() - sim.bodies().angularVelocity[b].y() * lever));
    if (v.x() <= 0) {
      // stopped within this step: interpolate the zero crossing of the speed
      const double f = vPrev / (vPrev - v.x());
      out.stoppingTime = tPrev + f * (sim.time() - tPrev);
      out.stoppingDistance = xPrev + f * (x - xPrev);
      return out;
    }
    xPrev = x;
    vPrev = v.x();
    tPrev = sim.time();
  }
  throw SimulationError("probe roll: the sphere was still rolling at " + numberText(vPrev) + " m/s after " +
                        numberText(tPrev) + " s (1.5 x the closed-form stopping time)");
}

}  // namespace pelletdem::solver
