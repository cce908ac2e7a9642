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

/// What the bonds of one kind share: the radius, the parameters and what the force loop needs
/// of them, derived once so that it multiplies only: stiffnesses k_n A, k_t A (N/m), k_t J,
/// k_n J/2 (N m/rad); strength as loads sigma_c A, tau_c A (N) and the arms that turn a moment
/// into the equivalent load, 2 R A / J and R A / J (1/m).
struct BondType {
  double radius = 0, area = 0, polarMoment = 0;  // R_B (m), A = pi R^2, J = pi R^4 / 2
  BondParams params;
  double knA = 0, ktA = 0, ktJ = 0, knHalfJ = 0, normalLimit = 0, shearLimit = 0, bendArm = 0, twistArm = 0;
};

/// Flat bond arrays (structure of arrays). Force convention: `normalForce` < 0 is tension.
/// A bonded pellet's bonds share a few kinds (one per bond radius), so the constants live in
/// `types` and each bond carries a 16-bit index: the force loop streams ~70 bytes per bond
/// instead of ~200.
struct BondStore {
  std::vector<SphereIndex> a, b;
  std::vector<double> restLength;  // m, centre distance when the bond formed
  std::vector<std::uint16_t> type;  // index into `types`
  std::vector<BondType> types;
  std::vector<double> normalForce;  // N, along the axis a->b
  std::vector<Vec3> shearForce;     // N, in the plane normal to the axis
  std::vector<double> twistMoment;  // N m, about the axis
  std::vector<Vec3> bendMoment;     // N m, across the axis
  std::vector<std::uint8_t> broken;

  [[nodiscard]] std::size_t size() const { return a.size(); }
  [[nodiscard]] const BondType& typeOf(std::size_t k) const { return types[type[k]]; }
  /// A new unloaded bond of radius r (m) between spheres ia and ib at rest length `restLength`.
  void add(SphereIndex ia, SphereIndex ib, double r, double restLength, const BondParams& p);
};

}  // namespace pelletdem::solver
