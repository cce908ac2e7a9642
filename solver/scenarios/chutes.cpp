#include "solver/scenarios/chutes.hpp"

#include <algorithm>
#include <functional>
#include <cmath>
#include <memory>
#include <numeric>
#include <numbers>
#include <optional>
#include <sstream>
#include <random>

#include "solver/scenarios/pellet_sample.hpp"
#include "solver/scenarios/world_setup.hpp"

namespace pelletdem::solver::scenarios {

using V2 = Eigen::Vector2d;

namespace {
void orientOutward(TriangleMesh& m) {
  if (m.signedVolume() < 0)
    for (auto& t : m.triangles) std::swap(t[1], t[2]);
}
}  // namespace

TriangleMesh thickProfile(const std::vector<V2>& pl, double thickness, double y0, double y1) {
  const std::size_t n = pl.size();
  if (n < 2) throw SetupError("profile needs at least two points");
  // offset to the left of the direction of travel, with mitred joints
  std::vector<V2> q(n);
  for (std::size_t i = 0; i < n; ++i) {
    V2 d0 = (i > 0 ? pl[i] - pl[i - 1] : pl[1] - pl[0]).normalized();
    V2 d1 = (i + 1 < n ? pl[i + 1] - pl[i] : pl[i] - pl[i - 1]).normalized();
    V2 n0(-d0.y(), d0.x()), n1(-d1.y(), d1.x());
    V2 m = (n0 + n1).normalized();
    const double c = std::max(0.3, m.dot(n1));
    q[i] = pl[i] + m * (thickness / c);
  }
  auto P = [&](const V2& a, double y) { return Vec3(a.x(), y, a.y()); };
  TriangleMesh m;
  for (std::size_t i = 0; i + 1 < n; ++i) {
    m.addQuad(P(pl[i], y0), P(pl[i + 1], y0), P(pl[i + 1], y1), P(pl[i], y1));  // working face
    m.addQuad(P(q[i], y0), P(q[i], y1), P(q[i + 1], y1), P(q[i + 1], y0));      // back face
    m.addQuad(P(pl[i], y0), P(q[i], y0), P(q[i + 1], y0), P(pl[i + 1], y0));    // y0 cap strip
    m.addQuad(P(pl[i], y1), P(pl[i + 1], y1), P(q[i + 1], y1), P(q[i], y1));    // y1 cap strip
  }
  m.addQuad(P(pl[0], y0), P(pl[0], y1), P(q[0], y1), P(q[0], y0));
  m.addQuad(P(pl[n - 1], y0), P(q[n - 1], y0), P(q[n - 1], y1), P(pl[n - 1], y1));
  m.weld(1e-9);
  orientOutward(m);
  return m;
}

TriangleMesh boxMesh(const Vec3& lo, const Vec3& hi) {
  const double X0 = lo.x(), Y0 = lo.y(), Z0 = lo.z(), X1 = hi.x(), Y1 = hi.y(), Z1 = hi.z();
  TriangleMesh m;
  m.addQuad({X0, Y0, Z0}, {X0, Y1, Z0}, {X1, Y1, Z0}, {X1, Y0, Z0});
  m.addQuad({X0, Y0, Z1}, {X1, Y0, Z1}, {X1, Y1, Z1}, {X0, Y1, Z1});
  m.addQuad({X0, Y0, Z0}, {X0, Y0, Z1}, {X0, Y1, Z1}, {X0, Y1, Z0});
  m.addQuad({X1, Y0, Z0}, {X1, Y1, Z0}, {X1, Y1, Z1}, {X1, Y0, Z1});
  m.addQuad({X0, Y0, Z0}, {X1, Y0, Z0}, {X1, Y0, Z1}, {X0, Y0, Z1});
  m.addQuad({X0, Y1, Z0}, {X0, Y1, Z1}, {X1, Y1, Z1}, {X1, Y1, Z0});
  m.weld(1e-12);
  orientOutward(m);
  return m;
}

TriangleMesh cylinderAlongY(const Vec3& c, double r, double y0, double y1, int segments) {
  TriangleMesh m;
  const Vec3 a0(c.x(), y0, c.z()), a1(c.x(), y1, c.z());
  for (int k = 0; k < segments; ++k) {
    const double t0 = 2 * std::numbers::pi * k / segments, t1 = 2 * std::numbers::pi * (k + 1) / segments;
    const Vec3 p0(c.x() + r * std::cos(t0), 0, c.z() + r * std::sin(t0));
    const Vec3 p1(c.x() + r * std::cos(t1), 0, c.z() + r * std::sin(t1));
    const Vec3 p00(p0.x(), y0, p0.z()), p10(p1.x(), y0, p1.z()), p01(p0.x(), y1, p0.z()), p11(p1.x(), y1, p1.z());
    m.addQuad(p00, p01, p11, p10);
    m.addTriangle(a0, p00, p10);
    m.addTriangle(a1, p11, p01);
  }
  m.weld(1e-12);
  orientOutward(m);
  return m;
}

namespace {
/// A helical band: the rectangle [r0, r1] x [dz0, dz1] (radius, height above the helix's floor
/// line) swept along the helix from angle a0 over `turns` with drop `pitch` per turn. `topAt`,
/// if given, lowers the band's top where it must stay under something (x, y, the floor's z ->
/// the highest z allowed); the band keeps at least dz0 + 0.01 there.
TriangleMesh helixSweep(const Vec3& axis, double r0, double r1, double dz0, double dz1, double a0,
                        double turns, double zTop, double pitch, int perTurn,
                        const std::function<double(double, double, double)>& topAt = {}) {
  const int n = std::max(8, static_cast<int>(std::ceil(turns * perTurn)));
  auto ring = [&](int k) {
    const double s = turns * 2 * std::numbers::pi * k / n;
    const double a = a0 + s, z = zTop - pitch * s / (2 * std::numbers::pi);
    const Vec3 u(std::cos(a), std::sin(a), 0);
    double top = z + dz1;
    if (topAt) {
      const Vec3 mid = axis + 0.5 * (r0 + r1) * u;
      top = std::max(z + dz0 + 0.01, std::min(top, topAt(mid.x(), mid.y(), z)));
    }
    return std::array<Vec3, 4>{axis + r0 * u + Vec3(0, 0, z + dz0), axis + r1 * u + Vec3(0, 0, z + dz0),
                               axis + r1 * u + Vec3(0, 0, top), axis + r0 * u + Vec3(0, 0, top)};
  };
  TriangleMesh m;
  auto prev = ring(0);
  m.addQuad(prev[3], prev[2], prev[1], prev[0]);  // start cap (opposite to the side quads' edges)
  for (int k = 1; k <= n; ++k) {
    const auto cur = ring(k);
    for (int e = 0; e < 4; ++e) m.addQuad(prev[e], prev[(e + 1) % 4], cur[(e + 1) % 4], cur[e]);
    prev = cur;
  }
  m.addQuad(prev[0], prev[1], prev[2], prev[3]);  // end cap
  m.weld(1e-9);
  orientOutward(m);
  return m;
}

}  // namespace

ChuteType chuteTypeFromName(const std::string& n) {
  for (ChuteType t : {ChuteType::Rockbox, ChuteType::Sloped, ChuteType::Hood, ChuteType::HoodSpoon,
                      ChuteType::Tralix, ChuteType::Custom})
    if (n == chuteTypeName(t)) return t;
  throw SetupError("chute_type must be one of rockbox, sloped, hood, hood_spoon, tralix, custom; got '" + n + "'");
}

bool chuteRepeatsAcrossBelt(ChuteType t) {
  return t == ChuteType::Rockbox || t == ChuteType::Sloped || t == ChuteType::Hood || t == ChuteType::HoodSpoon;
}

namespace {
// the y extent of belts and chute: the belt width, or past it on both sides with periodic sides
std::pair<double, double> acrossBelt(const ChuteSpec& s) {
  const double half = s.beltWidth / 2 + (s.periodicSides ? kPeriodicMargin : 0.0);
  return {-half, half};
}
}  // namespace

std::vector<ChutePart> chuteParts(const ChuteSpec& s) {
  const auto [y0, y1] = acrossBelt(s);
  const double t = 0.01;
  std::vector<ChutePart> parts;
  auto add = [&](std::string name, TriangleMesh m) { parts.push_back({std::move(name), std::move(m), false, {}}); };
  switch (s.type) {
    case ChuteType::Rockbox:
    case ChuteType::Sloped:
    case ChuteType::Hood:
    case ChuteType::HoodSpoon:
      // designed against the stream (chute_layout.hpp): profiles extruded across the belt
      for (const ChuteSurface& surface : chuteLayout(s).surfaces) add(surface.name, thickProfile(surface.profile, t, y0, y1));
      break;
    case ChuteType::Tralix: {
      // (chute_layout.hpp: helixLayout) the start at angle -90 deg about the axis, tangent to +x
      const HelixLayout x = helixLayout(s);
      const Vec3 axis(x.axisX, x.axisY, 0);
      const double pitch = (x.zTop - x.zEnd) / x.turns;
      const double a0 = -std::numbers::pi / 2;
      add("helix_floor", helixSweep(axis, x.inner, x.outer, -0.02, 0.0, a0, x.turns, x.zTop, pitch, 48));
      // the outer wall reaches the turn above (a helix in its casing: the stream, pressed
      // outwards at ~3 g where it enters, cannot climb out), to a 5 mm slit under it (one turn's
      // band must not share the next one's edge: each is a closed solid of its own); where it
      // passes under the feed belt and the pulley it stops 5 cm under the pulley's bottom
      const double under = s.dropHeight - 2 * s.pulleyRadius - 0.05, feedEdge = 0.5 * s.beltWidth + 0.1;
      auto clearOfTheFeed = [&](double px, double py, double) {
        return px < x.axisX && std::abs(py) < feedEdge ? under : 1e300;
      };
      add("helix_outer",
          helixSweep(axis, x.outer, x.outer + 0.02, -0.02, pitch - 0.025, a0, x.turns, x.zTop, pitch, 48, clearOfTheFeed));
      add("helix_inner", helixSweep(axis, x.inner - 0.02, x.inner, -0.02, x.wallHeight, a0, x.turns, x.zTop, pitch, 48));
      break;
    }
    case ChuteType::Custom: {
      if (s.customStlPath.empty() && s.customStlData.empty())
        throw SetupError("scenario.chute.custom_stl_path is required for chute_type custom");
      TriangleMesh m = s.customStlData.empty() ? readStl(s.customStlPath)
                                               : readStlFromString(s.customStlData, "scenario.chute.custom_stl_path");
      if (!m.isClosed())
        throw SetupError("scenario.chute.custom_stl_path: the STL is not a closed surface (every edge must be shared by two triangles)");
      orientOutward(m);
      add("custom", std::move(m));
      break;
    }
  }
  return parts;
}

std::vector<ChutePart> transferParts(const ChuteSpec& s) {
  const auto [y0, y1] = acrossBelt(s);
  const double H = s.dropHeight, v = s.beltSpeed;
  const double R = s.pulleyRadius;
  std::vector<ChutePart> parts;
  ChutePart feed{"feed_belt", boxMesh(Vec3(-s.feedLength, y0, H - 0.02), Vec3(0, y1, H)), true, {}};
  feed.motion.surfaceVelocity = Vec3(v, 0, 0);
  parts.push_back(feed);
  ChutePart pulley{"head_pulley", cylinderAlongY(Vec3(0, 0, H - R), R, y0, y1), true, {}};
  pulley.motion.surfaceOmega = Vec3(0, v / R, 0);  // top of the pulley moves at +v along x
  pulley.motion.surfaceOrigin = Vec3(0, 0, H - R);
  parts.push_back(pulley);
  const bool helix = s.type == ChuteType::Tralix;
  const double xr0 = helix ? helixLayout(s).axisX - 0.6 : -0.5, xr1 = xr0 + s.receivingLength;
  ChutePart recv{"receiving_belt", boxMesh(Vec3(xr0, y0, -0.02), Vec3(xr1, y1, 0)), true, {}};
  recv.motion.surfaceVelocity = Vec3(v, 0, 0);
  parts.push_back(recv);
  // side walls: along the feed belt; for the tralix along both belts only, else the whole height;
  // none with periodic sides (the slice is the inside of an endless belt)
  if (!s.periodicSides && helix) {
    // the feed skirts go on as a head chute over the pulley to the trough's start, down to just
    // above its floor: without them a strip's stream spread sideways in its flight and half of a
    // quick run's pellets missed the trough
    const HelixLayout hx = helixLayout(s);
    for (double y : {y0 - 0.01, y1}) {
      parts.push_back({"feed_skirt", boxMesh(Vec3(-s.feedLength, y, hx.zTop + 0.02), Vec3(hx.axisX, y + 0.01, H + 0.4)), false, {}});
      parts.push_back({"receiving_skirt", boxMesh(Vec3(xr0 + 1.2, y, 0), Vec3(xr1, y + 0.01, 0.4)), false, {}});
    }
  } else if (!s.periodicSides) {
    for (double y : {y0 - 0.01, y1})
      parts.push_back({"side_wall", boxMesh(Vec3(-s.feedLength, y, -0.02), Vec3(xr1, y + 0.01, H + 0.7)), false, {}});
  }
  for (auto& p : chuteParts(s)) parts.push_back(std::move(p));
  return parts;
}

TriangleMesh chuteMesh(const ChuteSpec& s) {
  TriangleMesh m;
  for (const auto& p : chuteParts(s)) m.append(p.mesh);
  return m;
}

Region chuteRegion(const ChuteSpec& s) {
  Region r;
  const bool helix = s.type == ChuteType::Tralix;
  // with periodic sides every pellet of the slice counts (its centre may stick out a little)
  const auto [y0, y1] = acrossBelt(s);
  const HelixLayout hx = helixLayout(s);
  r.min = Vec3(0.02, helix ? -(hx.outer - hx.centreRadius) - 0.1 : y0, 0.1);
  r.max = Vec3(helix ? hx.axisX + hx.outer + 0.1 : 3.2, helix ? hx.axisY + hx.outer + 0.1 : y1, s.dropHeight - 0.05);
  // and as far along the belt as the chute reaches (the sloped face ends at x = 4.4 m: the
  // stream meets it near 3.25 m, which a region ending at 3.2 m left out)
  if (!helix)
    for (const auto& part : chuteParts(s))
      for (const auto& v : part.mesh.vertices) r.max.x() = std::max(r.max.x(), v.x() + 0.05);
  return r;
}

const std::vector<std::string>& chuteZoneNames() {
  static const std::vector<std::string> names = {"feed_belt", "free_fall", "chute", "landing", "receiving_belt"};
  return names;
}

ZoneRules chuteZones(const ChuteSpec& spec, const std::vector<ChutePart>& parts) {
  // wall roles (bits 0-3) and zones (feed_belt 0, free_fall 1, chute 2, landing 3, receiving_belt 4)
  constexpr std::uint32_t kFeed = 1, kChute = 2, kReceiving = 4, kSide = 8;
  enum Zone { FeedBelt, FreeFall, ChuteZone, Landing, ReceivingBelt };
  ZoneRules z;
  z.names = chuteZoneNames();
  for (const auto& p : parts) {
    std::uint32_t role = kChute;
    if (p.name == "feed_belt" || p.name == "head_pulley") role = kFeed;
    else if (p.name == "receiving_belt" || p.name == "receiving_skirt") role = kReceiving;
    else if (p.name == "side_wall" || p.name == "feed_skirt") role = kSide;  // (the skirts reach past the pulley)
    z.wallRoles.push_back(role);
  }
  const double landingEnd = chuteLayout(spec).landingEnd;
  constexpr double kBeltBand = 0.3;  // m above the receiving belt: a side wall's contact there is the belt's
  z.resolve = [landingEnd](std::uint32_t bits, const Vec3& c) -> int {
    const auto seen = [bits](std::uint32_t role, Zone zone) { return (bits & (role | ZoneRules::zoneBit(zone))) != 0; };
    const int onBelt = c.x() < landingEnd ? Landing : ReceivingBelt;
    if (seen(kChute, ChuteZone)) return ChuteZone;
    if (seen(kReceiving, Landing) || (bits & ZoneRules::zoneBit(ReceivingBelt))) return onBelt;
    if (seen(kFeed, FeedBelt)) return FeedBelt;
    // in flight over the feed belt (the feeder's batches landing): the feed belt's
    if (bits == 0) return c.x() < 0 ? FeedBelt : FreeFall;
    // only side walls: by place
    if (c.x() < 0) return FeedBelt;
    return c.z() < kBeltBand ? onBelt : ChuteZone;
  };
  return z;
}

double detectSteadyStart(const std::vector<ForceSample>& samples, double window, double tolerance,
                         double ForceSample::*field) {
  if (samples.empty()) return 0;
  const double tEnd = samples.back().time;
  auto meanOver = [&](double a, double b) {
    double s = 0;
    int n = 0;
    for (const auto& x : samples)
      if (x.time > a && x.time <= b) {
        s += x.*field;
        ++n;
      }
    return n ? s / n : 0.0;
  };
  double candidate = -1;
  for (double t = samples.front().time; t + 2 * window <= tEnd + 1e-9; t += window / 5) {
    const double m1 = meanOver(t, t + window), m2 = meanOver(t + window, t + 2 * window);
    const bool close = m1 > 0 && std::abs(m2 - m1) <= tolerance * std::max(m1, m2);
    if (close && candidate < 0) candidate = t;
    if (!close) candidate = -1;
  }
  if (candidate >= 0 && candidate <= tEnd - 2 * window) return candidate;
  return tEnd - 0.4 * (tEnd - samples.front().time);
}

FeederLattice feederLattice(const ChuteSpec& c, double boundingRadius, double thickness) {
  FeederLattice out;
  const double rb = boundingRadius + 0.0005;  // horizontal: a pellet at any azimuth fits its cell
  const double dz = thickness + 0.001;
  const double len = 0.3;  // m of belt filled per batch
  out.interval = len / c.beltSpeed;
  const double x0 = -c.feedLength + 0.02 + rb, y0 = -c.beltWidth / 2 + rb;
  const int nx = std::max(1, static_cast<int>(std::floor((len - 2 * rb) / (2 * rb))) + 1);
  const int ny = std::max(1, static_cast<int>(std::floor((c.beltWidth - 2 * rb) / (2 * rb))) + 1);
  // centred across the belt; the first layer's pellets 1 mm over the belt
  const double yc = y0 + 0.5 * ((c.beltWidth - 2 * rb) - (ny - 1) * 2 * rb);
  const int nz = static_cast<int>(std::floor(0.6 / dz));
  for (int k = 0; k < nz; ++k)
    for (int i = 0; i < nx; ++i)
      for (int j = 0; j < ny; ++j)
        out.slots.emplace_back(x0 + 2 * rb * i, yc + 2 * rb * j, c.dropHeight + 0.001 + 0.5 * thickness + dz * k);
  out.layerSize = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  return out;
}

double lyingThickness(const PelletModel& model) {
  double r = 0;
  for (const auto& v : model.variants)
    for (const auto& sp : v.spheres) r = std::max(r, std::hypot(sp.centre.x(), sp.centre.y()) + sp.radius);
  return 2 * r;
}

Quat lyingFlatOrientation(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 2 * std::numbers::pi);
  const double azimuth = u(rng), roll = u(rng);
  return (Eigen::AngleAxisd(azimuth, Vec3::UnitZ()) * Eigen::AngleAxisd(0.5 * std::numbers::pi, Vec3::UnitY()) *
          Eigen::AngleAxisd(roll, Vec3::UnitZ()))
      .normalized();
}

