#pragma once
/// hertz_tsuji (and hertz_tsuji_clamped: its floor) lane by lane: HertzMindlin::evaluate's
/// operations in its order (hertz_mindlin.hpp, the scalar reference beside it; tests/solver:
/// PairContactBatch.MatchesTheScalarKernelBitForBit).
#include <cmath>

#include "solver/contact/lanes.hpp"

namespace pelletdem::solver {

struct HertzTsujiLanes {
  /// Lane inputs: the pair's normal (j -> i) and overlap, relative velocity of the contact
  /// points, spring (m), R* (m), m* (kg), then the pair's ContactParams (normalStiffness E*,
  /// normalDamping, tangentialStiffness G*, tangentialDamping, staticFriction, normalFloor).
  __attribute__((always_inline)) static lanes::LaneForce lane(double nx, double ny, double nz, double overlap,
                                                             double rvx, double rvy, double rvz, double sx, double sy,
                                                             double sz, double effRadius, double effMass,
                                                             double youngs, double normalDamping, double shear,
                                                             double tangentialDamping, double staticFriction,
                                                             double normalFloor, double hdt) {
    lanes::LaneForce o;
    // normal force: Fn = 4/3 E* sqrt(R*) d^3/2 - c_n v_n, at least the law's floor (0 or -inf)
    const double sqrtRd = std::sqrt(effRadius * overlap);
    const double fnElastic = (4.0 / 3.0) * youngs * sqrtRd * overlap;
    const double vn = lanes::dot3(rvx, rvy, rvz, nx, ny, nz);  // > 0 separating
    const double dampRoot = std::sqrt(sqrtRd * effMass);
    const double fnRaw = fnElastic - normalDamping * dampRoot * vn;
    o.fn = fnRaw < normalFloor ? normalFloor : fnRaw;
    o.fnMag = std::abs(o.fn);
    // S_t = 8 G* sqrt(R* d), c_t = beta' sqrt(S_t m*) (one root for both dampings)
    lanes::tangentialLane(o, nx, ny, nz, vn, rvx, rvy, rvz, sx, sy, sz, 8.0 * shear * sqrtRd,
                          tangentialDamping * dampRoot, staticFriction, hdt);
    return o;
  }
};

}  // namespace pelletdem::solver
