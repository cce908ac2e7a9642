#include "solver/integrate/body_drift_batch.hpp"

#include "solver/contact/pair_contact_batch.hpp"  // pairContactsUseAvx2, batchKernelsUseAvx512
#include "solver/integrate/rigid_rotation.hpp"       // the scalar path's series and product

#include <cmath>
#include <limits>
#include <stdexcept>

#if defined(__x86_64__)
#include <immintrin.h>
#define PELLETDEM_AVX2_TRANSPOSE 1
#endif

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
// AVX-512 (8 lanes), where the CPU has it. No fused multiply-adds (the file is built with
// -ffp-contract=off): every lane's operations are the baseline's.
__attribute__((target("avx512f,avx512dq,avx512vl"))) void driftLanesAvx512(SymmetricTopBatch& b, int n, double dt, bool track) {
  driftLanes(b, n, dt, track);
}
#endif
}  // namespace

void driftSymmetricTopsBaseline(SymmetricTopBatch& b, int n, double dt, bool track) {
  driftLanes(b, n, dt, track);
}

void driftSymmetricTops(SymmetricTopBatch& b, int n, double dt, bool track) {
#ifdef PELLETDEM_AVX2_CLONE
  if (batchKernelsUseAvx512()) return driftLanesAvx512(b, n, dt, track);
  if (pairContactsUseAvx2()) return driftLanesAvx2(b, n, dt, track);
#endif
  driftLanes(b, n, dt, track);
}


#ifdef PELLETDEM_AVX2_TRANSPOSE
namespace {
// The gather and scatter of four consecutive bodies: each record type moved by 4 x 4 transposes
// (rows: the four records; columns: the lanes' fields). No value is computed, only moved.
#define PELLETDEM_AVX2_INLINE __attribute__((target("avx2"), always_inline)) inline

PELLETDEM_AVX2_INLINE void transpose4(__m256d& r0, __m256d& r1, __m256d& r2, __m256d& r3) {
  const __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);
  const __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
  r0 = _mm256_permute2f128_pd(t0, t2, 0x20);
  r1 = _mm256_permute2f128_pd(t1, t3, 0x20);
  r2 = _mm256_permute2f128_pd(t0, t2, 0x31);
  r3 = _mm256_permute2f128_pd(t1, t3, 0x31);
}

// The first three values of four records `stride` (>= 3) doubles apart into three registers
// (one a field, the four records' values in it). Rows 0-2 read a fourth value, in their record or
// the next one; row 3 reads its three alone (nothing past the fourth record).
PELLETDEM_AVX2_INLINE void loadThreeInto(const double* p, __m256d (&v)[3], std::size_t stride = 3) {
  __m256d r0 = _mm256_loadu_pd(p), r1 = _mm256_loadu_pd(p + stride), r2 = _mm256_loadu_pd(p + 2 * stride);
  const double* q = p + 3 * stride;
  __m256d r3 = _mm256_insertf128_pd(_mm256_castpd128_pd256(_mm_loadu_pd(q)), _mm_load_sd(q + 2), 1);
  transpose4(r0, r1, r2, r3);
  v[0] = r0, v[1] = r1, v[2] = r2;
}

// The same into three lane columns (32-byte aligned)
PELLETDEM_AVX2_INLINE void loadThree(const double* p, std::size_t stride, double* c0, double* c1, double* c2) {
  __m256d v[3];
  loadThreeInto(p, v, stride);
  _mm256_store_pd(c0, v[0]);
  _mm256_store_pd(c1, v[1]);
  _mm256_store_pd(c2, v[2]);
}

PELLETDEM_AVX2_INLINE void loadFour(const double* p, double* c0, double* c1, double* c2, double* c3) {
  __m256d r0 = _mm256_loadu_pd(p), r1 = _mm256_loadu_pd(p + 4), r2 = _mm256_loadu_pd(p + 8), r3 = _mm256_loadu_pd(p + 12);
  transpose4(r0, r1, r2, r3);
  _mm256_store_pd(c0, r0);
  _mm256_store_pd(c1, r1);
  _mm256_store_pd(c2, r2);
  _mm256_store_pd(c3, r3);
}

// Records of nine: values 0-3 and 4-7 by two transposes, value 8 one by one.
PELLETDEM_AVX2_INLINE void loadNine(const double* p, double* const (&c)[9]) {
  for (int block = 0; block < 2; ++block) {
    const double* q = p + 4 * block;
    __m256d r0 = _mm256_loadu_pd(q), r1 = _mm256_loadu_pd(q + 9), r2 = _mm256_loadu_pd(q + 18), r3 = _mm256_loadu_pd(q + 27);
    transpose4(r0, r1, r2, r3);
    _mm256_store_pd(c[4 * block], r0);
    _mm256_store_pd(c[4 * block + 1], r1);
    _mm256_store_pd(c[4 * block + 2], r2);
    _mm256_store_pd(c[4 * block + 3], r3);
  }
  _mm256_store_pd(c[8], _mm256_set_pd(p[35], p[26], p[17], p[8]));
}