FeedInsertion feedInsertion(const ChuteSpec& c, const PelletModel& model, double density) {
  FeedInsertion out;
  double boundingRadius = 0, pelletsPerKg = 0;
  for (const auto& v : model.variants) {
    const ClumpTemplate t = ClumpTemplate::fromSpheres(model.name, v.spheres, density);
    boundingRadius = std::max(boundingRadius, t.boundingRadius);
    pelletsPerKg += v.massFraction / t.mass;
  }
  const FeederLattice lattice = feederLattice(c, boundingRadius, lyingThickness(model));
  if (lattice.layerSize == 0) return out;
  out.pelletsPerBatch = c.massFlowRate * 1000.0 / 3600.0 * lattice.interval * pelletsPerKg;
  out.layers = static_cast<int>(std::ceil(out.pelletsPerBatch / static_cast<double>(lattice.layerSize)));
  const std::size_t top = std::min(lattice.slots.size(), static_cast<std::size_t>(std::max(out.layers, 1)) * lattice.layerSize) - 1;
  // (the belt's top is at the drop height; a pellet lying on it has its centre half a
  // diameter above)
  out.topHeight = std::max(0.0, lattice.slots[top].z() - (c.dropHeight + 0.5 * model.diameter));
  out.landingTravel = c.beltSpeed * std::sqrt(2 * out.topHeight / 9.81);
  double xMax = -1e300;
  for (std::size_t k = 0; k < lattice.layerSize; ++k) xMax = std::max(xMax, lattice.slots[k].x());
  // (the slots' x are measured from the feed belt's tail at -feedLength)
  out.minFeedLength = (xMax + c.feedLength) + out.landingTravel + kFeedSettleLength;
  return out;
}

