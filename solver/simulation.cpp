#include "solver/simulation.hpp"

#include "solver/body_drift_batch.hpp"
#include "solver/normal_impact.hpp"
#include "solver/pair_contact_batch.hpp"
#include "solver/pair_search_kernel.hpp"
#include "solver/rigid_rotation.hpp"

#include "solver/spin_barrier.hpp"
#include "solver/thread_balance.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <sstream>

#include <omp.h>

namespace pelletdem::solver {

namespace {
inline __attribute__((always_inline)) Quat expMap(const Vec3& rotationVector) {
  const double t2 = rotationVector.squaredNorm();
  if (t2 < 1e-4) {
    // series of cos(t/2) and sin(t/2)/t: exact to ~1e-14 below 0.01 rad (a step turns far less)
    const double w = 1.0 - t2 / 8.0 + t2 * t2 / 384.0;
    const double k = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0;
    return Quat(w, k * rotationVector.x(), k * rotationVector.y(), k * rotationVector.z());
  }
  const double angle = std::sqrt(t2);
  return Quat(Eigen::AngleAxisd(angle, rotationVector / angle));
}
// An isotropic body's orientation after a drift at angular velocity w (the exponential map).
inline __attribute__((always_inline)) void turnIsotropic(Quat& q, const Vec3& w, double dt) {
  q = quatProduct(expMap(dt * w), q);
  if (std::abs(q.squaredNorm() - 1.0) > 1e-12) q.normalize();  // rounding drift only
}
// The three principal moments equal: a sphere (or an isotropic clump), its orientation turns
// by the exponential map and affects no force.
inline bool isotropic(const Vec3& inertia) { return inertia.x() == inertia.y() && inertia.y() == inertia.z(); }
// The symmetry axis (0, 1 or 2) of a symmetric top, whose principal moments have exactly two
// equal (ClumpTemplate::fromSpheres makes them so); -1 when all three differ. Isotropic bodies
// are taken before.
inline int symmetryAxis(const Vec3& inertia) {
  if (inertia.y() == inertia.z()) return 0;
  if (inertia.x() == inertia.z()) return 1;
  if (inertia.x() == inertia.y()) return 2;
  return -1;
}
// The triangles in the wall's current position with their planes: a sphere farther from a
// triangle's plane than its reach cannot touch it (the plane test before the closest point).
void refreshWorldPlanes(Wall& w) {
  w.worldTriangles.resize(w.mesh.triangles.size());
  for (std::size_t t = 0; t < w.mesh.triangles.size(); ++t) {
    const auto& tri = w.mesh.triangles[t];
    const Vec3 &a = w.worldVertices[tri[0]], &b = w.worldVertices[tri[1]], &c = w.worldVertices[tri[2]];
    const Vec3 n = (b - a).cross(c - a);
    const double len = n.norm();
    // (a zero normal: the plane test always passes)
    const Vec3 unit = len > 0 ? Vec3(n / len) : Vec3::Zero();
    w.worldTriangles[t] = {a, b, c, unit, unit.cross(b - a), unit.cross(c - b), unit.cross(a - c),
                           tri[0], tri[1], tri[2]};
  }
}
// One empty buffer per thread of a team (cleared all, also those of threads the runtime does
// not give; kept across rebuilds, so no allocation once they have grown).
template <class Buffers>
void clearThreadBuffers(Buffers& buffers, int team) {
  if (buffers.size() < static_cast<std::size_t>(team)) buffers.resize(team);
  for (auto& b : buffers) b.items.clear();
}
// Whether p lies at least `reach` from the plane of wall w's triangle t (then no point of the
// triangle is nearer than `reach`).
inline bool beyondPlane(const Wall::WorldTriangle& tri, const Vec3& p, double reach) {
  const double s = (p - tri.a).dot(tri.normal);
  return s * s >= reach * reach;
}
std::string vecStr(const Vec3& v) {
  std::ostringstream s;
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}
}  // namespace

double rayleighTime(double radius, double density, double youngs, double poisson) {
  const double g = youngs / (2 * (1 + poisson));
  return std::numbers::pi * radius * std::sqrt(density / g) / (0.1631 * poisson + 0.8766);
}

Simulation::Simulation(SimulationConfig config) : config_(std::move(config)) {
  if (!(config_.timeStep > 0 && std::isfinite(config_.timeStep)))
    throw SetupError("time_step must be > 0 s");
  if (!(config_.domainMax.array() > config_.domainMin.array()).all())
    throw SetupError("domain max must be above domain min in every direction");
  if (config_.threads < 1) throw SetupError("threads must be >= 1");
  if (config_.skin < 0) throw SetupError("skin must be >= 0 m");
  if (!(config_.skinPerRadius > 0 && config_.skinPerRadius <= 4))
    throw SetupError("skin per radius must be in (0, 4] largest sphere radii");
  escapeMin_ = config_.domainMin;
  escapeMax_ = config_.domainMax;
  for (int d = 0; d < 3; ++d)
    if (config_.periodic[d]) {
      periodic_ = true;
      period_[d] = config_.domainMax[d] - config_.domainMin[d];
      escapeMin_[d] = -std::numeric_limits<double>::infinity();
      escapeMax_[d] = std::numeric_limits<double>::infinity();
    }
}

void Simulation::wrapPeriodic() {
  // A pellet moves as a whole (its bonds and clump stay intact): the shift that brings its first
  // sphere's body into [min, max) along each periodic axis moves all of its bodies and spheres.
  const std::size_t ns = spheres_.size();
  std::size_t s = 0;
  while (s < ns) {
    std::size_t e = s + 1;
    while (e < ns && spheres_.pellet[e] == spheres_.pellet[s]) ++e;
    const Vec3 shift = periodicShift(bodies_.position[spheres_.body[s]]);
    if (!shift.isZero(0)) {
      BodyIndex last = kInvalidIndex;
      for (std::size_t k = s; k < e; ++k) {
        spheres_.position[k] += shift;
        if (spheres_.body[k] != last) bodies_.position[spheres_.body[k]] += shift;
        last = spheres_.body[k];
      }
    }
    s = e;
  }
}

Vec3 Simulation::periodicShift(const Vec3& x) const {
  Vec3 shift = Vec3::Zero();
  for (int d = 0; d < 3; ++d)
    if (config_.periodic[d]) shift[d] = -period_[d] * std::floor((x[d] - config_.domainMin[d]) / period_[d]);
  return shift;
}

std::uint64_t Simulation::cellKey(const Vec3& x) const {
  return grid_.key(periodic_ ? Vec3(x + periodicShift(x)) : x);
}

TemplateId Simulation::addClumpTemplate(ClumpTemplate t) {
  templates_.push_back(std::move(t));
  return static_cast<TemplateId>(templates_.size() - 1);
}

BodyIndex Simulation::addSphereWithMass(const Vec3& position, double radius, double mass,
                                        MaterialId material, const Vec3& velocity,
                                        const Vec3& omega, std::uint32_t pellet) {
  if (!(radius > 0)) throw SetupError("sphere radius must be > 0 m");
  if (!(mass > 0)) throw SetupError("sphere mass must be > 0 kg");
  if (material >= materials_.size()) throw SetupError("sphere material is unknown");
  const auto b = static_cast<BodyIndex>(bodies_.size());
  const double inertia = 0.4 * mass * radius * radius;
  bodies_.position.push_back(position);
  bodies_.velocity.push_back(velocity);
  bodies_.orientation.push_back(Quat::Identity());
  bodies_.rotation.push_back(Mat3::Identity());
  bodies_.angularMomentum.push_back(inertia * omega);
  bodies_.angularVelocity.push_back(omega);
  bodies_.mass.push_back(mass);
  bodies_.principalInertia.push_back(Vec3::Constant(inertia));
  bodies_.inverseInertia.push_back(Vec3::Constant(1.0 / inertia));
  bodies_.firstSphere.push_back(static_cast<std::uint32_t>(spheres_.size()));
  bodies_.sphereCount.push_back(1);
  bodies_.force.push_back(mass * config_.gravity);  // until its first force pass: its weight
  bodies_.torque.push_back(Vec3::Zero());
  spheres_.position.push_back(position);
  spheres_.velocity.push_back(velocity);
  spheres_.radius.push_back(radius);
  spheres_.body.push_back(b);
  spheres_.pellet.push_back(pellet);
  spheres_.material.push_back(material);
  spheres_.localOffset.push_back(Vec3::Zero());
  spheres_.force.push_back(Vec3::Zero());
  spheres_.torque.push_back(Vec3::Zero());
  bodies_.motion.push_back(classifyMotion(b));
  notePairShape(radius, mass, minInertia(b));
  nextPellet_ = std::max(nextPellet_, pellet + 1);
  maxRadius_ = std::max(maxRadius_, radius);
  forceRebuild_ = true;
  return b;
}

BodyIndex Simulation::addSphere(const Vec3& position, double radius, MaterialId material,
                                const Vec3& velocity, const Vec3& omega, long pellet) {
  if (material >= materials_.size()) throw SetupError("sphere material is unknown");
  const double mass = materials_.material(material).density * 4.0 / 3.0 * std::numbers::pi *
                      radius * radius * radius;
  const std::uint32_t p = pellet < 0 ? nextPellet_ : static_cast<std::uint32_t>(pellet);
  return addSphereWithMass(position, radius, mass, material, velocity, omega, p);
}

BodyIndex Simulation::addClump(TemplateId t, const Vec3& position, const Quat& orientation,
                               MaterialId material, const Vec3& velocity, const Vec3& omega) {
  const ClumpTemplate& tp = templates_.at(t);
  if (material >= materials_.size()) throw SetupError("clump material is unknown");
  const auto b = static_cast<BodyIndex>(bodies_.size());
  const Quat q = (orientation * tp.principalToInput).normalized();
  const Mat3 r = q.toRotationMatrix();
  const Vec3 iw = tp.principalInertia;
  bodies_.position.push_back(position);
  bodies_.velocity.push_back(velocity);
  bodies_.orientation.push_back(q);
  bodies_.rotation.push_back(q.toRotationMatrix());
  bodies_.angularMomentum.push_back(r * iw.asDiagonal() * r.transpose() * omega);
  bodies_.angularVelocity.push_back(omega);
  bodies_.mass.push_back(tp.mass);
  bodies_.principalInertia.push_back(iw);
  bodies_.inverseInertia.push_back(iw.cwiseInverse());
  bodies_.firstSphere.push_back(static_cast<std::uint32_t>(spheres_.size()));
  bodies_.sphereCount.push_back(static_cast<std::uint32_t>(tp.spheres.size()));
  bodies_.force.push_back(tp.mass * config_.gravity);
  bodies_.torque.push_back(Vec3::Zero());
  const std::uint32_t pellet = nextPellet_++;
  for (const auto& s : tp.spheres) {
    const Vec3 x = position + r * s.centre;
    spheres_.position.push_back(x);
    spheres_.velocity.push_back(velocity + omega.cross(x - position));
    spheres_.radius.push_back(s.radius);
    spheres_.body.push_back(b);
    spheres_.pellet.push_back(pellet);
    spheres_.material.push_back(material);
    spheres_.localOffset.push_back(s.centre);
    spheres_.force.push_back(Vec3::Zero());
    spheres_.torque.push_back(Vec3::Zero());
    maxRadius_ = std::max(maxRadius_, s.radius);
    notePairShape(s.radius, tp.mass, minInertia(b));
  }
  bodies_.motion.push_back(classifyMotion(b));
  forceRebuild_ = true;
  return b;
}

std::uint32_t Simulation::addBondedPellet(TemplateId t, const Vec3& position,
                                          const Quat& orientation, MaterialId material,
                                          const BondParams& bond, const Vec3& velocity,
                                          const Vec3& omega) {
  const ClumpTemplate& tp = templates_.at(t);
  const Mat3 r = (orientation * tp.principalToInput).normalized().toRotationMatrix();
  double sumVolume = 0;
  for (const auto& s : tp.spheres) sumVolume += s.radius * s.radius * s.radius;
  const std::uint32_t pellet = nextPellet_;
  const auto first = static_cast<SphereIndex>(spheres_.size());
  for (const auto& s : tp.spheres) {
    const Vec3 x = position + r * s.centre;
    // share the union mass in proportion to the sphere volumes: the pellet weighs the same
    // bonded or rigid
    const double m = tp.mass * s.radius * s.radius * s.radius / sumVolume;
    addSphereWithMass(x, s.radius, m, material, velocity + omega.cross(x - position), omega,
                      pellet);
  }
  for (std::size_t i = 0; i < tp.spheres.size(); ++i)
    for (std::size_t j = i + 1; j < tp.spheres.size(); ++j) {
      const auto& si = tp.spheres[i];
      const auto& sj = tp.spheres[j];
      if ((si.centre - sj.centre).norm() <= (si.radius + sj.radius) * (1 + 1e-9)) {
        const double rb = std::min({bond.radius, si.radius, sj.radius});
        bonds_.add(first + static_cast<SphereIndex>(i), first + static_cast<SphereIndex>(j), rb,
                   (si.centre - sj.centre).norm(), bond);
      }
    }
  bondIncidenceDirty_ = true;
  nextPellet_ = pellet + 1;
  return pellet;
}

WallId Simulation::addWall(std::string name, TriangleMesh mesh, MaterialId material,
                           WallMotion motion) {
  if (material >= materials_.size()) throw SetupError("wall '" + name + "' material is unknown");
  if (mesh.triangles.empty()) throw SetupError("wall '" + name + "' has no triangles");
  const double an = motion.axis.norm();
  if ((motion.kind == WallMotion::Kind::Rotation || motion.kind == WallMotion::Kind::Hinge) &&
      !(an > 0))
    throw SetupError("wall '" + name + "' rotation axis must be non-zero");
  if (an > 0) motion.axis /= an;
  mesh.weld(1e-9);
  Wall w;
  w.name = std::move(name);
  w.mesh = std::move(mesh);
  w.material = material;
  w.motion = motion;
  w.worldVertices = w.mesh.vertices;
  w.verticesAtRebuild = w.mesh.vertices;
  refreshWorldPlanes(w);
  walls_.push_back(std::move(w));
  ++wallsVersion_;  // (the threads' views of the walls are void: the vector may have moved)
  updateWalls(time_);
  forceRebuild_ = true;
  staticBinsDirty_ = true;
  return static_cast<WallId>(walls_.size() - 1);
}

void Simulation::setWallMotion(WallId w, const WallMotion& motion) {
  Wall& wall = walls_.at(w);
  WallMotion m = motion;
  const double an = m.axis.norm();
  if ((m.kind == WallMotion::Kind::Rotation || m.kind == WallMotion::Kind::Hinge) && !(an > 0))
    throw SetupError("wall '" + wall.name + "' rotation axis must be non-zero");
  if (an > 0) m.axis /= an;
  wall.motion = m;
  ++wallsVersion_;
  retrialTeams();
  updateWalls(time_);
  staticBinsDirty_ = true;  // the wall may have changed between fixed and moving
  forceRebuild_ = true;
}

void Simulation::setBodyVelocity(BodyIndex b, const Vec3& v, const Vec3& omega) {
  bodies_.velocity[b] = v;
  const Mat3 r = bodies_.orientation[b].toRotationMatrix();
  bodies_.angularMomentum[b] = r * bodies_.principalInertia[b].asDiagonal() * r.transpose() * omega;
  bodies_.angularVelocity[b] = omega;
  updateSpheresFromBodies();
}

void Simulation::setBodyPose(BodyIndex b, const Vec3& position, const Quat& orientation) {
  const Vec3 omega = bodies_.angularVelocity[b];
  bodies_.position[b] = position;
  bodies_.orientation[b] = orientation.normalized();
  const Mat3 r = bodies_.orientation[b].toRotationMatrix();
  bodies_.rotation[b] = r;
  bodies_.angularMomentum[b] = r * bodies_.principalInertia[b].asDiagonal() * r.transpose() * omega;
  updateSpheresFromBodies();
  forceRebuild_ = true;
}

double Simulation::minInertia(BodyIndex b) const { return bodies_.principalInertia[b].minCoeff(); }

Simulation::PairConstants Simulation::pairConstantsOf(double ri, double rj, double mi, double mj, double ii,
                                                      double ij, double dt) {
  return {ri * rj / (ri + rj), mi * mj / (mi + mj), ii * ij / (ii + ij) / dt};
}

Simulation::PairConstants Simulation::pairConstants(std::uint32_t i, std::uint32_t j) const {
  const BodyIndex bi = spheres_.body[i], bj = spheres_.body[j];
  return pairConstantsOf(spheres_.radius[i], spheres_.radius[j], bodies_.mass[bi], bodies_.mass[bj], minInertia(bi),
                         minInertia(bj), config_.timeStep);
}

void Simulation::notePairShape(double radius, double mass, double minInertia) {
  if (pairShapes_ == PairShapes::None) {
    pairShapes_ = PairShapes::One;
    shapeRadius_ = radius;
    shapeMass_ = mass;
    shapeMinInertia_ = minInertia;
  } else if (radius != shapeRadius_ || mass != shapeMass_ || minInertia != shapeMinInertia_) {
    pairShapes_ = PairShapes::Several;
  }
}

namespace {
// Wall w in its place at time t. A value that does not change is not written again: a write
// takes the line from every other core that reads it (a fixed wall's every step).
void placeWall(Wall& w, double t) {
  auto put = [](auto& field, const auto& value) {
    if (field != value) field = value;
  };
  const double angle = w.motion.angleAt(t);
  put(w.rotation, (angle != 0) ? Mat3(Eigen::AngleAxisd(angle, w.motion.axis)) : Mat3::Identity());
  put(w.translation, w.motion.displacementAt(t));
  put(w.angularVelocity, Vec3(w.motion.currentAngularSpeed(t) * w.motion.axis));
  put(w.velocity, w.motion.currentVelocity(t));
  if (w.motion.kind == WallMotion::Kind::Fixed) return;
  for (std::size_t v = 0; v < w.mesh.vertices.size(); ++v)
    w.worldVertices[v] = w.rotation * (w.mesh.vertices[v] - w.motion.origin) + w.motion.origin + w.translation;
  refreshWorldPlanes(w);
}
}  // namespace

namespace {
// The load balance's timing of one section of a thread's work (rebalanceThreads): the seconds
// from its construction to its destruction added to *into; nothing when into is null (a step
// that is not timed).
class SectionTimer {
 public:
  explicit SectionTimer(double* into) : into_(into) {
    if (into_) start_ = std::chrono::steady_clock::now();
  }
  ~SectionTimer() {
    if (into_) *into_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  SectionTimer(const SectionTimer&) = delete;
  SectionTimer& operator=(const SectionTimer&) = delete;

 private:
  double* into_;
  std::chrono::steady_clock::time_point start_;
};
}  // namespace

void Simulation::updateWalls(double t) {
  for (auto& w : walls_) placeWall(w, t);
}

void Simulation::placeWallView(WallWork& work, int me, double t) {
  if (work.viewVersion != wallsVersion_) {
    work.mirror.clear();
    work.view.assign(walls_.size(), nullptr);
    std::size_t moving = 0;
    for (const Wall& w : walls_) moving += w.motion.kind != WallMotion::Kind::Fixed;
    work.mirror.reserve(me != 0 ? moving : 0);  // (no reallocation below: the views stay valid)
    for (std::size_t w = 0; w < walls_.size(); ++w) {
      if (me != 0 && walls_[w].motion.kind != WallMotion::Kind::Fixed) {
        work.mirror.push_back(walls_[w]);  // (copied by the thread that reads it: its cache)
        work.view[w] = &work.mirror.back();
      } else {
        work.view[w] = &walls_[w];
      }
    }
    work.viewVersion = wallsVersion_;
  }
  for (Wall& m : work.mirror) placeWall(m, t);
}

void Simulation::updateSpheresFromBodies() {
  const auto n = static_cast<std::ptrdiff_t>(bodies_.size());
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t b = 0; b < n; ++b) updateBodySpheres(static_cast<BodyIndex>(b), true);
}

void Simulation::prepare() {
  if (prepared_) return;
  finalizeTables();
  prepared_ = true;
  updateWalls(time_);
  updateSpheresFromBodies();
  // The set-up evaluation only supplies the forces of the first half kick: no time passes, so the
  // incremental history (tangential springs, bond loads) must not grow by v * dt here (it did,
  // which doubled a bond's load after the first step and pre-loaded every initial contact).
  historyDt_ = 0;
  computeForces();
  historyDt_ = config_.timeStep;
}

void Simulation::finalizeTables() {
  materials_.finalize();
  // every pair of materials that can touch needs an interaction: no silent default
  std::vector<std::uint8_t> used(materials_.size(), 0);
  for (MaterialId m : spheres_.material) used[m] = 1;
  for (MaterialId a = 0; a < materials_.size(); ++a) {
    if (!used[a]) continue;
    for (MaterialId b = 0; b < materials_.size(); ++b)
      if (used[b] && !materials_.hasInteraction(a, b))
        throw SetupError("no interaction defined between materials '" + materials_.material(a).name +
                         "' and '" + materials_.material(b).name + "'");
    for (const auto& w : walls_)
      if (!materials_.hasInteraction(a, w.material))
        throw SetupError("no interaction defined between materials '" + materials_.material(a).name +
                         "' and wall '" + w.name + "' material '" +
                         materials_.material(w.material).name + "'");
  }
}

bool Simulation::pairExcluded(SphereIndex i, SphereIndex j) const {
  if (spheres_.body[i] == spheres_.body[j]) return true;
  if (spheres_.pellet[i] != spheres_.pellet[j] || sphereBondStart_.empty()) return false;
  for (std::uint32_t k = sphereBondStart_[i]; k < sphereBondStart_[i + 1]; ++k) {
    const std::uint32_t bi = sphereBonds_[k];
    if (!bonds_.broken[bi] && (bonds_.a[bi] == j || bonds_.b[bi] == j)) return true;
  }
  return false;
}

bool Simulation::needsRebuild() const {
  if (forceRebuild_) return true;
  if (positionAtRebuild_.size() != spheres_.size()) return true;
  Displacements moved;  // (before a run: one pass, serial)
  for (std::size_t i = 0; i < spheres_.size(); ++i) moved.add(spheres_.position[i] - positionAtRebuild_[i]);
  return rebuildDue(moved);
}

bool Simulation::rebuildDue(const Displacements& d, const WallWork* view) const {
  // a pair not in the lists was >= r_i + r_j + skin apart: it touches only after a relative
  // displacement |d_i - d_j| > skin, and |d_i - d_j| <= 2 max |d| and <= |hi - lo|
  const double maxDisp = std::sqrt(d.max2);
  // (std::min keeps the first on a NaN: a non-finite sphere is left to the escape check)
  const double relative = std::min(2 * maxDisp, (d.hi - d.lo).norm());
  return forceRebuild_ || relative > skin_ || wallsMovedTooFar(maxDisp, view);
}

void Simulation::startBusyTimings(int nt) {
  if (busyTeam_ == nt) return;  // (going on: the same team, the same shares)
  // the timings of another team, or of the shares before a rebalance, are void
  for (ThreadSlot& slot : batchSlots_) slot.busySeconds = 0, slot.driftSeconds = 0, slot.measured = 0;
  busyTeam_ = nt;
}

void Simulation::rebalanceThreads() {
  // (between batches, so no thread's share changes inside one; the threads' pair lists are
  // built anew after every rebuild)
  const int nt = busyTeam_;
  if (nt < 2 || nt != teamSize() || batchSlots_.size() < static_cast<std::size_t>(nt)) {
    busyTeam_ = 0;  // (the next batch starts its timings afresh)
    return;
  }
  std::vector<double> busy(nt), drift(nt);
  for (int t = 0; t < nt; ++t) {
    if (batchSlots_[t].measured < 32) return;  // too few steps yet: go on measuring
    busy[t] = batchSlots_[t].busySeconds;
    drift[t] = batchSlots_[t].driftSeconds;
  }
  busyTeam_ = 0;
  for (std::vector<double>* split : {&threadSplit_, &driftSplit_}) {
    if (split->size() == static_cast<std::size_t>(nt) + 1) continue;
    split->assign(nt + 1, 0.0);
    for (int t = 0; t <= nt; ++t) (*split)[t] = static_cast<double>(t) / nt;
  }
  threadSplit_ = rebalancedSplit(threadSplit_, busy);
  driftSplit_ = rebalancedSplit(driftSplit_, drift);  // (unchanged where a time is not positive)
}

void Simulation::rebuildNeighbors(const std::vector<std::uint32_t>* newToOld) {
  ++rebuilds_;
  rebalanceThreads();
  const std::size_t n = spheres_.size();
  skin_ = config_.skin > 0 ? config_.skin : config_.skinPerRadius * maxRadius_;
  const double cellSize = std::max(2 * maxRadius_ + skin_, 1e-6);
  if (cellSize != grid_.cellSize || gridOrigin_ != config_.domainMin) {
    grid_.origin = config_.domainMin;
    grid_.cellSize = cellSize;
    const Vec3 extent = config_.domainMax - config_.domainMin;
    for (int d = 0; d < 3; ++d) {
      // a periodic axis has whole cells only (the last one takes the remainder) so that they
      // tile the period; at least 3, or a cell's two neighbours would be one cell
      grid_.dims[d] = std::max(1LL, static_cast<long long>(config_.periodic[d] ? std::floor(extent[d] / cellSize)
                                                                                : std::ceil(extent[d] / cellSize)));
      if (config_.periodic[d] && grid_.dims[d] < 3)
        throw SetupError("periodic direction " + std::string(1, "xyz"[d]) + ": the domain's extent " +
                         std::to_string(extent[d]) + " m must be at least 3 cells = 3 x (largest diameter + skin) = " +
                         std::to_string(3 * cellSize) + " m");
    }
    if (static_cast<double>(grid_.dims[0]) * grid_.dims[1] * grid_.dims[2] > 4e18)
      throw SetupError("domain too large for the cell grid; shrink the domain");
    gridOrigin_ = config_.domainMin;
    staticBinsDirty_ = true;
  }

  if (periodic_) wrapPeriodic();
  // spheres into cells: sort by cell key (deterministic; cost independent of empty cells)
  sphereCell_.resize(n);
  {
    auto& entries = cellEntries_;
    entries.resize(n);
    // (a pellet is wrapped as a whole, so a sphere may stick out of a periodic side: its cell
    // is that of its image x + sphereWrap_, a multiple of the period on each axis)
    if (periodic_) sphereWrap_.resize(n);
#pragma omp parallel for schedule(static) num_threads(teamSize())
    for (std::size_t i = 0; i < n; ++i) {
      if (periodic_) {
        sphereWrap_[i] = periodicShift(spheres_.position[i]);
        sphereCell_[i] = grid_.key(Vec3(spheres_.position[i] + sphereWrap_[i]));
      } else {
        sphereCell_[i] = grid_.key(spheres_.position[i]);
      }
      entries[i] = {sphereCell_[i], static_cast<std::uint32_t>(i)};
    }
    // (the bins are walked in key order; only the pair search's wrapped cells look a key up)
    sphereBins_.buildFromAscendingValues(entries, cellEntriesScratch_, teamSize(), periodic_);
    // the members' images and radii in cell order: the pair search reads its candidates as a
    // contiguous stream instead of gathering positions by sphere index
    // (and each sphere's cell, as an index of the occupied cells: the wall candidates below)
    const auto& members = sphereBins_.values();
    cellSpheres_.resize(n);
    sphereBin_.resize(n);
    const auto ncells = static_cast<std::ptrdiff_t>(sphereBins_.cells());
#pragma omp parallel for schedule(static) num_threads(teamSize())
    for (std::ptrdiff_t u = 0; u < ncells; ++u) {
      for (std::uint32_t q = sphereBins_.begin(static_cast<std::uint32_t>(u)); q < sphereBins_.end(static_cast<std::uint32_t>(u)); ++q) {
        const std::uint32_t s = members[q];
        const Vec3 x = periodic_ ? Vec3(spheres_.position[s] + sphereWrap_[s]) : spheres_.position[s];
        cellSpheres_[q] = {x.x(), x.y(), x.z(), spheres_.radius[s]};
        sphereBin_[s] = static_cast<std::uint32_t>(u);
      }
    }
  }

  // bond incidence
  // (also when spheres were added since: a sphere or clump added to a world with bonds has no
  // incidence entry and no bond accumulator yet)
  const bool bondArraysShort = bonds_.size() > 0 && (sphereBondStart_.size() != n + 1 || bondSphereForce_.size() != n);
  if (bondIncidenceDirty_ || bondArraysShort) {
    sphereBondStart_.assign(n + 1, 0);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      ++sphereBondStart_[bonds_.a[b] + 1];
      ++sphereBondStart_[bonds_.b[b] + 1];
    }
    for (std::size_t i = 0; i < n; ++i) sphereBondStart_[i + 1] += sphereBondStart_[i];
    sphereBonds_.resize(sphereBondStart_[n]);
    std::vector<std::uint32_t> fill(sphereBondStart_.begin(), sphereBondStart_.end() - 1);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      sphereBonds_[fill[bonds_.a[b]]++] = static_cast<std::uint32_t>(b);
      sphereBonds_[fill[bonds_.b[b]]++] = static_cast<std::uint32_t>(b);
    }
    // bond groups: runs of consecutive bonds of one pellet. A pellet's bonds join only its own
    // spheres, so each group owns its spheres' bond accumulators and the groups can be summed in
    // parallel without atomics, always in the same order (results independent of threads).
    bondGroupStart_.clear();
    std::vector<std::uint8_t> seen(nextPellet_ + 1, 0);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      const std::uint32_t p = spheres_.pellet[bonds_.a[b]];
      if (spheres_.pellet[bonds_.b[b]] != p)
        throw std::logic_error("bond joins spheres of two pellets");
      if (b == 0 || spheres_.pellet[bonds_.a[b - 1]] != p) {
        if (p < seen.size() && seen[p]) throw std::logic_error("bonds of a pellet are not contiguous");
        if (p < seen.size()) seen[p] = 1;
        bondGroupStart_.push_back(static_cast<std::uint32_t>(b));
      }
    }
    bondGroupStart_.push_back(static_cast<std::uint32_t>(bonds_.size()));
    // each group's spheres as one index range (a pellet's spheres are contiguous), to clear the
    // group's sums with one sweep instead of four stores per bond
    const std::size_t ng = bondGroupStart_.size() - 1;
    bondGroupSpheres_.assign(ng, {0, 0});
    for (std::size_t g = 0; g < ng; ++g) {
      SphereIndex lo = bonds_.a[bondGroupStart_[g]], hi = lo;
      for (std::uint32_t k = bondGroupStart_[g]; k < bondGroupStart_[g + 1]; ++k) {
        lo = std::min({lo, bonds_.a[k], bonds_.b[k]});
        hi = std::max({hi, bonds_.a[k], bonds_.b[k]});
      }
      const std::uint32_t p = spheres_.pellet[lo];
      for (SphereIndex i = lo; i <= hi; ++i)
        if (spheres_.pellet[i] != p) throw std::logic_error("spheres of a bonded pellet are not contiguous");
      bondGroupSpheres_[g] = {lo, hi + 1};
    }
    bondSphereForce_.assign(n, Vec3::Zero());
    bondSphereTorque_.assign(n, Vec3::Zero());
    bondIncidenceDirty_ = false;
  }

  // half Verlet list: j > i within r_i + r_j + skin, not excluded (searchCandidatePairs); each
  // thread collects its pairs, then they are sorted into each sphere's list by j, a unique
  // order whatever the discovery order, so any schedule gives the same lists.
  const int team = teamSize();
  // Each thread sorts the pairs it finds into team buckets by i (bucket b: i in [n b / team,
  // n (b + 1) / team)), so that thread b then counts and places bucket b's pairs alone: the
  // lists are filled in parallel (serial, this was an eighth of a dense chute's rebuild).
  clearThreadBuffers(foundPairs_, team * team);
  std::array<std::uint32_t, kMaxFillBuckets + 1> bucketEnd{};
  const int buckets = std::min(team, kMaxFillBuckets);
  for (int b = 0; b < buckets; ++b)
    bucketEnd[b] = static_cast<std::uint32_t>(n * static_cast<std::size_t>(b + 1) / static_cast<std::size_t>(buckets));
  // the new lists are built in the previous rebuild's arrays (kept as scratch: no allocation
  // once they have grown), then swapped in
  std::vector<std::uint32_t>& newStart = scratchStart_;
  newStart.assign(n + 1, 0);
  const auto sn = static_cast<std::ptrdiff_t>(n);
  searchCandidatePairs(team, bucketEnd.data());
  // bucket b's pairs from every thread, in thread order (any order gives the same lists)
  auto forBucket = [&](int b, auto&& f) {
    for (int t = 0; t < team; ++t)
      for (const FoundPair& p : foundPairs_[static_cast<std::size_t>(t) * team + b].items) f(p);
  };
