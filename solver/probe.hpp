#pragma once
/// Single-contact probes (verification, `pelletdem probe impact|roll`; ARCHITECTURE.md "CLI
/// contract"). Each probe builds a tiny world in a real `Simulation`, runs the ordinary step loop
/// and reads the result back from the solver's state: nothing here re-derives a contact law. The
/// closed forms below are only there to compare against (and to size the time step).
///
/// Frame of every probe: the contact normal is +z (wall z = 0, or the line of centres), the
/// incident tangential direction is +x, spins are about +y = n x t, so a positive spin is the
/// forward-rolling sense of a positive tangential velocity (rolling on the wall: v_x = w_y R).
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>

#include "solver/materials.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Young's modulus standing in for a rigid wall (Pa): its compliance is < 1e-20 of any real
/// pellet or steel, so E* and G* are the sphere's own.
inline constexpr double kRigidYoungs = 1e35;

/// One sphere of an impact: geometry, material and initial motion.
struct ImpactSphere {
  double radius = 0;                 ///< m
  Material material;                 ///< density, E, nu
  Vec3 velocity = Vec3::Zero();      ///< m/s
  Vec3 omega = Vec3::Zero();         ///< rad/s
};

/// A collision of sphere `a` with the flat wall z = 0 (no `b`) or with the free sphere `b`
/// (centre at the origin, `a` above it on +z). No gravity.
struct ImpactSetup {
  ImpactSphere a;
  std::optional<ImpactSphere> b;
  Material wall{"rigid_wall", 7800.0, kRigidYoungs, 0.3};  ///< used without `b`
  Interaction interaction{1.0, 0.0, 0.0};                  ///< a-b or a-wall
  NormalLaw normalLaw = NormalLaw::HertzTsuji;
  double linearStiffness = 0;  ///< N/m, k_n of NormalLaw::LinearSpringDashpot (> 0 with it)
  double timeStep = 0;  ///< s; 0: the closed-form contact time / 1000
};

/// What the solver did during the collision.
struct ImpactRecord {
  double timeStep = 0;         ///< s
  std::uint64_t steps = 0;     ///< steps run in all
  std::uint64_t contactSteps = 0;
  double contactDuration = 0;  ///< s, steps with a normal force (|Fn| > 0) x dt
  double maxOverlap = 0;       ///< m
  double maxNormalForce = 0;   ///< N
  int maxContacts = 0;         ///< most wall contacts (or pair contacts) seen at once
  Vec3 velocityA = Vec3::Zero(), omegaA = Vec3::Zero();  ///< after the collision
  Vec3 velocityB = Vec3::Zero(), omegaB = Vec3::Zero();
  double massA = 0, massB = 0;  ///< kg
  double normalStiffness = 0;   ///< E*, Pa (the solver's pair table)
  double effectiveRadius = 0;   ///< R*, m
  double effectiveMass = 0;     ///< m*, kg
};

/// Runs one collision until the bodies no longer touch (with no gravity they then fly apart
/// freely). Throws SetupError if the spheres do not approach along z, SimulationError if the
/// contact has not ended after 20 elastic contact times.
ImpactRecord simulateImpact(const ImpactSetup& setup);

/// Hertz closed forms of an elastic normal impact at relative approach speed `vn` (VERIFICATION.md).
struct HertzImpact {
  double maxOverlap = 0;       ///< m
  double maxNormalForce = 0;   ///< N
  double contactDuration = 0;  ///< s
};
HertzImpact hertzImpact(double normalStiffness, double effectiveRadius, double effectiveMass,
                        double vn);
/// The same for a linear spring-dashpot pair (its ContactParams): the undamped spring's overlap
/// and force at vn, and the damped closed-form contact time (LinearSpringDashpot::contactTime).
HertzImpact linearImpact(const ContactParams& pair, double effectiveMass, double vn);