std::optional<std::string> sliceWidthProblem(const ScenarioSpec& spec) {
  const ChuteSpec& c = spec.chute;
  if (!c.periodicSides) return std::nullopt;
  double length = 0, radius = 0;
  const PelletModel model = makePelletModel(spec.pelletModel);
  for (const auto& v : model.variants)
    for (const auto& sp : v.spheres) {
      length = std::max(length, 2 * (std::abs(sp.centre.z()) + sp.radius));
      radius = std::max(radius, sp.radius);
    }
  const double cells = 3 * (2 * radius + kChuteSkinPerRadius * radius);
  const double least = std::max(2 * length, cells);
  if (c.beltWidth >= least) return std::nullopt;
  std::ostringstream m;
  m.precision(4);
  m << "must be >= " << least << " m with periodic_sides for pellet_model " << spec.pelletModel << " (got "
    << c.beltWidth << "): the slice must hold two pellet lengths (" << 2 * length << " m) and three neighbour cells ("
    << cells << " m)";
  return m.str();
}

std::optional<std::string> feedLengthProblem(const ScenarioSpec& spec) {
  const ChuteSpec& c = spec.chute;
  double density = 0;
  for (const auto& mat : spec.materials)
    if (mat.name == spec.pelletMaterial) density = mat.density;
  if (!(density > 0)) return std::nullopt;  // (an unknown pellet material is refused on its own)
  const FeedInsertion ins = feedInsertion(c, makePelletModel(spec.pelletModel), density);
  if (c.feedLength >= ins.minFeedLength) return std::nullopt;
  std::ostringstream m;
  m.precision(4);
  m << "must be >= " << ins.minFeedLength << " m for mass_flow_rate " << c.massFlowRate << " t/h over belt_width "
    << c.beltWidth << " m at belt_speed " << c.beltSpeed << " m/s (got " << c.feedLength << "): a batch of "
    << std::lround(ins.pelletsPerBatch) << " pellets stacks " << ins.layers << " lattice layers, whose top pellets fall "
    << ins.topHeight << " m and travel " << ins.landingTravel << " m along the belt before they land; on a shorter "
    << "belt they leave over the head pulley unsettled and the stream arrives in pulses";
  return m.str();
}