#pragma omp parallel for schedule(static, 1) num_threads(team)
  for (int b = 0; b < buckets; ++b) forBucket(b, [&](const FoundPair& f) { ++newStart[f.i + 1]; });
  for (std::size_t i = 0; i < n; ++i) newStart[i + 1] += newStart[i];
  const std::size_t np = newStart[n];
  // (every element of these is written below: the fill writes j and the shift, the history
  // pass the spring and the flag)
  std::vector<std::uint32_t>& newJ = scratchJ_;
  std::vector<Vec3>& newSpring = scratchSpring_;
  std::vector<std::uint8_t>& newActive = scratchActive_;
  std::vector<Vec3>& newShift = scratchShift_;
  std::vector<PairConstants>& newConst = scratchConst_;
  // (none while every pair's constants are the same; computed for every pair when they were not
  // kept before: a new shape joined)
  const bool constPerPair = !pairConstantsUniform();
  const bool constCarried = constPerPair && pairConst_.size() == pairJ_.size();
  newJ.resize(np);
  newConst.resize(constPerPair ? np : 0);
  newSpring.resize(np);
  newActive.resize(np);
  newShift.resize(periodic_ ? np : 0);
  {
    // each sphere's list sorted by j, with the shifts along (one image per j): insertion sort in
    // place, the lists are short; `fill` is each sphere's write position (a bucket's spheres
    // are its thread's alone)
    std::vector<std::uint32_t>& fill = scratchFill_;
    fill.assign(newStart.begin(), newStart.end() - 1);
#pragma omp parallel for schedule(static, 1) num_threads(team)
    for (int bk = 0; bk < buckets; ++bk)
      forBucket(bk, [&](const FoundPair& f) {
        const std::uint32_t b = newStart[f.i];
        std::uint32_t k = fill[f.i]++;
        for (; k > b && newJ[k - 1] > f.j; --k) {
          newJ[k] = newJ[k - 1];
          if (periodic_) newShift[k] = newShift[k - 1];
        }
        newJ[k] = f.j;
        if (periodic_) {
          // the images' cells are the code's shift apart; each sphere's own wrap on top (all
          // exact multiples of the period)
          newShift[k] = cellShiftVector(f.cellShift) + sphereWrap_[f.j] - sphereWrap_[f.i];
        }
      });
  }

  // carry the tangential history over (no hashing: short sorted lists, searched at rebuild only)
  {
    const std::size_t oldN = pairStart_.empty() ? 0 : pairStart_.size() - 1;
    // spheres added since the last rebuild (old index >= oldN) have no history yet
    auto oldIndex = [&](std::uint32_t i) -> std::uint32_t {
      const std::uint32_t o = newToOld ? (*newToOld)[i] : i;
      return o < oldN ? o : kInvalidIndex;
    };
    // (a pair's constants depend on its spheres alone, symmetrically to the bit: carried too)
    auto findOld = [&](std::uint32_t oi, std::uint32_t oj) -> std::uint32_t {
      if (oi == kInvalidIndex || oj == kInvalidIndex) return kInvalidIndex;
      const auto b = pairJ_.begin() + pairStart_[oi], e = pairJ_.begin() + pairStart_[oi + 1];
      const auto it = std::lower_bound(b, e, oj);
      return it == e || *it != oj ? kInvalidIndex : static_cast<std::uint32_t>(it - pairJ_.begin());
    };
    auto carry = [&](std::uint32_t i, std::uint32_t k, std::uint32_t old, bool reversed) {
      if (old == kInvalidIndex) {  // a new pair
        newSpring[k] = Vec3::Zero();
        newActive[k] = 0;
        if (constPerPair) newConst[k] = pairConstants(i, newJ[k]);
        return;
      }
      newSpring[k] = reversed ? Vec3(-pairSpring_[old]) : pairSpring_[old];
      newActive[k] = pairActive_[old];
      if (constCarried) newConst[k] = pairConst_[old];
      else if (constPerPair) newConst[k] = pairConstants(i, newJ[k]);
    };
    // a renumbering that keeps the order (escaped bodies removed, the rest in their order):
    // old j ascends with new j, and i < j holds in both, as without one
    const bool orderKept = newToOld && std::is_sorted(newToOld->begin(), newToOld->end());
#pragma omp parallel for schedule(dynamic, 256) num_threads(teamSize())
    for (std::ptrdiff_t si = 0; si < sn; ++si) {
      const auto i = static_cast<std::uint32_t>(si);
      if (!newToOld || orderKept) {
        // i's old and new lists, both sorted by j, side by side (j > i in both: no pair was
        // stored the other way round); a sphere added since has no old list, and no old pair
        const std::uint32_t oi = oldIndex(i);
        std::uint32_t old = oi != kInvalidIndex ? pairStart_[oi] : 0;
        const std::uint32_t oldEnd = oi != kInvalidIndex ? pairStart_[oi + 1] : 0;
        for (std::uint32_t k = newStart[i]; k < newStart[i + 1]; ++k) {
          const std::uint32_t oj = oldIndex(newJ[k]);
          while (old < oldEnd && pairJ_[old] < oj) ++old;
          carry(i, k, oj != kInvalidIndex && old < oldEnd && pairJ_[old] == oj ? old : kInvalidIndex, false);
        }
        continue;
      }
      const std::uint32_t oi = oldIndex(i);
      for (std::uint32_t k = newStart[i]; k < newStart[i + 1]; ++k) {
        const std::uint32_t oj = oldIndex(newJ[k]);
        const std::uint32_t old = findOld(oi, oj);
        if (old != kInvalidIndex) carry(i, k, old, false);
        else carry(i, k, findOld(oj, oi), true);  // stored the other way round before?
      }
    }
  }
  pairStart_.swap(newStart);
  pairJ_.swap(newJ);
  pairShift_.swap(newShift);
  pairSpring_.swap(newSpring);
  pairActive_.swap(newActive);
  pairConst_.swap(newConst);
  findPairMaterial();
  markShiftedPairs();
  fillOwners(pairStart_, pairJ_.size(), pairOwner_);
  // A pair's slots and forces are read only while it is active, and an active pair's are written
  // earlier in the same force pass (a cross pair's in phase 1): no need to clear them here.
  pairForce_.resize(np);
  pairTorqueI_.resize(np);
  pairTorqueJ_.resize(np);
  pairFn_.resize(np);
  pairFt2_.resize(np);
  pairFtVector_.resize(np);
  threadPairsTeam_ = 0;  // the threads' cross pairs are those of the old lists
  // reverse incidence: pairs in which each sphere is the j side, in ascending k (a counting
  // sort). Each thread counts and places the pairs of its own range of j, reading all the pairs
  // that can have one (those of i < its last j: j > i): the scattered increments and stores
  // are the cost, and they are split; the arrays are the same for any team.
  revStart_.assign(n + 1, 0);
  revPair_.resize(np);
  scratchFill_.resize(n);