// Three registers out to four records of three. Each of rows 0-2 is stored four wide, its
// fourth value over the next record's first, which the next row's store then writes; row 3
// writes its three alone.
PELLETDEM_AVX2_INLINE void storeThreeFrom(double* p, const __m256d (&v)[3]) {
  __m256d r0 = v[0], r1 = v[1], r2 = v[2], r3 = _mm256_setzero_pd();
  transpose4(r0, r1, r2, r3);
  _mm256_storeu_pd(p, r0);
  _mm256_storeu_pd(p + 3, r1);
  _mm256_storeu_pd(p + 6, r2);
  _mm_storeu_pd(p + 9, _mm256_castpd256_pd128(r3));
  _mm_store_sd(p + 11, _mm256_extractf128_pd(r3, 1));
}

// The same from three lane columns (32-byte aligned)
PELLETDEM_AVX2_INLINE void storeThree(double* p, const double* c0, const double* c1, const double* c2) {
  const __m256d v[3] = {_mm256_load_pd(c0), _mm256_load_pd(c1), _mm256_load_pd(c2)};
  storeThreeFrom(p, v);
}

PELLETDEM_AVX2_INLINE void storeFour(double* p, const double* c0, const double* c1, const double* c2, const double* c3) {
  __m256d r0 = _mm256_load_pd(c0), r1 = _mm256_load_pd(c1), r2 = _mm256_load_pd(c2), r3 = _mm256_load_pd(c3);
  transpose4(r0, r1, r2, r3);
  _mm256_storeu_pd(p, r0);
  _mm256_storeu_pd(p + 4, r1);
  _mm256_storeu_pd(p + 8, r2);
  _mm256_storeu_pd(p + 12, r3);
}

PELLETDEM_AVX2_INLINE void storeNine(double* p, const double* const (&c)[9]) {
  for (int block = 0; block < 2; ++block) {
    __m256d r0 = _mm256_load_pd(c[4 * block]), r1 = _mm256_load_pd(c[4 * block + 1]);
    __m256d r2 = _mm256_load_pd(c[4 * block + 2]), r3 = _mm256_load_pd(c[4 * block + 3]);
    transpose4(r0, r1, r2, r3);
    double* const q = p + 4 * block;
    _mm256_storeu_pd(q, r0);
    _mm256_storeu_pd(q + 9, r1);
    _mm256_storeu_pd(q + 18, r2);
    _mm256_storeu_pd(q + 27, r3);
  }
  const __m256d last = _mm256_load_pd(c[8]);
  const __m128d lo = _mm256_castpd256_pd128(last), hi = _mm256_extractf128_pd(last, 1);
  _mm_store_sd(p + 8, lo);
  _mm_storeh_pd(p + 17, lo);
  _mm_store_sd(p + 26, hi);
  _mm_storeh_pd(p + 35, hi);
}

PELLETDEM_AVX2_INLINE void loadNineInto(const double* p, double (&c)[9][4]) {
  double* const columns[9] = {c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8]};
  loadNine(p, columns);
}

static_assert(SymmetricTopBatch::kSpheres == 3, "the spheres' records are nine values a body");