namespace {

/// Mass-flow insertion onto the feed belt: every `interval` s a batch of pellets on a lattice
/// over the belt, moving at belt speed; the inserted mass follows rate x time to within one
/// pellet (a running account), and each length variant keeps its mass share. Layers fill from
/// the belt up, each in a random order of its slots: the last, partly filled layer of a batch
/// covers the batch's length evenly instead of its first part (which modulated the stream's
/// mass at 1 / interval).
class BeltFeeder {
 public:
  BeltFeeder(const ChuteSpec& c, PelletSample sample, std::uint64_t seed)
      : spec_(c), sample_(std::move(sample)), rng_(seed), massRate_(c.massFlowRate * 1000.0 / 3600.0) {
    FeederLattice lattice = feederLattice(c, sample_.boundingRadius, lyingThickness(sample_.model));
    interval_ = lattice.interval;
    slots_ = std::move(lattice.slots);
    layerSize_ = std::max<std::size_t>(lattice.layerSize, 1);
    variantMass_.assign(sample_.variantMass.size(), 0.0);
  }
  /// Inserts the batch that is due, if one is; returns the time the next one is due, s.
  double operator()(Simulation& sim) {
    if (sim.time() + 1e-12 < nextTime_) return nextTime_;
    nextTime_ += interval_;
    ++batches_;
    const double target = massRate_ * batches_ * interval_;  // mass due by this batch's end
    std::size_t slot = 0;
    while (slot < slots_.size()) {
      const int v = nextVariant();
      if (inserted_ + sample_.variantMass[v] > target) break;
      if (slot % layerSize_ == 0) {  // a new layer: its slots in a random order
        const std::size_t end = std::min(slots_.size(), slot + layerSize_);
        order_.resize(end - slot);
        std::iota(order_.begin(), order_.end(), slot);
        std::shuffle(order_.begin(), order_.end(), rng_);
      }
      const Vec3& at = slots_[order_[slot % layerSize_]];
      ++slot;
      addPellet(sim, sample_, v, at, lyingFlatOrientation(rng_), Vec3(spec_.beltSpeed, 0, 0));
      inserted_ += sample_.variantMass[v];
      variantMass_[v] += sample_.variantMass[v];
      ++count_;
    }
    if (slot == slots_.size()) saturated_ = true;
    return nextTime_;
  }
  [[nodiscard]] double insertedMass() const { return inserted_; }
  [[nodiscard]] std::uint64_t count() const { return count_; }
  [[nodiscard]] bool saturated() const { return saturated_; }
  /// Time the inserted mass stands for: batches x interval, s.
  [[nodiscard]] double feedTime() const { return batches_ * interval_; }
  /// What changes as it feeds (a checkpoint); the rest follows from the spec. The random
  /// engine goes as its standard text form.
  void save(StateWriter& out) const {
    out.section("feeder");
    std::ostringstream rng;
    rng << rng_;
    out.text(rng.str());
    archiveCounters(out, *this);
  }
  void load(StateReader& in) {
    in.section("feeder");
    std::istringstream rng(in.text());
    rng >> rng_;
    if (!rng) throw CheckpointError("checkpoint's feeder random state is unreadable");
    archiveCounters(in, *this);
    if (variantMass_.size() != sample_.variantMass.size())
      throw CheckpointError("checkpoint does not match this run: pellet variants");
  }