#pragma omp parallel num_threads(team)
  {
    const auto t = static_cast<std::size_t>(omp_get_thread_num()), nt = static_cast<std::size_t>(omp_get_num_threads());
    const auto jlo = static_cast<std::uint32_t>(n * t / nt), jhi = static_cast<std::uint32_t>(n * (t + 1) / nt);
    const std::uint32_t kEnd = pairStart_[jhi];
    for (std::uint32_t k = 0; k < kEnd; ++k) {
      const std::uint32_t j = pairJ_[k];
      if (j >= jlo && j < jhi) ++revStart_[j + 1];
    }
#pragma omp barrier
#pragma omp single
    for (std::size_t i = 0; i < n; ++i) revStart_[i + 1] += revStart_[i];
    std::copy(revStart_.begin() + jlo, revStart_.begin() + jhi, scratchFill_.begin() + jlo);
    for (std::uint32_t k = 0; k < kEnd; ++k) {
      const std::uint32_t j = pairJ_[k];
      if (j >= jlo && j < jhi) revPair_[scratchFill_[j]++] = k;
    }
  }

  // walls: bin triangles into the cells they can reach (static walls once, moving walls at every
  // rebuild), then each sphere collects the candidates of its own cell
  // (before any sphere exists the cell size is a placeholder of 1e-6 m: binning the walls
  // into such cells would take the memory and time of billions of cells; they are binned at the
  // first rebuild with spheres)
  if (staticBinsDirty_ && maxRadius_ > 0) {
    // fixed walls in world coordinates; moving walls once each in their rest frame (a sphere is
    // looked up at its position relative to the wall), so rigid motion never needs rebinning
    std::vector<WallId> fixed;
    movingWalls_.clear();
    for (WallId w = 0; w < walls_.size(); ++w)
      (walls_[w].motion.kind == WallMotion::Kind::Fixed ? fixed : movingWalls_).push_back(w);
    binTriangles(fixed, false, staticTriBins_);
    movingWallBins_.resize(movingWalls_.size());
    for (std::size_t k = 0; k < movingWalls_.size(); ++k) binTriangles({movingWalls_[k]}, true, movingWallBins_[k]);
    staticBinsDirty_ = false;
  }
  // each occupied cell's bin of fixed-wall triangles, found once per cell by walking the two
  // ascending key lists side by side (a hash lookup per sphere into bins that cover every cell a
  // wall can reach missed the cache: most of the wall candidates' time in a chute)
  {
    const auto ncells = static_cast<std::ptrdiff_t>(sphereBins_.cells());
    const auto staticCells = static_cast<std::uint32_t>(staticTriBins_.cells());
    cellStaticBin_.resize(static_cast<std::size_t>(ncells));
#pragma omp parallel num_threads(team)
    {
      std::uint32_t cursor = 0;
      bool started = false;
      // (static: each thread's cells are one ascending run, so its cursor only moves forward)
#pragma omp for schedule(static)
      for (std::ptrdiff_t u = 0; u < ncells; ++u) {
        const std::uint64_t key = sphereBins_.key(static_cast<std::uint32_t>(u));
        cursor = started ? staticTriBins_.lowerBoundFrom(cursor, key) : staticTriBins_.lowerBound(key);
        started = true;
        cellStaticBin_[u] = cursor < staticCells && staticTriBins_.key(cursor) == key ? cursor : staticTriBins_.kEmpty;
      }
    }
  }
  wallCandStart_.assign(n + 1, 0);
  auto wallVisit = [&](std::size_t i, auto&& emit) {
    const double cut = spheres_.radius[i] + wallSkin();
    auto test = [&](const TriangleRef& ref) {
      const Wall::WorldTriangle& tri = walls_[ref.wall].worldTriangles[ref.triangle];
      if (beyondPlane(tri, spheres_.position[i], cut)) return;
      const ClosestPoint cp = closestPointOnTriangle(spheres_.position[i], tri.a, tri.b, tri.c, 0, 1, 2);
      if ((cp.point - spheres_.position[i]).squaredNorm() < cut * cut) emit(ref.wall, ref.triangle);
    };
    staticTriBins_.forEachIn(cellStaticBin_[sphereBin_[i]], test);
    for (std::size_t k = 0; k < movingWalls_.size(); ++k) {
      const Wall& wall = walls_[movingWalls_[k]];
      const Vec3 rest = wall.rotation.transpose() * (spheres_.position[i] - wall.motion.origin - wall.translation) +
                        wall.motion.origin;
      movingWallBins_[k].forEach(cellKey(rest), test);
    }
  };
  // one pass: each thread collects the candidates of its (static, so contiguous and in thread
  // order) range of spheres; the ranges' lists, concatenated in thread order, are in sphere order
  clearThreadBuffers(foundWalls_, team);
#pragma omp parallel num_threads(team)
  {
    auto& found = foundWalls_[omp_get_thread_num()].items;
#pragma omp for schedule(static)
    for (std::ptrdiff_t i = 0; i < sn; ++i) {
      const std::size_t before = found.size();
      wallVisit(static_cast<std::size_t>(i), [&](WallId wid, std::uint32_t t) { found.emplace_back(wid, t); });
      wallCandStart_[i + 1] = static_cast<std::uint32_t>(found.size() - before);
    }
  }
  for (std::size_t i = 0; i < n; ++i) wallCandStart_[i + 1] += wallCandStart_[i];
  wallCand_.clear();
  for (int t = 0; t < team; ++t)
    wallCand_.insert(wallCand_.end(), foundWalls_[t].items.begin(), foundWalls_[t].items.end());
  fillOwners(wallCandStart_, wallCand_.size(), wallCandOwner_);
  // wall slots follow the spheres, in the new layout (the contacts of this step are in
  // wallSlots_; the previous step's are not needed: the force pass swaps before it writes)
  {
    // (built in the previous layout's scratch arrays, then swapped in; the copies in parallel)
    std::vector<std::uint32_t>& start = scratchWallSlotStart_;
    start.resize(n + 1);
    start[0] = 0;
    for (std::size_t i = 0; i < n; ++i)
      start[i + 1] = start[i] + std::min<std::uint32_t>(kMaxWallContacts, wallCandStart_[i + 1] - wallCandStart_[i]);
    std::vector<WallContact>& slots = scratchWallSlots_;
    std::vector<std::uint8_t>& count = scratchWallCount_;
    slots.resize(start[n]);
    count.resize(n);
    wallSlotsPrev_.resize(start[n]);
    wallCountPrev_.resize(n);
#pragma omp parallel for schedule(static) num_threads(team)
    for (std::ptrdiff_t si = 0; si < sn; ++si) {
      const auto i = static_cast<std::size_t>(si);
      const std::uint32_t o = newToOld ? (*newToOld)[i] : static_cast<std::uint32_t>(i);
      std::uint32_t keep = 0;
      if (o != kInvalidIndex && o < wallCount_.size() && o + 1 < wallSlotStart_.size()) {
        keep = std::min<std::uint32_t>(wallCount_[o], start[i + 1] - start[i]);
        std::copy_n(wallSlots_.begin() + wallSlotStart_[o], keep, slots.begin() + start[i]);
      }
      count[i] = static_cast<std::uint8_t>(keep);
      std::fill(slots.begin() + start[i] + keep, slots.begin() + start[i + 1], WallContact{});
      std::fill(wallSlotsPrev_.begin() + start[i], wallSlotsPrev_.begin() + start[i + 1], WallContact{});
      wallCountPrev_[i] = 0;
    }
    wallSlotStart_.swap(start);
    wallSlots_.swap(slots);
    wallCount_.swap(count);
    wallTorques_.resize(wallSlots_.size());
  }

  positionAtRebuild_.resize(n);
#pragma omp parallel for schedule(static) num_threads(team)
  for (std::ptrdiff_t i = 0; i < sn; ++i) positionAtRebuild_[i] = spheres_.position[i];
  for (auto& w : walls_) w.verticesAtRebuild = w.worldVertices;
  forceRebuild_ = false;
}

Vec3 Simulation::cellShiftVector(std::uint8_t code) const {
  Vec3 shift = Vec3::Zero();
  for (int d = 0; d < 3; ++d) {
    const unsigned bits = (code >> (2 * d)) & 3u;
    if (bits == 1) shift[d] = period_[d];
    else if (bits == 2) shift[d] = -period_[d];
  }
  return shift;
}

void Simulation::searchCandidatePairs(int team, const std::uint32_t* bucketEnd) {
  // One pass over the occupied cells with a half stencil: a cell meets its own later members
  // and its 13 forward neighbours (offsets after (0,0,0) in z, y, x order), so each pair of
  // spheres is tested once (two full 27-cell passes, a count and a fill, were most of a
  // rebuild). The 13 lie in five rows along x: x + 1 in the cell's own row, x - 1 .. x + 1 in
  // the rows (y + 1, z) and (y - 1 .. y + 1, z + 1). Bins are in key order, x fastest, so a
  // row's occupied cells are consecutive bins and their members one run of the packed array:
  // each row is found by a cursor that only moves forward as the cell does (not by three hash
  // lookups), and the runs are copied into one candidate list per cell, which each member scans
  // in one loop (one loop exit per member, not one per neighbour cell: those of runs of 2-3
  // candidates were mispredicted; with the 13 lookups a cell they were most of a chute's search).
  // A neighbour cell reached across a periodic boundary holds images one period away: its
  // shift (added to x_j - x_i when the sphere of cell u is i) is that of the wrap, the same for
  // all its spheres. (Positions were wrapped into the domain before and a periodic axis has >= 3
  // cells, so this is the nearest image.) A wrapped cell is found by its key's hash.
  if (stencil_.size() < static_cast<std::size_t>(team)) stencil_.resize(team);
  const auto ncells = static_cast<std::uint32_t>(sphereBins_.cells());
#pragma omp parallel num_threads(team)
  {
    const int me = omp_get_thread_num();
    ThreadBuffer<FoundPair>* found = &foundPairs_[static_cast<std::size_t>(me) * team];
    StencilCandidates& w = stencil_[me];
    const std::uint32_t* const members = sphereBins_.values().data();
    const PackedSphere* const packed = cellSpheres_.data();
    const long long nx = grid_.dims[0], ny = grid_.dims[1], nz = grid_.dims[2];
    const bool px = config_.periodic[0], py = config_.periodic[1], pz = config_.periodic[2];
    // a: in cell u, b: in the cell whose shift (from u's side) is cellCode; both within reach
    auto keep = [&](std::uint32_t a, std::uint32_t b, std::uint8_t cellCode) {
      const std::uint32_t i = std::min(a, b), j = std::max(a, b);
      if (pairExcluded(static_cast<SphereIndex>(i), j)) return;
      // (seen from i: the cell shift's sign turns when i is b; + and - swap bits on each axis)
      if (a > b) cellCode = static_cast<std::uint8_t>(((cellCode & 0x15u) << 1) | ((cellCode >> 1) & 0x15u));
      int bucket = 0;
      while (i >= bucketEnd[bucket]) ++bucket;
      found[bucket].items.push_back({i, j, cellCode});
    };
    auto append = [&](std::uint32_t lo, std::uint32_t hi, std::uint8_t code) {
      if (lo >= hi) return;
      const std::uint32_t len = hi - lo;
      w.reserve(w.n + len);
      PackedSphere* const to = w.packed.data() + w.n;
      std::uint32_t* const sphereTo = w.sphere.data() + w.n;
      std::uint8_t* const codeTo = w.code.data() + w.n;
      for (std::uint32_t q = 0; q < len; ++q) {
        to[q] = packed[lo + q];
        sphereTo[q] = members[lo + q];
        codeTo[q] = code;
      }
      if (periodic_) {
        const Vec3 shift = cellShiftVector(code);
        Vec3* const shiftTo = w.shift.data() + w.n;
        for (std::uint32_t q = 0; q < len; ++q) shiftTo[q] = shift;
      }
      w.n += len;
    };
    auto appendWrapped = [&](long long x, long long y, long long z, std::uint8_t code) {
      const std::uint32_t v = sphereBins_.find(grid_.key(x, y, z));
      if (v != sphereBins_.kEmpty) append(sphereBins_.begin(v), sphereBins_.end(v), code);
    };
    // the rows (dy, dz) of x - 1 .. x + 1, and their cursors (set at a thread's first cell; its
    // cells ascend: a monotonic schedule)
    constexpr long long kRowDy[4] = {1, -1, 0, 1}, kRowDz[4] = {0, 1, 1, 1};
    std::uint32_t cursor[4] = {0, 0, 0, 0};
    bool cursorSet[4] = {false, false, false, false};
#pragma omp for schedule(monotonic : dynamic, 64)
    for (std::ptrdiff_t cu = 0; cu < static_cast<std::ptrdiff_t>(ncells); ++cu) {
      const auto u = static_cast<std::uint32_t>(cu);
      const std::uint64_t ku = sphereBins_.key(u);
      const auto c = grid_.coordsOfKey(ku);
      const std::uint32_t b0 = sphereBins_.begin(u), e0 = sphereBins_.end(u);
      w.n = 0;
      append(b0, e0, 0);
      if (c[0] + 1 < nx) {
        if (u + 1 < ncells && sphereBins_.key(u + 1) == ku + 1) append(e0, sphereBins_.end(u + 1), 0);
      } else if (px) {
        appendWrapped(0, c[1], c[2], 1u);
      }
      for (int row = 0; row < 4; ++row) {
        long long y = c[1] + kRowDy[row], z = c[2] + kRowDz[row];
        unsigned code = 0;
        if (y >= ny) {
          if (!py) continue;
          y -= ny, code |= 1u << 2;
        } else if (y < 0) {
          if (!py) continue;
          y += ny, code |= 2u << 2;
        }
        if (z >= nz) {
          if (!pz) continue;
          z -= nz, code |= 1u << 4;
        }
        long long xlo = c[0] - 1, xhi = c[0] + 1;
        if (xlo < 0) {
          if (px) appendWrapped(nx - 1, y, z, static_cast<std::uint8_t>(code | 2u));
          xlo = 0;
        }
        if (xhi >= nx) {
          if (px) appendWrapped(0, y, z, static_cast<std::uint8_t>(code | 1u));
          xhi = nx - 1;
        }
        const std::uint64_t k0 = grid_.key(xlo, y, z), k1 = grid_.key(xhi, y, z);
        std::uint32_t first;
        if (code != 0) {  // (a wrapped row's keys do not follow u's)
          first = sphereBins_.lowerBound(k0);
        } else {
          if (!cursorSet[row]) cursor[row] = sphereBins_.lowerBound(k0), cursorSet[row] = true;
          while (cursor[row] < ncells && sphereBins_.key(cursor[row]) < k0) ++cursor[row];
          first = cursor[row];
        }
        std::uint32_t last = first;
        while (last < ncells && sphereBins_.key(last) <= k1) ++last;
        if (last > first) append(sphereBins_.begin(first), sphereBins_.end(last - 1), static_cast<std::uint8_t>(code));
      }
      // each member against the candidates after it: the distance test without a branch (a
      // hit's slot is kept by advancing the count), then the few hits. (Mispredicted "within
      // reach?" branches were most of the search: 1 candidate in 4 or 5 is a hit.) The test is
      // on the images' coordinates, x_b - (x_a - shift); a pair at the cut's edge may fall
      // either side of it by a rounding, which no force can see: it is a skin away from contact.
      const std::uint32_t own = e0 - b0, n = w.n;
      std::uint32_t* const hits = w.hits.data();
      const PackedSphere* const cand = w.packed.data();
      const Vec3* const shift = w.shift.data();
      for (std::uint32_t t = 0; t < own; ++t) {
        const PackedSphere a = cand[t];
        const double reach = a.r + skin_;
        std::uint32_t m = 0;
        if (periodic_) {
          for (std::uint32_t q = t + 1; q < n; ++q) {
            const double dx = cand[q].x - (a.x - shift[q].x()), dy = cand[q].y - (a.y - shift[q].y()),
                         dz = cand[q].z - (a.z - shift[q].z()), cut = reach + cand[q].r;
            hits[m] = q;
            m += (dx * dx + dy * dy + dz * dz < cut * cut) ? 1 : 0;
          }
        } else {  // (x - 0 = x: the same test without the shifts, 4 or 8 candidates at a time)
          m = candidatesWithinReach(cand, t + 1, n, a, reach, hits);
        }
        for (std::uint32_t h = 0; h < m; ++h) keep(w.sphere[t], w.sphere[hits[h]], w.code[hits[h]]);
      }
    }
  }
}

void Simulation::binTriangles(const std::vector<WallId>& walls, bool restFrame, KeyedBins<TriangleRef>& bins) const {
  std::vector<std::pair<std::uint64_t, TriangleRef>> binned;
  const double margin = maxRadius_ + wallSkin();
  // (+ a cell along a periodic axis: its last cell may be up to twice as long)
  const double reach = margin + 0.5 * std::sqrt(3.0) * grid_.cellSize;
  // along a periodic axis the last cell takes the remainder of the period (1 to 2 cells long):
  // its true centre and half-diagonal
  auto cellBounds = [&](long long x, long long y, long long z, Vec3& centre, double& cellReach) {
    centre = grid_.origin + Vec3(x + 0.5, y + 0.5, z + 0.5) * grid_.cellSize;
    cellReach = reach;
    if (!periodic_) return;
    Vec3 half = Vec3::Constant(0.5 * grid_.cellSize);
    const long long c[3] = {x, y, z};
    for (int d = 0; d < 3; ++d)
      if (config_.periodic[d] && c[d] == grid_.dims[d] - 1) {
        const double lo = grid_.origin[d] + c[d] * grid_.cellSize, hi = config_.domainMax[d];
        centre[d] = 0.5 * (lo + hi);
        half[d] = 0.5 * (hi - lo);
      }
    cellReach = margin + half.norm();
  };
  for (WallId w : walls) {
    const Wall& wall = walls_[w];
    const std::vector<Vec3>& verts = restFrame ? wall.mesh.vertices : wall.worldVertices;
    for (std::uint32_t t = 0; t < wall.mesh.triangles.size(); ++t) {
      const auto& tri = wall.mesh.triangles[t];
      const Vec3 &a = verts[tri[0]], &b = verts[tri[1]], &c = verts[tri[2]];
      const Vec3 lo = a.cwiseMin(b).cwiseMin(c) - Vec3::Constant(margin);
      const Vec3 hi = a.cwiseMax(b).cwiseMax(c) + Vec3::Constant(margin);
      long long l[3], h[3];
      bool outside = false;
      for (int d = 0; d < 3; ++d) {
        l[d] = static_cast<long long>(std::floor((lo[d] - grid_.origin[d]) / grid_.cellSize));
        h[d] = static_cast<long long>(std::floor((hi[d] - grid_.origin[d]) / grid_.cellSize));
        if (h[d] < 0 || l[d] >= grid_.dims[d]) outside = true;
        l[d] = std::clamp(l[d], 0LL, grid_.dims[d] - 1);
        h[d] = std::clamp(h[d], 0LL, grid_.dims[d] - 1);
      }
      if (outside) continue;
      for (long long z = l[2]; z <= h[2]; ++z)
        for (long long y = l[1]; y <= h[1]; ++y)
          for (long long x = l[0]; x <= h[0]; ++x) {
            Vec3 centre;
            double cellReach;
            cellBounds(x, y, z, centre, cellReach);
            const ClosestPoint cp = closestPointOnTriangle(centre, a, b, c, 0, 1, 2);
            if ((cp.point - centre).squaredNorm() > cellReach * cellReach) continue;
            binned.push_back({grid_.key(x, y, z), TriangleRef{w, t}});
          }
    }
  }
  bins.build(binned);
}

bool Simulation::threadPairsStale(int team) {
  if (threadPairs_.size() < static_cast<std::size_t>(team)) threadPairs_.resize(team);
  if (wallWork_.size() < static_cast<std::size_t>(team)) wallWork_.resize(team);  // (kept: no allocation a step)
  return threadPairsTeam_ != team;
}

Simulation::ThreadRange Simulation::threadRange(int me, int nt) const {
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  ThreadRange r{threadBodyStart(me, nt), threadBodyStart(me + 1, nt), 0, 0};
  r.slo = r.lo < nb ? bodies_.firstSphere[r.lo] : ns;
  r.shi = r.hi < nb ? bodies_.firstSphere[r.hi] : ns;
  return r;
}

void Simulation::buildThreadPairs(ThreadPairs& tp, const ThreadRange& r) const {
  tp.outI.clear();
  tp.outK.clear();
  tp.inS.clear();
  tp.inK.clear();
  for (std::size_t i = r.slo; i < r.shi; ++i) {
    // i's list is sorted by j: the cross pairs are its tail
    for (std::uint32_t k = pairStart_[i + 1]; k-- > pairStart_[i] && pairJ_[k] >= r.shi;) {
      tp.outI.push_back(static_cast<std::uint32_t>(i));
      tp.outK.push_back(k);
    }
    // revPair_ is in pair order: the pairs from spheres before the range are its head
    const std::uint32_t firstOwn = pairStart_[r.slo];
    for (std::uint32_t q = revStart_[i]; q < revStart_[i + 1] && revPair_[q] < firstOwn; ++q) {
      tp.inS.push_back(static_cast<std::uint32_t>(i));
      tp.inK.push_back(revPair_[q]);
    }
  }
}