__attribute__((target("avx2"))) void putFourAvx2(SymmetricTopBatch& b, int n, int k, const FourTopsIn& in, bool track) {
  _mm256_store_pd(&b.mass[n], _mm256_loadu_pd(in.mass));
  loadThree(in.force, 3, &b.fx[n], &b.fy[n], &b.fz[n]);
  loadThree(in.torque, 3, &b.tx[n], &b.ty[n], &b.tz[n]);
  loadThree(in.velocity, 3, &b.vx[n], &b.vy[n], &b.vz[n]);
  loadThree(in.angularMomentum, 3, &b.Lx[n], &b.Ly[n], &b.Lz[n]);
  loadThree(in.position, 3, &b.px[n], &b.py[n], &b.pz[n]);
  loadFour(in.orientation, &b.qx[n], &b.qy[n], &b.qz[n], &b.qw[n]);
  loadThree(in.rotation + 3 * k, 9, &b.ex[n], &b.ey[n], &b.ez[n]);  // the axis: column k
  __m256d inverse[3];
  loadThreeInto(in.inverseInertia, inverse);
  _mm256_store_pd(&b.invPerp[n], inverse[(k + 1) % 3]);
  _mm256_store_pd(&b.invAxial[n], inverse[k]);
  _mm256_store_pd(&b.axis[n], _mm256_set1_pd(k));
  _mm256_store_pd(&b.sphereCount[n], _mm256_set1_pd(SymmetricTopBatch::kSpheres));
  double* const offsets[9] = {&b.ox[0][n], &b.oy[0][n], &b.oz[0][n], &b.ox[1][n], &b.oy[1][n],
                              &b.oz[1][n], &b.ox[2][n], &b.oy[2][n], &b.oz[2][n]};
  loadNine(in.localOffset, offsets);
  if (!track) return;
  double* const atRebuild[9] = {&b.x0x[0][n], &b.x0y[0][n], &b.x0z[0][n], &b.x0x[1][n], &b.x0y[1][n],
                                &b.x0z[1][n], &b.x0x[2][n], &b.x0y[2][n], &b.x0z[2][n]};
  loadNine(in.positionAtRebuild, atRebuild);
}

__attribute__((target("avx2"))) void takeFourAvx2(const SymmetricTopBatch& b, int n, const FourTopsOut& out) {
  storeThree(out.velocity, &b.vx[n], &b.vy[n], &b.vz[n]);
  storeThree(out.angularMomentum, &b.Lx[n], &b.Ly[n], &b.Lz[n]);
  storeThree(out.position, &b.px[n], &b.py[n], &b.pz[n]);
  storeThree(out.angularVelocity, &b.wx[n], &b.wy[n], &b.wz[n]);
  storeFour(out.orientation, &b.qx[n], &b.qy[n], &b.qz[n], &b.qw[n]);
  const double* const rotation[9] = {&b.r[0][n], &b.r[1][n], &b.r[2][n], &b.r[3][n], &b.r[4][n],
                                     &b.r[5][n], &b.r[6][n], &b.r[7][n], &b.r[8][n]};
  storeNine(out.rotation, rotation);
  const double* const positions[9] = {&b.sx[0][n], &b.sy[0][n], &b.sz[0][n], &b.sx[1][n], &b.sy[1][n],
                                      &b.sz[1][n], &b.sx[2][n], &b.sy[2][n], &b.sz[2][n]};
  storeNine(out.sphereX, positions);
  const double* const velocities[9] = {&b.svx[0][n], &b.svy[0][n], &b.svz[0][n], &b.svx[1][n], &b.svy[1][n],
                                       &b.svz[1][n], &b.svx[2][n], &b.svy[2][n], &b.svz[2][n]};
  storeNine(out.sphereV, velocities);
}

// Simulation::stateBits of four bodies, or'ed: |value| < inf for all six (false for a NaN), then
// outside the escape box
PELLETDEM_AVX2_INLINE int stateBitsOfFour(const __m256d (&X)[3], const __m256d (&V)[3], const double* escapeMin,
                                          const double* escapeMax) {
  const __m256d signBit = _mm256_set1_pd(-0.0), inf = _mm256_set1_pd(std::numeric_limits<double>::infinity());
  __m256d finite = _mm256_castsi256_pd(_mm256_set1_epi64x(-1)), outside = _mm256_setzero_pd();
  for (int c = 0; c < 3; ++c) {
    finite = _mm256_and_pd(finite, _mm256_cmp_pd(_mm256_andnot_pd(signBit, X[c]), inf, _CMP_LT_OQ));
    finite = _mm256_and_pd(finite, _mm256_cmp_pd(_mm256_andnot_pd(signBit, V[c]), inf, _CMP_LT_OQ));
    outside = _mm256_or_pd(outside, _mm256_cmp_pd(X[c], _mm256_set1_pd(escapeMin[c]), _CMP_LT_OQ));
    outside = _mm256_or_pd(outside, _mm256_cmp_pd(X[c], _mm256_set1_pd(escapeMax[c]), _CMP_GT_OQ));
  }
  const int finiteLanes = _mm256_movemask_pd(finite), outsideLanes = _mm256_movemask_pd(outside);
  return (finiteLanes != 0xf ? 2 : 0) | ((outsideLanes & finiteLanes) != 0 ? 1 : 0);
}

