#include "solver/body_drift_batch.hpp"

#include "solver/pair_contact_batch.hpp"  // pairContactsUseAvx2
#include "solver/rigid_rotation.hpp"       // the scalar path's series and product

#include <cmath>
#include <limits>

namespace pelletdem::solver {

namespace {
// cosSinc's series (rigid_rotation.hpp) by select: three terms below a^2 = 1e-6, five below 1e-2;
// beyond, the lane falls back to the scalar path.
__attribute__((always_inline)) inline void cosSincLane(double a2, double& c, double& sinc, bool& beyond) {
  const bool small = a2 < 1e-6;
  double c3, s3, c5, s5;
  cosSincSeries3(a2, c3, s3);
  cosSincSeries5(a2, c5, s5);
  c = small ? c3 : c5;
  sinc = small ? s3 : s5;
  beyond = beyond || !(a2 < 1e-2);
}

constexpr double kInf = std::numeric_limits<double>::infinity();

template <bool kTrack>
__attribute__((always_inline)) inline void driftLanesOf(SymmetricTopBatch& b, int n, double dt) {
  const double halfDt = 0.5 * dt;
#pragma omp simd
  for (int l = 0; l < n; ++l) {
    // the half kick and the drift of the centre (kickAndDriftBodies)
    const double s = halfDt / b.mass[l];
    const double vx = b.vx[l] + s * b.fx[l], vy = b.vy[l] + s * b.fy[l], vz = b.vz[l] + s * b.fz[l];
    const double Lx = b.Lx[l] + halfDt * b.tx[l], Ly = b.Ly[l] + halfDt * b.ty[l], Lz = b.Lz[l] + halfDt * b.tz[l];
    b.vx[l] = vx;
    b.vy[l] = vy;
    b.vz[l] = vz;
    b.Lx[l] = Lx;
    b.Ly[l] = Ly;
    b.Lz[l] = Lz;
    b.px[l] = b.px[l] + dt * vx;
    b.py[l] = b.py[l] + dt * vy;
    b.pz[l] = b.pz[l] + dt * vz;
    // turnSymmetricTop: A (about L) and B (about the body's axis), R1 = A R0 B
    const double invPerp = b.invPerp[l], invAxial = b.invAxial[l];
    const double h = halfDt * invPerp;
    bool beyond = false;
    double c, sinc;
    cosSincLane(h * h * ((Lx * Lx + Ly * Ly) + Lz * Lz), c, sinc, beyond);
    const double aw = c, ax = sinc * h * Lx, ay = sinc * h * Ly, az = sinc * h * Lz;
    const double half = halfDt * (invAxial - invPerp) * ((Lx * b.ex[l] + Ly * b.ey[l]) + Lz * b.ez[l]);
    cosSincLane(half * half, c, sinc, beyond);
    const double k = b.axis[l], spinPart = sinc * half;
    const double cw = c, cx = k == 0 ? spinPart : 0.0, cy = k == 1 ? spinPart : 0.0, cz = k == 2 ? spinPart : 0.0;
    // (A q0) B, as quatProduct does it
    const QuatCoeffs p = hamiltonProduct({aw, ax, ay, az}, {b.qw[l], b.qx[l], b.qy[l], b.qz[l]});
    const QuatCoeffs r = hamiltonProduct(p, {cw, cx, cy, cz});
    double qw = r.w, qx = r.x, qy = r.y, qz = r.z;
    // unitQuat: Eigen's squared norm of the coefficients (x, y, z, w) in two SSE2 pairs
    const double n2 = (qx * qx + qz * qz) + (qy * qy + qw * qw);
    const double scale = std::abs(n2 - 1.0) < 1e-6 ? 1.5 - 0.5 * n2 : 1 / std::sqrt(n2);
    qw *= scale;
    qx *= scale;
    qy *= scale;
    qz *= scale;
    b.qw[l] = qw;
    b.qx[l] = qx;
    b.qy[l] = qy;
    b.qz[l] = qz;
    // placeSymmetricTop: Eigen's toRotationMatrix, then symmetricTopOmega about the new axis
    const double tx = 2.0 * qx, ty = 2.0 * qy, tz = 2.0 * qz;
    const double twx = tx * qw, twy = ty * qw, twz = tz * qw;
    const double txx = tx * qx, txy = ty * qx, txz = tz * qx;
    const double tyy = ty * qy, tyz = tz * qy, tzz = tz * qz;
    const double r00 = 1.0 - (tyy + tzz), r01 = txy - twz, r02 = txz + twy;
    const double r10 = txy + twz, r11 = 1.0 - (txx + tzz), r12 = tyz - twx;
    const double r20 = txz - twy, r21 = tyz + twx, r22 = 1.0 - (txx + tyy);
    b.r[0][l] = r00;
    b.r[1][l] = r10;
    b.r[2][l] = r20;
    b.r[3][l] = r01;
    b.r[4][l] = r11;
    b.r[5][l] = r21;
    b.r[6][l] = r02;
    b.r[7][l] = r12;
    b.r[8][l] = r22;
    const double ex = k == 0 ? r00 : (k == 1 ? r01 : r02);
    const double ey = k == 0 ? r10 : (k == 1 ? r11 : r12);
    const double ez = k == 0 ? r20 : (k == 1 ? r21 : r22);
    const double spin = (invAxial - invPerp) * ((Lx * ex + Ly * ey) + Lz * ez);
    const double wx = invPerp * Lx + spin * ex, wy = invPerp * Ly + spin * ey, wz = invPerp * Lz + spin * ez;
    b.wx[l] = wx;
    b.wy[l] = wy;
    b.wz[l] = wz;
    // setSpheresFromRotation: arm = R o (Eigen's order), x + arm, v + w x arm; then the
    // displacements as Displacements::add takes them
    const double count = b.sphereCount[l];
    double max2 = 0, loX = kInf, loY = kInf, loZ = kInf, hiX = -kInf, hiY = -kInf, hiZ = -kInf;
#pragma GCC unroll 3
    for (int j = 0; j < SymmetricTopBatch::kSpheres; ++j) {  // (unrolled: the vectoriser takes no inner loop)
      const double ox = b.ox[j][l], oy = b.oy[j][l], oz = b.oz[j][l];
      const double armX = (r00 * ox + r01 * oy) + r02 * oz;
      const double armY = (r10 * ox + r11 * oy) + r12 * oz;
      const double armZ = r20 * ox + (r21 * oy + r22 * oz);  // (Eigen: rows 0-1 a packet, row 2 unrolled by halves)
      const double sx = b.px[l] + armX, sy = b.py[l] + armY, sz = b.pz[l] + armZ;
      b.sx[j][l] = sx;
      b.sy[j][l] = sy;
      b.sz[j][l] = sz;
      b.svx[j][l] = vx + (wy * armZ - wz * armY);
      b.svy[j][l] = vy + (wz * armX - wx * armZ);
      b.svz[j][l] = vz + (wx * armY - wy * armX);
      if constexpr (!kTrack) continue;
      // (std::max and std::min's choices; a sphere the body does not have changes nothing)
      const bool in = j < count;
      const double dx = sx - b.x0x[j][l], dy = sy - b.x0y[j][l], dz = sz - b.x0z[j][l];
      const double d2 = (dx * dx + dy * dy) + dz * dz;
      const double max2In = max2 < d2 ? d2 : max2;
      const double loXIn = dx < loX ? dx : loX, loYIn = dy < loY ? dy : loY, loZIn = dz < loZ ? dz : loZ;
      const double hiXIn = hiX < dx ? dx : hiX, hiYIn = hiY < dy ? dy : hiY, hiZIn = hiZ < dz ? dz : hiZ;
      max2 = in ? max2In : max2;
      loX = in ? loXIn : loX;
      loY = in ? loYIn : loY;
      loZ = in ? loZIn : loZ;
      hiX = in ? hiXIn : hiX;
      hiY = in ? hiYIn : hiY;
      hiZ = in ? hiZIn : hiZ;
    }
    if constexpr (kTrack) {
      b.dMax2[l] = max2;
      b.dLoX[l] = loX;
      b.dLoY[l] = loY;
      b.dLoZ[l] = loZ;
      b.dHiX[l] = hiX;
      b.dHiY[l] = hiY;
      b.dHiZ[l] = hiZ;
    }
    b.fallback[l] = beyond ? 1.0 : 0.0;
  }
}

__attribute__((always_inline)) inline void driftLanes(SymmetricTopBatch& b, int n, double dt, bool track) {
  if (track)
    driftLanesOf<true>(b, n, dt);
  else
    driftLanesOf<false>(b, n, dt);
}

#if defined(__x86_64__) && !defined(__AVX2__)
#define PELLETDEM_AVX2_CLONE 1
// AVX2 (4 lanes). No FMA: the same roundings as the baseline.
__attribute__((target("avx2"))) void driftLanesAvx2(SymmetricTopBatch& b, int n, double dt, bool track) {
  driftLanes(b, n, dt, track);
}
#endif
}  // namespace

void driftSymmetricTopsBaseline(SymmetricTopBatch& b, int n, double dt, bool track) {
  driftLanes(b, n, dt, track);
}

void driftSymmetricTops(SymmetricTopBatch& b, int n, double dt, bool track) {
#ifdef PELLETDEM_AVX2_CLONE
  if (pairContactsUseAvx2()) return driftLanesAvx2(b, n, dt, track);
#endif
  driftLanes(b, n, dt, track);
}

}  // namespace pelletdem::solver
