// Local commands that link the solver directly: `probe impact`, `probe roll` and `pellets`
// (ARCHITECTURE.md, "CLI contract"). The physics set-up lives in solver/probe.hpp; this file
// only parses, validates (one-line errors naming the option) and prints.
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "client/commands.hpp"
#include "client/json.hpp"
#include "solver/clump_template.hpp"
#include "solver/materials.hpp"
#include "solver/pellet_models.hpp"
#include "solver/probe.hpp"

namespace pelletdem::client {

namespace {

namespace sv = pelletdem::solver;

/// Minimal JSON object writer (numbers with 12 significant digits, non-finite as null).
// A JSON object built key by key, in that order (JsonValue: strings escaped, numbers in their
// shortest exact form).
class JsonObject {
 public:
  JsonObject& num(const std::string& key, double v) { return value(key, jsonNumber(v)); }
  JsonObject& integer(const std::string& key, long long v) { return value(key, JsonValue(v)); }
  JsonObject& boolean(const std::string& key, bool v) { return value(key, jsonBool(v)); }
  JsonObject& str(const std::string& key, const std::string& v) { return value(key, jsonString(v)); }
  JsonObject& value(const std::string& key, JsonValue v) {
    j_[key] = std::move(v);
    return *this;
  }
  [[nodiscard]] const JsonValue& json() const { return j_; }
  [[nodiscard]] std::string text() const { return jsonText(j_, false); }