Simulation::CandidateArrays Simulation::candidateArrays() const {
  return {pairJ_.data(), spheres_.position.data(), spheres_.radius.data(), pairActive_.data(),
          periodic_ ? pairShifted_.data() : nullptr, periodic_ ? pairShift_.data() : nullptr};
}

__attribute__((always_inline)) inline Vec3 Simulation::pairSeparation(const CandidateArrays& a, const Vec3& xi,
                                                                    std::uint32_t j, std::uint32_t k) {
  Vec3 d = xi - a.position[j];
  if (a.shifted && a.shifted[k]) d -= a.shift[k];  // j's image nearest i
  return d;
}

__attribute__((always_inline)) inline bool Simulation::findTouching(const CandidateArrays& a, std::uint32_t i,
                                                                 const Vec3& xi, double ri, std::uint32_t k,
                                                                 TouchingPair& out) {
  const std::uint32_t j = a.pairJ[k];
  const Vec3 d = pairSeparation(a, xi, j, k);
  const double dist2 = d.squaredNorm();
  const double rs = ri + a.radius[j];
  const bool touches = !(dist2 >= rs * rs);  // (a NaN distance touches: the state check catches it)
  out = {i, k};
  if (a.active[k] > static_cast<std::uint8_t>(touches)) endPairContact(k);  // parted
  return touches;
}

void Simulation::markShiftedPairs() {
  // (x - 0 = x to the bit: skipping a zero shift changes no result)
  pairShifted_.resize(pairShift_.size());
  const auto np = static_cast<std::ptrdiff_t>(pairShift_.size());
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t k = 0; k < np; ++k) pairShifted_[k] = pairShift_[k].isZero(0) ? 0 : 1;
}

void Simulation::fillOwners(const std::vector<std::uint32_t>& start, std::size_t entries,
                            std::vector<std::uint32_t>& owner) const {
  owner.resize(entries);
  const auto n = static_cast<std::ptrdiff_t>(start.empty() ? 0 : start.size() - 1);
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t i = 0; i < n; ++i)
    std::fill(owner.begin() + start[i], owner.begin() + start[i + 1], static_cast<std::uint32_t>(i));
}

inline void Simulation::endPairContact(std::uint32_t k) {
  // (its slots and forces need no clearing: they are read only while the pair is active)
  pairActive_[k] = 0;
  pairSpring_[k].setZero();  // contact ended: its history ends with it
}

void Simulation::crossPairForces(int me, int nt) {
  // the me-th share of every thread's cross pairs: a pair writes only its own slots and history,
  // so any thread may evaluate it, and the phase stays balanced (the last thread has none)
  const CandidateArrays cand = candidateArrays();
  PairContactBatch batch;
  const PairLanes perContact = pairLanesPerContact(batch);
  std::uint32_t pairOf[PairContactBatch::kLanes];
  int n = 0;
  auto evaluate = [&] {
    evaluatePairContacts(batch, n, historyDt_);
    for (int l = 0; l < n; ++l) {
      const std::uint32_t k = pairOf[l];
      keepPairContact(batch, l, k);
      pairForce_[k] = Vec3(batch.fx[l], batch.fy[l], batch.fz[l]);
      pairTorqueI_[k] = Vec3(batch.tix[l], batch.tiy[l], batch.tiz[l]);
      pairTorqueJ_[k] = Vec3(batch.tjx[l], batch.tjy[l], batch.tjz[l]);
    }
    n = 0;
  };
  for (int t = 0; t < nt; ++t) {
    const ThreadPairs& tp = threadPairs_[t];
    const std::size_t np = tp.outK.size();
    for (std::size_t q = np * me / nt, qEnd = np * (me + 1) / nt; q < qEnd; ++q) {
      const std::uint32_t i = tp.outI[q];
      TouchingPair c;
      if (!findTouching(cand, i, cand.position[i], cand.radius[i], tp.outK[q], c)) continue;
      gatherPairContact(batch, n, c, perContact);
      pairOf[n++] = c.k;
      if (n == PairContactBatch::kLanes) evaluate();
    }
  }
  evaluate();
}

void Simulation::ownPairForces(const ThreadRange& r, const ThreadPairs& tp) {
  // Sphere s's sum receives, in this order, the pairs in which it is j (from spheres before it,
  // in pair order: first those of earlier threads, from their slots) and then its own pairs
  // (a cross pair's from its slot, in its place): the same order for any thread count.
  const std::size_t slo = r.slo, shi = r.shi;
  std::fill(spheres_.force.begin() + slo, spheres_.force.begin() + shi, Vec3::Zero());
  std::fill(spheres_.torque.begin() + slo, spheres_.torque.begin() + shi, Vec3::Zero());
  for (std::size_t q = 0; q < tp.inK.size(); ++q) {
    const std::uint32_t s = tp.inS[q], k = tp.inK[q];
    if (!pairActive_[k]) continue;
    spheres_.force[s] -= pairForce_[k];
    spheres_.torque[s] += pairTorqueJ_[k];
  }
  // Two passes over a chunk of candidates: the first finds the touching pairs (and ends the
  // contacts that parted), the second evaluates them together, one batch across SIMD lanes
  // (evaluatePairContacts), and adds their forces in the pairs' order: the sums are the same.
  // Most candidates do not touch (a can: 1 in 8, a dense drum: 1 in 3): a "touching?" branch
  // around each contact would keep it out of the batch and be mispredicted.
  // A full chunk is evaluated one chunk later, in order: when it fills, what its gather and sums
  // will read of j and of the pair (not near i in memory: in a large world, cache misses that
  // were most of the evaluation's time) is prefetched, and the chunk before it evaluated.
  constexpr int kChunk = PairContactBatch::kLanes;
  TouchingPair chunk[2][kChunk];
  int filled[2] = {0, 0};
  int cur = 0;  // the chunk being filled; cur ^ 1 the one before it, waiting
  PairContactBatch batch;
  const PairLanes perContact = pairLanesPerContact(batch);
  auto evaluate = [&](const TouchingPair* touching, int& nTouching) {
    int n = 0;
    for (int q = 0; q < nTouching; ++q)
      if (pairJ_[touching[q].k] < shi) gatherPairContact(batch, n++, touching[q], perContact);
    evaluatePairContacts(batch, n, historyDt_);
    int l = 0;
    for (int q = 0; q < nTouching; ++q) {
      const TouchingPair& c = touching[q];
      if (pairJ_[c.k] >= shi) {  // a cross pair, evaluated in phase 1
        spheres_.force[c.i] += pairForce_[c.k];
        spheres_.torque[c.i] += pairTorqueI_[c.k];
        continue;
      }
      // (only cross pairs keep their slots up to date: no one else reads them)
      keepPairContact(batch, l, c.k);
      const std::uint32_t j = pairJ_[c.k];
      const Vec3 f(batch.fx[l], batch.fy[l], batch.fz[l]);
      spheres_.force[c.i] += f;
      spheres_.torque[c.i] += Vec3(batch.tix[l], batch.tiy[l], batch.tiz[l]);
      spheres_.force[j] -= f;
      spheres_.torque[j] += Vec3(batch.tjx[l], batch.tjy[l], batch.tjz[l]);
      ++l;
    }
    nTouching = 0;
  };
  // (a prefetch only asks for a line: the results cannot depend on it)
  auto prefetchChunk = [&](const TouchingPair* touching, int nTouching) {
    for (int q = 0; q < nTouching; ++q) {
      const std::uint32_t k = touching[q].k, j = pairJ_[k];
      if (j >= shi) continue;
      __builtin_prefetch(spheres_.velocity.data() + j);
      __builtin_prefetch(spheres_.body.data() + j);
      __builtin_prefetch(spheres_.force.data() + j, 1);
      __builtin_prefetch(spheres_.torque.data() + j, 1);
      __builtin_prefetch(pairSpring_.data() + k, 1);
      if (perContact.constants) __builtin_prefetch(pairConst_.data() + k);
    }
  };
  // The candidate test has no branch on its outcome (1 in 3 touch in a dense drum: a branch was
  // mispredicted often): every candidate is written to the next free entry, which a hit keeps.
  // The candidates of the range in one flat loop, in the lists' order (i, then its list): each
  // one's i from pairOwner_. j's position is asked for kPositionAhead candidates before its test
  // (the lists' j are near i in space, not always in memory: the test waited on it).
  constexpr std::uint32_t kPositionAhead = 24;
  const CandidateArrays cand = candidateArrays();
  const std::uint32_t* const owner = pairOwner_.data();
  const std::uint32_t kEnd = pairStart_[shi];
  for (std::uint32_t k = pairStart_[slo]; k < kEnd; ++k) {
    if (k + kPositionAhead < kEnd) __builtin_prefetch(cand.position + cand.pairJ[k + kPositionAhead]);
    const std::uint32_t i = owner[k];
    TouchingPair* const touching = chunk[cur];
    int& nTouching = filled[cur];
    if (cand.pairJ[k] >= shi) {  // a cross pair (the tail of i's list)
      if (cand.active[k]) touching[nTouching++] = {i, k};
    } else {
      nTouching += findTouching(cand, i, cand.position[i], cand.radius[i], k, touching[nTouching]);
    }
    if (nTouching == kChunk) {
      prefetchChunk(touching, nTouching);
      evaluate(chunk[cur ^ 1], filled[cur ^ 1]);  // (empty before the first)
      cur ^= 1;
    }
  }
  evaluate(chunk[cur ^ 1], filled[cur ^ 1]);
  evaluate(chunk[cur], filled[cur]);
}

void Simulation::findPairMaterial() {
  const std::size_t n = spheres_.material.size();
  pairMaterial_ = n > 0 ? spheres_.material[0] : kMixedMaterials;
  for (std::size_t i = 1; i < n && pairMaterial_ != kMixedMaterials; ++i)
    if (spheres_.material[i] != pairMaterial_) pairMaterial_ = kMixedMaterials;
}

Simulation::PairLanes Simulation::pairLanesPerContact(PairContactBatch& b) const {
  const PairLanes perContact{pairMaterial_ == kMixedMaterials, !pairConstantsUniform()};
  if (!perContact.params) {
    const ContactParams& p = materials_.params(pairMaterial_, pairMaterial_);
    for (int l = 0; l < PairContactBatch::kLanes; ++l) putContactParams(b, l, p);
  }
  if (!perContact.constants) {
    const PairConstants pc = pairConstantsOf(shapeRadius_, shapeRadius_, shapeMass_, shapeMass_, shapeMinInertia_,
                                             shapeMinInertia_, config_.timeStep);
    for (int l = 0; l < PairContactBatch::kLanes; ++l) {
      b.effRadius[l] = pc.effRadius;
      b.effMass[l] = pc.effMass;
      b.rollCapRate[l] = pc.rollCapRate;
    }
  }
  return perContact;
}

inline void Simulation::gatherPairContact(PairContactBatch& b, int l, const TouchingPair& c, PairLanes perContact) const {
  const std::uint32_t i = c.i, k = c.k, j = pairJ_[k];
  const Vec3 d = pairSeparation(candidateArrays(), spheres_.position[i], j, k);  // (as findTouching found it)
  b.dx[l] = d.x();
  b.dy[l] = d.y();
  b.dz[l] = d.z();
  b.dist2[l] = d.squaredNorm();
  b.ri[l] = spheres_.radius[i];
  b.rj[l] = spheres_.radius[j];
  const Vec3& vi = spheres_.velocity[i];
  const Vec3& vj = spheres_.velocity[j];
  b.vix[l] = vi.x();
  b.viy[l] = vi.y();
  b.viz[l] = vi.z();
  b.vjx[l] = vj.x();
  b.vjy[l] = vj.y();
  b.vjz[l] = vj.z();
  const Vec3& wi = bodies_.angularVelocity[spheres_.body[i]];
  const Vec3& wj = bodies_.angularVelocity[spheres_.body[j]];
  b.wix[l] = wi.x();
  b.wiy[l] = wi.y();
  b.wiz[l] = wi.z();
  b.wjx[l] = wj.x();
  b.wjy[l] = wj.y();
  b.wjz[l] = wj.z();
  const Vec3& s = pairSpring_[k];
  b.sx[l] = s.x();
  b.sy[l] = s.y();
  b.sz[l] = s.z();
  if (perContact.constants) {
    const PairConstants& pc = pairConst_[k];
    b.effRadius[l] = pc.effRadius;
    b.effMass[l] = pc.effMass;
    b.rollCapRate[l] = pc.rollCapRate;
  }
  if (!perContact.params) return;
  putContactParams(b, l, materials_.params(spheres_.material[i], spheres_.material[j]));
}

inline void Simulation::keepPairContact(const PairContactBatch& b, int l, std::uint32_t k) {
  // (stored only when it changes: the flags of a thread's cross pairs are read by the thread of
  // their j every step, and a store to their line, even of the same value, takes the line back
  // from that core; drum-6000 on two threads 1.5-2.5 % faster)
  if (pairActive_[k] == 0) pairActive_[k] = 1;
  pairSpring_[k] = Vec3(b.sx[l], b.sy[l], b.sz[l]);
  pairFn_[k] = b.fn[l];
  pairFt2_[k] = b.ft2[l];
  if (recordVectors_) pairFtVector_[k] = Vec3(b.ftx[l], b.fty[l], b.ftz[l]);
}

void Simulation::wallForces(std::size_t slo, std::size_t shi, WallWork& work) {
  const double dt = historyDt_;  // spring increment only; 0 in the set-up evaluation
  // The contacts are found in two flat passes over the range's candidates (each one's sphere from
  // wallCandOwner_), the plane test, then the closest points of those within reach, each keeping
  // its hits in the next free entry whatever the outcome: no branch on an outcome that a sphere's
  // place or the box's rotation makes unpredictable (about one mispredicted branch in three
  // candidates before, two thirds of the drum's). Then, sphere by sphere, one contact per
  // surface, evaluated in batches (SIMD lanes); each one's force and torques go to its slot,
  // summed into the sphere by addWallContacts in phase 2 (the spheres touched: work.touched).
  WallContactBatch batch;
  int nb = 0;
  auto flush = [&] {
    evaluateWallContacts(batch, nb, dt, config_.timeStep);
    for (int l = 0; l < nb; ++l) {
      WallContact& s = wallSlots_[batch.slot[l]];
      s.spring = Vec3(batch.sx[l], batch.sy[l], batch.sz[l]);
      s.force = Vec3(batch.fx[l], batch.fy[l], batch.fz[l]);
      s.normalForce = batch.fn[l];
      s.tangentialForce = batch.ft[l];
      WallContactTorques& m = wallTorques_[batch.slot[l]];
      m.moment = Vec3(batch.tx[l], batch.ty[l], batch.tz[l]);
      m.rolling = Vec3(batch.rx[l], batch.ry[l], batch.rz[l]);
    }
    nb = 0;
  };
  std::fill(wallCount_.begin() + static_cast<std::ptrdiff_t>(slo), wallCount_.begin() + static_cast<std::ptrdiff_t>(shi), 0);
  work.touched.clear();
  const std::uint32_t k0 = wallCandStart_[slo], k1 = wallCandStart_[shi];
  const std::uint32_t* const owner = wallCandOwner_.data();
  const Vec3* const position = spheres_.position.data();
  const double* const radius = spheres_.radius.data();
  const Wall* const* const view = work.view.data();  // (placeWallView: this thread's)
  // (resize: the range's candidates change only at a rebuild)
  work.withinReach.resize(k1 - k0);
  std::uint32_t* const reach = work.withinReach.data();
  std::size_t nr = 0;
  for (std::uint32_t k = k0; k < k1; ++k) {
    const auto [w, t] = wallCand_[k];
    const std::uint32_t i = owner[k];
    reach[nr] = k;
    nr += !beyondPlane(view[w]->worldTriangles[t], position[i], radius[i]);
  }
  work.touching.resize(nr);
  WallWork::Touch* const touch = work.touching.data();
  std::size_t nt = 0;
  for (std::size_t q = 0; q < nr; ++q) {
    const std::uint32_t k = reach[q], i = owner[k];
    const auto [w, t] = wallCand_[k];
    const Wall::WorldTriangle& tri = view[w]->worldTriangles[t];
    const Vec3 xi = position[i];
    // A centre over the face (most contacts of a box or a chute's plates) has the foot of its
    // perpendicular for closest point, at |h| from it: three signs, no barycentric division
    // (the wall search 9 % cheaper a contact, drum-179 3 % a step). Face contacts take their
    // distance and normal from the plane (an exact plane normal: the closest point's roundings
    // no longer tilt it); a degenerate triangle (no normal) never does.
    const Vec3 ap = xi - tri.a;
    const double h = ap.dot(tri.normal);
    WallWork::Touch& out = touch[nt];
    if (ap.dot(tri.inAB) > 0 && (xi - tri.b).dot(tri.inBC) > 0 && (xi - tri.c).dot(tri.inCA) > 0) {
      out.cp = {xi - h * tri.normal, TriangleFeature::Face, kInvalidIndex, kInvalidIndex};
      out.onPlane = true;
    } else {
      out.cp = closestPointOnTriangle(xi, tri.a, tri.b, tri.c, tri.ia, tri.ib, tri.ic);
      out.onPlane = out.cp.feature == TriangleFeature::Face && !tri.normal.isZero(0);
    }
    out.d2 = out.onPlane ? h * h : (xi - out.cp.point).squaredNorm();
    out.h = h;
    out.k = k;
    const double d2 = out.d2;
    const double ri = radius[i];
    nt += d2 < ri * ri;
  }
  for (std::size_t q = 0; q < nt;) {
    const std::uint32_t i = owner[touch[q].k];
    struct Candidate {
      WallId wall;
      std::uint32_t tri;
      ClosestPoint cp;
      double dist;
      double h;      // the signed distance from the plane
      bool onPlane;  // distance and normal from the plane (WallWork::Touch)
    };
    // (at most the first kMaxCandidates touching, in the list's order)
    constexpr int kMaxCandidates = 32;
    Candidate cand[kMaxCandidates];
    int nc = 0;
    for (; q < nt && owner[touch[q].k] == i; ++q) {
      if (nc == kMaxCandidates) continue;
      const auto [w, t] = wallCand_[touch[q].k];
      const WallWork::Touch& tq = touch[q];
      cand[nc++] = {w, t, tq.cp, tq.onPlane ? std::abs(tq.h) : std::sqrt(tq.d2), tq.h, tq.onPlane};
    }
    const Vec3 xi = position[i];
    const double ri = radius[i];
    // One contact per touching surface: faces first; an edge or vertex contact is dropped when a
    // face already accepted on the same wall shares its vertex (a sphere over a shared edge of
    // coplanar triangles, or near it, gets one contact), and duplicates of one edge/vertex merge.
    int accepted[kMaxWallContacts];
    int na = 0;
    const auto cap = static_cast<int>(wallSlotStart_[i + 1] - wallSlotStart_[i]);  // <= kMaxWallContacts
    auto sharesVertex = [&](const Candidate& face, std::uint32_t v) {
      const auto& t = walls_[face.wall].mesh.triangles[face.tri];
      return t[0] == v || t[1] == v || t[2] == v;
    };
    if (nc == 1) accepted[na++] = 0;  // (the passes accept a lone candidate: cap >= 1)
    for (int pass = 0; pass < 3 && nc > 1; ++pass) {
      const auto feature = static_cast<TriangleFeature>(pass);
      for (int c = 0; c < nc && na < cap; ++c) {
        const Candidate& cd = cand[c];
        if (cd.cp.feature != feature) continue;
        bool drop = false;
        for (int a = 0; a < na && !drop; ++a) {
          const Candidate& acc = cand[accepted[a]];
          if (acc.wall != cd.wall) continue;
          if (feature == TriangleFeature::Face) continue;
          if (acc.cp.feature == TriangleFeature::Face) {
            drop = sharesVertex(acc, cd.cp.v0) || sharesVertex(acc, cd.cp.v1);
          } else if (acc.cp.feature == TriangleFeature::Edge) {
            drop = (feature == TriangleFeature::Edge)
                       ? (acc.cp.v0 == cd.cp.v0 && acc.cp.v1 == cd.cp.v1)
                       : (acc.cp.v0 == cd.cp.v0 || acc.cp.v1 == cd.cp.v0);
          } else {
            drop = acc.cp.v0 == cd.cp.v0;
          }
        }
        if (!drop) accepted[na++] = c;
      }
    }
    const BodyIndex bi = spheres_.body[i];
    const Vec3& wi = bodies_.angularVelocity[bi];
    const double mass = bodies_.mass[bi];
    const std::uint32_t slot0 = wallSlotStart_[i];
    WallContact* slots = wallSlots_.data() + slot0;
    const WallContact* prev = wallSlotsPrev_.data() + slot0;
    const int nPrev = wallCountPrev_[i];
    for (int a = 0; a < na; ++a) {
      const Candidate& cd = cand[accepted[a]];
      const Wall& wall = *view[cd.wall];
      // a face's normal is its plane's, on the centre's side; an edge's or vertex's points from
      // the closest point to the centre (the plane's for a centre on it)
      Vec3 nrm = wall.worldTriangles[cd.tri].normal;
      if (cd.onPlane) {
        if (cd.h < 0) nrm = -nrm;
      } else if (cd.dist > 0) {
        nrm = (xi - cd.cp.point) / cd.dist;
      }
      double overlap = ri - cd.dist;
      // A centre that crossed the triangle's plane while in contact (a deep overlap in a violent
      // impact) keeps the side it came from: the wall pushes it back instead of through.
      for (int q = 0; q < nPrev; ++q)
        if (prev[q].wall == cd.wall && prev[q].triangle == cd.tri && prev[q].normal.dot(nrm) < 0) {
          nrm = prev[q].normal;
          overlap = std::min(ri - (xi - cd.cp.point).dot(nrm), 2 * ri);
          break;
        }
      WallContact& s = slots[a];
      s.wall = cd.wall;
      s.triangle = cd.tri;
      s.normal = nrm;
      s.spring.setZero();
      // history follows the contact across triangles of the same surface
      for (int q = 0; q < nPrev; ++q)
        if (prev[q].wall == cd.wall && (prev[q].triangle == cd.tri || prev[q].normal.dot(nrm) > 0.95)) {
          s.spring = prev[q].spring;
          break;
        }
      const Vec3 arm = -nrm * (ri - 0.5 * overlap);
      const Vec3 point = xi + arm;
      Vec3 wallVel = wall.angularVelocity.cross(point - wall.motion.origin - wall.translation) + wall.velocity;
      if (!wall.motion.surfaceVelocity.isZero(0) || !wall.motion.surfaceOmega.isZero(0)) {
        // moving surface (belt, pulley): only its tangential part acts
        Vec3 belt = wall.rotation * wall.motion.surfaceVelocity;
        if (!wall.motion.surfaceOmega.isZero(0)) {
          const Vec3 o = wall.rotation * (wall.motion.surfaceOrigin - wall.motion.origin) +
                         wall.motion.origin + wall.translation;
          belt += (wall.rotation * wall.motion.surfaceOmega).cross(point - o);
        }
        belt -= belt.dot(nrm) * nrm;
        wallVel += belt;
      }
      s.point = point;
      // the Hertz-Mindlin evaluation, the moments and the rolling torque: in batches
      const Vec3 rv = spheres_.velocity[i] + wi.cross(arm) - wallVel;
      const Vec3 ro = wi - wall.angularVelocity;
      const Vec3 lever = point - xi;  // (not arm: the point was rounded)
      const ContactParams& p = materials_.params(spheres_.material[i], wall.material);
      const int l = nb;
      batch.nx[l] = nrm.x(), batch.ny[l] = nrm.y(), batch.nz[l] = nrm.z();
      batch.overlap[l] = overlap;
      batch.rvx[l] = rv.x(), batch.rvy[l] = rv.y(), batch.rvz[l] = rv.z();
      batch.rox[l] = ro.x(), batch.roy[l] = ro.y(), batch.roz[l] = ro.z();
      batch.lx[l] = lever.x(), batch.ly[l] = lever.y(), batch.lz[l] = lever.z();
      batch.sx[l] = s.spring.x(), batch.sy[l] = s.spring.y(), batch.sz[l] = s.spring.z();
      batch.effRadius[l] = ri;
      batch.effMass[l] = mass;
      batch.rollInertia[l] = minInertia(bi);
      putContactParams(batch, l, p);
      batch.slot[l] = slot0 + static_cast<std::uint32_t>(a);
      if (++nb == WallContactBatch::kLanes) flush();
    }
    wallCount_[i] = static_cast<std::uint8_t>(na);
    work.touched.push_back(i);
  }
  flush();
}

