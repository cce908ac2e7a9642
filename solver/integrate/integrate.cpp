// The integrator (velocity Verlet on rigid bodies): first half kick and drift (symmetric tops a
// batch at a time across SIMD lanes), and the reduction of the spheres' sums onto their bodies
// with the fused second half kick.
// Reads: bodies' state, forces and torques, the spheres' offsets. Writes: bodies' state, the
// spheres' positions and velocities (and the displacements since the last rebuild when tracked).
// Pre: forces of the last pass in place. Post: positions at t + dt, velocities at t + dt/2
// (drift); after the reduction, velocities at t + dt.
#include "solver/simulation.hpp"

#include "solver/integrate/body_drift_batch.hpp"
#include "solver/integrate/rigid_rotation.hpp"

#include <algorithm>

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
}  // namespace


void Simulation::updateSpheresFromBodies() {
  const auto n = static_cast<std::ptrdiff_t>(bodies_.size());
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t b = 0; b < n; ++b) updateBodySpheres(static_cast<BodyIndex>(b), true);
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

void Simulation::updateBodySpheres(BodyIndex b, bool positions) {
  const std::uint32_t first = bodies_.firstSphere[b], count = bodies_.sphereCount[b];
  if (count == 1 && spheres_.localOffset[first].isZero(0)) {
    if (positions) spheres_.position[first] = bodies_.position[b];
    spheres_.velocity[first] = bodies_.velocity[b];
    return;
  }
  setSpheresFromRotation(b, bodies_.orientation[b].toRotationMatrix(), positions);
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

std::uint8_t Simulation::reduceBodies(const ThreadRange& r, double halfDt, bool refresh, bool haveBonds) {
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

}  // namespace pelletdem::solver
