#include "solver/bonds.hpp"

#include <numbers>

namespace pelletdem::solver {

void BondStore::add(SphereIndex ia, SphereIndex ib, double r, double rest, const BondParams& p) {
  a.push_back(ia);
  b.push_back(ib);
  radius.push_back(r);
  restLength.push_back(rest);
  area.push_back(std::numbers::pi * r * r);
  polarMoment.push_back(std::numbers::pi * r * r * r * r / 2.0);
  kn.push_back(p.normalStiffness);
  kt.push_back(p.shearStiffness);
  sigmaC.push_back(p.criticalNormalStress);
  tauC.push_back(p.criticalShearStress);
  const double A = area.back(), J = polarMoment.back();
  knA.push_back(p.normalStiffness * A);
  ktA.push_back(p.shearStiffness * A);
  ktJ.push_back(p.shearStiffness * J);
  knHalfJ.push_back(p.normalStiffness * J / 2);
  normalLimit.push_back(p.criticalNormalStress * A);
  shearLimit.push_back(p.criticalShearStress * A);
  bendArm.push_back(2 * r * A / J);
  twistArm.push_back(r * A / J);
  normalForce.push_back(0);
  shearForce.push_back(Vec3::Zero());
  twistMoment.push_back(0);
  bendMoment.push_back(Vec3::Zero());
  broken.push_back(0);
}

}  // namespace pelletdem::solver