void Simulation::addWallContacts(const WallWork& work) {
  // after the pairs' sums (ownPairForces) and before the bonds' (gatherSphere): the order of
  // the terms in every sphere's sums is that of one sweep
  for (const std::uint32_t i : work.touched) {
    Vec3 f = spheres_.force[i], t = spheres_.torque[i];
    const std::uint32_t slot0 = wallSlotStart_[i];
    for (int a = 0; a < wallCount_[i]; ++a) {
      f += wallSlots_[slot0 + a].force;
      const WallContactTorques& m = wallTorques_[slot0 + a];
      t += m.moment;
      t += m.rolling;  // rolling resistance against the wall
    }
    spheres_.force[i] = f;
    spheres_.torque[i] = t;
  }
}

void Simulation::bondForces() {
  const double dt = historyDt_;  // incremental bond loads; 0 in the set-up evaluation
  const auto ngroups = static_cast<std::ptrdiff_t>(bondGroupStart_.size()) - 1;
#pragma omp for schedule(static) nowait
  for (std::ptrdiff_t g = 0; g < ngroups; ++g) {
    // the group's spheres are touched by no other group: clear, then sum in bond order
    for (SphereIndex i = bondGroupSpheres_[g].first; i < bondGroupSpheres_[g].second; ++i) {
      bondSphereForce_[i].setZero();
      bondSphereTorque_[i].setZero();
    }
    // chunks of the group's bonds, in order (the sums are the same as in one sweep): the
    // chunk's scratch lives on this thread's stack and stays in L1
    for (std::uint32_t c0 = bondGroupStart_[g], gEnd = bondGroupStart_[g + 1]; c0 < gEnd; c0 += kBondChunk) {
    const std::uint32_t c1 = std::min<std::uint32_t>(c0 + kBondChunk, gEnd);
    BondGeometry chunk[kBondChunk];
    // Pass 1 (the square roots and divisions): the bond axes and the rescale factors. A short
    // loop, so the CPU overlaps the latencies of several bonds.
    for (std::uint32_t k = c0; k < c1; ++k) {
      BondGeometry& geo = chunk[k - c0];
      geo.len = 0;
      if (bonds_.broken[k]) continue;
      const SphereIndex a = bonds_.a[k], b = bonds_.b[k];
      const Vec3& xa = spheres_.position[a];
      const Vec3& xb = spheres_.position[b];
      // The increments use the half-step velocities, so they are split along the bond as it was
      // at mid-step (the positions minus half a drift): second-order accurate, where the end-of-
      // step axis leaks ~ omega^2 len dt / 2 of a turning pair's motion into the wrong component.
      const Vec3 d = xb - xa;
      const Vec3 dMid = d - (0.5 * dt) * (spheres_.velocity[b] - spheres_.velocity[a]);
      const double len = std::sqrt(d.squaredNorm()), lenMid = std::sqrt(dMid.squaredNorm());
      if (!(len > 0 && lenMid > 0)) continue;  // coincident centres: no axis, no load
      const double invBoth = 1 / (len * lenMid);  // both axes with one division
      geo.axis = (invBoth * lenMid) * d;
      geo.axisMid = (invBoth * len) * dMid;
      geo.len = len;
      geo.lenMid = lenMid;
      // the shear force and bending moment are turned into the plane normal to the new axis
      // with their magnitudes kept: rescale by 1/sqrt(1 - x), x = (v.axis)^2 / |v|^2; the axis
      // turns by ~omega dt per step, so x is tiny and a series (error < x^3) replaces the roots
      const Vec3& shear = bonds_.shearForce[k];
      const Vec3& bend = bonds_.bendMoment[k];
      const double s0 = shear.squaredNorm(), b0 = bend.squaredNorm();
      geo.shearAlong = shear.dot(geo.axis);
      geo.bendAlong = bend.dot(geo.axis);
      auto factor = [](double x) {
        return x < 1e-4 ? 1 + x * (0.5 + 0.375 * x) : (x < 1 ? 1 / std::sqrt(1 - x) : 1.0);
      };
      const double inv = 1 / ((s0 > 0 ? s0 : 1) * (b0 > 0 ? b0 : 1));
      geo.shearScale = s0 > 0 ? factor(geo.shearAlong * geo.shearAlong * (b0 > 0 ? b0 : 1) * inv) : 1;
      geo.bendScale = b0 > 0 ? factor(geo.bendAlong * geo.bendAlong * (s0 > 0 ? s0 : 1) * inv) : 1;
    }
    // Pass 2: loads, breakage and the sums (multiplications and additions only)
    for (std::uint32_t k = c0; k < c1; ++k) {
      const BondGeometry& geo = chunk[k - c0];
      if (!(geo.len > 0)) continue;  // broken, or no axis
      const SphereIndex a = bonds_.a[k], b = bonds_.b[k];
      const Vec3& wa = bodies_.angularVelocity[spheres_.body[a]];
      const Vec3& wb = bodies_.angularVelocity[spheres_.body[b]];
      const Vec3& va = spheres_.velocity[a];
      const Vec3& vb = spheres_.velocity[b];
      const Vec3& axis = geo.axis;
      const Vec3& axisMid = geo.axisMid;
      // arms from the mid-step centre: c - x = -(x_b - x_a)/2 for b, +/2 for a
      const Vec3 halfMid = (0.5 * geo.lenMid) * axisMid;
      const Vec3 vrel = (vb - wb.cross(halfMid)) - (va + wa.cross(halfMid));
      const Vec3 vt = vrel - vrel.dot(axisMid) * axisMid;
      const Vec3 wrel = wb - wa;
      const double wn = wrel.dot(axisMid);
      const Vec3 wt = wrel - wn * axisMid;
      Vec3 shear = (bonds_.shearForce[k] - geo.shearAlong * axis) * geo.shearScale;
      Vec3 bend = (bonds_.bendMoment[k] - geo.bendAlong * axis) * geo.bendScale;
      // PHYSICS.md section 5; normalForce < 0 is tension. The normal force is the exact integral
      // of dFn = -k_n A vn dt, i.e. -k_n A times the extension: the incremental sum drifts when
      // the pair turns (the half-step velocity has a spurious axial part ~ omega^2 len dt / 2,
      // which made a spinning pellet build kilonewtons of tension and blow up). Shear, twist
      // and bending stay incremental (path-dependent, rotated with the axis).
      const BondType& bt = bonds_.types[bonds_.type[k]];
      const double normal = -bt.knA * (geo.len - bonds_.restLength[k]);
      const double twist = bonds_.twistMoment[k] - bt.ktJ * dt * wn;
      shear -= (bt.ktA * dt) * vt;
      bend -= (bt.knHalfJ * dt) * wt;
      bonds_.normalForce[k] = normal;
      bonds_.shearForce[k] = shear;
      bonds_.twistMoment[k] = twist;
      bonds_.bendMoment[k] = bend;
      // breakage (PHYSICS.md section 5), in loads: sigma A = -Fn + |Mt| 2 R A / J against
      // sigma_c A, tau A = |Ft| + |Mn| R A / J against tau_c A. The L1 norm bounds the Euclidean
      // one from above, so the square roots are taken only when a bond is near its strength.
      const double sigmaBound = -normal + bend.lpNorm<1>() * bt.bendArm;
      const double tauBound = shear.lpNorm<1>() + std::abs(twist) * bt.twistArm;
      if (sigmaBound > bt.normalLimit || tauBound > bt.shearLimit) {
        const double sigmaA = -normal + bend.norm() * bt.bendArm;
        const double tauA = shear.norm() + std::abs(twist) * bt.twistArm;
        if (sigmaA > bt.normalLimit || tauA > bt.shearLimit) {
          bonds_.broken[k] = 1;  // counted after the pass; the pair collides from the next rebuild
          continue;
        }
      }
      // force on b: along +axis for compression (normalForce > 0 pushes b away from a); the
      // torques about the sphere centres, with the end-of-step centre c = (x_a + x_b)/2
      const Vec3 fb = normal * axis + shear;
      const Vec3 mb = twist * axis + bend;
      const Vec3 half = (0.5 * geo.len) * axis;  // c - x_a = half, c - x_b = -half
      bondSphereForce_[b] += fb;
      bondSphereTorque_[b] += mb - half.cross(fb);
      bondSphereForce_[a] -= fb;
      bondSphereTorque_[a] += -mb - half.cross(fb);
    }
    }  // chunk
  }
}

void Simulation::countBrokenBonds() {
  // a broken bond lets the pair collide: rebuild the neighbour list
  std::size_t broken = 0;
  for (std::size_t k = 0; k < bonds_.size(); ++k) broken += bonds_.broken[k];
  if (broken != brokenBonds_) {
    brokenBonds_ = broken;
    forceRebuild_ = true;
  }
}

inline void Simulation::gatherSphere(std::size_t i, bool haveBonds) {
  // the pairs' and the walls' sums are in place (ownPairForces, addWallContacts): the bonds' are
  // added to them
  if (!haveBonds || sphereBondStart_[i + 1] == sphereBondStart_[i]) return;
  spheres_.force[i] += bondSphereForce_[i];
  spheres_.torque[i] += bondSphereTorque_[i];
}

std::uint8_t Simulation::reduceBody(std::size_t b, double halfDt, bool refresh) {
  Vec3 f = bodies_.mass[b] * config_.gravity, t = Vec3::Zero();
  const std::uint32_t first = bodies_.firstSphere[b], count = bodies_.sphereCount[b];
  for (std::uint32_t s = first; s < first + count; ++s) {
    f += spheres_.force[s];
    t += spheres_.torque[s] + (spheres_.position[s] - bodies_.position[b]).cross(spheres_.force[s]);
  }
  bodies_.force[b] = f;
  bodies_.torque[b] = t;
  if (halfDt > 0) {  // second half kick, fused: the body's data is hot
    bodies_.velocity[b] += halfDt / bodies_.mass[b] * f;
    bodies_.angularMomentum[b] += halfDt * t;
    if (refresh) refreshVelocities(b);
  }
  return stateBits(bodies_.position[b], bodies_.velocity[b]);
}

void Simulation::refreshVelocities(std::size_t b) {
  const Vec3& invI = bodies_.inverseInertia[b];
  const auto body = static_cast<BodyIndex>(b);
  if (isotropicMotion(body)) {
    bodies_.angularVelocity[b] = bodies_.angularMomentum[b] * invI.x();
    updateBodySpheres(static_cast<BodyIndex>(b), false);
  } else {
    const Mat3& r = bodies_.rotation[b];  // the drift's, for both uses
    const Vec3& L = bodies_.angularMomentum[b];
    const int k = symmetricTopAxis(body);
    bodies_.angularVelocity[b] = k >= 0 ? symmetricTopOmega(L, r.col(k), invI[(k + 1) % 3], invI[k])
                                        : Vec3(r * (invI.asDiagonal() * (r.transpose() * L)));
    setSpheresFromRotation(static_cast<BodyIndex>(b), r, false);
  }
}

void Simulation::forcePhase1(int me, int nt, bool haveBonds) {
  crossPairForces(me, nt);
  if (haveBonds) bondForces();
}

Simulation::BodyArrays Simulation::bodyArrays() {
  return {bodies_.motion.data(),          bodies_.firstSphere.data(),     bodies_.sphereCount.data(),
          bodies_.position.data(),        bodies_.velocity.data(),        bodies_.angularMomentum.data(),
          bodies_.angularVelocity.data(), bodies_.force.data(),           bodies_.torque.data(),
          bodies_.mass.data(),            bodies_.inverseInertia.data(),  spheres_.position.data(),
          spheres_.velocity.data(),       spheres_.force.data(),          spheres_.torque.data()};
}

inline bool Simulation::fourPointSpheresAt(std::size_t b, std::size_t hi) const {
  const std::uint8_t* const m = bodies_.motion.data() + b;
  return b + 4 <= hi && m[0] == BodyStore::kPointSphere && m[1] == BodyStore::kPointSphere &&
         m[2] == BodyStore::kPointSphere && m[3] == BodyStore::kPointSphere &&
         bodies_.firstSphere[b + 3] == bodies_.firstSphere[b] + 3;
}

inline bool Simulation::fourThreeSphereBodiesAt(std::size_t b, std::size_t hi) const {
  constexpr std::uint32_t kThree = SymmetricTopBatch::kSpheres;
  const std::uint32_t* const count = bodies_.sphereCount.data() + b;
  return b + 4 <= hi && count[0] == kThree && count[1] == kThree && count[2] == kThree && count[3] == kThree &&
         bodies_.firstSphere[b + 3] == bodies_.firstSphere[b] + 3 * kThree;
}

std::uint8_t Simulation::forcePhase2(const ThreadRange& r, const ThreadPairs& tp, WallWork& walls, double halfDt,
                                     bool refresh, bool haveBonds) {
  // (the walls' contacts are the range's own, as the drift before and the reduction after: in
  // phase 1 they made it uneven where the walls' contacts crowd in one thread's range, the
  // chute's belts, and the barrier after it waited for them)
  wallForces(r.slo, r.shi, walls);
  ownPairForces(r, tp);
  addWallContacts(walls);
  // each body's spheres' bonds, then the body (one sweep: its data is hot)
  const BodyArrays a = bodyArrays();
  const Vec3 gravity = config_.gravity;
  std::uint8_t bits = 0;
  constexpr std::uint32_t kThree = SymmetricTopBatch::kSpheres;
  const bool fourWide = fourBodyTransposes();
  for (std::size_t b = r.lo; b < r.hi; ++b) {
    const std::uint32_t first = a.firstSphere[b];
    if (a.motion[b] != BodyStore::kPointSphere) {
      // four consecutive bodies of three spheres each (the simple model's pellets): reduced
      // across SIMD lanes, reduceBody's arithmetic lane by lane (reduceFourBodies)
      if (fourWide && fourThreeSphereBodiesAt(b, r.hi)) {
        for (std::uint32_t s = first; s < first + 4 * kThree; ++s) gatherSphere(s, haveBonds);
        const FourBodiesReduce four{a.mass + b,          a.x[b].data(),       a.sphereF[first].data(),
                                    a.sphereT[first].data(), a.sphereX[first].data(), a.f[b].data(),
                                    a.t[b].data(),       a.v[b].data(),       a.L[b].data()};
        static_assert(kEscapedOutside == 1 && kNotFinite == 2, "reduceFourBodies' bits");
        bits |= static_cast<std::uint8_t>(reduceFourBodies(four, gravity.data(), halfDt, escapeMin_.data(), escapeMax_.data()));
        if (halfDt > 0 && refresh)
          for (std::size_t i = b; i < b + 4; ++i) refreshVelocities(i);
        b += 3;
        continue;
      }
      for (std::uint32_t s = first; s < first + a.sphereCount[b]; ++s) gatherSphere(s, haveBonds);
      bits |= reduceBody(b, halfDt, refresh);
      continue;
    }
    if (fourWide && fourPointSpheresAt(b, r.hi)) {
      // four at a time across SIMD lanes, the operations below lane by lane
      for (std::uint32_t s = first; s < first + 4; ++s) gatherSphere(s, haveBonds);
      const FourPointSpheresReduce four{a.mass + b,           a.x[b].data(),  a.sphereF[first].data(),
                                        a.sphereT[first].data(), a.invInertia[b].data(), a.f[b].data(),
                                        a.t[b].data(),        a.v[b].data(),  a.L[b].data(),
                                        a.w[b].data(),        a.sphereV[first].data()};
      bits |= static_cast<std::uint8_t>(
          reduceFourPointSpheres(four, gravity.data(), halfDt, refresh, escapeMin_.data(), escapeMax_.data()));
      b += 3;
      continue;
    }
    gatherSphere(first, haveBonds);
    // reduceBody for one sphere at the centre of mass: its arm is zero, and the torque sum,
    // begun at +0, is never -0, so t + 0 x f = t to the bit (for a finite force)
    const Vec3 f = a.mass[b] * gravity + a.sphereF[first];
    const Vec3 t = a.sphereT[first];
    a.f[b] = f;
    a.t[b] = t;
    Vec3 v = a.v[b];
    if (halfDt > 0) {
      v += halfDt / a.mass[b] * f;
      a.v[b] = v;
      const Vec3 L = a.L[b] + halfDt * t;
      a.L[b] = L;
      if (refresh) {
        a.w[b] = L * a.invInertia[b].x();
        a.sphereV[first] = v;
      }
    }
    bits |= stateBits(a.x[b], v);
  }
  return bits;
}

