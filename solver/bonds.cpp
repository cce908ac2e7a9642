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
  normalForce.push_back(0);
  shearForce.push_back(Vec3::Zero());
  twistMoment.push_back(0);
  bendMoment.push_back(Vec3::Zero());
  broken.push_back(0);
}

}  // namespace pelletdem::solver
