#pragma once
/// Hertz-Mindlin (no slip) contact with constant directional torque rolling friction, as EDEM
/// documents it (PHYSICS.md sections 2 and 3). A small value-type kernel: no state of its own;
/// the tangential spring is the caller's contact history.
#include <cmath>

#include "solver/materials.hpp"  // ContactParams, NormalLaw
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Inputs of one contact evaluation. `normal` points from body j (or the wall) to body i.
struct ContactKinematics {
  Vec3 normal;          ///< unit contact normal, j -> i
  double overlap;       ///< d > 0, m
  Vec3 relVelocity;     ///< velocity of i's contact point minus j's, m/s
  Vec3 relOmega;        ///< angular velocity of i minus j (for rolling), rad/s
  double effRadius;     ///< R*, m
  double effMass;       ///< m*, kg
};

/// Result of one contact evaluation: force on i (j receives the opposite).
struct ContactForce {
  /// Fn along the normal (j -> i), N: > 0 pushes apart; < 0 (attractive) only under
  /// NormalLaw::HertzTsuji, near the end of a damped contact
  double normalForce = 0;
  double normalMagnitude = 0;   ///< |Fn|, N: what statistics, Coulomb and rolling friction use
  Vec3 tangentialForce = Vec3::Zero();  ///< N, in the tangent plane
  double tangentialMagnitude = 0;       ///< |tangentialForce|, N (known to the kernel: no extra root)
  /// |tangentialForce|^2, N^2: its root is tangentialMagnitude to the bit (sqrt(fl(x^2)) = x in
  /// binary floating point), so a caller that reports |Ft| only now and then stores this and
  /// spares the contact a root (an unused tangentialMagnitude is compiled away)
  double tangentialSquared = 0;
  bool sliding = false;
};

struct HertzMindlin {
  /// Evaluates the normal and tangential force and updates the tangential spring `spring`
  /// (history, m). Fn is clamped at p.normalFloor (0 or -infinity: the NormalLaw). Pre:
  /// overlap > 0, |normal| = 1. Post: |Ft| <= mu_s |Fn|.
  __attribute__((always_inline)) static ContactForce evaluate(const ContactKinematics& k, const ContactParams& p, double dt,
                               Vec3& spring) {
    ContactForce out;
    const double sqrtRd = std::sqrt(k.effRadius * k.overlap);
    // eq. (Fn = 4/3 E* sqrt(R*) d^3/2), Sn = 2 E* sqrt(R* d)
    const double fnElastic = (4.0 / 3.0) * p.normalStiffness * sqrtRd * k.overlap;
    const double vn = k.relVelocity.dot(k.normal);  // > 0 separating
    // c_n = beta' sqrt(S_n m*), c_t = beta' sqrt(S_t m*): one root for both (see ContactParams)
    const double dampRoot = std::sqrt(sqrtRd * k.effMass);
    const double cn = p.normalDamping * dampRoot;
    double fn = fnElastic - cn * vn;
    if (fn < p.normalFloor) fn = p.normalFloor;
    out.normalForce = fn;
    out.normalMagnitude = std::abs(fn);

    // S_t = 8 G* sqrt(R* d), c_t = beta' sqrt(S_t m*)
    tangential(out, k, vn, 8.0 * p.tangentialStiffness * sqrtRd, p.tangentialDamping * dampRoot, p.staticFriction, dt,
               spring);
    return out;
  }

  /// The tangential part of every law's scalar kernel, into `out` (out.normalMagnitude set):
  /// the spring rotated into the current tangent plane keeping its length, advanced by vt dt,
  /// Ft = -st s - ct vt (st N/m, ct N s/m), on the Coulomb limit mu |Fn| when sliding.
  __attribute__((always_inline)) static void tangential(ContactForce& out, const ContactKinematics& k, double vn,
                                                        double st, double ct, double staticFriction, double dt,
                                                        Vec3& spring) {
    // Tangential spring: rotate into the current tangent plane keeping its length (one root:
    // the ratio of the squared lengths).
    const double len0sq = spring.squaredNorm();
    if (len0sq > 0) {
      spring -= spring.dot(k.normal) * k.normal;
      const double len1sq = spring.squaredNorm();
      if (len1sq > 0) spring *= std::sqrt(len0sq / len1sq);
    }
    const Vec3 vt = k.relVelocity - vn * k.normal;
    spring += vt * dt;
    Vec3 ft = -st * spring - ct * vt;
    const double limit = staticFriction * out.normalMagnitude;  // (LIGGGHTS: xmu |Fn|)
    // squared lengths decide (no root on the branch's path); the root is for the report
    const double ft2 = ft.squaredNorm();
    if (ft2 > limit * limit) {
      // Gross sliding: force on the Coulomb limit, spring scaled back so it carries exactly that
      // force (damping dropped while sliding: no energy is created).
      const double ftNorm = std::sqrt(ft2);
      ft *= limit / ftNorm;  // ftNorm > limit >= 0
      spring = (st > 0) ? Vec3(ft * (-1.0 / st)) : Vec3::Zero();
      out.sliding = true;
      out.tangentialMagnitude = limit;
      out.tangentialSquared = limit * limit;
    } else {
      out.tangentialMagnitude = std::sqrt(ft2);
      out.tangentialSquared = ft2;
    }
    out.tangentialForce = ft;
  }

  /// Constant directional torque rolling friction on body i: tau = -mu_r |Fn| R_i w_hat
  /// (`normalForce`: |Fn|), limited
  /// so that it cannot reverse the relative rolling velocity within one step (`inertiaI`: moment
  /// of inertia resisting it, kg m^2).
  static Vec3 rollingTorque(const Vec3& relOmega, double normalForce, double leverI,
                            double rollingFriction, double inertiaI, double dt) {
    return rollingTorqueCapped(relOmega, normalForce, leverI, rollingFriction, inertiaI / dt);
  }
  /// The same with the cap's rate inertiaI / dt given (kg m^2 / s: a pair's is fixed between
  /// list rebuilds, so the pair loop keeps it instead of dividing at every contact).
  __attribute__((always_inline)) static Vec3 rollingTorqueCapped(const Vec3& relOmega, double normalForce,
                                                                 double leverI, double rollingFriction,
                                                                 double capRate) {
    // compared squared, so that no root sits on the branch's path; capped, the torque is
    // -capRate relOmega (cap = |w| inertiaI / dt) and needs no root at all
    const double w2 = relOmega.squaredNorm();
    if (!(w2 > 0) || rollingFriction <= 0 || normalForce <= 0) return Vec3::Zero();
    const double mag = rollingFriction * normalForce * leverI;
    if (mag * mag > w2 * capRate * capRate) return (-capRate) * relOmega;
    return (-mag / std::sqrt(w2)) * relOmega;
  }
};

}  // namespace pelletdem::solver