void Simulation::forcePass(double halfDt, bool timed) {
  // One parallel region for the whole pass (fork/join and barriers dominate small systems);
  // the two phases of the force stages with one barrier between them.
  std::swap(wallSlots_, wallSlotsPrev_);
  std::swap(wallCount_, wallCountPrev_);
  const bool haveBonds = bonds_.size() > 0;
  const int team = teamSize();
  const bool buildPairs = threadPairsStale(team);
  int given = team;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
    if (me == 0) given = nt;  // (fewer threads than asked for: the lists are those of nt)
    const ThreadRange r = threadRange(me, nt);
    placeWallView(wallWork_[me], me, time_);  // (nothing writes the walls in this region)
    if (buildPairs || nt != team) {  // (the same for every thread)
      buildThreadPairs(threadPairs_[me], r);
#pragma omp barrier
    }
    // (the drift of this step started the timings of this team: firstHalfStep; only phase 2's
    // work depends on the shares)
    const bool timeMe = timed && busyTeam_ == nt;
    forcePhase1(me, nt, haveBonds);
#pragma omp barrier
    {
      const SectionTimer timer(timeMe ? &batchSlots_[me].busySeconds : nullptr);
      if (escapeStops(forcePhase2(r, threadPairs_[me], wallWork_[me], halfDt, true, haveBonds)))
        escapeFlag_.store(true, std::memory_order_relaxed);
    }
    if (timeMe) ++batchSlots_[me].measured;
  }
  threadPairsTeam_ = given;
  if (haveBonds) countBrokenBonds();
}

void Simulation::computeForces() {
  if (needsRebuild()) rebuildNeighbors(nullptr);
  forcePass(0.0);
}

void Simulation::updateBodySpheres(BodyIndex b, bool positions) {
  const std::uint32_t first = bodies_.firstSphere[b], count = bodies_.sphereCount[b];
  if (count == 1 && spheres_.localOffset[first].isZero(0)) {
    if (positions) spheres_.position[first] = bodies_.position[b];
    spheres_.velocity[first] = bodies_.velocity[b];
    return;
  }
  setSpheresFromRotation(b, bodies_.orientation[b].toRotationMatrix(), positions);
}

Simulation::Displacements Simulation::firstHalfStep(double dt, bool timed) {
  // first half kick + drift + sphere update; returns the spheres' displacements since the last
  // rebuild
  const bool track = !forceRebuild_ && positionAtRebuild_.size() == spheres_.size();
  const int team = teamSize();
  if (batchSlots_.size() < static_cast<std::size_t>(team)) batchSlots_.resize(team);
  int given = 1;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
    if (timed) {  // (the same for every thread)
#pragma omp single
      startBusyTimings(nt);
    }
    Displacements moved;
    {
      const SectionTimer timer(timed ? &batchSlots_[me].driftSeconds : nullptr);
      kickAndDriftBodies(threadBodyStart(me, nt, true), threadBodyStart(me + 1, nt, true), dt, track, moved);
    }
    batchSlots_[me].moved = moved;
    if (me == 0) given = nt;
  }
  if (!track) return Displacements::infinite();
  Displacements all;
  for (int t = 0; t < given; ++t) all.merge(batchSlots_[t].moved);
  return all;
}

std::size_t Simulation::threadBodyStart(int t, int nt, bool drift) const {
  // about spheres / nt spheres a thread, or the balanced shares (a body's spheres are contiguous
  // and in body order: firstSphere ascends)
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  if (t <= 0) return 0;
  if (t >= nt) return nb;
  const std::vector<double>& split = drift ? driftSplit_ : threadSplit_;
  const auto target = split.size() == static_cast<std::size_t>(nt) + 1
                          ? static_cast<std::uint32_t>(split[t] * static_cast<double>(ns))
                          : static_cast<std::uint32_t>(ns * static_cast<std::size_t>(t) / static_cast<std::size_t>(nt));
  return static_cast<std::size_t>(
      std::lower_bound(bodies_.firstSphere.begin(), bodies_.firstSphere.end(), target) - bodies_.firstSphere.begin());
}

__attribute__((always_inline)) inline int Simulation::symmetricTopAxis(BodyIndex b) const {
  const std::uint8_t m = bodies_.motion[b];
  return m >= BodyStore::kSymmetricTop ? m - BodyStore::kSymmetricTop : -1;
}

inline void Simulation::putSymmetricTop(SymmetricTopBatch& batch, int n, BodyIndex b, int k, bool track) const {
  const Vec3& invI = bodies_.inverseInertia[b];
  const Vec3 &f = bodies_.force[b], &t = bodies_.torque[b], &v = bodies_.velocity[b];
  const Vec3 &L = bodies_.angularMomentum[b], &x = bodies_.position[b];
  const Quat& q = bodies_.orientation[b];
  const auto e = bodies_.rotation[b].col(k);
  batch.mass[n] = bodies_.mass[b];
  batch.fx[n] = f.x(), batch.fy[n] = f.y(), batch.fz[n] = f.z();
  batch.tx[n] = t.x(), batch.ty[n] = t.y(), batch.tz[n] = t.z();
  batch.vx[n] = v.x(), batch.vy[n] = v.y(), batch.vz[n] = v.z();
  batch.Lx[n] = L.x(), batch.Ly[n] = L.y(), batch.Lz[n] = L.z();
  batch.px[n] = x.x(), batch.py[n] = x.y(), batch.pz[n] = x.z();
  batch.qw[n] = q.w(), batch.qx[n] = q.x(), batch.qy[n] = q.y(), batch.qz[n] = q.z();
  batch.ex[n] = e.x(), batch.ey[n] = e.y(), batch.ez[n] = e.z();
  batch.invPerp[n] = invI[(k + 1) % 3];
  batch.invAxial[n] = invI[k];
  batch.axis[n] = k;
  const std::uint32_t count = bodies_.sphereCount[b], first = bodies_.firstSphere[b];
  const bool inLane = count <= SymmetricTopBatch::kSpheres;
  batch.sphereCount[n] = inLane ? count : 0;
  for (std::uint32_t j = 0; j < SymmetricTopBatch::kSpheres; ++j) {
    const bool real = inLane && j < count;
    const Vec3 o = real ? spheres_.localOffset[first + j] : Vec3::Zero();
    batch.ox[j][n] = o.x(), batch.oy[j][n] = o.y(), batch.oz[j][n] = o.z();
    if (!track) continue;
    const Vec3 x0 = real ? positionAtRebuild_[first + j] : Vec3::Zero();
    batch.x0x[j][n] = x0.x(), batch.x0y[j][n] = x0.y(), batch.x0z[j][n] = x0.z();
  }
}

// (putFourSymmetricTops and takeFourSymmetricTops read and write the records as packed doubles)
static_assert(sizeof(Vec3) == 3 * sizeof(double) && sizeof(Quat) == 4 * sizeof(double) && sizeof(Mat3) == 9 * sizeof(double));

void Simulation::kickAndDriftBodies(std::size_t lo, std::size_t hi, double dt, bool track, Displacements& moved) {
  // Symmetric tops (the pellets' clumps) are kicked and turned a batch at a time across SIMD
  // lanes (SymmetricTopBatch: the arithmetic of turnSymmetricTop and placeSymmetricTop, lane by
  // lane), then their spheres placed; a lane that turned too far for the series takes the scalar
  // path. Other bodies drift whole here (driftBody).
  // A point sphere (one isotropic sphere at the centre of mass: the drums, equivalent spheres,
  // the spheres of bonded pellets) is kicked, drifted and tracked in the first sweep and turned
  // in a second (only when snapshots report its orientation); the same arithmetic as driftBody's
  // isotropic branch and updateBodySpheres.
  const BodyArrays a = bodyArrays();
  Displacements m = moved;
  FourDisplacements fourMoved;  // (the four-wide point spheres', merged into m at the end)
  const Vec3* const xAtRebuild = positionAtRebuild_.data();
  const double halfDt = 0.5 * dt;
  auto halfKick = [&](std::size_t b) {
    a.v[b] += halfDt / a.mass[b] * a.f[b];
    a.L[b] += halfDt * a.t[b];
  };
  auto trackSpheres = [&](std::size_t b) {
    if (!track) return;
    const std::uint32_t first = a.firstSphere[b], count = a.sphereCount[b];
    for (std::uint32_t s = first; s < first + count; ++s) m.add(a.sphereX[s] - xAtRebuild[s]);
  };
  SymmetricTopBatch batch;
  BodyIndex lanes[SymmetricTopBatch::kLanes];
  int n = 0;
  Quat* const orientation = bodies_.orientation.data();
  Mat3* const rotation = bodies_.rotation.data();
  // Four consecutive symmetric tops about one axis with kSpheres spheres each (the simple
  // model's pellets) go in and out of their lanes by transposes (putFourSymmetricTops): the
  // same values as lane by lane. fourTops[g]: lanes [4g, 4g + 4) were put so.
  bool fourTops[SymmetricTopBatch::kLanes / 4] = {};
  const bool fourWide = fourBodyTransposes();
  auto fourTopsAt = [&](std::size_t b) {  // (b itself is a symmetric top)
    return fourWide && fourThreeSphereBodiesAt(b, hi) && a.motion[b + 1] == a.motion[b] &&
           a.motion[b + 2] == a.motion[b] && a.motion[b + 3] == a.motion[b];
  };
  auto mergeLane = [&](int l) {
    m.max2 = std::max(m.max2, batch.dMax2[l]);
    m.lo = m.lo.cwiseMin(Vec3(batch.dLoX[l], batch.dLoY[l], batch.dLoZ[l]));
    m.hi = m.hi.cwiseMax(Vec3(batch.dHiX[l], batch.dHiY[l], batch.dHiZ[l]));
  };
  auto driftBatch = [&] {
    driftSymmetricTops(batch, n, dt, track);
    for (int l = 0; l < n; ++l) {
      if (l % 4 == 0 && l + 4 <= n && fourTops[l / 4] &&
          batch.fallback[l] == 0 && batch.fallback[l + 1] == 0 && batch.fallback[l + 2] == 0 && batch.fallback[l + 3] == 0) {
        const BodyIndex b = lanes[l];
        const std::uint32_t first = a.firstSphere[b];
        const FourTopsOut out{a.v[b].data(), a.L[b].data(), a.x[b].data(), a.w[b].data(), orientation[b].coeffs().data(),
                              rotation[b].data(), a.sphereX[first].data(), a.sphereV[first].data()};
        takeFourSymmetricTops(batch, l, out);
        if (track)
          for (int i = 0; i < 4; ++i) mergeLane(l + i);
        l += 3;
        continue;
      }
      const BodyIndex b = lanes[l];
      const int k = static_cast<int>(batch.axis[l]);
      if (batch.fallback[l] != 0) {
        halfKick(b);
        a.x[b] += dt * a.v[b];
        turnSymmetricTop(b, dt, k);
        placeSymmetricTop(b, k);
        trackSpheres(b);
        continue;
      }
      a.v[b] = Vec3(batch.vx[l], batch.vy[l], batch.vz[l]);
      a.L[b] = Vec3(batch.Lx[l], batch.Ly[l], batch.Lz[l]);
      a.x[b] = Vec3(batch.px[l], batch.py[l], batch.pz[l]);
      orientation[b] = Quat(batch.qw[l], batch.qx[l], batch.qy[l], batch.qz[l]);
      double* const rd = rotation[b].data();
      for (int e = 0; e < 9; ++e) rd[e] = batch.r[e][l];
      a.w[b] = Vec3(batch.wx[l], batch.wy[l], batch.wz[l]);
      const int count = static_cast<int>(batch.sphereCount[l]);
      if (count == 0) {  // more spheres than a lane places
        setSpheresFromRotation(b, rotation[b], true);
        trackSpheres(b);
        continue;
      }
      const std::uint32_t first = a.firstSphere[b];
      for (int j = 0; j < count; ++j) {
        a.sphereX[first + j] = Vec3(batch.sx[j][l], batch.sy[j][l], batch.sz[j][l]);
        a.sphereV[first + j] = Vec3(batch.svx[j][l], batch.svy[j][l], batch.svz[j][l]);
      }
      if (track) mergeLane(l);
    }
    n = 0;
  };
  for (std::size_t b = lo; b < hi; ++b) {
    if (a.motion[b] == BodyStore::kPointSphere) {
      if (fourWide && fourPointSpheresAt(b, hi)) {  // four at a time across SIMD lanes, the same operations
        const std::uint32_t s = a.firstSphere[b];
        const FourPointSpheres four{a.mass + b,        a.f[b].data(),       a.t[b].data(),
                                    a.invInertia[b].data(), a.v[b].data(),  a.x[b].data(),
                                    a.L[b].data(),     a.w[b].data(),       a.sphereX[s].data(),
                                    a.sphereV[s].data(), track ? xAtRebuild[s].data() : nullptr};
        driftFourPointSpheres(four, dt, track ? &fourMoved : nullptr);
        b += 3;
        continue;
      }
      const Vec3 v = a.v[b] + halfDt / a.mass[b] * a.f[b];
      const Vec3 x = a.x[b] + dt * v;
      const Vec3 L = a.L[b] + halfDt * a.t[b];
      a.v[b] = v;
      a.x[b] = x;
      a.L[b] = L;
      a.w[b] = L * a.invInertia[b].x();
      const std::uint32_t s = a.firstSphere[b];
      a.sphereX[s] = x;
      a.sphereV[s] = v;
      if (track) m.add(x - xAtRebuild[s]);
      continue;
    }
    const auto body = static_cast<BodyIndex>(b);
    if (const int k = symmetricTopAxis(body); k >= 0) {
      if (n % 4 == 0 && fourTopsAt(b)) {
        const std::uint32_t first = a.firstSphere[b];
        const FourTopsIn in{a.mass + b, a.f[b].data(), a.t[b].data(), a.v[b].data(), a.L[b].data(), a.x[b].data(),
                            a.invInertia[b].data(), orientation[b].coeffs().data(), rotation[b].data(),
                            spheres_.localOffset[first].data(), track ? xAtRebuild[first].data() : nullptr};
        putFourSymmetricTops(batch, n, k, in, track);
        fourTops[n / 4] = true;
        for (int i = 0; i < 4; ++i) lanes[n + i] = body + i;
        n += 4;
        b += 3;
        if (n == SymmetricTopBatch::kLanes) driftBatch();
        continue;
      }
      fourTops[n / 4] = false;
      putSymmetricTop(batch, n, body, k, track);
      lanes[n] = body;
      if (++n == SymmetricTopBatch::kLanes) driftBatch();
      continue;
    }
    halfKick(b);
    driftBody(body, dt);
    trackSpheres(b);
  }
  driftBatch();
  if (config_.pointSphereOrientations) {
    for (std::size_t b = lo; b < hi; ++b)
      if (a.motion[b] == BodyStore::kPointSphere)
        turnIsotropic(orientation[b], a.w[b], dt);  // (reported only: it turns no force)
  }
  for (int l = 0; l < 4; ++l)
    m.merge({fourMoved.max2[l], Vec3(fourMoved.lo[0][l], fourMoved.lo[1][l], fourMoved.lo[2][l]),
             Vec3(fourMoved.hi[0][l], fourMoved.hi[1][l], fourMoved.hi[2][l])});
  moved = m;
}

std::uint8_t Simulation::classifyMotion(BodyIndex b) const {
  const Vec3& inertia = bodies_.principalInertia[b];
  if (isotropic(inertia))
    return bodies_.sphereCount[b] == 1 && spheres_.localOffset[bodies_.firstSphere[b]].isZero(0)
               ? BodyStore::kPointSphere
               : BodyStore::kIsotropic;
  const int k = symmetryAxis(inertia);
  return k >= 0 ? static_cast<std::uint8_t>(BodyStore::kSymmetricTop + k) : std::uint8_t{BodyStore::kGeneral};
}

__attribute__((always_inline)) inline void Simulation::turnSymmetricTop(BodyIndex b, double dt, int k) {
  // (reads the rotation matrix of the start of the drift: placeSymmetricTop renews it)
  const Vec3& invI = bodies_.inverseInertia[b];
  bodies_.orientation[b] = turnedSymmetricTop(bodies_.orientation[b], bodies_.angularMomentum[b],
                                              bodies_.rotation[b].col(k), invI[(k + 1) % 3], invI[k], k, dt);
}

__attribute__((always_inline)) inline void Simulation::placeSymmetricTop(BodyIndex b, int k) {
  const Vec3& invI = bodies_.inverseInertia[b];
  const Mat3 r1 = bodies_.orientation[b].toRotationMatrix();
  bodies_.rotation[b] = r1;
  bodies_.angularVelocity[b] =
      symmetricTopOmega(bodies_.angularMomentum[b], r1.col(k), invI[(k + 1) % 3], invI[k]);
  setSpheresFromRotation(b, r1, true);
}

bool Simulation::wallsMovedTooFar(double maxSphereDisp, const WallWork* view) const {
  // (no wall lists to outgrow; but a periodic world keeps the bound anyway: its pellets are
  // wrapped back into the box at rebuilds, so they stay within a wall skin of it)
  if (walls_.empty() && !periodic_) return false;
  double wallDisp = 0;
  for (std::size_t k = 0; k < walls_.size(); ++k) {
    const Wall& w = walls_[k];  // (its vertices at the rebuild: read only between rebuilds)
    if (w.motion.kind == WallMotion::Kind::Fixed) continue;
    const std::vector<Vec3>& now = view ? view->view[k]->worldVertices : w.worldVertices;
    for (std::size_t v = 0; v < now.size(); ++v)
      wallDisp = std::max(wallDisp, (now[v] - w.verticesAtRebuild[v]).norm());
  }
  return maxSphereDisp + wallDisp > wallSkin();
}

void Simulation::driftBody(BodyIndex b, double dt) {
  // Pre: b is not a symmetric top (kickAndDriftBodies turns those a batch at a time).
  // Post: position, orientation, angular velocity (from the angular momentum) and the body's
  // spheres' positions and velocities are those of the end of the drift.
  bodies_.position[b] += dt * bodies_.velocity[b];
  const Vec3& invI = bodies_.inverseInertia[b];
  const Vec3& L = bodies_.angularMomentum[b];
  if (isotropicMotion(b)) {
    bodies_.angularVelocity[b] = L * invI.x();
    // isotropic: the orientation only matters for reporting (and offset spheres, if any)
    turnIsotropic(bodies_.orientation[b], bodies_.angularVelocity[b], dt);
    updateBodySpheres(b, true);
    return;
  }
  const Mat3& r0 = bodies_.rotation[b];
  const Quat q0 = bodies_.orientation[b];
  // Rigid rotation at constant angular momentum, three different moments: midpoint rule on the
  // orientation so that the angular velocity seen by the rotation is the one of the half-turned
  // body (no division here: the inverse inertia is stored; divisions' latency was a third of
  // this function).
  auto omegaAt = [&](const Mat3& r) { return Vec3(r * (invI.asDiagonal() * (r.transpose() * L))); };
  // The half-turned body to first order, R_h = (I + dt/2 [w0]x) R0 (the explicit midpoint
  // rule's predictor: its O(dt^2) error in w_h keeps the step second order), so that no
  // quaternion, exponential or matrix of the half step is formed:
  // w_h = R_h I^-1 R_h^T L, R_h^T L = R0^T (L - dt/2 w0 x L), R_h u = u + dt/2 w0 x u.
  const double h2 = 0.5 * dt;
  const Vec3 w0 = omegaAt(r0);
  const Vec3 u = r0 * (invI.asDiagonal() * (r0.transpose() * (L - h2 * w0.cross(L))));
  const Vec3 wHalf = u + h2 * w0.cross(u);
  const Quat q1 = unitQuat(quatProduct(expMap(dt * wHalf), q0));
  bodies_.orientation[b] = q1;
  const Mat3 r1 = q1.toRotationMatrix();
  bodies_.rotation[b] = r1;
  bodies_.angularVelocity[b] = omegaAt(r1);
  setSpheresFromRotation(b, r1, true);
}

