#pragma once
/// linear_spring_dashpot lane by lane: LinearSpringDashpot::evaluate's operations in its order
/// (linear_spring_dashpot.hpp, the scalar reference beside it).
#include <cmath>

#include "solver/contact/lanes.hpp"

namespace pelletdem::solver {

struct LinearSpringDashpotLanes {
  /// HertzTsujiLanes::lane's inputs, the stiffnesses k_n and k_t (N/m) in their places.
  __attribute__((always_inline)) static lanes::LaneForce lane(double nx, double ny, double nz, double overlap,
                                                             double rvx, double rvy, double rvz, double sx, double sy,
                                                             double sz, double /*effRadius*/, double effMass,
                                                             double kn, double normalDamping, double kt,
                                                             double tangentialDamping, double staticFriction,
                                                             double normalFloor, double hdt) {
    lanes::LaneForce o;
    const double vn = lanes::dot3(rvx, rvy, rvz, nx, ny, nz);  // > 0 separating
    const double dampRoot = std::sqrt(effMass);
    const double fnRaw = kn * overlap - normalDamping * dampRoot * vn;
    o.fn = fnRaw < normalFloor ? normalFloor : fnRaw;
    o.fnMag = std::abs(o.fn);
    lanes::tangentialLane(o, nx, ny, nz, vn, rvx, rvy, rvz, sx, sy, sz, kt, tangentialDamping * dampRoot,
                          staticFriction, hdt);
    return o;
  }
};

}  // namespace pelletdem::solver
