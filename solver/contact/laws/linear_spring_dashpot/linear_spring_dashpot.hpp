#pragma once
/// linear_spring_dashpot: Fn = k_n d - c_n vn with c_n = D sqrt(k_n m*), D = 2 |beta'| from the
/// restitution (beta' = ln e / sqrt(ln^2 e + pi^2)), no clamp; a tangential spring k_t = 2/7 k_n
/// with c_t = D sqrt(k_t m*), capped at mu_s |Fn| (Cundall and Strack). Its impact has a closed
/// form: t_c = pi / sqrt(k_n/m* - (c_n/2m*)^2), e = exp(-c_n t_c / (2 m*)), the input restitution.
/// The scalar reference kernel; its lane kernel is linear_spring_dashpot_lanes.hpp, beside it
/// (tests/solver/linear_spring_dashpot_test.cpp holds them to the same bits).
#include <cmath>
#include <numbers>

#include "solver/contact/laws/hertz_tsuji/hertz_mindlin.hpp"  // ContactKinematics, ContactForce

namespace pelletdem::solver {

struct LinearSpringDashpot {
  /// k_t / k_n (a homogeneous sphere's ratio of the normal and tangential oscillation periods
  /// made equal: LAMMPS' and LIGGGHTS' default for Hooke contacts)
  static constexpr double kTangentialRatio = 2.0 / 7.0;
  /// D of c = D sqrt(k m*): 2 |beta'|, 0 for e = 1
  static double dampingFactor(double restitution) { return 2.0 * std::abs(dampingBeta(restitution)); }
  /// The pair's ContactParams for stiffness kn (N/m) and the interaction's restitution and
  /// friction. Pre: kn > 0.
  static ContactParams params(double kn, const Interaction& in) {
    ContactParams p;
    p.normalStiffness = kn;
    p.tangentialStiffness = kTangentialRatio * kn;
    p.dampingFactor = dampingFactor(in.restitution);
    p.normalDamping = p.dampingFactor * std::sqrt(p.normalStiffness);
    p.tangentialDamping = p.dampingFactor * std::sqrt(p.tangentialStiffness);
    p.staticFriction = in.staticFriction;
    p.rollingFriction = in.rollingFriction;
    return p;
  }
  /// The closed-form contact time (s) of an impact of reduced mass mstar (kg), at any speed.
  static double contactTime(const ContactParams& p, double mstar) {
    const double c = p.normalDamping * std::sqrt(mstar);
    const double w2 = p.normalStiffness / mstar - (c / (2 * mstar)) * (c / (2 * mstar));
    return std::numbers::pi / std::sqrt(w2);
  }
  /// The energy stored in an overlap d (m), J.
  static double elasticEnergy(const ContactParams& p, double d) { return 0.5 * p.normalStiffness * d * d; }

  /// Evaluates the normal and tangential force and updates the tangential spring `spring`
  /// (history, m). Pre: overlap > 0, |normal| = 1. Post: |Ft| <= mu_s |Fn|.
  __attribute__((always_inline)) static ContactForce evaluate(const ContactKinematics& k, const ContactParams& p,
                                                              double dt, Vec3& spring) {
    ContactForce out;
    const double vn = k.relVelocity.dot(k.normal);  // > 0 separating
    const double dampRoot = std::sqrt(k.effMass);
    double fn = p.normalStiffness * k.overlap - p.normalDamping * dampRoot * vn;
    if (fn < p.normalFloor) fn = p.normalFloor;
    out.normalForce = fn;
    out.normalMagnitude = std::abs(fn);
    HertzMindlin::tangential(out, k, vn, p.tangentialStiffness, p.tangentialDamping * dampRoot,
                             p.staticFriction, dt, spring);
    return out;
  }
};

}  // namespace pelletdem::solver