__attribute__((always_inline)) inline void Simulation::setSpheresFromRotation(BodyIndex b, const Mat3& r, bool positions) {
  const std::uint32_t first = bodies_.firstSphere[b], count = bodies_.sphereCount[b];
  for (std::uint32_t s = first; s < first + count; ++s) {
    const Vec3 arm = r * spheres_.localOffset[s];
    if (positions) spheres_.position[s] = bodies_.position[b] + arm;
    spheres_.velocity[s] = bodies_.velocity[b] + bodies_.angularVelocity[b].cross(arm);
  }
}

void Simulation::handleEscapes(std::size_t lo, std::size_t hi) {
  // (called when a step's escape bits stop the run: a non-finite state, or an escape under Fail;
  // under Remove, escaped bodies are taken out at the next rebuild: removeEscapedBodies)
  const auto n = std::min(hi, bodies_.size());
  for (std::size_t b = lo; b < n; ++b) {
    const Vec3& x = bodies_.position[b];
    if (!x.allFinite() || !bodies_.velocity[b].allFinite())
      throw SimulationError("non-finite state of body " + std::to_string(b) + " at t = " +
                            std::to_string(time_) + " s (time step unstable?)");
    if (outsideDomain(x) && config_.escape == SimulationConfig::EscapePolicy::Fail)
      throw SimulationError("particle escaped: body " + std::to_string(b) + " at " + vecStr(x) +
                            " m left the domain at t = " + std::to_string(time_) + " s");
  }
}

bool Simulation::removeEscapedBodies() {
  std::vector<BodyIndex> escaped;
  for (std::size_t b = 0; b < bodies_.size(); ++b)
    if (outsideDomain(bodies_.position[b])) escaped.push_back(static_cast<BodyIndex>(b));
  if (escaped.empty()) return false;
  removeBodies(std::move(escaped));
  return true;
}

void Simulation::removeBodies(std::vector<BodyIndex> gone) {
  if (gone.empty()) return;
  std::sort(gone.begin(), gone.end());
  gone.erase(std::unique(gone.begin(), gone.end()), gone.end());
  const std::size_t nb = bodies_.size();
  std::vector<std::uint8_t> dropBody(nb, 0);
  for (auto b : gone) dropBody.at(b) = 1;
  std::vector<BodyIndex> keep;
  keep.reserve(nb - gone.size());
  for (std::size_t b = 0; b < nb; ++b)
    if (!dropBody[b]) keep.push_back(static_cast<BodyIndex>(b));
  removedBodies_ += gone.size();
  applyBodyOrder(keep);
}

namespace {
/// The bits of v (up to 21) spread `stride` apart: bit b goes to bit stride * b.
std::uint64_t spreadBits(std::uint64_t v, int stride) {
  std::uint64_t out = 0;
  for (int b = 0; b < 21; ++b) out |= ((v >> b) & 1u) << (stride * b);
  return out;
}

/// A body's place in the space-filling order: its cell's slab along `axis` (one cell thick),
/// then the Z-order (Morton) code of the two other coordinates in the slab. Cells close in
/// space get close codes, as with a 3D Morton code, and a contiguous range of the order, a
/// thread's share, is bounded by slab planes across `axis` (with a step inside one slab), where
/// 3D Morton ranges are unions of blocks with about twice their surface: drum-6000's candidate
/// pairs across a thread boundary, a horizontal plane there, ~570 against 871-1095 for 3D Morton.
std::uint64_t slabMortonCode(const std::array<long long, 3>& c, int axis) {
  const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
  return static_cast<std::uint64_t>(c[axis]) << 42 | spreadBits(static_cast<std::uint64_t>(c[a1]), 2) |
         spreadBits(static_cast<std::uint64_t>(c[a2]), 2) << 1;
}
}  // namespace

int Simulation::slabAxis() const {
  // Gravity's axis: the slabs are horizontal layers, and the threads' ranges are cut across
  // the height, through the beds on the belts and the falling stream alike. (Measured on two
  // threads: drum-6000 -10 %, the quick sloped chute -1 % against 3D Morton ranges;
  // choosing, at each reorder, the axis whose planes the fewest pairs cross was better for the
  // drum, -16 %, and 8 % worse in the chute, as slabs across the belts' width were.) From the
  // config alone: the same order for any thread count.
  const Vec3 g = config_.gravity.cwiseAbs();
  int axis = 2;
  for (int d : {0, 1})
    if (g[d] > g[axis]) axis = d;
  return axis;
}

bool Simulation::reorderBySpace() {
  // Units are runs of consecutive bodies of one pellet (a bonded pellet's spheres stay
  // contiguous, as the bond groups need); each moves as a whole, ordered by the slab-Morton code
  // of its first body's cell, ties by its old place (deterministic).
  const std::size_t nb = bodies_.size();
  const int axis = slabAxis();
  std::vector<std::array<std::uint64_t, 3>> units;  // (code, first body, end body)
  for (std::size_t b = 0; b < nb;) {
    const std::uint32_t p = spheres_.pellet[bodies_.firstSphere[b]];
    std::size_t e = b + 1;
    while (e < nb && spheres_.pellet[bodies_.firstSphere[e]] == p) ++e;
    units.push_back({slabMortonCode(grid_.coordsOfKey(cellKey(bodies_.position[b])), axis), b, e});
    b = e;
  }
  if (std::is_sorted(units.begin(), units.end())) return false;
  std::sort(units.begin(), units.end());
  std::vector<BodyIndex> order;
  order.reserve(nb);
  for (const auto& u : units)
    for (std::uint64_t b = u[1]; b < u[2]; ++b) order.push_back(static_cast<BodyIndex>(b));
  applyBodyOrder(order);
  return true;
}

namespace {
/// v[i] = old v[newToOld[i]], through one temporary of v's size (field by field, so that a
/// reorder of a million-sphere world never holds a second copy of all of its stores), on
/// `threads` threads
template <class T>
void gatherInto(std::vector<T>& v, const std::vector<std::uint32_t>& newToOld, int threads) {
  std::vector<T> out(newToOld.size());
  const auto n = static_cast<std::ptrdiff_t>(out.size());
#pragma omp parallel for schedule(static) num_threads(threads)
  for (std::ptrdiff_t i = 0; i < n; ++i) out[i] = v[newToOld[i]];
  v.swap(out);
}
}  // namespace

void Simulation::applyBodyOrder(const std::vector<BodyIndex>& order) {
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  std::vector<std::uint32_t> bodyOldToNew(nb, kInvalidIndex), sphereNewToOld, newFirst;
  sphereNewToOld.reserve(ns);
  newFirst.reserve(order.size());
  // each pellet's rank in the new order: bonds follow their pellets, in their old order within one
  std::vector<std::uint32_t> pelletRank(nextPellet_, kInvalidIndex);
  std::uint32_t ranks = 0;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const BodyIndex b = order[k];
    bodyOldToNew[b] = static_cast<std::uint32_t>(k);
    newFirst.push_back(static_cast<std::uint32_t>(sphereNewToOld.size()));
    for (std::uint32_t s = bodies_.firstSphere[b]; s < bodies_.firstSphere[b] + bodies_.sphereCount[b]; ++s) {
      sphereNewToOld.push_back(s);
      if (pelletRank[spheres_.pellet[s]] == kInvalidIndex) pelletRank[spheres_.pellet[s]] = ranks++;
    }
  }
  std::vector<std::uint32_t> sphereOldToNew(ns, kInvalidIndex);
  for (std::size_t i = 0; i < sphereNewToOld.size(); ++i) sphereOldToNew[sphereNewToOld[i]] = static_cast<std::uint32_t>(i);
  const std::vector<std::uint32_t> bodyNewToOld(order.begin(), order.end());
  const int team = teamSize();
  gatherInto(bodies_.position, bodyNewToOld, team);
  gatherInto(bodies_.velocity, bodyNewToOld, team);
  gatherInto(bodies_.orientation, bodyNewToOld, team);
  gatherInto(bodies_.rotation, bodyNewToOld, team);
  gatherInto(bodies_.angularMomentum, bodyNewToOld, team);
  gatherInto(bodies_.angularVelocity, bodyNewToOld, team);
  gatherInto(bodies_.mass, bodyNewToOld, team);
  gatherInto(bodies_.principalInertia, bodyNewToOld, team);
  gatherInto(bodies_.inverseInertia, bodyNewToOld, team);
  gatherInto(bodies_.sphereCount, bodyNewToOld, team);
  gatherInto(bodies_.force, bodyNewToOld, team);
  gatherInto(bodies_.torque, bodyNewToOld, team);
  gatherInto(bodies_.motion, bodyNewToOld, team);
  bodies_.firstSphere = std::move(newFirst);
  gatherInto(spheres_.position, sphereNewToOld, team);
  gatherInto(spheres_.velocity, sphereNewToOld, team);
  gatherInto(spheres_.radius, sphereNewToOld, team);
  gatherInto(spheres_.body, sphereNewToOld, team);
  for (auto& b : spheres_.body) b = bodyOldToNew[b];
  gatherInto(spheres_.material, sphereNewToOld, team);
  gatherInto(spheres_.localOffset, sphereNewToOld, team);
  gatherInto(spheres_.force, sphereNewToOld, team);
  gatherInto(spheres_.torque, sphereNewToOld, team);
  gatherInto(spheres_.pellet, sphereNewToOld, team);
  // bonds whose spheres both survive, grouped in the new pellet order
  std::vector<std::uint32_t> bondOrder;
  for (std::size_t k = 0; k < bonds_.size(); ++k)
    if (sphereOldToNew[bonds_.a[k]] != kInvalidIndex && sphereOldToNew[bonds_.b[k]] != kInvalidIndex)
      bondOrder.push_back(static_cast<std::uint32_t>(k));
  std::stable_sort(bondOrder.begin(), bondOrder.end(), [&](std::uint32_t x, std::uint32_t y) {
    auto rank = [&](std::uint32_t k) { return pelletRank[spheres_.pellet[sphereOldToNew[bonds_.a[k]]]]; };
    return rank(x) < rank(y);
  });
  BondStore nbonds;
  std::size_t broken = 0;
  for (const std::uint32_t k : bondOrder) {
    const BondType& t = bonds_.typeOf(k);
    nbonds.add(sphereOldToNew[bonds_.a[k]], sphereOldToNew[bonds_.b[k]], t.radius, bonds_.restLength[k], t.params);
    const std::size_t q = nbonds.size() - 1;
    nbonds.normalForce[q] = bonds_.normalForce[k];
    nbonds.shearForce[q] = bonds_.shearForce[k];
    nbonds.twistMoment[q] = bonds_.twistMoment[k];
    nbonds.bendMoment[q] = bonds_.bendMoment[k];
    nbonds.broken[q] = bonds_.broken[k];
    broken += bonds_.broken[k];
  }
  bonds_ = std::move(nbonds);
  brokenBonds_ = broken;
  bondIncidenceDirty_ = true;
  rebuildNeighbors(&sphereNewToOld);  // (which also takes the positions at rebuild anew)
}

void Simulation::takeThreadBudget() {
  if (config_.threadBudget) {
    const int t = config_.threadBudget->load(std::memory_order_relaxed);
    if (t >= 1 && t != config_.threads) config_.threads = t;
  }
}

void Simulation::rebuildOrReorder() {
  // escaped bodies go first (Remove): the removal renumbers and rebuilds (a due reorder waits
  // for the next rebuild)
  if (config_.escape == SimulationConfig::EscapePolicy::Remove && removeEscapedBodies()) return;
  // every reorderEveryRebuilds-th rebuild renumbers the pellets in space (the grid exists after
  // the first rebuild); the rebuild counter is checkpointed, so a resumed run reorders at the
  // same steps
  const std::uint32_t every = config_.reorderEveryRebuilds;
  if (!(every > 0 && rebuilds_ > 0 && (rebuilds_ + 1) % every == 0 && reorderBySpace())) rebuildNeighbors(nullptr);
}

void Simulation::step() {
  takeThreadBudget();
  prepare();
  if (recordVectorsAlways_) recordVectors_ = true;
  const double dt = config_.timeStep;
  // every kBalanceEvery-th step is timed for the load balance, as in the batch
  const bool timed = teamSize() > 1 && stepCount_ % kBalanceEvery == 0;
  const Displacements moved = firstHalfStep(dt, timed);
  time_ += dt;
  ++stepCount_;
  updateWalls(time_);
  // (a rebuild may move the shares: this step's force pass is then not timed)
  const std::uint64_t rebuildsBefore = rebuilds_;
  if (rebuildDue(moved)) rebuildOrReorder();
  forcePass(0.5 * dt, timed && rebuilds_ == rebuildsBefore);
  if (escapeFlag_.exchange(false, std::memory_order_relaxed)) handleEscapes();
  if (recordVectors_) vectorsStep_ = stepCount_;
  recordVectors_ = false;
  if (stepHook_) stepHook_(*this);
  runTimedHook();
}

void Simulation::runTimedHook() {
  if (timedHook_ && time_ >= hookDue_ - 0.5 * config_.timeStep) hookDue_ = timedHook_(*this);
}

void Simulation::advance(std::uint64_t n) {
  prepare();
  std::uint64_t done = 0;
  while (done < n) {
    takeThreadBudget();
    if (canBatch()) {
      done += advanceBatchTrialled(n - done, 1e300, 1e300, nullptr);
      runTimedHook();
    } else {
      step();
      ++done;
    }
  }
}

std::uint64_t Simulation::advanceBatchTrialled(std::uint64_t maxSteps, double endTime, double nextSample,
                                               const std::atomic<bool>* cancel) {
  using Clock = std::chrono::steady_clock;
  const int full = fullTeam();
  if (!teamTrialApplies(full)) {
    teamTrials_.stop();
    return advanceBatch(maxSteps, endTime, nextSample, cancel);
  }
  const auto start = Clock::now();
  const std::uint64_t limit = teamTrials_.begin(maxSteps, full, start);
  const std::uint64_t steps = advanceBatch(limit, endTime, nextSample, cancel);
  const auto end = Clock::now();
  teamTrials_.end(steps, std::chrono::duration<double>(end - start).count(), end);
  return steps;
}

std::uint64_t Simulation::advanceBatch(std::uint64_t maxSteps, double endTime, double nextSample,
                                       const std::atomic<bool>* cancel) {
  // The stages of step() with their data split the same way, but the threads stay in one
  // region: per step two spin barriers instead of two fork/joins and three OpenMP barriers
  // (~11 us a step on this machine, a fifth of a small can's step). Each thread reduces its
  // balanced share of the bodies (threadSplit_: their cost is where the contacts are) and drifts
  // the same bodies for the next step at once, their data hot: the drift reads only the bodies'
  // own reduced forces, so no barrier stands between the reduction and the drift (a barrier
  // there waits for the jitter of both: drum-6000 on two threads spent 5 % of its time in it),
  // and the balance times the two together.
  // Who writes what between which barriers (B1 after the drift, B3 after phase 1): thread 0
  // alone swaps the wall slots, advances the clock, moves the walls and samples the stop
  // conditions between B1 and B3 (every phase-2 reader of the slots and walls is past B1), and
  // counts broken bonds (written in phase 1) after its phase 2; every thread reads those after
  // the next barrier, before thread 0 can write them again.
  // A step whose escape bits stop the run (escapeStops: a non-finite state, or an escape under
  // Fail) is known only to the threads whose bodies raised them: they do not drift and raise
  // escapeFlag_, the others have drifted theirs when all see it after B1; the run then fails
  // with the error step() gives (handleEscapes over the ranges that raised it, at the step's
  // time), the drifted bodies one drift further (a failed run's state is not used on).
  const double dt = config_.timeStep;
  const double halfDt = 0.5 * dt;
  const int team = teamSize();
  const bool haveBonds = bonds_.size() > 0;
  if (batchSlots_.size() < static_cast<std::size_t>(team)) batchSlots_.resize(team);
  const bool buildPairs = threadPairsStale(team);
  int given = team;
  SpinBarrier barrier(team, barrierSpins_);  // (the spin budget carries over from batch to batch)
  const double startTime = time_;  // (read before thread 0 writes it in the first step)
  bool midStep = false;    // the last drift asks for a rebuild: the step is finished outside
  bool escapeStop = false;  // a step's escape bits stopped the run after some threads drifted
  bool stopAfter = false;   // thread 0's stop decision for the current step
  std::uint64_t steps = 0;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
#pragma omp single
    {
      barrier.reset(nt);  // (fewer threads than asked for: the barrier counts those given)
      given = nt;
      startBusyTimings(nt);
    }
    const ThreadRange r = threadRange(me, nt);
    ThreadPairs& tp = threadPairs_[me];
    bool buildMine = buildPairs || nt != team;  // (the lists are valid until the next rebuild)
    ThreadSlot& mine = batchSlots_[me];
    // Each thread places its own copies of the moving walls every step (placeWallView), at its
    // own copy of the clock: time_ += dt on every thread gives thread 0's time to the bit, so
    // that a moving wall's triangles, rewritten every step, never cross from one core to the
    // other (drum-179 on 2 threads: 0.80 / 0.87 s against 0.89 / 0.89 s with one shared copy).
    WallWork& walls = wallWork_[me];
    double myTime = startTime;
    placeWallView(walls, me, myTime);
    barrier.wait();  // (thread 0 places walls_ in the first step: every copy is taken)
    // the drift of a step, and (other threads) the walls' copies at its time
    auto drift = [&] {
      Displacements md;
      kickAndDriftBodies(r.lo, r.hi, dt, true, md);
      mine.moved = md;
      myTime += dt;
      if (me != 0) placeWallView(walls, me, myTime);
    };
    drift();
    for (std::uint32_t local = 0;; ++local) {
      barrier.wait();  // B1: the drift is done (and every thread's phase 2 of the step before)
      if (escapeFlag_.load(std::memory_order_relaxed)) {  // (raised before B1, read after it)
        if (me == 0) escapeStop = true;
        break;
      }
      if (me == 0) {
        std::swap(wallSlots_, wallSlotsPrev_);
        std::swap(wallCount_, wallCountPrev_);
        time_ = myTime;
        ++stepCount_;
        updateWalls(time_);
      }
      Displacements moved;
      for (int t = 0; t < nt; ++t) moved.merge(batchSlots_[t].moved);
      if (rebuildDue(moved, &walls)) {
        if (me == 0) {  // the force pass outside swaps them itself
          std::swap(wallSlots_, wallSlotsPrev_);
          std::swap(wallCount_, wallCountPrev_);
          midStep = true;
        }
        break;
      }
      if (me == 0)
        stopAfter = steps + 1 >= maxSteps || (cancel && cancel->load(std::memory_order_relaxed)) ||
                    !(time_ < endTime - 0.5 * dt) || time_ >= nextSample - 0.5 * dt ||
                    (timedHook_ && time_ >= hookDue_ - 0.5 * dt);
      if (buildMine) {  // (the same for every thread)
        buildThreadPairs(tp, r);
        barrier.wait();  // every thread's cross pairs are listed
        buildMine = false;
      }
      forcePhase1(me, nt, haveBonds);
      barrier.wait();  // B3: the cross pairs and bonds are evaluated (and stopAfter is set)
      // the kicked angular velocity and sphere velocities serve only who looks between steps:
      // the next drift sets both afresh, so inside the batch only its last step computes them
      const bool last = stopAfter;
      // every kBalanceEvery-th step's phase 2 and the next drift are timed for the load balance
      // (rebalanceThreads)
      const bool timed = nt > 1 && local % kBalanceEvery == 0;
      {
        const SectionTimer timer(timed ? &mine.busySeconds : nullptr);
        mine.escaped = forcePhase2(r, tp, walls, halfDt, last, haveBonds);
        if (timed) ++mine.measured;
        if (me == 0) {
          ++steps;
          if (haveBonds) countBrokenBonds();
        }
        const bool stops = escapeStops(mine.escaped);
        if (stops) {
          // an unplanned last step: this range's velocities as step() leaves them
          if (!last)
            for (std::size_t b = r.lo; b < r.hi; ++b) refreshVelocities(b);
          escapeFlag_.store(true, std::memory_order_relaxed);
        }
        if (last) break;  // (nobody drifts: the end of the region is the step's end)
        if (!stops) drift();
      }
    }
  }
  threadPairsTeam_ = given;
  barrierSpins_ = barrier.spins();
  if (escapeStop) {
    // the ranges that raised it were not drifted: their first failing body is step()'s
    escapeFlag_.store(false, std::memory_order_relaxed);
    for (int t = 0; t < given; ++t)
      if (escapeStops(batchSlots_[t].escaped)) {
        const ThreadRange rt = threadRange(t, given);
        handleEscapes(rt.lo, rt.hi);
      }
    throw SimulationError("escape bits raised at t = " + std::to_string(time_) + " s, but no body failed the check");
  }
  if (midStep) {
    rebuildOrReorder();
    forcePass(halfDt);
    ++steps;
  }
  if (escapeFlag_.exchange(false, std::memory_order_relaxed)) handleEscapes();
  return steps;
}

