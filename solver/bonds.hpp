#pragma once
/// Parallel bonds (Potyondy & Cundall; EDEM's "Hertz-Mindlin with bonding"), PHYSICS.md sec. 5.
#include <cstdint>
#include <vector>

#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Parameters of the bonds of a bonded pellet (paper Table 2 defaults).
struct BondParams {
  double radius = 0.006;                 ///< R_B, m (capped at the smaller sphere's radius)
  double normalStiffness = 5e6;          ///< k_n, N/m^3
  double shearStiffness = 5e6;           ///< k_t, N/m^3
  double criticalNormalStress = 4e7;     ///< sigma_c, Pa
  double criticalShearStress = 2e7;      ///< tau_c, Pa
};

/// Flat bond arrays (structure of arrays). Force convention: `normalForce` < 0 is tension.
struct BondStore {
  std::vector<SphereIndex> a, b;
  std::vector<double> area, polarMoment, radius;          // A = pi R^2, J = pi R^4 / 2
  std::vector<double> restLength;                         // m, centre distance when the bond formed
  std::vector<double> kn, kt, sigmaC, tauC;               // per bond (copied from params)
  // derived per bond at add(), so that the force loop multiplies only: stiffnesses k_n A, k_t A
  // (N/m), k_t J, k_n J/2 (N m/rad); strength as loads: sigma_c A, tau_c A (N) and the arms
  // that turn a moment into the equivalent load, 2 R A / J and R A / J (1/m)
  std::vector<double> knA, ktA, ktJ, knHalfJ, normalLimit, shearLimit, bendArm, twistArm;
  std::vector<double> normalForce;                        // N, along the axis a->b
  std::vector<Vec3> shearForce;                           // N, in the plane normal to the axis
  std::vector<double> twistMoment;                        // N m, about the axis
  std::vector<Vec3> bendMoment;                           // N m, across the axis
  std::vector<std::uint8_t> broken;

  [[nodiscard]] std::size_t size() const { return a.size(); }
  void add(SphereIndex ia, SphereIndex ib, double r, double restLength, const BondParams& p);
};

}  // namespace pelletdem::solver
