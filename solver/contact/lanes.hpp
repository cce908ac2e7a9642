#pragma once
/// What every contact law's lane kernel shares (contact/laws/*/..._lanes.hpp): the dot product
/// in Eigen's order, the lane's result, the tangential spring with its Coulomb cap and the
/// rolling torque. Written lane by lane with every branch a select, for `omp simd`; each law's
/// scalar reference performs the same operations in the same order (tested bit for bit).
#include <cmath>

namespace pelletdem::solver::lanes {

// (a . b) as Eigen sums a Vector3d's products: (a0 b0 + a1 b1) + a2 b2
__attribute__((always_inline)) inline double dot3(double ax, double ay, double az, double bx, double by, double bz) {
  return (ax * bx + ay * by) + az * bz;
}

/// One lane's contact force: the law's normal force and the tangential spring's.
struct LaneForce {
  double fn;             ///< along the normal after the law's floor (signed), N
  double fnMag;          ///< |fn|, N
  double ftx, fty, ftz;  ///< tangential force, N
  double ft2;            ///< |Ft|^2 as the scalar kernel reports it, N^2
  double limit;          ///< mu_s |Fn|, N
  bool sliding;
  double sx, sy, sz;  ///< the spring after the step, m
};

/// The tangential spring of `o` (o.fnMag set): rotated into the tangent plane keeping its length,
/// advanced by vt hdt, Ft = -st s - ct vt, on the Coulomb limit (and the spring carrying exactly
/// that force) when sliding. st: the law's tangential stiffness at this overlap (N/m), ct: its
/// tangential damping (N s/m).
__attribute__((always_inline)) inline void tangentialLane(LaneForce& o, double nx, double ny, double nz, double vn,
                                                          double rvx, double rvy, double rvz, double sx, double sy,
                                                          double sz, double st, double ct, double staticFriction,
                                                          double hdt) {
  const double len0sq = dot3(sx, sy, sz, sx, sy, sz);
  const double sn = dot3(sx, sy, sz, nx, ny, nz);
  const double px = sx - sn * nx, py = sy - sn * ny, pz = sz - sn * nz;
  const double len1sq = dot3(px, py, pz, px, py, pz);
  const double rescale = std::sqrt(len0sq / len1sq);
  const bool rotate = len0sq > 0, scaled = len1sq > 0;
  const double qx = px * rescale, qy = py * rescale, qz = pz * rescale;
  sx = rotate ? (scaled ? qx : px) : sx;
  sy = rotate ? (scaled ? qy : py) : sy;
  sz = rotate ? (scaled ? qz : pz) : sz;
  const double vtx = rvx - vn * nx, vty = rvy - vn * ny, vtz = rvz - vn * nz;
  sx = sx + vtx * hdt;
  sy = sy + vty * hdt;
  sz = sz + vtz * hdt;
  double ftx = -st * sx - ct * vtx, fty = -st * sy - ct * vty, ftz = -st * sz - ct * vtz;
  const double limit = staticFriction * o.fnMag;
  const double ft2 = dot3(ftx, fty, ftz, ftx, fty, ftz);
  // gross sliding: the force on the Coulomb limit, the spring carrying exactly that force
  const bool sliding = ft2 > limit * limit;
  const double toLimit = limit / std::sqrt(ft2);
  const double lx = ftx * toLimit, ly = fty * toLimit, lz = ftz * toLimit;
  o.ftx = sliding ? lx : ftx;
  o.fty = sliding ? ly : fty;
  o.ftz = sliding ? lz : ftz;
  const double invSt = -1.0 / st;
  const bool stiff = st > 0;
  const double kx = o.ftx * invSt, ky = o.fty * invSt, kz = o.ftz * invSt;
  o.sx = sliding ? (stiff ? kx : 0.0) : sx;
  o.sy = sliding ? (stiff ? ky : 0.0) : sy;
  o.sz = sliding ? (stiff ? kz : 0.0) : sz;
  o.ft2 = sliding ? limit * limit : ft2;
  o.limit = limit;
  o.sliding = sliding;
}

}  // namespace pelletdem::solver::lanes