__attribute__((target("avx2"))) void driftFourPointSpheresAvx2(const FourPointSpheres& p, double dt,
                                                               FourDisplacements* track) {
  const double halfDt = 0.5 * dt;
  const __m256d s = _mm256_div_pd(_mm256_set1_pd(halfDt), _mm256_loadu_pd(p.mass));
  const __m256d h = _mm256_set1_pd(halfDt), step = _mm256_set1_pd(dt);
  __m256d f[3], t[3], v[3], x[3], L[3], inverse[3], w[3];
  loadThreeInto(p.force, f);
  loadThreeInto(p.torque, t);
  loadThreeInto(p.velocity, v);
  loadThreeInto(p.position, x);
  loadThreeInto(p.angularMomentum, L);
  loadThreeInto(p.inverseInertia, inverse);
  for (int c = 0; c < 3; ++c) {
    v[c] = _mm256_add_pd(v[c], _mm256_mul_pd(s, f[c]));  // v + (halfDt / m) f
    x[c] = _mm256_add_pd(x[c], _mm256_mul_pd(step, v[c]));
    L[c] = _mm256_add_pd(L[c], _mm256_mul_pd(h, t[c]));
    w[c] = _mm256_mul_pd(L[c], inverse[0]);  // L * (1/I).x()
  }
  storeThreeFrom(p.velocity, v);
  storeThreeFrom(p.position, x);
  storeThreeFrom(p.angularMomentum, L);
  storeThreeFrom(p.angularVelocity, w);
  storeThreeFrom(p.sphereX, x);
  storeThreeFrom(p.sphereV, v);
  if (!track) return;
  __m256d x0[3], d[3];
  loadThreeInto(p.positionAtRebuild, x0);
  for (int c = 0; c < 3; ++c) d[c] = _mm256_sub_pd(x[c], x0[c]);
  const __m256d d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(d[0], d[0]), _mm256_mul_pd(d[1], d[1])),
                                   _mm256_mul_pd(d[2], d[2]));
  // (max_pd and min_pd return their second operand where one is NaN: the lanes' own)
  _mm256_store_pd(track->max2, _mm256_max_pd(d2, _mm256_load_pd(track->max2)));
  for (int c = 0; c < 3; ++c) {
    _mm256_store_pd(track->lo[c], _mm256_min_pd(d[c], _mm256_load_pd(track->lo[c])));
    _mm256_store_pd(track->hi[c], _mm256_max_pd(d[c], _mm256_load_pd(track->hi[c])));
  }
}

__attribute__((target("avx2"))) int reduceFourPointSpheresAvx2(const FourPointSpheresReduce& r, const double* gravity,
                                                               double halfDt, bool refresh, const double* escapeMin,
                                                               const double* escapeMax) {
  const __m256d m = _mm256_loadu_pd(r.mass);
  __m256d F[3], T[3], X[3], V[3];
  loadThreeInto(r.sphereForce, F);
  loadThreeInto(r.sphereTorque, T);
  loadThreeInto(r.position, X);
  loadThreeInto(r.velocity, V);
  __m256d f[3];
  for (int c = 0; c < 3; ++c) f[c] = _mm256_add_pd(_mm256_mul_pd(m, _mm256_set1_pd(gravity[c])), F[c]);  // m g + F
  storeThreeFrom(r.force, f);
  storeThreeFrom(r.torque, T);
  if (halfDt > 0) {
    const __m256d s = _mm256_div_pd(_mm256_set1_pd(halfDt), m), h = _mm256_set1_pd(halfDt);
    __m256d L[3];
    loadThreeInto(r.angularMomentum, L);
    for (int c = 0; c < 3; ++c) {
      V[c] = _mm256_add_pd(V[c], _mm256_mul_pd(s, f[c]));
      L[c] = _mm256_add_pd(L[c], _mm256_mul_pd(h, T[c]));
    }
    storeThreeFrom(r.velocity, V);
    storeThreeFrom(r.angularMomentum, L);
    if (refresh) {
      __m256d inverse[3], w[3];
      loadThreeInto(r.inverseInertia, inverse);
      for (int c = 0; c < 3; ++c) w[c] = _mm256_mul_pd(L[c], inverse[0]);
      storeThreeFrom(r.angularVelocity, w);
      storeThreeFrom(r.sphereV, V);
    }
  }
  return stateBitsOfFour(X, V, escapeMin, escapeMax);
}