 private:
  template <class Archive, class Self>
  static void archiveCounters(Archive& a, Self& self) {
    a.value(self.nextTime_);
    a.values(self.variantMass_);
    a.value(self.inserted_);
    a.value(self.count_);
    a.value(self.batches_);
    a.value(self.saturated_);
  }
  int nextVariant() {  // the variant furthest below its mass share
    int best = 0;
    double deficit = -1e300;
    for (std::size_t v = 0; v < variantMass_.size(); ++v) {
      const double d = sample_.model.variants[v].massFraction * (inserted_ + sample_.variantMass[v]) - variantMass_[v];
      if (d > deficit) {
        deficit = d;
        best = static_cast<int>(v);
      }
    }
    return best;
  }
  ChuteSpec spec_;
  PelletSample sample_;
  std::mt19937_64 rng_;
  double massRate_;
  double interval_ = 0.05, nextTime_ = 0;
  std::vector<Vec3> slots_;
  std::size_t layerSize_ = 1;
  std::vector<std::size_t> order_;  // the current layer's slots, shuffled
  std::vector<double> variantMass_;
  double inserted_ = 0;
  std::uint64_t count_ = 0;
  std::uint64_t batches_ = 0;
  bool saturated_ = false;
};

/// `saveOuter` writes runChute's own state first in a checkpoint; `resume`: go on from a
/// checkpoint of this replicate (read past runChute's part); `reportedBefore`: the samples the
/// earlier replicates reported.
ScenarioResult runChuteOnce(const ScenarioSpec& spec, std::uint64_t seed, RunObserver* out,
                            double p0, double p1, const std::atomic<bool>* cancel,
                            const std::function<void(StateWriter&)>& saveOuter, StateReader* resume,
                            const std::vector<ForceSample>& reportedBefore) {
  const ChuteSpec& c = spec.chute;
  const std::vector<ChutePart> parts = transferParts(c);
  Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
  for (const auto& p : parts)
    for (const auto& v : p.mesh.vertices) {
      lo = lo.cwiseMin(v);
      hi = hi.cwiseMax(v);
    }
  SimulationConfig cfg;
  cfg.timeStep = spec.timeStep;
  cfg.threads = spec.threads;
  cfg.threadBudget = spec.threadBudget;
  cfg.reorderEveryRebuilds = kReorderEveryRebuilds;
  cfg.skinPerRadius = kChuteSkinPerRadius;
  cfg.pointSphereOrientations = spec.snapshotInterval > 0;  // only snapshots report them
  // pellets leaving this box (off the receiving belt's end, over the sides) are removed
  cfg.domainMin = Vec3(lo.x() - 0.1, lo.y() - 0.05, -0.3);
  cfg.domainMax = Vec3(hi.x() + 0.3, hi.y() + 0.05, c.dropHeight + 0.7);
  if (c.periodicSides) {  // the period is the belt slice
    cfg.periodic = {false, true, false};
    cfg.domainMin.y() = -c.beltWidth / 2;
    cfg.domainMax.y() = c.beltWidth / 2;
  }
  cfg.escape = SimulationConfig::EscapePolicy::Remove;
  Simulation sim(cfg);
  addMaterials(sim, spec);
  const MaterialId pellet = materialByName(sim, spec.pelletMaterial, "scenario.pellet_material");
  const MaterialId wall = materialByName(sim, c.wallMaterial, "scenario.chute.wall_material");
  const MaterialId belt = materialByName(sim, c.beltMaterial, "scenario.chute.belt_material");
  for (const auto& p : parts) sim.addWall(p.name, p.mesh, p.belt ? belt : wall, p.motion);
  PelletSample sample = registerModel(sim, makePelletModel(spec.pelletModel), pellet, spec.bond);
  auto feeder = std::make_shared<BeltFeeder>(c, sample, seed);
  // (a timed hook: between its batches the run goes on in batched steps; the first call, after
  // the first step, learns the due time - also that of a loaded checkpoint's feeder)
  sim.setTimedHook([feeder](Simulation& s) { return (*feeder)(s); }, 0.0);
  if (!resume) (*feeder)(sim);  // the first batch at t = 0

  ScenarioResult r;
  // the fastest impact: the stream off the belt falling the whole drop (~10.4 m/s at 4.7 m, 4 m/s)
  r.warnings = sim.checkTimeStep(std::sqrt(2 * 9.81 * c.dropHeight + c.beltSpeed * c.beltSpeed)).warnings;
  const ZoneRules zones = chuteZones(c, parts);
  SeriesObserver obs(r, out, chuteRegion(c), 0.0, c.duration, p0, p1, spec.snapshotInterval, &zones);
  obs.enableCheckpoints([&](const Simulation& s, StateWriter& w) {
    saveOuter(w);
    feeder->save(w);
    s.saveState(w);
    obs.saveSeries(w);
  });
  if (resume) {
    feeder->load(*resume);
    sim.loadState(*resume);
    obs.loadSeries(*resume, reportedBefore);
    if (!resume->atEnd()) throw CheckpointError("checkpoint has trailing bytes");
  }
  const RunResult rr = sim.run(c.duration, spec.outputInterval, &obs, cancel, 0.0);
  r.cancelled = rr.cancelled;
  sim.removeEscapedBodies();  // (those that left since the last rebuild: not in the counts)
  r.steps = sim.stepCount();
  r.pellets = static_cast<std::uint32_t>(feeder->count());
  r.spheres = static_cast<std::uint32_t>(sim.spheres().size());
  r.sampleMassKg = feeder->insertedMass();
  const double window = c.steadyStart >= 0 ? c.steadyStart : detectSteadyStart(r.samples);
  r.summary = summarizeSamples(r.samples, window, &zones);
  // residence time in each zone (Little's law: the mean number of pellets in it over the
  // pellets fed per second)
  const double pelletsPerSecond = feeder->feedTime() > 0 ? static_cast<double>(feeder->count()) / feeder->feedTime() : 0.0;
  for (const auto& name : zones.names) {
    const double n = r.summary.extras["zone_" + name + "_pellets"];
    r.summary.extras["zone_" + name + "_residence_time"] = pelletsPerSecond > 0 ? n / pelletsPerSecond : 0.0;
  }
  r.summary.extras["inserted_mass_kg"] = feeder->insertedMass();
  r.summary.extras["feed_time_s"] = feeder->feedTime();
  r.summary.extras["inserted_pellets"] = static_cast<double>(feeder->count());
  r.summary.extras["removed_bodies"] = static_cast<double>(sim.removedBodies());
  r.summary.extras["neighbor_rebuilds"] = static_cast<double>(sim.neighborRebuilds());
  r.summary.extras["pellets_in_domain_end"] = static_cast<double>(sim.bodies().size());
  r.summary.extras["mass_flow_t_per_h"] = c.massFlowRate;
  r.summary.extras["feeder_saturated"] = feeder->saturated() ? 1.0 : 0.0;
  r.summary.extras["steady_detected"] = c.steadyStart >= 0 ? 0.0 : 1.0;
  std::size_t inRegion = 0;
  for (const auto& s : r.samples) inRegion = std::max<std::size_t>(inRegion, s.particles);
  r.summary.extras["max_pellets_in_chute"] = static_cast<double>(inRegion);
  return r;
}

}  // namespace