/// `pelletdem probe impact` input.
struct ImpactProbeSpec {
  double radius = 0;           ///< m, > 0
  double density = 0;          ///< kg/m^3, > 0
  double youngs = 0;           ///< Pa, > 0
  double poisson = 0;          ///< (-1, 0.5)
  double restitution = 1;      ///< (0, 1]
  double friction = 0;         ///< mu_s, [0, 10]
  double rollingFriction = 0;  ///< mu_r, [0, 10]
  double speed = 0;            ///< m/s, > 0: resultant approach speed
  double angleDeg = 0;         ///< incident angle from the normal, [0, 90) deg
  double spin = 0;             ///< rad/s about n x t (positive: forward rolling)
  enum class Target { Wall, Sphere } target = Target::Wall;
  std::optional<double> wallYoungs;  ///< Pa; unset: rigid wall
  double wallPoisson = 0.3;          ///< (-1, 0.5)
  std::optional<double> timeStep;    ///< s; unset: the closed-form contact time / 1000
  NormalLaw normalLaw = NormalLaw::HertzTsuji;
  std::optional<double> normalStiffness;  ///< N/m: k_n, required with linear_spring_dashpot only
};

/// `pelletdem probe impact` output. For a sphere target the rebound speeds are relative
/// (impactor minus target), the spin is the impactor's.
struct ImpactProbeResult {
  ImpactRecord record;
  HertzImpact hertz;                     ///< closed forms at the incident normal speed (Hertz, or linear)
  double incidentNormalSpeed = 0;        ///< m/s (> 0, approaching)
  double incidentTangentialSpeed = 0;    ///< m/s, along +x
  double reboundNormalSpeed = 0;         ///< m/s (> 0, separating)
  double reboundTangentialSpeed = 0;     ///< m/s, centre velocity along +x
  double reboundAngularSpeed = 0;        ///< rad/s about +y
  double reboundContactTangentialSpeed = 0;  ///< m/s, contact point's velocity along +x
  double restitution = 0;                ///< rebound / incident normal speed
};

/// Renders a field name of the specs below for error messages (the CLI maps "rolling_friction"
/// to "--rolling-friction"); the default leaves it as it is.
using FieldNamer = std::function<std::string(std::string_view field)>;

/// Throws SetupError naming the first bad field and its allowed range, e.g.
/// "radius must be > 0 m, got -0.01".
void validateImpactProbe(const ImpactProbeSpec& spec, const FieldNamer& name = {});
ImpactProbeResult runImpactProbe(const ImpactProbeSpec& spec, const FieldNamer& name = {});

/// `pelletdem probe roll` input: a sphere rolling without slip on the wall z = 0 under gravity.
struct RollProbeSpec {
  double radius = 0;           ///< m, > 0
  double density = 0;          ///< kg/m^3, > 0
  double youngs = 0;           ///< Pa, > 0
  double poisson = 0;          ///< (-1, 0.5)
  double rollingFriction = 0;  ///< mu_r, (0, 10]
  double speed = 0;            ///< m/s, > 0, initial rolling speed
  double friction = 0.5;       ///< mu_s, [0, 10] (keeps the rolling free of slip)
  double restitution = 0.5;    ///< (0, 1] (damps the contact's vertical ringing)
  double gravity = 9.81;       ///< m/s^2, > 0
  std::optional<double> wallYoungs;  ///< Pa; unset: rigid wall
  double wallPoisson = 0.3;
  std::optional<double> timeStep;    ///< s; unset: 10 % of the Rayleigh time
};

struct RollProbeResult {
  double stoppingDistance = 0;  ///< m, centre travel until the rolling speed reached zero
  double stoppingTime = 0;      ///< s
  double theoryDistance = 0;    ///< m, v0^2 / (2 (5/7) mu_r g)
  double theoryTime = 0;        ///< s, v0 / ((5/7) mu_r g)
  double timeStep = 0;          ///< s
  std::uint64_t steps = 0;
  double maxSlipSpeed = 0;      ///< m/s, largest contact-point speed seen while rolling
};

void validateRollProbe(const RollProbeSpec& spec, const FieldNamer& name = {});
RollProbeResult runRollProbe(const RollProbeSpec& spec, const FieldNamer& name = {});

}  // namespace pelletdem::solver