 private:
  JsonValue j_ = JsonValue::object();
};

/// "rolling_friction" -> "--rolling-friction": the solver's field names as this CLI spells them.
std::string optionName(std::string_view field) {
  std::string s = "--";
  for (char c : field) s += (c == '_') ? '-' : c;
  return s;
}

void requireGiven(const CLI::Option* opt, const std::string& what) {
  if (opt->count() == 0) throw CommandError(opt->get_name() + " is required (" + what + ")");
}

JsonValue vec3Json(const sv::Vec3& v) { return jsonList({jsonNumber(v.x()), jsonNumber(v.y()), jsonNumber(v.z())}); }

// ---------------------------------------------------------------- probe impact
struct ImpactArgs {
  sv::ImpactProbeSpec spec;
  std::string target = "wall", normalLaw = "hertz_tsuji";
  double wallYoungs = 0, dt = 0, normalStiffness = 0;
  CLI::Option *radius = nullptr, *density = nullptr, *youngs = nullptr, *poisson = nullptr,
              *restitution = nullptr, *friction = nullptr, *speed = nullptr,
              *wallYoungsOpt = nullptr, *dtOpt = nullptr, *stiffnessOpt = nullptr;
  bool json = false;
};

void runImpact(const ImpactArgs& a) {
  requireGiven(a.radius, "sphere radius, m, > 0");
  requireGiven(a.density, "sphere density, kg/m^3, > 0");
  requireGiven(a.youngs, "Young's modulus, Pa, > 0");
  requireGiven(a.poisson, "Poisson's ratio, in (-1, 0.5)");
  requireGiven(a.restitution, "coefficient of restitution, in (0, 1]");
  requireGiven(a.friction, "static friction coefficient, in [0, 10]");
  requireGiven(a.speed, "impact speed, m/s, > 0");
  sv::ImpactProbeSpec spec = a.spec;
  if (a.target == "wall") spec.target = sv::ImpactProbeSpec::Target::Wall;
  else if (a.target == "sphere") spec.target = sv::ImpactProbeSpec::Target::Sphere;
  else throw CommandError("--target must be wall or sphere, got '" + a.target + "'");
  if (a.wallYoungsOpt->count()) spec.wallYoungs = a.wallYoungs;
  if (a.dtOpt->count()) spec.timeStep = a.dt;
  if (a.stiffnessOpt->count()) spec.normalStiffness = a.normalStiffness;
  sv::ImpactProbeResult r;
  try {
    spec.normalLaw = sv::normalLawFromName(a.normalLaw, "--normal-law");
    r = sv::runImpactProbe(spec, optionName);
  } catch (const sv::SetupError& e) {
    throw CommandError(e.what());
  }
  JsonObject hertz;
  hertz.num("max_overlap", r.hertz.maxOverlap)
      .num("max_normal_force", r.hertz.maxNormalForce)
      .num("contact_duration", r.hertz.contactDuration);
  JsonObject o;
  o.str("target", a.target)
      .str("normal_law", sv::normalLawName(spec.normalLaw))
      .num("contact_duration", r.record.contactDuration)
      .num("max_overlap", r.record.maxOverlap)
      .num("max_normal_force", r.record.maxNormalForce)
      .num("incident_normal_speed", r.incidentNormalSpeed)
      .num("incident_tangential_speed", r.incidentTangentialSpeed)
      .num("incident_angular_speed", spec.spin)
      .num("rebound_normal_speed", r.reboundNormalSpeed)
      .num("rebound_tangential_speed", r.reboundTangentialSpeed)
      .num("rebound_angular_speed", r.reboundAngularSpeed)
      .num("rebound_contact_tangential_speed", r.reboundContactTangentialSpeed)
      .num("restitution", r.restitution)
      .num("tangential_restitution", r.incidentTangentialSpeed > 0
                                         ? r.reboundTangentialSpeed / r.incidentTangentialSpeed
                                         : std::nan(""))
      .num("effective_youngs", r.record.normalStiffness)
      .num("effective_radius", r.record.effectiveRadius)
      .num("effective_mass", r.record.effectiveMass)
      .num("time_step", r.record.timeStep)
      .integer("steps", static_cast<long long>(r.record.steps))
      .integer("contact_steps", static_cast<long long>(r.record.contactSteps))
      .value(spec.normalLaw == sv::NormalLaw::LinearSpringDashpot ? "linear_closed_form" : "hertz_elastic",
             hertz.json())
      .str("units", "SI; normal +z, incident tangent +x, spins about +y (positive: forward rolling)");
  std::cout << o.text() << "\n";
}

// ---------------------------------------------------------------- probe roll
struct RollArgs {
  sv::RollProbeSpec spec;
  double wallYoungs = 0, dt = 0;
  CLI::Option *radius = nullptr, *density = nullptr, *youngs = nullptr, *poisson = nullptr,
              *rolling = nullptr, *speed = nullptr, *wallYoungsOpt = nullptr, *dtOpt = nullptr;
  bool json = false;
};

void runRoll(const RollArgs& a) {
  requireGiven(a.radius, "sphere radius, m, > 0");
  requireGiven(a.density, "sphere density, kg/m^3, > 0");
  requireGiven(a.youngs, "Young's modulus, Pa, > 0");
  requireGiven(a.poisson, "Poisson's ratio, in (-1, 0.5)");
  requireGiven(a.rolling, "rolling friction coefficient, in (0, 10]");
  requireGiven(a.speed, "initial rolling speed, m/s, > 0");
  sv::RollProbeSpec spec = a.spec;
  if (a.wallYoungsOpt->count()) spec.wallYoungs = a.wallYoungs;
  if (a.dtOpt->count()) spec.timeStep = a.dt;
  sv::RollProbeResult r;
  try {
    r = sv::runRollProbe(spec, optionName);
  } catch (const sv::SetupError& e) {
    throw CommandError(e.what());
  }
  JsonObject o;
  o.num("stopping_distance", r.stoppingDistance)
      .num("stopping_time", r.stoppingTime)
      .num("theory_stopping_distance", r.theoryDistance)
      .num("theory_stopping_time", r.theoryTime)
      .num("max_slip_speed", r.maxSlipSpeed)
      .num("time_step", r.timeStep)
      .integer("steps", static_cast<long long>(r.steps))
      .str("units", "SI");
  std::cout << o.text() << "\n";
}

// ---------------------------------------------------------------- pellets
struct PelletsArgs {
  bool json = false;
  double density = 1389.0;
};

void runPellets(const PelletsArgs& a) {
  if (!(a.density > 0 && std::isfinite(a.density)))
    throw CommandError("--density must be > 0 kg/m^3, got " + jsonText(jsonNumber(a.density), false));
  std::vector<JsonValue> models;
  std::ostringstream text;
  text << "pellet models at " << a.density << " kg/m^3 (SI units; mass and inertia of the union of "
       << "the spheres)\n";
  char line[256];
  std::snprintf(line, sizeof line, "%-20s %-7s %9s %9s %8s %12s %12s  %s\n", "model", "bonded",
                "length_m", "fraction", "spheres", "mass_kg", "volume_m3",
                "principal_inertia_kg_m2");
  text << line;
  for (const auto& name : sv::pelletModelNames()) {
    const sv::PelletModel m = sv::makePelletModel(name);
    std::vector<JsonValue> variants;
    for (const auto& v : m.variants) {
      const sv::ClumpTemplate t = sv::ClumpTemplate::fromSpheres(name, v.spheres, a.density);
      JsonObject o;
      o.num("length", v.length)
          .num("mass_fraction", v.massFraction)
          .integer("spheres", static_cast<long long>(v.spheres.size()))
          .num("mass", t.mass)
          .num("volume", t.volume)
          .value("principal_inertia", vec3Json(t.principalInertia));
      variants.push_back(o.json());
      std::snprintf(line, sizeof line, "%-20s %-7s %9.4f %9.2f %8zu %12.5g %12.5g  %.4g %.4g %.4g\n",
                    name.c_str(), m.bonded ? "yes" : "no", v.length, v.massFraction,
                    v.spheres.size(), t.mass, t.volume, t.principalInertia.x(),
                    t.principalInertia.y(), t.principalInertia.z());
      text << line;
    }
    JsonObject mo;
    mo.str("name", name)
        .boolean("bonded", m.bonded)
        .num("diameter", m.diameter)
        .value("variants", jsonList(std::move(variants)));
    models.push_back(mo.json());
  }
  if (a.json) {
    JsonObject o;
    o.num("density", a.density).value("models", jsonList(std::move(models)));
    std::cout << o.text() << "\n";
  } else {
    std::cout << text.str();
  }
}

}  // namespace

void addLocalCommands(CLI::App& app) {
  // ---- probe
  CLI::App* probe = app.add_subcommand("probe", "One collision or one rolling sphere, as JSON (verification)");
  probe->require_subcommand(1);

  auto ia = std::make_shared<ImpactArgs>();
  CLI::App* impact = probe->add_subcommand(
      "impact",
      "A sphere hits a fixed flat wall (or an identical free sphere at rest, head-on) with no "
      "gravity; prints contact time, overlap, force and rebound as JSON");
  ia->radius = impact->add_option("--radius", ia->spec.radius, "sphere radius, m (> 0)");
  ia->density = impact->add_option("--density", ia->spec.density, "sphere density, kg/m^3 (> 0)");
  ia->youngs = impact->add_option("--youngs", ia->spec.youngs, "Young's modulus, Pa (> 0)");
  ia->poisson = impact->add_option("--poisson", ia->spec.poisson, "Poisson's ratio (-1, 0.5)");
  ia->restitution =
      impact->add_option("--restitution", ia->spec.restitution, "coefficient of restitution (0, 1]");
  ia->friction = impact->add_option("--friction", ia->spec.friction, "static friction mu_s [0, 10]");
  impact->add_option("--rolling-friction", ia->spec.rollingFriction,
                     "rolling friction mu_r [0, 10] (default 0)");
  ia->speed = impact->add_option("--speed", ia->spec.speed, "resultant approach speed, m/s (> 0)");
  impact->add_option("--angle", ia->spec.angleDeg,
                     "incident angle from the wall normal, deg [0, 90) (default 0)");
  impact->add_option("--spin", ia->spec.spin,
                     "initial angular velocity about n x t, rad/s (positive: forward rolling; default 0)");
  impact->add_option("--target", ia->target, "wall (default) or sphere");
  impact->add_option("--normal-law", ia->normalLaw,
                     "hertz_tsuji (default: EDEM's, no clamp), hertz_tsuji_clamped (Fn >= 0, damping solved for e) or "
                     "linear_spring_dashpot (with --normal-stiffness)");
  ia->stiffnessOpt = impact->add_option("--normal-stiffness", ia->normalStiffness,
                                        "k_n of linear_spring_dashpot, N/m (> 0; that law only)");
  ia->wallYoungsOpt =
      impact->add_option("--wall-youngs", ia->wallYoungs, "wall Young's modulus, Pa (default: rigid)");
  impact->add_option("--wall-poisson", ia->spec.wallPoisson, "wall Poisson's ratio (default 0.3)");
  ia->dtOpt = impact->add_option("--dt", ia->dt,
                                 "time step, s (default: 1/1000 of the Hertz contact time)");
  impact->add_flag("--json", ia->json, "JSON output (the only format)");
  impact->callback([ia] { runImpact(*ia); });

  auto ra = std::make_shared<RollArgs>();
  CLI::App* roll = probe->add_subcommand(
      "roll",
      "A sphere rolls without slip on a wall under gravity from --speed; prints stopping distance "
      "and time as JSON");
  ra->radius = roll->add_option("--radius", ra->spec.radius, "sphere radius, m (> 0)");
  ra->density = roll->add_option("--density", ra->spec.density, "sphere density, kg/m^3 (> 0)");
  ra->youngs = roll->add_option("--youngs", ra->spec.youngs, "Young's modulus, Pa (> 0)");
  ra->poisson = roll->add_option("--poisson", ra->spec.poisson, "Poisson's ratio (-1, 0.5)");
  ra->rolling = roll->add_option("--rolling-friction", ra->spec.rollingFriction,
                                 "rolling friction mu_r (0, 10]");
  ra->speed = roll->add_option("--speed", ra->spec.speed, "initial rolling speed, m/s (> 0)");
  roll->add_option("--friction", ra->spec.friction, "static friction mu_s [0, 10] (default 0.5)");
  roll->add_option("--restitution", ra->spec.restitution,
                   "coefficient of restitution (0, 1] (default 0.5)");
  roll->add_option("--gravity", ra->spec.gravity, "gravity, m/s^2 (> 0, default 9.81)");
  ra->wallYoungsOpt =
      roll->add_option("--wall-youngs", ra->wallYoungs, "wall Young's modulus, Pa (default: rigid)");
  roll->add_option("--wall-poisson", ra->spec.wallPoisson, "wall Poisson's ratio (default 0.3)");
  ra->dtOpt = roll->add_option("--dt", ra->dt, "time step, s (default: 10 % of the Rayleigh time)");
  roll->add_flag("--json", ra->json, "JSON output (the only format)");
  roll->callback([ra] { runRoll(*ra); });

  // ---- pellets
  auto pa = std::make_shared<PelletsArgs>();
  CLI::App* pellets = app.add_subcommand(
      "pellets", "The pellet models with mass, volume, spheres and principal inertia (SI units)");
  pellets->add_flag("--json", pa->json, "JSON output");
  pellets->add_option("--density", pa->density, "pellet density, kg/m^3 (default 1389)");
  pellets->callback([pa] { runPellets(*pa); });
}

}  // namespace pelletdem::client
