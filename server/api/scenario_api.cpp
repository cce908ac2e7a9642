#include "server/api/scenario_api.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <google/protobuf/util/json_util.h>
#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <map>
#include <mutex>
#include <regex>
#include <set>
#include <tuple>
#include <unordered_map>
#include <unordered_set>

#include "solver/clump_template.hpp"
#include "solver/walls/mesh.hpp"
#include "solver/pellet_models.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/tumbling_can.hpp"
#include "solver/scenarios/chutes.hpp"
#include "solver/scenarios/fidelity.hpp"

namespace pelletdem::server::api {

namespace sc = solver::scenarios;

ValidationError::ValidationError(const std::string& field, const std::string& message)
    : std::invalid_argument(field + " " + message), field_(field) {}

std::string printable(std::string_view text, std::size_t max) {
  std::string out;
  const std::size_t n = std::min(text.size(), max);
  out.reserve(n + 8);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<unsigned char>(text[k]);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\\') {
      out += "\\\\";
    } else if (c < 0x20 || c >= 0x7f) {
      out += fmt::format("\\x{:02x}", c);
    } else {
      out += static_cast<char>(c);
    }
  }
  if (text.size() > max) out += "...";
  return out;
}

std::string logSafe(std::string_view text, std::size_t max) {
  std::string out;
  const std::size_t n = std::min(text.size(), max);
  out.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    const auto c = static_cast<unsigned char>(text[k]);
    if (c < 0x20 || c == 0x7f)
      out += fmt::format("\\x{:02x}", c);
    else
      out += static_cast<char>(c);
  }
  if (text.size() > max) out += "...";
  return out;
}

