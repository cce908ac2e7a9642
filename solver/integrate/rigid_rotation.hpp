#pragma once
/// The scalar rotation helpers of the drift (Simulation::kickAndDriftBodies), inline: the
/// symmetric top's closed-form turn and its angular velocity. SymmetricTopBatch performs the same
/// operations lane by lane (tests/solver: SymmetricTopBatch.*).
#include <cmath>

#include "solver/vec.hpp"

namespace pelletdem::solver {

// cos(a) and sin(a)/a from a^2: the series below a = 0.1 (truncation < 3e-17), the library beyond.
// A step turns a body by far less than 1e-3 rad: then three terms (truncation < 2e-21) keep the
// latency chain short.
// (the two series on their own: SymmetricTopBatch's lanes evaluate both and select)
__attribute__((always_inline)) inline void cosSincSeries3(double a2, double& c, double& sinc) {
  c = 1 + a2 * (-1.0 / 2 + a2 * (1.0 / 24));
  sinc = 1 + a2 * (-1.0 / 6 + a2 * (1.0 / 120));
}
__attribute__((always_inline)) inline void cosSincSeries5(double a2, double& c, double& sinc) {
  c = 1 + a2 * (-1.0 / 2 + a2 * (1.0 / 24 + a2 * (-1.0 / 720 + a2 * (1.0 / 40320))));
  sinc = 1 + a2 * (-1.0 / 6 + a2 * (1.0 / 120 + a2 * (-1.0 / 5040 + a2 * (1.0 / 362880))));
}
__attribute__((always_inline)) inline void cosSinc(double a2, double& c, double& sinc) {
  if (a2 < 1e-6) return cosSincSeries3(a2, c, sinc);
  if (a2 < 1e-2) return cosSincSeries5(a2, c, sinc);
  const double a = std::sqrt(a2);
  c = std::cos(a);
  sinc = std::sin(a) / a;
}
// A product of unit quaternions is unit to rounding: one Newton step of 1/sqrt renormalises it
// (no division; the exact one only for a far-off norm, which no step produces).
__attribute__((always_inline)) inline Quat unitQuat(Quat q) {
  const double n2 = q.coeffs().squaredNorm();
  q.coeffs() *= std::abs(n2 - 1.0) < 1e-6 ? 1.5 - 0.5 * n2 : 1 / std::sqrt(n2);
  return q;
}
// A symmetric top's angular velocity: L / I_perp plus the extra spin about its axis e (world).
__attribute__((always_inline)) inline Vec3 symmetricTopOmega(const Vec3& L, const Vec3& e, double invPerp, double invAxial) {
  return invPerp * L + ((invAxial - invPerp) * L.dot(e)) * e;
}
/// A torque-free symmetric top's orientation after a drift of dt at angular momentum L, in
/// closed form (the splitting of Dullweber, Leimkuhler & McLachlan 1997): the body turns about
/// the fixed L at |L| / I_perp and about its own axis e (body axis k, `axis` in the world at the
/// start) at (1/I_a - 1/I_perp) L.e (conserved): q1 = A q0 B with A the turn about L, B the one
/// about the body's axis. No square root or division: both quaternions' halves come from
/// cos(a) and sin(a)/a of a^2.
__attribute__((always_inline)) inline Quat turnedSymmetricTop(const Quat& q0, const Vec3& L, const Vec3& axis,
                                                              double invPerp, double invAxial, int k, double dt) {
  const double h = 0.5 * dt * invPerp;  // A's half angle per unit |L|
  double c, sinc;
  cosSinc(h * h * L.squaredNorm(), c, sinc);
  const Quat turnAboutL(c, sinc * h * L.x(), sinc * h * L.y(), sinc * h * L.z());
  const double half = 0.5 * dt * (invAxial - invPerp) * L.dot(axis);  // B's half angle
  cosSinc(half * half, c, sinc);
  Quat spin(c, 0, 0, 0);
  spin.vec()[k] = sinc * half;
  return unitQuat(quatProduct(quatProduct(turnAboutL, q0), spin));
}

}  // namespace pelletdem::solver