RunResult Simulation::run(double endTime, double sampleInterval, StepObserver* observer,
                          const std::atomic<bool>* cancel, double sampleOrigin) {
  prepare();
  RunResult r;
  if (observer) observer->onStart(*this);
  const double dt = config_.timeStep;
  // samples every sampleInterval counted from the origin (k-th sample at origin + k * interval,
  // computed from k so that rounding does not accumulate); a resumed run goes on with the k
  // after the sample it was saved at
  const double tStart = std::isnan(sampleOrigin) ? time_ : sampleOrigin;
  std::uint64_t k = 1;
  if (sampleInterval > 0 && time_ > tStart)
    k = static_cast<std::uint64_t>(std::llround((time_ - tStart) / sampleInterval)) + 1;
  double nextSample = sampleInterval > 0 ? tStart + static_cast<double>(k) * sampleInterval : 1e300;
  while (time_ < endTime - 0.5 * dt) {
    if (cancel && cancel->load(std::memory_order_relaxed)) {
      r.cancelled = true;
      break;
    }
    takeThreadBudget();
    // The step that reaches a sample keeps the contacts' tangential force vectors for the
    // observer: it runs on its own (step(), the batch's arithmetic to the bit), the batch stops
    // one step before it. (The same expression as the batch's stop: no rounding between them.)
    const double beforeSample = nextSample - dt;
    const bool samplesNext = observer && time_ >= beforeSample - 0.5 * dt;
    if (canBatch() && !samplesNext) {
      // up to the step before the one that reaches the next sample (or the end, or a cancel)
      r.steps += advanceBatchTrialled(~std::uint64_t{0}, endTime, observer ? beforeSample : 1e300, cancel);
      runTimedHook();
    } else {
      recordVectors_ = samplesNext;
      step();
      ++r.steps;
    }
    if (observer && time_ >= nextSample - 0.5 * dt) {
      observer->onSample(*this);
      nextSample = tStart + static_cast<double>(++k) * sampleInterval;
    }
  }
  if (observer) observer->onFinish(*this);
  return r;
}

Vec3 Simulation::forceOnWall(WallId w) const {
  Vec3 f = Vec3::Zero();
  for (std::size_t i = 0; i < spheres_.size() && i < wallCount_.size(); ++i)
    for (int a = 0; a < wallCount_[i]; ++a) {
      const WallContact& s = wallSlots_[wallSlotStart_[i] + a];
      if (s.wall == w) f -= s.force;
    }
  return f;
}

double Simulation::kineticEnergy() const {
  double e = 0;
  for (std::size_t b = 0; b < bodies_.size(); ++b)
    e += 0.5 * bodies_.mass[b] * bodies_.velocity[b].squaredNorm() +
         0.5 * bodies_.angularVelocity[b].dot(bodies_.angularMomentum[b]);
  return e;
}

double Simulation::potentialEnergy() const {
  double e = 0;
  for (std::size_t b = 0; b < bodies_.size(); ++b) e -= bodies_.mass[b] * config_.gravity.dot(bodies_.position[b]);
  return e;
}

double Simulation::elasticEnergy() const {
  // Hertz normal: U = 8/15 E* sqrt(R*) d^(5/2)
  double e = 0;
  for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
    for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k) {
      const std::uint32_t j = pairJ_[k];
      const double rs = spheres_.radius[i] + spheres_.radius[j];
      const Vec3 shift = pairShift_.empty() ? Vec3::Zero() : pairShift_[k];
      const double d = rs - (spheres_.position[i] - spheres_.position[j] - shift).norm();
      if (d <= 0) continue;
      const auto& p = materials_.params(spheres_.material[i], spheres_.material[j]);
      const double rstar = spheres_.radius[i] * spheres_.radius[j] / rs;
      e += 8.0 / 15.0 * p.effectiveYoungs * std::sqrt(rstar) * std::pow(d, 2.5);
    }
  for (std::size_t i = 0; i < wallCount_.size(); ++i)
    for (int a = 0; a < wallCount_[i]; ++a) {
      const WallContact& s = wallSlots_[wallSlotStart_[i] + a];
      // the contact point sits at r - d/2 from the centre
      const double d = 2 * (spheres_.radius[i] - (spheres_.position[i] - s.point).norm());
      if (d <= 0) continue;
      const auto& p = materials_.params(spheres_.material[i], walls_[s.wall].material);
      e += 8.0 / 15.0 * p.effectiveYoungs * std::sqrt(spheres_.radius[i]) * std::pow(d, 2.5);
    }
  return e;
}

double Simulation::maxSphereSpeed() const {
  double v = 0;
  for (const auto& x : spheres_.velocity) v = std::max(v, x.norm());
  return v;
}

TimeStepReport Simulation::checkTimeStep(double impactSpeed) const {
  TimeStepReport r;
  if (spheres_.size() == 0) return r;
  // A body of one sphere (a bonded pellet's sphere, which carries its share of the union's mass)
  // has the density of its own mass over its sphere's volume: the material's for a free sphere,
  // a third of it for the advanced bonded pellet's overlapping spheres
  auto densityOf = [&](std::size_t i) {
    const BodyIndex b = spheres_.body[i];
    if (bodies_.sphereCount[b] != 1) return materials_.material(spheres_.material[i]).density;
    const double rad = spheres_.radius[i];
    return bodies_.mass[b] / (4.0 / 3.0 * std::numbers::pi * rad * rad * rad);
  };
  double tr = 1e300;
  std::size_t smallest = 0;
  for (std::size_t i = 0; i < spheres_.size(); ++i) {
    const Material& m = materials_.material(spheres_.material[i]);
    const double t = rayleighTime(spheres_.radius[i], densityOf(i), m.youngsModulus, m.poissonRatio);
    if (t < tr) {
      tr = t;
      smallest = i;
    }
  }
  const double dt = config_.timeStep;
  r.rayleighTime = tr;
  r.fractionOfRayleigh = dt / tr;
  double stable = kMaxFractionOfRayleigh * tr;
  if (r.fractionOfRayleigh > kMaxFractionOfRayleigh) {
    std::ostringstream s;
    s << "time step " << dt << " s is " << 100 * r.fractionOfRayleigh << " % of the Rayleigh time " << tr
      << " s (recommended <= 40 %, 20 % for dense packings)";
    r.warnings.push_back(s.str());
  }
  // The contact of the smallest sphere at impactSpeed, against its own kind and against each
  // wall material in use, whichever is shortest: the elastic Hertz time times the damped
  // contact's duration ratio (the scale-free impact of the pair's damping); and its damping at
  // the impact's deepest (elastic) overlap, c_n = beta' sqrt(S_n m*) as the contact kernel has it
  const MaterialId mat = spheres_.material[smallest];
  const double rad = spheres_.radius[smallest];
  const double mass = bodies_.mass[spheres_.body[smallest]];
  r.hertzContactTime = 1e300;
  MaterialTable table = materials_;  // (the world may not be prepared yet: its pair table then is not)
  table.finalize();
  auto consider = [&](MaterialId other, double rstar, double mstar) {
    if (!table.hasInteraction(mat, other)) return;
    const ContactParams& p = table.params(mat, other);
    if (!(p.effectiveYoungs > 0)) return;
    const double elastic = 2.868 * std::pow(mstar * mstar / (rstar * p.effectiveYoungs * p.effectiveYoungs * impactSpeed), 0.2);
    r.hertzContactTime = std::min(r.hertzContactTime, elastic * scaleFreeImpact(p.dampingFactor, materials_.normalLaw()).durationRatio);
    const double deepest =
        std::pow(15.0 * mstar * impactSpeed * impactSpeed / (16.0 * p.effectiveYoungs * std::sqrt(rstar)), 0.4);
    const double cn = p.normalDamping * std::sqrt(std::sqrt(rstar * deepest) * mstar);
    r.dampingPerStep = std::max(r.dampingPerStep, cn * dt / mstar);
  };
  consider(mat, rad / 2, mass / 2);
  for (const Wall& w : walls_) consider(w.material, rad, mass);
  if (r.hertzContactTime < 1e300) {
    r.stepsPerContact = r.hertzContactTime / dt;
    stable = std::min(stable, r.hertzContactTime / kMinStepsPerContact);
    if (r.stepsPerContact < kMinStepsPerContact) {
      std::ostringstream s;
      s << "a contact at " << impactSpeed << " m/s lasts " << r.hertzContactTime << " s (damped Hertz) and spans only "
        << r.stepsPerContact << " steps (want >= 20)";
      r.warnings.push_back(s.str());
    }
  }
  if (r.dampingPerStep > 0) {
    stable = std::min(stable, dt * kMaxDampingPerStep / r.dampingPerStep);
    if (r.dampingPerStep > kMaxDampingPerStep) {
      std::ostringstream s;
      s << "the damping of a contact at " << impactSpeed << " m/s takes " << r.dampingPerStep
        << " of a " << mass << " kg body's approach speed per step (c_n dt / m*; want <= 0.5: pressed between "
        << "two contacts the explicit step overshoots and adds energy)";
      r.warnings.push_back(s.str());
    }
  }
  r.stableTimeStep = stable;
  return r;
}

// ---- checkpoint and resume -------------------------------------------------------------------

namespace {
constexpr std::uint32_t kStateVersion = 2;  // 2: pair image shifts (periodic worlds)
}  // namespace

// The dynamic state, in one list for both directions (Archive: StateWriter with a const
// Simulation, StateReader with a mutable one), so that save and load cannot drift apart.
template <class Archive, class Self>
void Simulation::archiveState(Archive& a, Self& self) {
  a.section("spheres");
  a.values("spheres.position", self.spheres_.position);
  a.values("spheres.velocity", self.spheres_.velocity);
  a.values("spheres.radius", self.spheres_.radius);
  a.values("spheres.body", self.spheres_.body);
  a.values("spheres.pellet", self.spheres_.pellet);
  a.values("spheres.material", self.spheres_.material);
  a.values("spheres.localOffset", self.spheres_.localOffset);
  a.values("spheres.force", self.spheres_.force);
  a.values("spheres.torque", self.spheres_.torque);
  a.section("bodies");
  a.values("bodies.position", self.bodies_.position);
  a.values("bodies.velocity", self.bodies_.velocity);
  a.values("bodies.orientation", self.bodies_.orientation);
  a.values("bodies.angularMomentum", self.bodies_.angularMomentum);
  a.values("bodies.angularVelocity", self.bodies_.angularVelocity);
  a.values("bodies.mass", self.bodies_.mass);
  a.values("bodies.principalInertia", self.bodies_.principalInertia);
  a.values("bodies.firstSphere", self.bodies_.firstSphere);
  a.values("bodies.sphereCount", self.bodies_.sphereCount);
  a.values("bodies.force", self.bodies_.force);
  a.values("bodies.torque", self.bodies_.torque);
  a.section("bonds");
  a.values("bonds.a", self.bonds_.a);
  a.values("bonds.b", self.bonds_.b);
  a.values("bonds.restLength", self.bonds_.restLength);
  a.values("bonds.type", self.bonds_.type);
  a.values("bonds.types", self.bonds_.types);
  a.values("bonds.normalForce", self.bonds_.normalForce);
  a.values("bonds.shearForce", self.bonds_.shearForce);
  a.values("bonds.twistMoment", self.bonds_.twistMoment);
  a.values("bonds.bendMoment", self.bonds_.bendMoment);
  a.values("bonds.broken", self.bonds_.broken);
  a.section("walls");
  for (auto& w : self.walls_) {
    a.value("wall.motion", w.motion);
    a.values("wall.worldVertices", w.worldVertices);
    a.value("wall.rotation", w.rotation);
    a.value("wall.translation", w.translation);
    a.value("wall.angularVelocity", w.angularVelocity);
    a.value("wall.velocity", w.velocity);
    a.values("wall.verticesAtRebuild", w.verticesAtRebuild);
  }
  a.section("clock");
  a.value("time", self.time_);
  a.value("stepCount", self.stepCount_);
  a.value("nextPellet", self.nextPellet_);
  a.value("brokenBonds", self.brokenBonds_);
  a.value("removedBodies", self.removedBodies_);
  a.value("rebuilds", self.rebuilds_);
  a.value("prepared", self.prepared_);
  a.value("historyDt", self.historyDt_);
  a.value("forceRebuild", self.forceRebuild_);
  a.value("skin", self.skin_);
  a.value("maxRadius", self.maxRadius_);
  a.section("neighbours");
  a.value("grid", self.grid_);
  a.value("gridOrigin", self.gridOrigin_);
  a.values("sphereCell", self.sphereCell_);
  a.values("positionAtRebuild", self.positionAtRebuild_);
  a.values("pairStart", self.pairStart_);
  a.values("pairJ", self.pairJ_);
  a.values("pairShift", self.pairShift_);
  a.values("pairSpring", self.pairSpring_);
  a.values("pairActive", self.pairActive_);
  // (per-pair outputs: meaningful only for an active cross pair, written in the force pass that
  // reads them; the others hold whatever the slot last held)
  a.scratchValues("pairForce", self.pairForce_);
  a.scratchValues("pairTorqueI", self.pairTorqueI_);
  a.scratchValues("pairTorqueJ", self.pairTorqueJ_);
  a.values("pairFn", self.pairFn_);
  a.values("pairFt2", self.pairFt2_);
  a.values("revStart", self.revStart_);
  a.values("revPair", self.revPair_);
  a.section("wall contacts");
  a.values("wallCandStart", self.wallCandStart_);
  a.values("wallCand", self.wallCand_);
  a.values("wallSlotStart", self.wallSlotStart_);
  a.values("wallSlots", self.wallSlots_);
  a.values("wallSlotsPrev", self.wallSlotsPrev_);
  a.values("wallCount", self.wallCount_);
  a.values("wallCountPrev", self.wallCountPrev_);
  a.section("bond incidence");
  a.value("bondIncidenceDirty", self.bondIncidenceDirty_);
  a.values("sphereBondStart", self.sphereBondStart_);
  a.values("sphereBonds", self.sphereBonds_);
  a.values("bondGroupStart", self.bondGroupStart_);
  a.values("bondGroupSpheres", self.bondGroupSpheres_);
  a.values("bondSphereForce", self.bondSphereForce_);
  a.values("bondSphereTorque", self.bondSphereTorque_);
  a.section("end");
}

std::vector<StateDigest::Item> Simulation::stateDigest() const {
  StateDigest d;
  archiveState(d, *this);
  return d.items();
}

void Simulation::saveState(StateWriter& out) const {
  out.section("simulation");
  out.value(kStateVersion);
  // what the loading world must share (its set-up), checked on load
  out.value(config_.timeStep);
  out.value(static_cast<std::uint64_t>(materials_.size()));
  out.value(static_cast<std::uint64_t>(templates_.size()));
  out.value(static_cast<std::uint64_t>(walls_.size()));
  for (const Wall& w : walls_) {
    out.value(static_cast<std::uint64_t>(w.mesh.vertices.size()));
    out.value(static_cast<std::uint64_t>(w.mesh.triangles.size()));
  }
  archiveState(out, *this);
}


void Simulation::loadState(StateReader& in) {
  in.section("simulation");
  in.expect(kStateVersion, "state version");
  in.expect(config_.timeStep, "time step");
  in.expect(static_cast<std::uint64_t>(materials_.size()), "material count");
  in.expect(static_cast<std::uint64_t>(templates_.size()), "clump template count");
  in.expect(static_cast<std::uint64_t>(walls_.size()), "wall count");
  for (const Wall& w : walls_) {
    in.expect(static_cast<std::uint64_t>(w.mesh.vertices.size()), "wall vertex count");
    in.expect(static_cast<std::uint64_t>(w.mesh.triangles.size()), "wall triangle count");
  }
  archiveState(in, *this);
  for (const Wall& w : walls_)
    if (w.worldVertices.size() != w.mesh.vertices.size() || w.verticesAtRebuild.size() != w.mesh.vertices.size())
      throw CheckpointError("checkpoint does not match this run: wall '" + w.name + "' vertices");
  for (Wall& w : walls_) refreshWorldPlanes(w);
  ++wallsVersion_;
  const std::size_t ns = spheres_.size(), nb = bodies_.size();
  // (positionAtRebuild_ may be shorter: spheres added since the last rebuild force the next one)
  if (spheres_.velocity.size() != ns || spheres_.body.size() != ns || spheres_.radius.size() != ns ||
      spheres_.localOffset.size() != ns || bodies_.mass.size() != nb || bodies_.firstSphere.size() != nb ||
      bodies_.sphereCount.size() != nb || bodies_.orientation.size() != nb)
    throw CheckpointError("checkpoint is inconsistent (array sizes)");
  // the rotation matrices follow from the orientations, as the drift computes them
  bodies_.rotation.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.rotation[b] = bodies_.orientation[b].toRotationMatrix();
  bodies_.inverseInertia.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.inverseInertia[b] = bodies_.principalInertia[b].cwiseInverse();
  for (std::size_t b = 0; b < nb; ++b)
    if (bodies_.firstSphere[b] + static_cast<std::size_t>(bodies_.sphereCount[b]) > ns)
      throw CheckpointError("checkpoint is inconsistent (body spheres)");
  bodies_.motion.resize(nb);
  for (std::size_t b = 0; b < nb; ++b) bodies_.motion[b] = classifyMotion(static_cast<BodyIndex>(b));
  for (MaterialId m : spheres_.material)
    if (m >= materials_.size()) throw CheckpointError("checkpoint names a material this run does not have");
  findPairMaterial();
  pairShapes_ = PairShapes::None;
  for (std::size_t i = 0; i < ns; ++i)
    notePairShape(spheres_.radius[i], bodies_.mass[spheres_.body[i]], minInertia(spheres_.body[i]));
  // the pairs' constants follow from the lists and the spheres (not saved)
  // (the lists may be shorter than the spheres: those added since the last rebuild force the next)
  if (pairStart_.size() > ns + 1 || (!pairStart_.empty() && pairStart_.back() != pairJ_.size()))
    throw CheckpointError("checkpoint is inconsistent (neighbour lists)");
  pairConst_.assign(pairConstantsUniform() ? 0 : pairJ_.size(), PairConstants{});
  for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
    for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k)
      if (pairJ_[k] >= ns) throw CheckpointError("checkpoint is inconsistent (neighbour lists)");
      else if (!pairConstantsUniform()) pairConst_[k] = pairConstants(static_cast<std::uint32_t>(i), pairJ_[k]);
  fillOwners(pairStart_, pairJ_.size(), pairOwner_);
  if (!pairShift_.empty() && pairShift_.size() != pairJ_.size())
    throw CheckpointError("checkpoint is inconsistent (neighbour list shifts)");
  markShiftedPairs();
  if (wallCandStart_.empty() ? !wallCand_.empty() : wallCandStart_.back() != wallCand_.size())
    throw CheckpointError("checkpoint is inconsistent (wall candidate lists)");
  fillOwners(wallCandStart_, wallCand_.size(), wallCandOwner_);
  wallTorques_.resize(wallSlots_.size());  // (each force pass writes them before it reads them)
  // The triangle bins are a function of the walls' geometry and the grid: built again at the next
  // rebuild, as they were built in the saved run. The sphere bins are rebuilt at every rebuild.
  staticBinsDirty_ = true;
  threadPairsTeam_ = 0;  // the threads' cross pairs follow from the loaded lists
  escapeFlag_.store(false);
  if (prepared_) finalizeTables();  // no first force pass: the saved forces are the next kick's
}

}  // namespace pelletdem::solver