__attribute__((target("avx2"))) int reduceFourAvx2(const FourBodiesReduce& r, const double* gravity, double halfDt,
                                                   const double* escapeMin, const double* escapeMax) {
  alignas(32) double force[9][4], torque[9][4], position[9][4];
  loadNineInto(r.sphereForce, force);
  loadNineInto(r.sphereTorque, torque);
  loadNineInto(r.spherePosition, position);
  const __m256d m = _mm256_loadu_pd(r.mass);
  __m256d f[3], t[3];
  for (int c = 0; c < 3; ++c) {
    f[c] = _mm256_mul_pd(m, _mm256_set1_pd(gravity[c]));
    t[c] = _mm256_setzero_pd();
  }
  __m256d X[3];
  loadThreeInto(r.position, X);
  for (int j = 0; j < SymmetricTopBatch::kSpheres; ++j) {
    __m256d F[3], T[3], arm[3];
    for (int c = 0; c < 3; ++c) {
      F[c] = _mm256_load_pd(force[3 * j + c]);
      T[c] = _mm256_load_pd(torque[3 * j + c]);
      arm[c] = _mm256_sub_pd(_mm256_load_pd(position[3 * j + c]), X[c]);
      f[c] = _mm256_add_pd(f[c], F[c]);
    }
    // Eigen's cross: (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0); then t += T + cross
    const __m256d cross[3] = {_mm256_sub_pd(_mm256_mul_pd(arm[1], F[2]), _mm256_mul_pd(arm[2], F[1])),
                              _mm256_sub_pd(_mm256_mul_pd(arm[2], F[0]), _mm256_mul_pd(arm[0], F[2])),
                              _mm256_sub_pd(_mm256_mul_pd(arm[0], F[1]), _mm256_mul_pd(arm[1], F[0]))};
    for (int c = 0; c < 3; ++c) t[c] = _mm256_add_pd(t[c], _mm256_add_pd(T[c], cross[c]));
  }
  storeThreeFrom(r.force, f);
  storeThreeFrom(r.torque, t);
  __m256d V[3];
  loadThreeInto(r.velocity, V);
  if (halfDt > 0) {
    // v += (halfDt / m) f, L += halfDt t
    const __m256d s = _mm256_div_pd(_mm256_set1_pd(halfDt), m), h = _mm256_set1_pd(halfDt);
    __m256d L[3];
    loadThreeInto(r.angularMomentum, L);
    for (int c = 0; c < 3; ++c) {
      V[c] = _mm256_add_pd(V[c], _mm256_mul_pd(s, f[c]));
      L[c] = _mm256_add_pd(L[c], _mm256_mul_pd(h, t[c]));
    }
    storeThreeFrom(r.velocity, V);
    storeThreeFrom(r.angularMomentum, L);
  }
  return stateBitsOfFour(X, V, escapeMin, escapeMax);
}

}  // namespace
#endif

bool fourBodyTransposes() {
#if defined(PELLETDEM_AVX2_TRANSPOSE) && defined(__AVX2__)
  return true;
#elif defined(PELLETDEM_AVX2_TRANSPOSE)
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
#else
  return false;
#endif
}

#ifdef PELLETDEM_AVX2_TRANSPOSE
void putFourSymmetricTops(SymmetricTopBatch& b, int n, int k, const FourTopsIn& in, bool track) {
  putFourAvx2(b, n, k, in, track);
}
void takeFourSymmetricTops(const SymmetricTopBatch& b, int n, const FourTopsOut& out) { takeFourAvx2(b, n, out); }
int reduceFourBodies(const FourBodiesReduce& r, const double* gravity, double halfDt, const double* escapeMin,
                     const double* escapeMax) {
  return reduceFourAvx2(r, gravity, halfDt, escapeMin, escapeMax);
}
void driftFourPointSpheres(const FourPointSpheres& p, double dt, FourDisplacements* track) {
  driftFourPointSpheresAvx2(p, dt, track);
}
int reduceFourPointSpheres(const FourPointSpheresReduce& r, const double* gravity, double halfDt, bool refresh,
                           const double* escapeMin, const double* escapeMax) {
  return reduceFourPointSpheresAvx2(r, gravity, halfDt, refresh, escapeMin, escapeMax);
}
#else
// (never called: fourBodyTransposes() is false on this CPU family)
[[noreturn]] static void noFourBodyTransposes() { throw std::logic_error("four-body transposes need AVX2"); }
void putFourSymmetricTops(SymmetricTopBatch&, int, int, const FourTopsIn&, bool) { noFourBodyTransposes(); }
void takeFourSymmetricTops(const SymmetricTopBatch&, int, const FourTopsOut&) { noFourBodyTransposes(); }
int reduceFourBodies(const FourBodiesReduce&, const double*, double, const double*, const double*) { noFourBodyTransposes(); }
void driftFourPointSpheres(const FourPointSpheres&, double, FourDisplacements*) { noFourBodyTransposes(); }
int reduceFourPointSpheres(const FourPointSpheresReduce&, const double*, double, bool, const double*, const double*) {
  noFourBodyTransposes();
}
#endif

}  // namespace pelletdem::solver
