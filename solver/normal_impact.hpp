#pragma once
/// The Hertz normal impact with Tsuji-type damping in the units where it is scale-free
/// (PHYSICS.md section 2). With Fn = 4/3 E* sqrt(R*) d^1.5 - D sqrt(Sn m*) vn, Sn = 2 E* sqrt(R* d)
/// (D: ContactParams::dampingFactor), the overlap scaled by the elastic peak's scale and the time
/// by the matching time obey
///     u'' = -u^1.5 - sqrt(3/2) D u^0.25 u',   u(0) = 0, u'(0) = 1,
/// whatever the masses, radii, moduli and impact speed: the coefficient of restitution and the
/// ratio of the contact's duration to the elastic one depend on D (and the law) alone. Reads and
/// writes nothing but its arguments.
#include "solver/materials.hpp"

namespace pelletdem::solver {

/// One scale-free impact, integrated (RK4) until the overlap returns to zero.
struct NormalImpact {
  double restitution = 1;     ///< rebound / incident normal speed
  double durationRatio = 1;   ///< contact duration / the elastic (D = 0) duration
};
/// Pre: dampingFactor >= 0.
NormalImpact scaleFreeImpact(double dampingFactor, NormalLaw law);

/// The damping factor D whose impact rebounds with `restitution` (in (0, 1]) under `law`:
/// EDEM's closed form 2 sqrt(5/6) |ln e| / sqrt(ln^2 e + pi^2) for HertzTsuji (exact: the scale-free
/// impact measures e to 1e-5), solved by bisection on scaleFreeImpact for HertzTsujiClamped
/// (whose clamp lets the sphere leave early, so it needs more damping for the same e).
double dampingFactorFor(double restitution, NormalLaw law);

}  // namespace pelletdem::solver
