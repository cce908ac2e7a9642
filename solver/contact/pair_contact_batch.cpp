#include "solver/contact/pair_contact_batch.hpp"

#include "solver/contact/contact_laws.hpp"
#include "solver/contact/lanes.hpp"

#include <cmath>

namespace pelletdem::solver {

namespace {
using lanes::dot3;
using lanes::LaneForce;

// Rolling friction on i (HertzMindlin::rollingTorqueCapped with lever `lever`, `fn` = |Fn|):
// none (the scalar kernel's Vec3::Zero(): +0 in every component) without rotation, rolling
// friction or normal force. Every operation is computed in every lane, then selected: conditional divisions
// or roots would be branches, and a branch keeps the loop from being vectorised.
struct LaneVector {
  double x, y, z;
};
__attribute__((always_inline)) inline LaneVector rollingLane(double rox, double roy, double roz, double fn,
                                                             double lever, double mur, double cap) {
  const double w2 = dot3(rox, roy, roz, rox, roy, roz);
  const double mag = mur * fn * lever;
  const bool capped = mag * mag > w2 * cap * cap;
  const double free = -mag / std::sqrt(w2);
  const double coef = capped ? -cap : free;
  const double cx = coef * rox, cy = coef * roy, cz = coef * roz;
  const bool rolls = w2 > 0, resists = mur > 0, pressed = fn > 0;
  return {rolls ? (resists ? (pressed ? cx : 0.0) : 0.0) : 0.0, rolls ? (resists ? (pressed ? cy : 0.0) : 0.0) : 0.0,
          rolls ? (resists ? (pressed ? cz : 0.0) : 0.0) : 0.0};
}

// The pair kernel of law `Law`, lane by lane (every lane independent: `omp simd` may run them
// side by side).
template <class Law>
__attribute__((always_inline)) inline void evaluateLanes(PairContactBatch& b, int n, double hdt) {
#pragma omp simd
  for (int l = 0; l < n; ++l) {
    // geometry: unit normal j -> i, overlap, arms from the centres to the contact point
    const double dist = std::sqrt(b.dist2[l]);
    const bool apart = dist > 0;
    const double inv = 1.0 / dist;  // one division, not three
    const double ux = b.dx[l] * inv, uy = b.dy[l] * inv, uz = b.dz[l] * inv;
    const double nx = apart ? ux : 0.0, ny = apart ? uy : 0.0, nz = apart ? uz : 1.0;
    const double ri = b.ri[l], rj = b.rj[l];
    const double overlap = (ri + rj) - dist;
    const double li = ri - 0.5 * overlap, lj = rj - 0.5 * overlap;  // |armI|, |armJ|
    const double aix = -nx * li, aiy = -ny * li, aiz = -nz * li;     // armI = -n li
    const double ajx = nx * lj, ajy = ny * lj, ajz = nz * lj;        // armJ = n lj
    const double wix = b.wix[l], wiy = b.wiy[l], wiz = b.wiz[l];
    const double wjx = b.wjx[l], wjy = b.wjy[l], wjz = b.wjz[l];
    // relative velocity of the contact points: (v_i + w_i x armI) - (v_j + w_j x armJ)
    const double rvx = (b.vix[l] + (wiy * aiz - wiz * aiy)) - (b.vjx[l] + (wjy * ajz - wjz * ajy));
    const double rvy = (b.viy[l] + (wiz * aix - wix * aiz)) - (b.vjy[l] + (wjz * ajx - wjx * ajz));
    const double rvz = (b.viz[l] + (wix * aiy - wiy * aix)) - (b.vjz[l] + (wjx * ajy - wjy * ajx));
    const double rox = wix - wjx, roy = wiy - wjy, roz = wiz - wjz;

    const LaneForce c = Law::lane(nx, ny, nz, overlap, rvx, rvy, rvz, b.sx[l], b.sy[l], b.sz[l],
                                         b.effRadius[l], b.effMass[l], b.normalStiffness[l], b.normalDamping[l], b.tangentialStiffness[l],
                                         b.tangentialDamping[l], b.staticFriction[l], b.normalFloor[l], hdt);
    b.sx[l] = c.sx;
    b.sy[l] = c.sy;
    b.sz[l] = c.sz;
    b.ft2[l] = c.ft2;
    b.fn[l] = c.fnMag;
    b.ftx[l] = c.ftx;
    b.fty[l] = c.fty;
    b.ftz[l] = c.ftz;
    const double fx = c.fn * nx + c.ftx, fy = c.fn * ny + c.fty, fz = c.fn * nz + c.ftz;
    b.fx[l] = fx;
    b.fy[l] = fy;
    b.fz[l] = fz;

    const LaneVector rl = rollingLane(rox, roy, roz, c.fnMag, li, b.rollingFriction[l], b.rollCapRate[l]);
    // torques about the centres: armI x f + tau on i, armJ x (-f) - tau lj/li on j
    b.tix[l] = (aiy * fz - aiz * fy) + rl.x;
    b.tiy[l] = (aiz * fx - aix * fz) + rl.y;
    b.tiz[l] = (aix * fy - aiy * fx) + rl.z;
    const double quotient = lj / li;
    const double ratio = li > 0 ? (lj == li ? 1.0 : quotient) : 1.0;  // 1 to the bit for equal radii
    const double gx = -fx, gy = -fy, gz = -fz;
    b.tjx[l] = (ajy * gz - ajz * gy) - rl.x * ratio;
    b.tjy[l] = (ajz * gx - ajx * gz) - rl.y * ratio;
    b.tjz[l] = (ajx * gy - ajy * gx) - rl.z * ratio;
  }
}

// The wall kernel of law `Law`, lane by lane.
template <class Law>
__attribute__((always_inline)) inline void evaluateWallLanes(WallContactBatch& b, int n, double hdt, double timeStep) {
#pragma omp simd
  for (int l = 0; l < n; ++l) {
    const double nx = b.nx[l], ny = b.ny[l], nz = b.nz[l];
    const LaneForce c = Law::lane(nx, ny, nz, b.overlap[l], b.rvx[l], b.rvy[l], b.rvz[l], b.sx[l], b.sy[l],
                                         b.sz[l], b.effRadius[l], b.effMass[l], b.normalStiffness[l], b.normalDamping[l],
                                         b.tangentialStiffness[l], b.tangentialDamping[l], b.staticFriction[l], b.normalFloor[l],
                                         hdt);
    b.sx[l] = c.sx;
    b.sy[l] = c.sy;
    b.sz[l] = c.sz;
    b.fn[l] = c.fnMag;
    b.ft[l] = c.sliding ? c.limit : std::sqrt(c.ft2);
    const double fx = c.fn * nx + c.ftx, fy = c.fn * ny + c.fty, fz = c.fn * nz + c.ftz;
    b.fx[l] = fx;
    b.fy[l] = fy;
    b.fz[l] = fz;
    const double lx = b.lx[l], ly = b.ly[l], lz = b.lz[l];
    b.tx[l] = ly * fz - lz * fy;
    b.ty[l] = lz * fx - lx * fz;
    b.tz[l] = lx * fy - ly * fx;
    const double lever = std::sqrt(dot3(lx, ly, lz, lx, ly, lz));
    const LaneVector rl = rollingLane(b.rox[l], b.roy[l], b.roz[l], c.fnMag, lever, b.rollingFriction[l],
                                      b.rollInertia[l] / timeStep);
    b.rx[l] = rl.x;
    b.ry[l] = rl.y;
    b.rz[l] = rl.z;
  }
}

#if defined(__x86_64__) && !defined(__AVX2__)
#define PELLETDEM_AVX2_CLONE 1
// AVX2 (4 lanes). No FMA: the same roundings as the baseline.
template <class Law>
__attribute__((target("avx2"))) void evaluateLanesAvx2(PairContactBatch& b, int n, double hdt) {
  evaluateLanes<Law>(b, n, hdt);
}
template <class Law>
__attribute__((target("avx2"))) void evaluateWallLanesAvx2(WallContactBatch& b, int n, double hdt, double timeStep) {
  evaluateWallLanes<Law>(b, n, hdt, timeStep);
}
// AVX-512 (8 lanes). No FMA either: the file is built with -ffp-contract=off.
#define PELLETDEM_AVX512_TARGET __attribute__((target("avx512f,avx512dq,avx512vl")))
template <class Law>
PELLETDEM_AVX512_TARGET void evaluateLanesAvx512(PairContactBatch& b, int n, double hdt) {
  evaluateLanes<Law>(b, n, hdt);
}
template <class Law>
PELLETDEM_AVX512_TARGET void evaluateWallLanesAvx512(WallContactBatch& b, int n, double hdt, double timeStep) {
  evaluateWallLanes<Law>(b, n, hdt, timeStep);
}
#endif
template <class Law>
void evaluateLanesBaseline(PairContactBatch& b, int n, double hdt) {
  evaluateLanes<Law>(b, n, hdt);
}
template <class Law>
void evaluateWallLanesBaseline(WallContactBatch& b, int n, double hdt, double timeStep) {
  evaluateWallLanes<Law>(b, n, hdt, timeStep);
}
}  // namespace

bool pairContactsUseAvx2() {
#ifdef PELLETDEM_AVX2_CLONE
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
#else
  return false;
#endif
}

bool batchKernelsUseAvx512() {
#ifdef PELLETDEM_AVX2_CLONE
  static const bool avx512 =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  return avx512;
#else
  return false;
#endif
}

PairContactKernel pairContactKernel(NormalLaw law, bool baseline) {
  return withLaneKernel(law, [baseline](auto lanes) -> PairContactKernel {
    using Law = decltype(lanes);
#ifdef PELLETDEM_AVX2_CLONE
    if (!baseline && batchKernelsUseAvx512()) return &evaluateLanesAvx512<Law>;
    if (!baseline && pairContactsUseAvx2()) return &evaluateLanesAvx2<Law>;
#endif
    (void)baseline;
    return &evaluateLanesBaseline<Law>;
  });
}

WallContactKernel wallContactKernel(NormalLaw law, bool baseline) {
  return withLaneKernel(law, [baseline](auto lanes) -> WallContactKernel {
    using Law = decltype(lanes);
#ifdef PELLETDEM_AVX2_CLONE
    if (!baseline && batchKernelsUseAvx512()) return &evaluateWallLanesAvx512<Law>;
    if (!baseline && pairContactsUseAvx2()) return &evaluateWallLanesAvx2<Law>;
#endif
    (void)baseline;
    return &evaluateWallLanesBaseline<Law>;
  });
}

void evaluatePairContacts(PairContactBatch& b, int n, double hdt) { pairContactKernel(NormalLaw::HertzTsuji)(b, n, hdt); }
void evaluatePairContactsBaseline(PairContactBatch& b, int n, double hdt) {
  evaluateLanesBaseline<HertzTsujiLanes>(b, n, hdt);
}
void evaluateWallContacts(WallContactBatch& b, int n, double hdt, double timeStep) {
  wallContactKernel(NormalLaw::HertzTsuji)(b, n, hdt, timeStep);
}
void evaluateWallContactsBaseline(WallContactBatch& b, int n, double hdt, double timeStep) {
  evaluateWallLanesBaseline<HertzTsujiLanes>(b, n, hdt, timeStep);
}

}  // namespace pelletdem::solver