namespace {

// ---------------------------------------------------------------------------------------------
// checks

std::string num(double v) { return fmt::format("{}", v); }

[[noreturn]] void fail(const std::string& field, const std::string& message) {
  throw ValidationError(field, message);
}

/// One end of an allowed interval.
struct Bound {
  double value;
  bool open;  ///< true: the value itself is excluded
};
constexpr Bound above(double v) { return {v, true}; }    // > v
constexpr Bound atLeast(double v) { return {v, false}; }  // >= v
constexpr Bound below(double v) { return {v, true}; }    // < v
constexpr Bound atMost(double v) { return {v, false}; }   // <= v

/// What a value that is neither 0 nor a normal double is told (NaN, infinities, subnormals:
/// a subnormal time step or rate passes `> 0` and gives a run that never progresses).
std::optional<std::string> notNormal(double v) {
  if (!std::isfinite(v)) return "must be a finite number, got " + num(v);
  if (std::fpclassify(v) == FP_SUBNORMAL)
    return "must be 0 or a normal number (at least 2.2250738585072014e-308 in magnitude), got " + num(v);
  return std::nullopt;
}

/// Checks lo (<|<=) v (<|<=) hi; the message names the bound that is violated. NaN, infinities
/// and subnormal numbers are refused whatever the bounds.
void check(const std::string& field, double v, std::optional<Bound> lo, std::optional<Bound> hi) {
  if (!std::isfinite(v)) fail(field, "must be a finite number, got " + num(v));
  const bool subnormal = std::fpclassify(v) == FP_SUBNORMAL;
  // the lower bound's own message where it refuses the value, else the general one
  if (subnormal && !(lo && (lo->open ? !(v > lo->value) : !(v >= lo->value)))) fail(field, *notNormal(v));
  if (lo && (lo->open ? !(v > lo->value) : !(v >= lo->value)))
    fail(field, fmt::format("must be {} {}, got {}", lo->open ? ">" : ">=", num(lo->value), num(v)));
  if (hi && (hi->open ? !(v < hi->value) : !(v <= hi->value)))
    fail(field, fmt::format("must be {} {}, got {}", hi->open ? "<" : "<=", num(hi->value), num(v)));
}

/// If `has`, checks `v` and stores it in `target`.
void take(bool has, const std::string& field, double v, std::optional<Bound> lo,
          std::optional<Bound> hi, double& target) {
  if (!has) return;
  check(field, v, lo, hi);
  target = v;
}

/// Every double of `m` (nested messages and repeated ones included) must be 0 or a normal
/// number: the safety net under the field checks, so that a field added later without its own
/// check still refuses NaN, infinities and subnormals. `path` is m's field path ("scenario").
void rejectNotNormal(const google::protobuf::Message& m, const std::string& path) {
  const auto* r = m.GetReflection();
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  r->ListFields(m, &fields);
  for (const auto* f : fields) {
    const std::string at = path + "." + f->name();
    using FD = google::protobuf::FieldDescriptor;
    if (f->is_repeated()) {
      const int n = r->FieldSize(m, f);
      for (int i = 0; i < n; ++i) {
        const std::string ai = at + "[" + std::to_string(i) + "]";
        if (f->cpp_type() == FD::CPPTYPE_MESSAGE) rejectNotNormal(r->GetRepeatedMessage(m, f, i), ai);
        if (f->cpp_type() == FD::CPPTYPE_DOUBLE)
          if (auto e = notNormal(r->GetRepeatedDouble(m, f, i))) fail(ai, *e);
        if (f->cpp_type() == FD::CPPTYPE_FLOAT)
          if (auto e = notNormal(r->GetRepeatedFloat(m, f, i))) fail(ai, *e);
      }
      continue;
    }
    if (f->cpp_type() == FD::CPPTYPE_MESSAGE) rejectNotNormal(r->GetMessage(m, f), at);
    if (f->cpp_type() == FD::CPPTYPE_DOUBLE)
      if (auto e = notNormal(r->GetDouble(m, f))) fail(at, *e);
    if (f->cpp_type() == FD::CPPTYPE_FLOAT)
      if (auto e = notNormal(r->GetFloat(m, f))) fail(at, *e);
  }
}

std::string joined(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n;
  return s;
}

bool validName(const std::string& n) {
  if (n.empty() || n.size() > 64) return false;
  return std::all_of(n.begin(), n.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

const std::vector<std::string>& chuteTypes() {
  // in the order of solver::scenarios::ChuteType
  static const std::vector<std::string> t = {"rockbox", "sloped", "hood", "hood_spoon", "tralix",
                                             "custom"};
  return t;
}

const std::vector<std::string>& kindNames() {
  static const std::vector<std::string> k = {"tumbling_can", "ledge_test", "lifting_can",
                                             "bulk_density", "chute"};
  return k;
}

bool hasMaterial(const sc::ScenarioSpec& s, const std::string& name) {
  return std::any_of(s.materials.begin(), s.materials.end(),
                     [&](const solver::Material& m) { return m.name == name; });
}

std::string materialNames(const sc::ScenarioSpec& s) {
  std::vector<std::string> n;
  for (const auto& m : s.materials) n.push_back(m.name);
  return joined(n);
}

void checkMaterialName(const sc::ScenarioSpec& s, const std::string& field, const std::string& name) {
  if (!hasMaterial(s, name))
    fail(field, "must name a material (" + materialNames(s) + "), got '" + printable(name) + "'");
}

bool samePair(const sc::InteractionSpec& i, const std::string& a, const std::string& b) {
  return (i.materialA == a && i.materialB == b) || (i.materialA == b && i.materialB == a);
}

std::vector<sc::InteractionSpec>::iterator findPair(sc::ScenarioSpec& s, const std::string& a,
                                                    const std::string& b) {
  return std::find_if(s.interactions.begin(), s.interactions.end(),
                      [&](const sc::InteractionSpec& i) { return samePair(i, a, b); });
}

/// A pair the scenario's contacts need must have an interaction.
void requirePair(sc::ScenarioSpec& s, const std::string& a, const std::string& b,
                 const std::string& because) {
  if (findPair(s, a, b) == s.interactions.end())
    fail("scenario.interactions", "has no " + a + "-" + b + " pair, needed by " + because);
}

// ---------------------------------------------------------------------------------------------
// pellets, custom meshes and the measured phase (for the checks and the cost estimate)

/// What a pellet model is made of, per variant (its templates at unit density: a volume in
/// m^3 is a mass in kg per kg/m^3); computed once per model (ClumpTemplate's union integration).
struct ModelInfo {
  std::vector<double> volume, fraction;
  std::vector<int> spheres;
  double boundingRadius = 0, maxSphereRadius = 0;
  bool bonded = false;
};

const ModelInfo& modelInfo(const std::string& name) {
  static std::mutex m;
  static std::map<std::string, ModelInfo> cache;
  std::lock_guard lock(m);
  auto it = cache.find(name);
  if (it != cache.end()) return it->second;
  const solver::PelletModel model = solver::makePelletModel(name);
  ModelInfo info;
  info.bonded = model.bonded;
  for (const auto& v : model.variants) {
    const solver::ClumpTemplate t = solver::ClumpTemplate::fromSpheres(model.name, v.spheres, 1.0);
    info.volume.push_back(t.volume);
    info.fraction.push_back(v.massFraction);
    info.spheres.push_back(static_cast<int>(v.spheres.size()));
    info.boundingRadius = std::max(info.boundingRadius, t.boundingRadius);
    for (const auto& sp : v.spheres) info.maxSphereRadius = std::max(info.maxSphereRadius, sp.radius);
  }
  return cache.emplace(name, std::move(info)).first->second;
}

double pelletDensity(const sc::ScenarioSpec& s) {
  for (const auto& m : s.materials)
    if (m.name == s.pelletMaterial) return m.density;
  return 0;
}

/// Pellets and spheres of a sample of `mass` kg planned as planSample plans it (per variant
/// floor(fraction x mass / pellet mass)).
std::pair<double, double> plannedSample(const sc::ScenarioSpec& s, double mass) {
  const ModelInfo& mi = modelInfo(s.pelletModel);
  const double density = pelletDensity(s);
  double pellets = 0, spheres = 0;
  for (std::size_t v = 0; v < mi.volume.size(); ++v) {
    const double n = std::floor(mi.fraction[v] * mass / (density * mi.volume[v]) + 1e-9);
    pellets += n;
    spheres += n * mi.spheres[v];
  }
  return {pellets, spheres};
}

/// Pellets and spheres of a stream carrying `mass` kg (the mean pellet by mass share).
std::pair<double, double> streamSample(const sc::ScenarioSpec& s, double mass) {
  const ModelInfo& mi = modelInfo(s.pelletModel);
  const double density = pelletDensity(s);
  double pellets = 0, spheres = 0;
  for (std::size_t v = 0; v < mi.volume.size(); ++v) {
    const double n = mi.fraction[v] * mass / (density * mi.volume[v]);
    pellets += n;
    spheres += n * mi.spheres[v];
  }
  return {pellets, spheres};
}

/// The tumbling can's fill lattice: room for the sample (runTumblingCan's slots, baffle included).
std::size_t canSlots(const sc::ScenarioSpec& s, std::size_t enough) {
  const sc::TumblingCanSpec& can = s.tumblingCan;
  const double rb = modelInfo(s.pelletModel).boundingRadius + 0.0005;
  const solver::Vec3 lo(-can.width / 2, -can.depth / 2, -can.height / 2), hi = -lo;
  // without the baffle: a count, no lattice (a large can has room for any allowed sample)
  double plain = 1;
  for (int d = 0; d < 3; ++d) {
    const double len = hi[d] - lo[d] - 2 * (rb + 0.0005);
    plain *= len < 0 ? 0 : std::floor(len / (2 * rb)) + 1;
  }
  if (plain >= 2.0 * static_cast<double>(enough)) return enough;
  const solver::TriangleMesh baffle =
      can.baffleLength > 0 && can.baffleWidth > 0 ? sc::tumblingCanBaffle(can) : solver::TriangleMesh{};
  return sc::latticeSlots(lo, hi, 2 * rb, rb + 0.0005, [&](const solver::Vec3& p) {
           for (const auto& t : baffle.triangles) {
             const auto cp = solver::closestPointOnTriangle(p, baffle.vertices[t[0]], baffle.vertices[t[1]],
                                                            baffle.vertices[t[2]], 0, 1, 2);
             if ((cp.point - p).norm() < rb) return true;
           }
           return false;
         }).size();
}

/// A pellet sample must hold a pellet, and the tumbling can must have room for it (the solver's
/// set-up checks, here so that a run that passes does not fail at its set-up).
void checkSampleMass(const sc::ScenarioSpec& s) {
  if (s.kind != sc::ScenarioKind::TumblingCan) return;
  const auto [pellets, spheres] = plannedSample(s, s.sampleMass);
  (void)spheres;
  if (pellets < 1) {
    const ModelInfo& mi = modelInfo(s.pelletModel);
    double least = 1e300;
    for (std::size_t v = 0; v < mi.volume.size(); ++v)
      least = std::min(least, pelletDensity(s) * mi.volume[v] / mi.fraction[v]);
    fail("scenario.sample_mass",
         fmt::format("must be >= {:.4g} kg (one {} pellet), got {}", least, s.pelletModel, num(s.sampleMass)));
  }
  const std::size_t need = static_cast<std::size_t>(pellets);
  const std::size_t room = canSlots(s, need);
  if (room < need)
    fail("scenario.sample_mass", fmt::format("gives {} pellets, which do not fit the tumbling can (room for {})",
                                             need, room));
}

/// A custom chute's mesh: an STL the solver can read, a closed surface, inside +-100 m, and a
/// set-up whose wall binning is bounded. Messages say nothing of the file's content.
void checkCustomMesh(const sc::ChuteSpec& t, const std::string& field) {
  solver::TriangleMesh m;
  try {
    m = solver::readStlFromString(t.customStlData, field);
  } catch (const solver::SetupError&) {
    fail(field, "does not hold a valid STL mesh (ASCII or binary, finite vertices in metres)");
  }
  if (!m.isClosed()) fail(field, "holds an STL mesh that is not a closed surface (every edge must be shared by two triangles)");
  for (const auto& v : m.vertices)
    if (!(v.cwiseAbs().maxCoeff() <= 100)) fail(field, "holds an STL mesh that reaches beyond 100 m of the head pulley");
}

/// The measured phase: its simulated seconds (per replicate for chutes) and the simulated
/// seconds between its samples (the calibration tests sample every 5 output intervals).
struct Phase {
  double seconds = 0;
  double sampleEvery = 0;
};

Phase measuredPhase(const sc::ScenarioSpec& s) {
  switch (s.kind) {
    case sc::ScenarioKind::TumblingCan: return {s.duration, s.outputInterval};
    case sc::ScenarioKind::Chute: return {s.chute.duration, s.outputInterval};
    case sc::ScenarioKind::LedgeTest: return {s.ledgeTest.flowTime, 5 * s.outputInterval};
    case sc::ScenarioKind::LiftingCan:
      return {s.liftingCan.liftHeight / s.liftingCan.liftSpeed + s.liftingCan.restTime, 5 * s.outputInterval};
    case sc::ScenarioKind::BulkDensity: return {2.0, 5 * s.outputInterval};
  }
  return {s.duration, s.outputInterval};
}

std::string gib(double bytes) {
  return bytes >= 1e9 ? fmt::format("{:.3g} GB", bytes / 1e9) : fmt::format("{:.3g} MB", bytes / 1e6);
}

/// The field that sizes the pellet count of the kind, and how (for the messages).
std::pair<std::string, std::string> sizingField(const sc::ScenarioSpec& s) {
  switch (s.kind) {
    case sc::ScenarioKind::TumblingCan: return {"scenario.sample_mass", "a sample of " + num(s.sampleMass) + " kg"};
    case sc::ScenarioKind::LedgeTest: return {"scenario.ledge_test.fill_height", "the box filled to " + num(s.ledgeTest.fillHeight) + " m"};
    case sc::ScenarioKind::LiftingCan: return {"scenario.lifting_can.fill_height", "the can filled to " + num(s.liftingCan.fillHeight) + " m"};
    case sc::ScenarioKind::BulkDensity:
      return {"scenario.bulk_density.overfill", fmt::format("a pour of {} x {} kg/m^3 into {} x {} m", num(s.bulkDensity.overfill),
                                                            num(s.bulkDensity.expectedBulkDensity), num(s.bulkDensity.diameter),
                                                            num(s.bulkDensity.height))};
    case sc::ScenarioKind::Chute: return {"scenario.chute.mass_flow_rate", num(s.chute.massFlowRate) + " t/h"};
  }
  return {"scenario", ""};
}

/// Refuses what passes a limit, naming the field that drives the cost.
void admit(const sc::ScenarioSpec& s, const CostEstimate& c, const AdmissionLimits& limits) {
  const Phase ph = measuredPhase(s);
  if (c.samples > limits.maxSamples)
    throw CostLimitError("scenario.output_interval",
                         fmt::format("gives {:.4g} samples ({} s measured{} every {} s); at most {:.4g} are allowed (--max-samples)",
                                     c.samples, num(ph.seconds),
                                     s.kind == sc::ScenarioKind::Chute && s.chute.replicates > 1
                                         ? fmt::format(" x {} replicates", s.chute.replicates) : std::string(),
                                     num(ph.sampleEvery), limits.maxSamples));
  if (c.steps > limits.maxSteps)
    throw CostLimitError("scenario.time_step",
                         fmt::format("gives {:.4g} steps ({:.4g} s simulated at {} s); at most {:.4g} are allowed (--max-steps)",
                                     c.steps, c.simulatedSeconds, num(s.timeStep), limits.maxSteps));
  const auto [field, how] = sizingField(s);
  if (c.spheres > limits.maxSpheres)
    throw CostLimitError(field, fmt::format("gives about {:.4g} spheres at once ({:.4g} {} pellets from {}); at most {:.4g} "
                                            "are allowed (--max-spheres)",
                                            c.spheres, c.pellets, s.pelletModel, how, limits.maxSpheres));
  if (c.wallBinTests > kMaxWallBinTests)
    throw CostLimitError("scenario.chute.custom_stl_path",
                         fmt::format("holds triangles whose set-up binning tests {:.3g} cells; at most {:.3g} are allowed "
                                     "(split large triangles)",
                                     c.wallBinTests, kMaxWallBinTests));
  if (c.memoryBytes > limits.maxRunMemory) {
    // the field of the largest part of the estimate
    const double world = c.spheres * 1000, series = c.samples * 6 * sizeof(solver::ForceSample);
    const std::string driver = series > world ? "scenario.output_interval" : field;
    throw CostLimitError(driver, fmt::format("gives a run of about {} ({:.4g} spheres, {:.4g} samples{}); at most {} are "
                                             "allowed (--max-run-memory)",
                                             gib(c.memoryBytes), c.spheres, c.samples,
                                             s.snapshotInterval > 0 ? ", snapshots" : "", gib(limits.maxRunMemory)));
  }
}

// ---------------------------------------------------------------------------------------------
// the kinds

void checkTumblingCan(const v1::TumblingCan& c, sc::TumblingCanSpec& t, sc::ScenarioSpec& s) {
  const std::string f = "scenario.tumbling_can.";
  take(c.has_width(), f + "width", c.width(), above(0.05), atMost(2.0), t.width);
  take(c.has_height(), f + "height", c.height(), above(0.05), atMost(2.0), t.height);
  take(c.has_depth(), f + "depth", c.depth(), above(0.03), atMost(1.0), t.depth);
  take(c.has_rpm(), f + "rpm", c.rpm(), above(0), atMost(600), t.rpm);
  take(c.has_baffle_length(), f + "baffle_length", c.baffle_length(), atLeast(0),
          atMost(std::hypot(t.width, t.height)), t.baffleLength);
  take(c.has_baffle_width(), f + "baffle_width", c.baffle_width(), atLeast(0), atMost(1.0), t.baffleWidth);
  if (!(t.baffleWidth < t.depth))
    fail(f + "baffle_width", fmt::format("must be < depth ({}), got {}", num(t.depth), num(t.baffleWidth)));
  if (c.has_wall_material()) {
    checkMaterialName(s, f + "wall_material", c.wall_material());
    t.wallMaterial = c.wall_material();
  }
  requirePair(s, s.pelletMaterial, t.wallMaterial, f + "wall_material");
}

/// A wall material named (or defaulted) by a kind must exist and meet the pellets in a pair.
void checkWallMaterial(sc::ScenarioSpec& s, const std::string& field, bool has,
                       const std::string& given, std::string& target) {
  if (has) {
    checkMaterialName(s, field, given);
    target = given;
  }
  if (!hasMaterial(s, target))
    fail(field, "must name a material (" + materialNames(s) + "); the default '" + target +
                    "' is not defined");
  requirePair(s, s.pelletMaterial, target, field);
}

void checkLedgeTest(const v1::LedgeTest& l, sc::LedgeTestSpec& t, sc::ScenarioSpec& s) {
  const std::string f = "scenario.ledge_test.";
  // (the ranges of the solver's own set-up checks, runLedgeTest)
  take(l.has_width(), f + "width", l.width(), above(0.05), atMost(2), t.width);
  take(l.has_depth(), f + "depth", l.depth(), above(0.03), atMost(2), t.depth);
  take(l.has_height(), f + "height", l.height(), above(0.05), atMost(2), t.height);
  take(l.has_door_height(), f + "door_height", l.door_height(), above(0), atMost(t.height),
       t.doorHeight);
  take(l.has_fill_height(), f + "fill_height", l.fill_height(), above(0.02), below(t.doorHeight),
       t.fillHeight);
  take(l.has_door_speed(), f + "door_speed", l.door_speed(), atLeast(0.01), atMost(100), t.doorSpeed);
  take(l.has_flow_time(), f + "flow_time", l.flow_time(), above(0), atMost(60), t.flowTime);
  if (!(t.doorHeight <= t.height))
    fail(f + "door_height", fmt::format("must be <= height ({}), got {}", num(t.height), num(t.doorHeight)));
  if (!(t.fillHeight < t.doorHeight))
    fail(f + "fill_height",
         fmt::format("must be < door_height ({}), got {}", num(t.doorHeight), num(t.fillHeight)));
  checkWallMaterial(s, f + "wood_material", l.has_wood_material(), l.wood_material(), t.woodMaterial);
  checkWallMaterial(s, f + "acrylic_material", l.has_acrylic_material(), l.acrylic_material(),
                    t.acrylicMaterial);
}

void checkLiftingCan(const v1::LiftingCan& l, sc::LiftingCanSpec& t, sc::ScenarioSpec& s) {
  const std::string f = "scenario.lifting_can.";
  // (the ranges of the solver's own set-up checks, runLiftingCan)
  take(l.has_diameter(), f + "diameter", l.diameter(), above(0.05), atMost(2), t.diameter);
  take(l.has_height(), f + "height", l.height(), above(0.05), atMost(2), t.height);
  take(l.has_fill_height(), f + "fill_height", l.fill_height(), above(0.02), below(t.height),
       t.fillHeight);
  take(l.has_lift_speed(), f + "lift_speed", l.lift_speed(), atLeast(1e-3), atMost(10), t.liftSpeed);
  take(l.has_lift_height(), f + "lift_height", l.lift_height(), above(0), atMost(5), t.liftHeight);
  take(l.has_rest_time(), f + "rest_time", l.rest_time(), atLeast(0), atMost(60), t.restTime);
  take(l.has_base_size(), f + "base_size", l.base_size(), above(t.diameter), atMost(10), t.baseSize);
  if (l.has_directions()) {
    check(f + "directions", l.directions(), atLeast(1), atMost(36));
    t.directions = static_cast<int>(l.directions());
  }
  if (!(t.fillHeight < t.height))
    fail(f + "fill_height", fmt::format("must be < height ({}), got {}", num(t.height), num(t.fillHeight)));
  if (!(t.liftHeight >= t.fillHeight + 0.01))  // else pellets stay in the can
    fail(f + "lift_height", fmt::format("must be >= fill_height + 0.01 m ({}), got {}", num(t.fillHeight + 0.01),
                                        num(t.liftHeight)));
  if (!(t.baseSize > t.diameter))
    fail(f + "base_size", fmt::format("must be > diameter ({}), got {}", num(t.diameter), num(t.baseSize)));
  checkWallMaterial(s, f + "can_material", l.has_can_material(), l.can_material(), t.canMaterial);
  checkWallMaterial(s, f + "base_material", l.has_base_material(), l.base_material(), t.baseMaterial);
}

void checkBulkDensity(const v1::BulkDensity& b, sc::BulkDensitySpec& t, sc::ScenarioSpec& s) {
  const std::string f = "scenario.bulk_density.";
  // (the ranges of the solver's own set-up checks, runBulkDensity)
  take(b.has_diameter(), f + "diameter", b.diameter(), above(0.05), atMost(2), t.diameter);
  take(b.has_height(), f + "height", b.height(), above(0.05), atMost(2), t.height);
  take(b.has_overfill(), f + "overfill", b.overfill(), atLeast(1), atMost(3), t.overfill);
  take(b.has_expected_bulk_density(), f + "expected_bulk_density", b.expected_bulk_density(),
       above(50), below(2000), t.expectedBulkDensity);
  checkWallMaterial(s, f + "container_material", b.has_container_material(),
                    b.container_material(), t.containerMaterial);
}

void checkChute(const v1::Chute& c, sc::ChuteSpec& t, sc::ScenarioSpec& s, const AdmissionLimits& limits) {
  const std::string f = "scenario.chute.";
  const auto& types = chuteTypes();
  const auto it = std::find(types.begin(), types.end(), c.type());
  if (it == types.end())
    fail(f + "type", "must be one of " + joined(types) + "; got '" + printable(c.type()) + "'");
  t.type = static_cast<sc::ChuteType>(it - types.begin());
  if (t.type == sc::ChuteType::Tralix) t.dropHeight = 11.2;  // the paper's Tralix drop (as the presets)
  take(c.has_belt_speed(), f + "belt_speed", c.belt_speed(), atLeast(0.1), atMost(20), t.beltSpeed);
  take(c.has_drop_height(), f + "drop_height", c.drop_height(), atLeast(0.5), atMost(30), t.dropHeight);
  take(c.has_mass_flow_rate(), f + "mass_flow_rate", c.mass_flow_rate(), above(0), atMost(20000),
       t.massFlowRate);
  take(c.has_belt_width(), f + "belt_width", c.belt_width(), atLeast(0.05), atMost(3), t.beltWidth);
  take(c.has_feed_length(), f + "feed_length", c.feed_length(), atLeast(0.5), atMost(50), t.feedLength);
  take(c.has_receiving_length(), f + "receiving_length", c.receiving_length(), atLeast(1), atMost(100),
       t.receivingLength);
  take(c.has_pulley_radius(), f + "pulley_radius", c.pulley_radius(), atLeast(0.01), atMost(2), t.pulleyRadius);
  take(c.has_duration(), f + "duration", c.duration(), above(0), atMost(600), t.duration);
  take(c.has_steady_start(), f + "steady_start", c.steady_start(), atLeast(0), below(t.duration),
       t.steadyStart);
  if (c.has_replicates()) {
    check(f + "replicates", c.replicates(), atLeast(1), atMost(10));
    t.replicates = static_cast<int>(c.replicates());
  }
  if (c.has_periodic_sides()) t.periodicSides = c.periodic_sides();
  if (t.periodicSides && !sc::chuteRepeatsAcrossBelt(t.type))
    fail(f + "periodic_sides", std::string("must be false for type ") + sc::chuteTypeName(t.type) +
                                   ": only rockbox, sloped, hood and hood_spoon repeat across the belt");
  // a stream, not a trickle: the feeder's first batch (0.3 m of belt) must hold a pellet, else
  // the world starts empty (and a rate of 1e-320 t/h never feeds at all)
  {
    const ModelInfo& mi = modelInfo(s.pelletModel);
    const double density = pelletDensity(s);
    double heaviest = 0;
    for (double v : mi.volume) heaviest = std::max(heaviest, density * v);
    const double interval =
        sc::feederLattice(t, mi.boundingRadius, sc::lyingThickness(solver::makePelletModel(s.pelletModel)))
            .interval;  // s of belt per batch
    const double least = heaviest / interval * 3.6;  // t/h
    if (!(t.massFlowRate >= least))
      fail(f + "mass_flow_rate",
           fmt::format("must be >= {:.4g} t/h (one {} pellet per {:.3g} s batch of the feeder at belt_speed {} m/s), "
                       "got {}",
                       least, s.pelletModel, interval, num(t.beltSpeed), num(t.massFlowRate)));
  }
  if (t.type == sc::ChuteType::Custom) {
    const std::string& p = c.custom_stl_path();
    t.customStlPath = p;
    t.customStlData = readStlFile(p, limits.stlDir, f + "custom_stl_path");
    checkCustomMesh(t, f + "custom_stl_path");
  } else if (c.has_custom_stl_path()) {
    fail(f + "custom_stl_path", "applies to type custom only");
  }
  checkWallMaterial(s, f + "wall_material", c.has_wall_material(), c.wall_material(), t.wallMaterial);
  checkWallMaterial(s, f + "belt_material", c.has_belt_material(), c.belt_material(), t.beltMaterial);
  // the feeder's batches must land and settle before the head pulley (t is s.chute)
  if (const auto problem = sc::sliceWidthProblem(s)) fail(f + "belt_width", *problem);
  if (const auto problem = sc::feedLengthProblem(s)) fail(f + "feed_length", *problem);
}

// ---------------------------------------------------------------------------------------------
// spec -> complete proto

v1::Scenario completeFrom(const sc::ScenarioSpec& s, const v1::Scenario& in) {
  v1::Scenario c;
  c.set_name(s.name);
  c.set_pellet_model(s.pelletModel);
  c.set_pellet_material(s.pelletMaterial);
  c.set_normal_law(solver::normalLawName(s.normalLaw));
  if (s.normalStiffness > 0) c.set_normal_stiffness(s.normalStiffness);
  for (const auto& m : s.materials) {
    auto* pm = c.add_materials();
    pm->set_name(m.name);
    pm->set_density(m.density);
    pm->set_youngs_modulus(m.youngsModulus);
    pm->set_poisson_ratio(m.poissonRatio);
  }
  for (const auto& i : s.interactions) {
    auto* pi = c.add_interactions();
    pi->set_material_a(i.materialA);
    pi->set_material_b(i.materialB);
    pi->set_restitution(i.interaction.restitution);
    pi->set_static_friction(i.interaction.staticFriction);
    pi->set_rolling_friction(i.interaction.rollingFriction);
  }
  auto* b = c.mutable_bond();
  b->set_radius(s.bond.radius);
  b->set_normal_stiffness(s.bond.normalStiffness);
  b->set_shear_stiffness(s.bond.shearStiffness);
  b->set_critical_normal_stress(s.bond.criticalNormalStress);
  b->set_critical_shear_stress(s.bond.criticalShearStress);
  c.set_sample_mass(s.sampleMass);
  c.set_time_step(s.timeStep);
  c.set_duration(s.duration);
  c.set_output_interval(s.outputInterval);
  if (s.snapshotInterval > 0) c.set_snapshot_interval(s.snapshotInterval);
  c.set_settle_time(s.settleTime);
  if (s.steadyStart >= 0) c.set_steady_start(s.steadyStart);
  c.set_seed(s.seed);
  if (in.has_threads()) c.set_threads(in.threads());
  if (in.has_fidelity()) c.set_fidelity(in.fidelity());
  if (in.has_max_run_seconds()) c.set_max_run_seconds(in.max_run_seconds());
  // friction_from is resolved before this (its values are in the interactions): the complete
  // scenario does not repeat it, so that it can be submitted again as it is
  if (s.regionOfInterest) {
    auto* r = c.mutable_region_of_interest();
    r->mutable_min()->set_x(s.regionOfInterest->min.x());
    r->mutable_min()->set_y(s.regionOfInterest->min.y());
    r->mutable_min()->set_z(s.regionOfInterest->min.z());
    r->mutable_max()->set_x(s.regionOfInterest->max.x());
    r->mutable_max()->set_y(s.regionOfInterest->max.y());
    r->mutable_max()->set_z(s.regionOfInterest->max.z());
  }
  switch (in.setup_case()) {
    case v1::Scenario::kTumblingCan: {
      auto* t = c.mutable_tumbling_can();
      t->set_width(s.tumblingCan.width);
      t->set_height(s.tumblingCan.height);
      t->set_depth(s.tumblingCan.depth);
      t->set_baffle_length(s.tumblingCan.baffleLength);
      t->set_baffle_width(s.tumblingCan.baffleWidth);
      t->set_rpm(s.tumblingCan.rpm);
      t->set_wall_material(s.tumblingCan.wallMaterial);
      break;
    }
    case v1::Scenario::kLedgeTest: {
      const sc::LedgeTestSpec& l = s.ledgeTest;
      auto* t = c.mutable_ledge_test();
      t->set_width(l.width);
      t->set_depth(l.depth);
      t->set_height(l.height);
      t->set_door_height(l.doorHeight);
      t->set_fill_height(l.fillHeight);
      t->set_door_speed(l.doorSpeed);
      t->set_flow_time(l.flowTime);
      t->set_wood_material(l.woodMaterial);
      t->set_acrylic_material(l.acrylicMaterial);
      break;
    }
    case v1::Scenario::kLiftingCan: {
      const sc::LiftingCanSpec& l = s.liftingCan;
      auto* t = c.mutable_lifting_can();
      t->set_diameter(l.diameter);
      t->set_height(l.height);
      t->set_fill_height(l.fillHeight);
      t->set_lift_speed(l.liftSpeed);
      t->set_lift_height(l.liftHeight);
      t->set_rest_time(l.restTime);
      t->set_base_size(l.baseSize);
      t->set_directions(static_cast<std::uint32_t>(l.directions));
      t->set_can_material(l.canMaterial);
      t->set_base_material(l.baseMaterial);
      break;
    }
    case v1::Scenario::kBulkDensity: {
      const sc::BulkDensitySpec& b = s.bulkDensity;
      auto* t = c.mutable_bulk_density();
      t->set_diameter(b.diameter);
      t->set_height(b.height);
      t->set_overfill(b.overfill);
      t->set_expected_bulk_density(b.expectedBulkDensity);
      t->set_container_material(b.containerMaterial);
      break;
    }
    case v1::Scenario::kChute: {
      const sc::ChuteSpec& h = s.chute;
      auto* t = c.mutable_chute();
      t->set_type(sc::chuteTypeName(h.type));
      t->set_belt_speed(h.beltSpeed);
      t->set_drop_height(h.dropHeight);
      t->set_mass_flow_rate(h.massFlowRate);
      t->set_belt_width(h.beltWidth);
      t->set_feed_length(h.feedLength);
      t->set_receiving_length(h.receivingLength);
      t->set_pulley_radius(h.pulleyRadius);
      t->set_duration(h.duration);
      if (h.steadyStart >= 0) t->set_steady_start(h.steadyStart);
      t->set_replicates(static_cast<std::uint32_t>(h.replicates));
      t->set_periodic_sides(h.periodicSides);
      if (!h.customStlPath.empty()) t->set_custom_stl_path(h.customStlPath);
      t->set_wall_material(h.wallMaterial);
      t->set_belt_material(h.beltMaterial);
      break;
    }
    case v1::Scenario::SETUP_NOT_SET: break;
  }
  return c;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

v1::Scenario parseScenarioJson(const std::string& json) {
  v1::Scenario s;
  google::protobuf::util::JsonParseOptions opts;
  opts.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(json, &s, opts);
  if (status.ok()) return s;
  // protobuf 3.21 says "(path) name: Cannot find field.", "(path): invalid value ..." or
  // "<syntax error>"; turn that into a field path and a message
  std::string m(status.message());
  m = m.substr(0, m.find('\n'));
  while (!m.empty() && m.back() == ' ') m.pop_back();
  static const std::regex unknownIn(R"(^\(([^)]*)\) ([A-Za-z0-9_]+): Cannot find field\.$)");
  static const std::regex unknownTop(R"(^([A-Za-z0-9_]+): Cannot find field\.$)");
  static const std::regex badValue(R"(^\(([^)]*)\): (.*)$)");
  static const std::regex bare(R"(^: (.*)$)");
  std::smatch g;
  // (the parser's message quotes what the client sent: escaped, on one line)
  if (std::regex_match(m, g, unknownIn))
    fail("scenario." + printable(g[1].str(), 200) + "." + g[2].str(), "is not a field of the scenario schema");
  if (std::regex_match(m, g, unknownTop))
    fail("scenario." + g[1].str(), "is not a field of the scenario schema");
  if (std::regex_match(m, g, badValue))
    fail("scenario." + printable(g[1].str(), 200), "has an invalid value: " + printable(g[2].str(), 200));
  if (std::regex_match(m, g, bare)) fail("scenario", "is not valid: " + printable(g[1].str(), 200));
  fail("scenario", "is not valid JSON: " + printable(m, 300));
}

std::string scenarioToJson(const v1::Scenario& scenario, bool pretty) {
  std::string out;
  google::protobuf::util::JsonPrintOptions opts;
  opts.add_whitespace = pretty;
  (void)google::protobuf::util::MessageToJsonString(scenario, &out, opts);
  return out;
}

sc::ScenarioKind scenarioKind(const v1::Scenario& s) {
  switch (s.setup_case()) {
    case v1::Scenario::kTumblingCan: return sc::ScenarioKind::TumblingCan;
    case v1::Scenario::kLedgeTest: return sc::ScenarioKind::LedgeTest;
    case v1::Scenario::kLiftingCan: return sc::ScenarioKind::LiftingCan;
    case v1::Scenario::kBulkDensity: return sc::ScenarioKind::BulkDensity;
    case v1::Scenario::kChute: return sc::ScenarioKind::Chute;
    case v1::Scenario::SETUP_NOT_SET: break;
  }
  fail("scenario", "must set one of " + joined(kindNames()) + " (the scenario kind)");
}

PreparedScenario prepareScenario(const v1::Scenario& in, const AdmissionLimits& limits) {
  const sc::ScenarioKind kind = scenarioKind(in);
  sc::ScenarioSpec s = sc::defaultScenario(kind);
  s.kind = kind;
  const std::string P = "scenario.";
  if (in.has_fidelity()) {
    // the preset sits between the defaults and the fields given
    if (in.fidelity() != "quick" && in.fidelity() != "paper")
      fail(P + "fidelity", "must be quick or paper, got '" + printable(in.fidelity()) + "'");
    if (kind == sc::ScenarioKind::Chute) {
      const auto& types = chuteTypes();
      const auto it = std::find(types.begin(), types.end(), in.chute().type());
      if (it != types.end()) s.chute.type = static_cast<sc::ChuteType>(it - types.begin());
    }
    sc::applyFidelity(s, sc::fidelityFromName(in.fidelity()));
  }

  if (in.has_friction_from() && !ResultsStore::validRunId(in.friction_from()))
    fail(P + "friction_from", "must be a run id (1-64 characters of [A-Za-z0-9_-]), got '" +
                                  printable(in.friction_from()) + "'");
  if (in.has_name()) {
    if (in.name().size() > 128) fail(P + "name", "must be at most 128 characters");
    s.name = in.name();
  }
  if (in.has_pellet_model()) {
    const auto& names = solver::pelletModelNames();
    if (std::find(names.begin(), names.end(), in.pellet_model()) == names.end())
      fail(P + "pellet_model", "must be one of " + joined(names) + "; got '" + printable(in.pellet_model()) + "'");
    s.pelletModel = in.pellet_model();
  }

  if (in.has_normal_law()) {
    try {
      s.normalLaw = solver::normalLawFromName(in.normal_law(), P + "normal_law");
    } catch (const solver::SetupError&) {
      fail(P + "normal_law",
           std::string("must be one of ") + solver::normalLawNames() + "; got '" + printable(in.normal_law()) + "'");
    }
  }
  if (in.has_normal_stiffness()) {
    check(P + "normal_stiffness", in.normal_stiffness(), above(0), std::nullopt);
    if (s.normalLaw != solver::NormalLaw::LinearSpringDashpot)
      fail(P + "normal_stiffness", "applies to normal_law linear_spring_dashpot only");
    s.normalStiffness = in.normal_stiffness();
  } else if (s.normalLaw == solver::NormalLaw::LinearSpringDashpot) {
    fail(P + "normal_stiffness", "is required with normal_law linear_spring_dashpot (N/m)");
  }

  // materials: merged by name into the defaults (lookups by name: linear in the request)
  if (in.materials_size() > kMaxMaterials)
    fail(P + "materials", fmt::format("has {} entries; at most {} are allowed", in.materials_size(), kMaxMaterials));
  if (in.interactions_size() > 0 && static_cast<std::size_t>(in.interactions_size()) > limits.maxInteractions)
    throw CostLimitError(P + "interactions",
                         fmt::format("has {} entries; at most {} are allowed (--max-interactions)",
                                     in.interactions_size(), limits.maxInteractions));
  std::unordered_map<std::string, std::size_t> materialAt;
  for (std::size_t k = 0; k < s.materials.size(); ++k) materialAt.emplace(s.materials[k].name, k);
  std::unordered_set<std::string> seen;
  for (int i = 0; i < in.materials_size(); ++i) {
    const auto& m = in.materials(i);
    const std::string f = fmt::format("scenario.materials[{}]", i);
    if (!validName(m.name()))
      fail(f + ".name", "must be 1-64 characters of [A-Za-z0-9_-], got '" + printable(m.name()) + "'");
    if (!seen.insert(m.name()).second) fail(f + ".name", "repeats material '" + m.name() + "'");
    const auto at = materialAt.find(m.name());
    const bool isNew = at == materialAt.end();
    solver::Material mat = isNew ? solver::Material{m.name(), 0, 0, 0} : s.materials[at->second];
    const std::string req = "is required for the new material '" + m.name() + "'";
    if (isNew && !m.has_density()) fail(f + ".density", req);
    if (isNew && !m.has_youngs_modulus()) fail(f + ".youngs_modulus", req);
    if (isNew && !m.has_poisson_ratio()) fail(f + ".poisson_ratio", req);
    take(m.has_density(), f + ".density", m.density(), atLeast(1), atMost(1e5), mat.density);
    take(m.has_youngs_modulus(), f + ".youngs_modulus", m.youngs_modulus(), atLeast(1e3), atMost(1e13),
         mat.youngsModulus);
    take(m.has_poisson_ratio(), f + ".poisson_ratio", m.poisson_ratio(), atLeast(0), below(0.5),
         mat.poissonRatio);
    if (isNew) {
      materialAt.emplace(mat.name, s.materials.size());
      s.materials.push_back(mat);
    } else {
      s.materials[at->second] = mat;
    }
  }
  if (in.has_pellet_material()) {
    checkMaterialName(s, P + "pellet_material", in.pellet_material());
    s.pelletMaterial = in.pellet_material();
  }

  // interactions: merged by (unordered) pair into the defaults (lookups by pair: linear too)
  auto pairKey = [](const std::string& a, const std::string& b) {
    return a < b ? a + '\0' + b : b + '\0' + a;
  };
  std::unordered_map<std::string, std::size_t> pairAt;  // into s.interactions
  for (std::size_t k = 0; k < s.interactions.size(); ++k)
    pairAt.emplace(pairKey(s.interactions[k].materialA, s.interactions[k].materialB), k);
  std::unordered_map<std::string, int> givenAt;  // into in.interactions
  for (int i = 0; i < in.interactions_size(); ++i) {
    const auto& x = in.interactions(i);
    const std::string f = fmt::format("scenario.interactions[{}]", i);
    for (const auto& [name, sub] : {std::pair<const std::string*, const char*>{&x.material_a(), ".material_a"},
                                    std::pair<const std::string*, const char*>{&x.material_b(), ".material_b"}})
      if (!materialAt.count(*name))
        fail(f + sub, "must name a material (" + materialNames(s) + "), got '" + printable(*name) + "'");
    const std::string key = pairKey(x.material_a(), x.material_b());
    if (const auto [it, fresh] = givenAt.emplace(key, i); !fresh)
      fail(f, fmt::format("repeats the pair {}-{} of interactions[{}]", x.material_a(), x.material_b(), it->second));
    const auto at = pairAt.find(key);
    const bool isNew = at == pairAt.end();
    sc::InteractionSpec spec =
        isNew ? sc::InteractionSpec{x.material_a(), x.material_b(), solver::Interaction{}} : s.interactions[at->second];
    take(x.has_restitution(), f + ".restitution", x.restitution(), above(0), atMost(1), spec.interaction.restitution);
    take(x.has_static_friction(), f + ".static_friction", x.static_friction(), atLeast(0), atMost(10), spec.interaction.staticFriction);
    take(x.has_rolling_friction(), f + ".rolling_friction", x.rolling_friction(), atLeast(0), atMost(1), spec.interaction.rollingFriction);
    if (isNew) {
      pairAt.emplace(key, s.interactions.size());
      s.interactions.push_back(spec);
    } else {
      s.interactions[at->second] = spec;
    }
  }
  requirePair(s, s.pelletMaterial, s.pelletMaterial, "scenario.pellet_material");

  if (in.has_bond()) {
    const auto& b = in.bond();
    const std::string f = "scenario.bond.";
    take(b.has_radius(), f + "radius", b.radius(), above(0), atMost(0.05), s.bond.radius);
    take(b.has_normal_stiffness(), f + "normal_stiffness", b.normal_stiffness(), above(0), atMost(1e15), s.bond.normalStiffness);
    take(b.has_shear_stiffness(), f + "shear_stiffness", b.shear_stiffness(), above(0), atMost(1e15), s.bond.shearStiffness);
    take(b.has_critical_normal_stress(), f + "critical_normal_stress", b.critical_normal_stress(), above(0), atMost(1e12), s.bond.criticalNormalStress);
    take(b.has_critical_shear_stress(), f + "critical_shear_stress", b.critical_shear_stress(), above(0), atMost(1e12), s.bond.criticalShearStress);
  }

  take(in.has_sample_mass(), P + "sample_mass", in.sample_mass(), above(0), atMost(kMaxSampleMass), s.sampleMass);
  take(in.has_time_step(), P + "time_step", in.time_step(), atLeast(kMinTimeStep), below(1e-3), s.timeStep);
  s.timeStepDefaulted = !in.has_time_step();
  take(in.has_duration(), P + "duration", in.duration(), above(0), atMost(kMaxDuration), s.duration);
  take(in.has_output_interval(), P + "output_interval", in.output_interval(), above(0), atMost(kMaxDuration), s.outputInterval);
  take(in.has_settle_time(), P + "settle_time", in.settle_time(), atLeast(0), atMost(60), s.settleTime);
  take(in.has_steady_start(), P + "steady_start", in.steady_start(), atLeast(0), below(s.duration), s.steadyStart);
  if (in.has_seed()) s.seed = in.seed();
  if (in.has_threads()) {
    check(P + "threads", in.threads(), atLeast(0), atMost(256));
    if (in.threads() > 0) s.threads = static_cast<int>(in.threads());
  }
  double maxRunSeconds = limits.maxRunSeconds;
  if (in.has_max_run_seconds()) {
    const std::string f = P + "max_run_seconds";
    check(f, in.max_run_seconds(), atLeast(1), std::nullopt);
    if (limits.maxRunSeconds > 0 && in.max_run_seconds() > limits.maxRunSeconds)
      fail(f, fmt::format("must be <= {} (the server's --max-run-seconds), got {}", num(limits.maxRunSeconds),
                          num(in.max_run_seconds())));
    maxRunSeconds = in.max_run_seconds();
  }
  // cross-field checks, reported at the field the user is most likely to have set
  if (!(s.outputInterval >= s.timeStep))
    fail(P + "output_interval",
         fmt::format("must be >= time_step ({}), got {}", num(s.timeStep), num(s.outputInterval)));
  if (kind != sc::ScenarioKind::Chute && !(s.outputInterval <= s.duration))
    fail(P + "output_interval",
         fmt::format("must be <= duration ({}), got {}", num(s.duration), num(s.outputInterval)));
  if (in.has_snapshot_interval() && in.snapshot_interval() != 0) {
    const std::string f = P + "snapshot_interval";
    check(f, in.snapshot_interval(), above(0), atMost(kMaxDuration));
    if (!(in.snapshot_interval() >= s.outputInterval))
      fail(f, fmt::format("must be 0 or >= output_interval ({}), got {}", num(s.outputInterval),
                          num(in.snapshot_interval())));
    s.snapshotInterval = in.snapshot_interval();  // (its count over the measured phase: below)
  }

  if (in.has_region_of_interest()) {
    const auto& r = in.region_of_interest();
    const std::string f = "scenario.region_of_interest.";
    if (!r.has_min()) fail(f + "min", "is required");
    if (!r.has_max()) fail(f + "max", "is required");
    const double lo[3] = {r.min().x(), r.min().y(), r.min().z()};
    const double hi[3] = {r.max().x(), r.max().y(), r.max().z()};
    const char* axis[3] = {"x", "y", "z"};
    for (int k = 0; k < 3; ++k) {
      check(f + "min." + axis[k], lo[k], atLeast(-100), atMost(100));
      check(f + "max." + axis[k], hi[k], above(lo[k]), atMost(100));
    }
    solver::Region reg;
    reg.min = solver::Vec3(lo[0], lo[1], lo[2]);
    reg.max = solver::Vec3(hi[0], hi[1], hi[2]);
    s.regionOfInterest = reg;
  }

  PreparedScenario out;
  switch (in.setup_case()) {
    case v1::Scenario::kTumblingCan: checkTumblingCan(in.tumbling_can(), s.tumblingCan, s); break;
    case v1::Scenario::kLedgeTest: checkLedgeTest(in.ledge_test(), s.ledgeTest, s); break;
    case v1::Scenario::kLiftingCan: checkLiftingCan(in.lifting_can(), s.liftingCan, s); break;
    case v1::Scenario::kBulkDensity: checkBulkDensity(in.bulk_density(), s.bulkDensity, s); break;
    case v1::Scenario::kChute:
      checkChute(in.chute(), s.chute, s, limits);
      out.chuteType = sc::chuteTypeName(s.chute.type);
      break;
    case v1::Scenario::SETUP_NOT_SET: break;
  }
  // the measured phase's own length and sampling (a chute's is chute.duration, per replicate)
  const Phase measured = measuredPhase(s);
  if (kind == sc::ScenarioKind::Chute && !(s.outputInterval <= measured.seconds))
    fail(P + "output_interval", fmt::format("must be <= chute.duration ({}), got {}", num(measured.seconds),
                                            num(s.outputInterval)));
  if (s.snapshotInterval > 0 && measured.seconds / s.snapshotInterval > 2000)
    fail(P + "snapshot_interval", fmt::format("gives {} snapshots over the measured {} s; at most 2000 are allowed",
                                              num(std::floor(measured.seconds / s.snapshotInterval)),
                                              num(measured.seconds)));
  checkSampleMass(s);
  // the whole request is checked field by field; anything left that is not 0 or a normal number
  rejectNotNormal(in, "scenario");

  out.cost = estimateCost(s);
  admit(s, out.cost, limits);
  out.maxRunSeconds = maxRunSeconds;
  out.spec = s;
  out.complete = completeFrom(s, in);
  out.json = scenarioToJson(out.complete);
  out.kind = sc::scenarioKindName(kind);
  out.pelletModel = s.pelletModel;
  return out;
}

void validateScenario(const v1::Scenario& scenario, const AdmissionLimits& limits) {
  (void)prepareScenario(scenario, limits);
}

std::string readStlFile(const std::string& path, const std::string& stlDir, const std::string& field) {
  std::string lower = path;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char ch) { return std::tolower(ch); });
  const std::string shown = "'" + printable(path, 200) + "'";
  if (path.empty() || path.size() > 4096 || !lower.ends_with(".stl") || path.find('\0') != std::string::npos ||
      (stlDir.empty() && path.front() != '/'))
    fail(field, (stlDir.empty() ? "must be the absolute path of an .stl file, got "
                                : "must be the path of an .stl file in the server's --stl-dir, got ") + shown);
  // the folder the walk starts from, and the components below it
  std::string rest = path;
  std::string base = "/";
  if (!stlDir.empty()) {
    std::error_code ec;
    const std::filesystem::path real = std::filesystem::canonical(stlDir, ec);
    if (ec) fail(field, "cannot be read: the server's --stl-dir is not a folder");
    base = real.string();
    if (path.front() == '/') {
      // an absolute path must name the folder (as given or resolved) first
      bool inside = false;
      for (std::string dir : {std::filesystem::path(stlDir).lexically_normal().string(), base}) {
        while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
        if (path.size() > dir.size() + 1 && path.compare(0, dir.size(), dir) == 0 && path[dir.size()] == '/') {
          rest = path.substr(dir.size() + 1);
          inside = true;
          break;
        }
      }
      if (!inside) fail(field, "must name a file in the server's --stl-dir, got " + shown);
    }
  }
  std::vector<std::string> parts;
  for (std::size_t a = 0; a <= rest.size();) {
    std::size_t b = rest.find('/', a);
    if (b == std::string::npos) b = rest.size();
    const std::string c = rest.substr(a, b - a);
    if (c == "..") fail(field, "must not contain '..', got " + shown);
    if (!c.empty() && c != ".") parts.push_back(c);
    a = b + 1;
  }
  if (parts.empty()) fail(field, "must name a file, got " + shown);
  const std::string noFile = "names no regular file the server can read without following a symbolic link: " + shown;
  int dir = ::open(base.c_str(), O_PATH | O_DIRECTORY | O_CLOEXEC);
  if (dir < 0) fail(field, noFile);
  for (std::size_t k = 0; k + 1 < parts.size(); ++k) {
    const int next = ::openat(dir, parts[k].c_str(), O_PATH | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
    ::close(dir);
    if (next < 0) fail(field, noFile);
    dir = next;
  }
  const int fd = ::openat(dir, parts.back().c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
  ::close(dir);
  if (fd < 0) fail(field, noFile);
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) fail(field, noFile);
  if (!stlDir.empty()) {
    // checked after opening: the file that was opened lies inside the folder
    char buf[4096];
    const std::string link = "/proc/self/fd/" + std::to_string(fd);
    const ssize_t n = ::readlink(link.c_str(), buf, sizeof buf - 1);
    if (n <= 0 || !std::string(buf, static_cast<std::size_t>(n)).starts_with(base + (base == "/" ? "" : "/")))
      fail(field, "must name a file in the server's --stl-dir, got " + shown);
  }
  if (static_cast<std::uintmax_t>(st.st_size) > kMaxStlBytes)
    fail(field, "names a file larger than the " + std::to_string(kMaxStlBytes >> 20) + " MiB allowed");
  std::string data;
  data.resize(static_cast<std::size_t>(st.st_size));
  std::size_t got = 0;
  while (got < data.size()) {
    const ssize_t r = ::read(fd, data.data() + got, data.size() - got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) fail(field, "cannot be read");
    got += static_cast<std::size_t>(r);
  }
  return data;
}

CostEstimate estimateCost(const sc::ScenarioSpec& s) {
  CostEstimate c;
  const ModelInfo& mi = modelInfo(s.pelletModel);
  const Phase ph = measuredPhase(s);
  double copies = 3;  // of each sample: the solver's series, the run's, the copy a persist writes
  double setupBytes = 0;
  std::pair<double, double> n{0, 0};
  switch (s.kind) {
    case sc::ScenarioKind::TumblingCan: {
      n = plannedSample(s, s.sampleMass);
      c.simulatedSeconds = s.settleTime + s.duration;
      const double rb = mi.boundingRadius + 0.0005;
      const auto& can = s.tumblingCan;
      setupBytes = 24.0 * (can.width / (2 * rb) + 1) * (can.height / (2 * rb) + 1) * (can.depth / (2 * rb) + 1);
      break;
    }
    case sc::ScenarioKind::LedgeTest: {
      const auto& l = s.ledgeTest;
      n = plannedSample(s, 1.2 * 650.0 * l.width * l.depth * l.fillHeight);  // runLedgeTest's fill
      c.simulatedSeconds = 1.5 + 0.3 + l.flowTime;  // the settles' longest, then the flow
      break;
    }
    case sc::ScenarioKind::LiftingCan: {
      const auto& l = s.liftingCan;
      n = plannedSample(s, 1.2 * 650.0 * std::numbers::pi * l.diameter * l.diameter / 4 * l.fillHeight);
      c.simulatedSeconds = 1.5 + 0.3 + ph.seconds;
      break;
    }
    case sc::ScenarioKind::BulkDensity: {
      const auto& b = s.bulkDensity;
      n = plannedSample(s, b.overfill * b.expectedBulkDensity * std::numbers::pi * b.diameter * b.diameter / 4 * b.height);
      c.simulatedSeconds = ph.seconds;
      break;
    }
    case sc::ScenarioKind::Chute: {
      const auto& h = s.chute;
      // in the domain at once: the stream over its residence (feed belt, fall, receiving belt,
      // 2 s in the chute itself), at most what the whole flow feeds; a custom chute may hold
      // everything it is fed
      const double residence = (h.feedLength + h.receivingLength) / h.beltSpeed + std::sqrt(2 * h.dropHeight / 9.81) + 2;
      const double held = h.type == sc::ChuteType::Custom ? h.duration : std::min(h.duration, residence);
      n = streamSample(s, h.massFlowRate / 3.6 * held);
      n.first = std::max(n.first, 1.0);
      c.simulatedSeconds = h.replicates * h.duration;
      copies = 5;  // and the whole-domain series, and the replicates' reported series
      // the walls' bins: every cell within reach of a triangle holds an entry (16 bytes)
      const double cell = (2 + sc::kChuteSkinPerRadius) * mi.maxSphereRadius;
      const double margin = mi.maxSphereRadius * 1.5;
      double area = 0, entries = 0, tests = 0;
      try {
        for (const auto& part : sc::transferParts(h)) {
          area += part.mesh.area();
          if (part.name != "custom") continue;  // (the built-in parts are the project's: bounded)
          for (const auto& t : part.mesh.triangles) {
            const solver::Vec3 &a = part.mesh.vertices[t[0]], &b = part.mesh.vertices[t[1]], &d = part.mesh.vertices[t[2]];
            const solver::Vec3 lo = a.cwiseMin(b).cwiseMin(d), hi = a.cwiseMax(b).cwiseMax(d);
            double box = 1;
            for (int k = 0; k < 3; ++k) box *= std::floor((hi[k] - lo[k] + 2 * margin) / cell) + 2;
            tests += box;
          }
        }
      } catch (const solver::SetupError&) {
        // (a mesh the checks refused; nothing to estimate)
      }
      entries = 4 * area / (cell * cell);
      c.wallBinTests = tests;
      setupBytes = 16 * entries + 2.0 * static_cast<double>(h.customStlData.size());
      break;
    }
  }
  c.pellets = n.first;
  c.spheres = n.second;
  const double replicates = s.kind == sc::ScenarioKind::Chute ? s.chute.replicates : 1;
  c.samples = replicates * std::floor(ph.seconds / ph.sampleEvery + 1e-9);
  double stepSeconds = s.timeStep;
  if (s.kind == sc::ScenarioKind::TumblingCan) {
    try {
      stepSeconds = sc::tumblingCanTimeStep(s);  // (smaller for the bonded advanced pellet when none is given)
    } catch (const std::exception&) {
      // (a set-up the run itself refuses, with its field: the estimate keeps the given step)
    }
  }
  c.steps = c.simulatedSeconds / stepSeconds;
  // a snapshot holds a record per sphere (~140 bytes) and one per contact (~100 bytes; a packed
  // can has about one contact between pellets for every two spheres: 1 a sphere is ample)
  double snapshotRecords = 0;
  if (s.snapshotInterval > 0)
    snapshotRecords = std::min(replicates * (std::floor(ph.seconds / s.snapshotInterval) + 1) * 2 * c.spheres,
                               2e7);  // SeriesObserver's cap on sphere and contact records in all
  c.memoryBytes = 24e6 + c.spheres * (mi.bonded ? 1400 : 1000) +
                  c.samples * copies * static_cast<double>(sizeof(solver::ForceSample)) + snapshotRecords * 140 +
                  setupBytes;
  return c;
}

void applyInteractionOverrides(v1::Scenario& scenario, std::optional<double> staticFriction,
                               std::optional<double> rollingFriction,
                               std::optional<double> restitution) {
  if (!staticFriction && !rollingFriction && !restitution) return;
  sc::ScenarioKind kind = sc::ScenarioKind::TumblingCan;
  if (scenario.setup_case() != v1::Scenario::SETUP_NOT_SET) kind = scenarioKind(scenario);
  const sc::ScenarioSpec defaults = sc::defaultScenario(kind);
  const std::string pellet =
      scenario.has_pellet_material() ? scenario.pellet_material() : defaults.pelletMaterial;
  auto apply = [&](v1::Interaction* i) {
    if (staticFriction) i->set_static_friction(*staticFriction);
    if (rollingFriction) i->set_rolling_friction(*rollingFriction);
    if (restitution) i->set_restitution(*restitution);
  };
  for (auto& i : *scenario.mutable_interactions())
    if (i.material_a() == pellet || i.material_b() == pellet) apply(&i);
  for (const auto& d : defaults.interactions) {
    if (d.materialA != pellet && d.materialB != pellet) continue;
    const bool present = std::any_of(
        scenario.interactions().begin(), scenario.interactions().end(), [&](const v1::Interaction& i) {
          return (i.material_a() == d.materialA && i.material_b() == d.materialB) ||
                 (i.material_a() == d.materialB && i.material_b() == d.materialA);
        });
    if (present) continue;
    auto* i = scenario.add_interactions();
    i->set_material_a(d.materialA);
    i->set_material_b(d.materialB);
    apply(i);
  }
}

void resolveFrictionReference(v1::Scenario& scenario,
                              const std::function<std::string(const std::string& runId)>& scenarioJsonOf) {
  if (!scenario.has_friction_from()) return;
  const std::string field = "scenario.friction_from";
  const std::string& id = scenario.friction_from();
  if (!ResultsStore::validRunId(id))
    throw ValidationError(field, "must be a run id (1-64 characters of [A-Za-z0-9_-])");
  sc::ScenarioKind kind = sc::ScenarioKind::TumblingCan;
  if (scenario.setup_case() != v1::Scenario::SETUP_NOT_SET) kind = scenarioKind(scenario);
  const std::string pellet =
      scenario.has_pellet_material() ? scenario.pellet_material() : sc::defaultScenario(kind).pelletMaterial;
  for (int k = 0; k < scenario.interactions_size(); ++k) {
    const auto& i = scenario.interactions(k);
    if ((i.material_a() == pellet || i.material_b() == pellet) &&
        (i.has_static_friction() || i.has_rolling_friction()))
      throw ValidationError("scenario.interactions[" + std::to_string(k) + "]",
                            "sets a pellet friction and scenario.friction_from takes them from run " + id +
                                ": give one or the other");
  }
  // the referenced run's complete scenario: its pellet-pellet pair carries the calibrated pair
  const v1::Scenario ref = parseScenarioJson(scenarioJsonOf(id));
  const std::string refPellet = ref.has_pellet_material() ? ref.pellet_material() : pellet;
  std::optional<double> muS, muR;
  for (const auto& i : ref.interactions())
    if (i.material_a() == refPellet && i.material_b() == refPellet) {
      if (i.has_static_friction()) muS = i.static_friction();
      if (i.has_rolling_friction()) muR = i.rolling_friction();
    }
  if (!muS || !muR)
    throw ValidationError(field, "run " + id + " has no pellet-pellet static and rolling friction in its scenario");
  applyInteractionOverrides(scenario, muS, muR, std::nullopt);
}

std::string fidelityNote(const v1::Scenario& s) {
  if (!s.has_fidelity() || s.setup_case() == v1::Scenario::SETUP_NOT_SET) return "";
  const sc::ScenarioKind kind = scenarioKind(s);
  const sc::Fidelity f = sc::fidelityFromName(s.fidelity() == "quick" ? "quick" : "paper");
  std::string note = sc::fidelityDescription(kind, f);
  if (note.empty()) note = s.fidelity() + ": as in the paper (no scale-down)";
  // the preset's fields that the scenario sets itself win over it
  std::vector<std::string> kept;
  auto given = [&](bool has, const char* name) {
    if (has) kept.push_back(name);
  };
  switch (s.setup_case()) {
    case v1::Scenario::kTumblingCan:
      given(s.has_duration(), "duration");
      given(s.has_settle_time(), "settle_time");
      given(s.has_steady_start(), "steady_start");
      break;
    case v1::Scenario::kChute:
      given(s.chute().has_belt_width(), "chute.belt_width");
      given(s.chute().has_mass_flow_rate(), "chute.mass_flow_rate");
      given(s.chute().has_feed_length(), "chute.feed_length");
      given(s.chute().has_receiving_length(), "chute.receiving_length");
      given(s.chute().has_duration(), "chute.duration");
      given(s.chute().has_replicates(), "chute.replicates");
      given(s.chute().has_periodic_sides(), "chute.periodic_sides");
      break;
    case v1::Scenario::kLedgeTest: given(s.ledge_test().has_flow_time(), "ledge_test.flow_time"); break;
    case v1::Scenario::kLiftingCan: given(s.lifting_can().has_rest_time(), "lifting_can.rest_time"); break;
    default: break;
  }
  if (!kept.empty()) note += "; kept as given: " + joined(kept);
  return note;
}

// ---------------------------------------------------------------------------------------------
// results

v1::ForceSample toProto(const solver::ForceSample& s) {
  v1::ForceSample p;
  p.set_time(s.time);
  p.set_mean_normal_force(s.meanNormalForce);
  p.set_mean_tangential_force(s.meanTangentialForce);
  p.set_particles(s.particles);
  p.set_contacts(s.contacts);
  p.set_mean_contact_normal_force(s.meanContactNormalForce);
  p.set_contact_normal_p50(s.contactNormalP50);
  p.set_contact_normal_p95(s.contactNormalP95);
  p.set_contact_normal_p99(s.contactNormalP99);
  p.set_contact_normal_max(s.contactNormalMax);
  p.set_mean_angular_velocity(s.meanAngularVelocity);
  p.set_broken_bonds(s.brokenBonds);
  p.set_kinetic_energy(s.kineticEnergy);
  p.set_domain_particles(s.domainParticles);
  p.set_domain_mean_normal_force(s.domainMeanNormalForce);
  p.set_domain_mean_tangential_force(s.domainMeanTangentialForce);
  p.set_tangential_vector_mean(s.tangentialVectorMean);
  p.set_touching_mean_normal_force(s.touchingMeanNormalForce);
  p.set_touching_mean_tangential_force(s.touchingMeanTangentialForce);
  p.set_touching_fraction(s.touchingFraction);
  p.set_mobilisation_mean(s.mobilisationMean);
  p.set_coulomb_fraction(s.coulombFraction);
  bool zoned = false;
  for (std::uint32_t n : s.zonePellets) zoned = zoned || n > 0;
  if (zoned)
    for (int z = 0; z < solver::kMaxZones; ++z) {
      p.add_zone_pellets(s.zonePellets[z]);
      p.add_zone_mean_normal_force(s.zoneMeanNormalForce[z]);
    }
  return p;
}

v1::ForceSummary toProto(const solver::ForceSummary& s) {
  v1::ForceSummary p;
  p.set_window_start(s.windowStart);
  p.set_window_end(s.windowEnd);
  auto ci = [](const solver::MeanWithCi& m, v1::MeanWithCi* o) {
    o->set_mean(m.mean);
    o->set_ci95_low(m.low);
    o->set_ci95_high(m.high);
    o->set_batches(m.batches);
  };
  ci(s.normal, p.mutable_normal());
  ci(s.tangential, p.mutable_tangential());
  p.set_tangential_to_normal(s.tangentialToNormal);
  for (const auto& [k, v] : s.extras) (*p.mutable_extras())[k] = v;
  return p;
}

v1::RunState toProto(RunState state) {
  switch (state) {
    case RunState::Queued: return v1::RUN_STATE_QUEUED;
    case RunState::Running: return v1::RUN_STATE_RUNNING;
    case RunState::Succeeded: return v1::RUN_STATE_SUCCEEDED;
    case RunState::Failed: return v1::RUN_STATE_FAILED;
    case RunState::Cancelled: return v1::RUN_STATE_CANCELLED;
    case RunState::Interrupted: return v1::RUN_STATE_INTERRUPTED;
    case RunState::Damaged: return v1::RUN_STATE_DAMAGED;
  }
  return v1::RUN_STATE_UNSPECIFIED;
}

std::optional<RunState> fromProto(v1::RunState state) {
  for (RunState s : kRunStates)
    if (toProto(s) == state) return s;
  return std::nullopt;
}

v1::RunState runStateFromName(const std::string& name) {
  const std::string_view prefix = "RUN_STATE_";
  std::string_view n = name;
  if (n.substr(0, prefix.size()) == prefix) n.remove_prefix(prefix.size());
  const auto s = server::runStateFromName(n);
  return s ? toProto(*s) : v1::RUN_STATE_UNSPECIFIED;
}

std::string runStateName(v1::RunState state) {
  if (const auto s = fromProto(state)) return server::runStateName(*s);
  return state == v1::RUN_STATE_UNSPECIFIED ? "UNSPECIFIED" : "";
}

std::string parametersLabel(const v1::Scenario& c) {
  const v1::Interaction* pp = nullptr;
  for (const auto& i : c.interactions())
    if (i.material_a() == c.pellet_material() && i.material_b() == c.pellet_material()) pp = &i;
  std::string s = c.has_fidelity() ? "fidelity=" + c.fidelity() + " " : "";
  if (pp)
    s += fmt::format("mu_s={} mu_r={} e={} ", num(pp->static_friction()), num(pp->rolling_friction()),
                     num(pp->restitution()));
  return s + fmt::format("duration={}s", num(measuredDuration(c)));
}

double measuredDuration(const v1::Scenario& c) {
  switch (c.setup_case()) {
    case v1::Scenario::kChute: return c.chute().duration();
    case v1::Scenario::kLedgeTest: return c.ledge_test().flow_time();
    default: return c.duration();
  }
}

v1::GetComparisonTableResponse comparisonTable(const std::vector<StoredRun>& runs, bool latestPerKey) {
  struct Item {
    const StoredRun* run;
    v1::Scenario complete;
    std::string key;
  };
  std::vector<Item> items;
  for (const auto& r : runs) {
    if (r.state != server::runStateName(RunState::Succeeded) || !r.summary) {
      if (latestPerKey) continue;
      fail("run_ids", "names run " + r.runId + " which is " + r.state +
                          "; the table needs SUCCEEDED runs");
    }
    Item it{&r, {}, {}};
    try {
      it.complete = parseScenarioJson(r.scenarioJson);
    } catch (const ValidationError&) {
      if (latestPerKey) continue;
      fail("run_ids", "names run " + r.runId + " whose stored scenario cannot be read");
    }
    v1::Scenario keyed = it.complete;
    keyed.clear_name();
    keyed.clear_seed();
    keyed.clear_threads();
    keyed.clear_max_run_seconds();
    keyed.clear_pellet_model();
    keyed.clear_snapshot_interval();  // (snapshots change no force: a run with them is the same row)
    it.key = r.scenarioKind + "|" + r.pelletModel + "|" + r.chuteType + "|" + scenarioToJson(keyed);
    items.push_back(std::move(it));
  }
  if (latestPerKey) {
    std::map<std::string, Item> latest;
    for (auto& it : items) {
      auto f = latest.find(it.key);
      auto stamp = [](const Item& i) {
        return std::tie(i.run->finishedAt, i.run->createdAt, i.run->runId);
      };
      if (f == latest.end())
        latest.emplace(it.key, std::move(it));
      else if (stamp(it) > stamp(f->second))
        f->second = std::move(it);
    }
    items.clear();
    for (auto& [k, it] : latest) items.push_back(std::move(it));
  }

  auto order = [](const std::vector<std::string>& names, const std::string& n) {
    auto it = std::find(names.begin(), names.end(), n);
    return static_cast<int>(it - names.begin());
  };
  std::vector<v1::ComparisonRow> rows;
  std::vector<std::tuple<int, int, int, std::string, std::string, std::size_t>> keys;
  for (const auto& it : items) {
    const StoredRun& r = *it.run;
    v1::ComparisonRow row;
    row.set_run_id(r.runId);
    row.set_scenario(r.scenarioKind);
    row.set_pellet_model(r.pelletModel);
    row.set_chute_type(r.chuteType);
    row.set_parameters(parametersLabel(it.complete));
    row.set_state(runStateFromName(r.state));
    row.set_mean_normal_force(r.summary->normal.mean);
    row.set_normal_ci95_low(r.summary->normal.low);
    row.set_normal_ci95_high(r.summary->normal.high);
    row.set_mean_tangential_force(r.summary->tangential.mean);
    row.set_tangential_ci95_low(r.summary->tangential.low);
    row.set_tangential_ci95_high(r.summary->tangential.high);
    row.set_tangential_to_normal(r.summary->tangentialToNormal);
    row.set_finished_at(r.finishedAt);
    const auto& x = r.summary->extras;
    auto extra = [&](const char* name) {
      const auto f = x.find(name);
      return f == x.end() ? 0.0 : f->second;
    };
    row.set_domain_mean_normal_force(extra("domain_mean_normal_force"));
    row.set_domain_normal_ci95_low(extra("domain_normal_ci95_low"));
    row.set_domain_normal_ci95_high(extra("domain_normal_ci95_high"));
    row.set_domain_mean_tangential_force(extra("domain_mean_tangential_force"));
    row.set_touching_mean_normal_force(extra("touching_mean_normal_force"));
    row.set_touching_fraction(extra("touching_fraction"));
    row.set_tangential_vector_mean(extra("tangential_vector_mean"));
    row.set_tangential_to_normal_vector(extra("tangential_to_normal_vector"));
    for (const auto& [name, value] : x) (*row.mutable_summary())[name] = value;
    keys.emplace_back(order(kindNames(), r.scenarioKind), order(solver::pelletModelNames(), r.pelletModel),
                      order(chuteTypes(), r.chuteType), row.parameters(), r.finishedAt, rows.size());
    rows.push_back(std::move(row));
  }
  std::sort(keys.begin(), keys.end());

  v1::GetComparisonTableResponse resp;
  for (const auto& k : keys) *resp.add_rows() = rows[std::get<5>(k)];
  // the reference: the latest finished `simple` tumbling-can row, else the latest can row
  const v1::ComparisonRow* ref = nullptr;
  for (const bool simpleOnly : {true, false}) {
    for (const auto& row : resp.rows())
      if (row.scenario() == "tumbling_can" && (!simpleOnly || row.pellet_model() == "simple") &&
          (!ref || row.finished_at() > ref->finished_at()))
        ref = &row;
    if (ref) break;
  }
  if (ref) {
    resp.set_reference_run_id(ref->run_id());
    const double base = ref->mean_normal_force(), domain = ref->domain_mean_normal_force(),
                 touching = ref->touching_mean_normal_force();
    for (auto& row : *resp.mutable_rows()) {
      if (base > 0) row.set_ratio_to_can(row.mean_normal_force() / base);
      if (domain > 0) row.set_domain_ratio_to_can(row.domain_mean_normal_force() / domain);
      if (touching > 0) row.set_touching_ratio_to_can(row.touching_mean_normal_force() / touching);
    }
  }
  return resp;
}

}  // namespace pelletdem::server::api