namespace {
// A finished replicate's result (the first one's is the run's, completed by the others').
template <class Archive, class Result>
void archiveResult(Archive& a, Result& r) {
  a.section("replicate result");
  a.values(r.samples);
  a.value(r.summary.windowStart);
  a.value(r.summary.windowEnd);
  a.value(r.summary.normal);
  a.value(r.summary.tangential);
  a.value(r.summary.tangentialToNormal);
  a.entries(r.summary.extras);
  a.value(r.pellets);
  a.value(r.spheres);
  a.value(r.sampleMassKg);
  a.value(r.steps);
  a.texts(r.warnings);
}
void saveResult(StateWriter& w, const ScenarioResult& r) {
  archiveResult(w, r);
  saveSnapshots(w, r.snapshots);
}
void loadResult(StateReader& in, ScenarioResult& r) {
  archiveResult(in, r);
  loadSnapshots(in, r.snapshots);
}
}  // namespace

ScenarioResult runChute(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel,
                        const std::string* resumeFrom) {
  const ChuteSpec& c = spec.chute;
  if (!(c.beltSpeed > 0 && c.beltSpeed <= 20))
    throw SetupError("scenario.chute.belt_speed must be in (0, 20] m/s, got " + std::to_string(c.beltSpeed));
  if (!(c.massFlowRate > 0 && c.massFlowRate <= 20000))
    throw SetupError("scenario.chute.mass_flow_rate must be in (0, 20000] t/h, got " + std::to_string(c.massFlowRate));
  if (!(c.beltWidth >= 0.05 && c.beltWidth <= 3)) throw SetupError("scenario.chute.belt_width must be in [0.05, 3] m");
  if (!(c.dropHeight >= 0.5 && c.dropHeight <= 30)) throw SetupError("scenario.chute.drop_height must be in [0.5, 30] m");
  if (!(c.duration > 0 && c.duration <= 600)) throw SetupError("scenario.chute.duration must be in (0, 600] s");
  if (c.replicates < 1 || c.replicates > 10) throw SetupError("scenario.chute.replicates must be in [1, 10]");
  if (c.periodicSides && !chuteRepeatsAcrossBelt(c.type))
    throw SetupError(std::string("scenario.chute.periodic_sides: only rockbox, sloped, hood and hood_spoon repeat across "
                                 "the belt; chute_type ") + chuteTypeName(c.type) + " needs side walls (periodic_sides false)");
  if (!(c.feedLength >= 0.5 && c.receivingLength >= 1.0))
    throw SetupError("scenario.chute: feed_length must be >= 0.5 m and receiving_length >= 1 m");
  if (const auto problem = sliceWidthProblem(spec)) throw SetupError("scenario.chute.belt_width " + *problem);
  if (const auto problem = feedLengthProblem(spec)) throw SetupError("scenario.chute.feed_length " + *problem);
  if (out) out->onPhase("flow");
  ScenarioResult total;
  std::vector<double> normalMeans, tangentialMeans;
  std::vector<ForceSample> reported;  // what the finished replicates reported, in order
  int first = 0;
  std::optional<StateReader> resume;
  if (resumeFrom) {
    resume.emplace(*resumeFrom);
    resume->section("chute");
    resume->value(first);
    resume->values(normalMeans);
    resume->values(tangentialMeans);
    resume->values(reported);
    if (first < 0 || first >= c.replicates || normalMeans.size() != static_cast<std::size_t>(first))
      throw CheckpointError("checkpoint does not match this run: replicates");
    if (first > 0) loadResult(*resume, total);
  }
  for (int k = first; k < c.replicates; ++k) {
    const double p0 = static_cast<double>(k) / c.replicates, p1 = static_cast<double>(k + 1) / c.replicates;
    auto saveOuter = [&](StateWriter& w) {
      w.section("chute");
      w.value(k);
      w.values(normalMeans);
      w.values(tangentialMeans);
      w.values(reported);
      if (k > 0) saveResult(w, total);
    };
    ScenarioResult r = runChuteOnce(spec, spec.seed + static_cast<std::uint64_t>(k), out, p0, p1, cancel, saveOuter,
                                    k == first && resume ? &*resume : nullptr, reported);
    reported.insert(reported.end(), r.samples.begin(), r.samples.end());
    normalMeans.push_back(r.summary.normal.mean);
    tangentialMeans.push_back(r.summary.tangential.mean);
    if (k == 0) {
      total = std::move(r);
    } else {
      total.steps += r.steps;
      total.pellets += r.pellets;
      total.cancelled = total.cancelled || r.cancelled;
      total.summary.extras["replicate_" + std::to_string(k) + "_mean_normal_force"] = r.summary.normal.mean;
    }
    if (total.cancelled) break;
  }
  total.summary.extras["replicates"] = static_cast<double>(normalMeans.size());
  total.summary.extras["replicate_0_mean_normal_force"] = normalMeans.front();
  if (normalMeans.size() >= 2) {
    // the CI across replicates (Student's t over replicate means) replaces the batch-means one
    auto across = [](const std::vector<double>& v) {
      MeanWithCi ci;
      double m = 0;
      for (double x : v) m += x;
      m /= static_cast<double>(v.size());
      double s2 = 0;
      for (double x : v) s2 += (x - m) * (x - m);
      s2 /= static_cast<double>(v.size() - 1);
      const double h = studentT975(static_cast<int>(v.size()) - 1) * std::sqrt(s2 / v.size());
      ci.mean = m;
      ci.low = m - h;
      ci.high = m + h;
      ci.batches = static_cast<int>(v.size());
      return ci;
    };
    total.summary.normal = across(normalMeans);
    total.summary.tangential = across(tangentialMeans);
    total.summary.tangentialToNormal = total.summary.normal.mean > 0 ? total.summary.tangential.mean / total.summary.normal.mean : 0;
  }
  return total;
}

}  // namespace pelletdem::solver::scenarios
