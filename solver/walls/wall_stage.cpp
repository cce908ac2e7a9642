// The wall stage: walls placed at a time, sphere-wall contacts found on the candidates (plane
// test, closest point, one contact per surface) and evaluated in batches (SIMD lanes).
// Reads: the walls, positions, velocities, the wall candidates, the previous step's wall contacts.
// Writes: wallSlots_/wallCount_ of the range, wallTorques_, then (addWallContacts) the touched
// spheres' sums. Pre: candidates current. Post: each touched sphere's sums end with its walls.
#include "solver/simulation.hpp"

#include "solver/contact/pair_contact_batch.hpp"

namespace pelletdem::solver {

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
    wallKernel_(batch, nb, dt, config_.timeStep);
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

Vec3 Simulation::forceOnWall(WallId w) const {
  Vec3 f = Vec3::Zero();
  for (std::size_t i = 0; i < spheres_.size() && i < wallCount_.size(); ++i)
    for (int a = 0; a < wallCount_[i]; ++a) {
      const WallContact& s = wallSlots_[wallSlotStart_[i] + a];
      if (s.wall == w) f -= s.force;
    }
  return f;
}

}  // namespace pelletdem::solver
