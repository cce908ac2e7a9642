#include "solver/bonds/bonds.hpp"

#include <limits>
#include <numbers>
#include <stdexcept>

namespace pelletdem::solver {

void BondStore::add(SphereIndex ia, SphereIndex ib, double r, double rest, const BondParams& p) {
  auto same = [&](const BondType& t) {
    return t.radius == r && t.params.normalStiffness == p.normalStiffness &&
           t.params.shearStiffness == p.shearStiffness &&
           t.params.criticalNormalStress == p.criticalNormalStress &&
           t.params.criticalShearStress == p.criticalShearStress;
  };
  std::size_t t = 0;
  while (t < types.size() && !same(types[t])) ++t;
  if (t == types.size()) {
    if (types.size() > std::numeric_limits<std::uint16_t>::max())
      throw std::length_error("more than 65536 kinds of bond (radius and parameters)");
    BondType n;
    n.radius = r;
    n.area = std::numbers::pi * r * r;
    n.polarMoment = std::numbers::pi * r * r * r * r / 2.0;
    n.params = p;
    const double A = n.area, J = n.polarMoment;
    n.knA = p.normalStiffness * A;
    n.ktA = p.shearStiffness * A;
    n.ktJ = p.shearStiffness * J;
    n.knHalfJ = p.normalStiffness * J / 2;
    n.normalLimit = p.criticalNormalStress * A;
    n.shearLimit = p.criticalShearStress * A;
    n.bendArm = 2 * r * A / J;
    n.twistArm = r * A / J;
    types.push_back(n);
  }
  a.push_back(ia);
  b.push_back(ib);
  restLength.push_back(rest);
  type.push_back(static_cast<std::uint16_t>(t));
  normalForce.push_back(0);
  shearForce.push_back(Vec3::Zero());
  twistMoment.push_back(0);
  bendMoment.push_back(Vec3::Zero());
  broken.push_back(0);
}

}  // namespace pelletdem::solver
