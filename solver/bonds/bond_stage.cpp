// The bond stage (PHYSICS.md section 5): each pellet's bonds as a group, loads advanced and
// checked for breakage, summed into its own spheres' bond accumulators.
// Reads: positions, velocities, angular velocities, bonds. Writes: the bonds' loads and broken
// flags, bondSphereForce_/Torque_. Pre: inside the force pass's region (omp for nowait). Post:
// every group's accumulators hold its bonds' sums in bond order.
#include "solver/simulation.hpp"

namespace pelletdem::solver {


void Simulation::bondForces() {
  const double dt = historyDt_;  // incremental bond loads; 0 in the set-up evaluation
  const auto ngroups = static_cast<std::ptrdiff_t>(bondGroupStart_.size()) - 1;
#pragma omp for schedule(static) nowait
  for (std::ptrdiff_t g = 0; g < ngroups; ++g) {
    // the group's spheres are touched by no other group: clear, then sum in bond order
    for (SphereIndex i = bondGroupSpheres_[g].first; i < bondGroupSpheres_[g].second; ++i) {
      bondSphereForce_[i].setZero();
      bondSphereTorque_[i].setZero();
    }
    // chunks of the group's bonds, in order (the sums are the same as in one sweep): the
    // chunk's scratch lives on this thread's stack and stays in L1
    for (std::uint32_t c0 = bondGroupStart_[g], gEnd = bondGroupStart_[g + 1]; c0 < gEnd; c0 += kBondChunk) {
    const std::uint32_t c1 = std::min<std::uint32_t>(c0 + kBondChunk, gEnd);
    BondGeometry chunk[kBondChunk];
    // Pass 1 (the square roots and divisions): the bond axes and the rescale factors. A short
    // loop, so the CPU overlaps the latencies of several bonds.
    for (std::uint32_t k = c0; k < c1; ++k) {
      BondGeometry& geo = chunk[k - c0];
      geo.len = 0;
      if (bonds_.broken[k]) continue;
      const SphereIndex a = bonds_.a[k], b = bonds_.b[k];
      const Vec3& xa = spheres_.position[a];
      const Vec3& xb = spheres_.position[b];
      // The increments use the half-step velocities, so they are split along the bond as it was
      // at mid-step (the positions minus half a drift): second-order accurate, where the end-of-
      // step axis leaks ~ omega^2 len dt / 2 of a turning pair's motion into the wrong component.
      const Vec3 d = xb - xa;
      const Vec3 dMid = d - (0.5 * dt) * (spheres_.velocity[b] - spheres_.velocity[a]);
      const double len = std::sqrt(d.squaredNorm()), lenMid = std::sqrt(dMid.squaredNorm());
      if (!(len > 0 && lenMid > 0)) continue;  // coincident centres: no axis, no load
      const double invBoth = 1 / (len * lenMid);  // both axes with one division
      geo.axis = (invBoth * lenMid) * d;
      geo.axisMid = (invBoth * len) * dMid;
      geo.len = len;
      geo.lenMid = lenMid;
      // the shear force and bending moment are turned into the plane normal to the new axis
      // with their magnitudes kept: rescale by 1/sqrt(1 - x), x = (v.axis)^2 / |v|^2; the axis
      // turns by ~omega dt per step, so x is tiny and a series (error < x^3) replaces the roots
      const Vec3& shear = bonds_.shearForce[k];
      const Vec3& bend = bonds_.bendMoment[k];
      const double s0 = shear.squaredNorm(), b0 = bend.squaredNorm();
      geo.shearAlong = shear.dot(geo.axis);
      geo.bendAlong = bend.dot(geo.axis);
      auto factor = [](double x) {
        return x < 1e-4 ? 1 + x * (0.5 + 0.375 * x) : (x < 1 ? 1 / std::sqrt(1 - x) : 1.0);
      };
      const double inv = 1 / ((s0 > 0 ? s0 : 1) * (b0 > 0 ? b0 : 1));
      geo.shearScale = s0 > 0 ? factor(geo.shearAlong * geo.shearAlong * (b0 > 0 ? b0 : 1) * inv) : 1;
      geo.bendScale = b0 > 0 ? factor(geo.bendAlong * geo.bendAlong * (s0 > 0 ? s0 : 1) * inv) : 1;
    }
    // Pass 2: loads, breakage and the sums (multiplications and additions only)
    for (std::uint32_t k = c0; k < c1; ++k) {
      const BondGeometry& geo = chunk[k - c0];
      if (!(geo.len > 0)) continue;  // broken, or no axis
      const SphereIndex a = bonds_.a[k], b = bonds_.b[k];
      const Vec3& wa = bodies_.angularVelocity[spheres_.body[a]];
      const Vec3& wb = bodies_.angularVelocity[spheres_.body[b]];
      const Vec3& va = spheres_.velocity[a];
      const Vec3& vb = spheres_.velocity[b];
      const Vec3& axis = geo.axis;
      const Vec3& axisMid = geo.axisMid;
      // arms from the mid-step centre: c - x = -(x_b - x_a)/2 for b, +/2 for a
      const Vec3 halfMid = (0.5 * geo.lenMid) * axisMid;
      const Vec3 vrel = (vb - wb.cross(halfMid)) - (va + wa.cross(halfMid));
      const Vec3 vt = vrel - vrel.dot(axisMid) * axisMid;
      const Vec3 wrel = wb - wa;
      const double wn = wrel.dot(axisMid);
      const Vec3 wt = wrel - wn * axisMid;
      Vec3 shear = (bonds_.shearForce[k] - geo.shearAlong * axis) * geo.shearScale;
      Vec3 bend = (bonds_.bendMoment[k] - geo.bendAlong * axis) * geo.bendScale;
      // PHYSICS.md section 5; normalForce < 0 is tension. The normal force is the exact integral
      // of dFn = -k_n A vn dt, i.e. -k_n A times the extension: the incremental sum drifts when
      // the pair turns (the half-step velocity has a spurious axial part ~ omega^2 len dt / 2,
      // which made a spinning pellet build kilonewtons of tension and blow up). Shear, twist
      // and bending stay incremental (path-dependent, rotated with the axis).
      const BondType& bt = bonds_.types[bonds_.type[k]];
      const double normal = -bt.knA * (geo.len - bonds_.restLength[k]);
      const double twist = bonds_.twistMoment[k] - bt.ktJ * dt * wn;
      shear -= (bt.ktA * dt) * vt;
      bend -= (bt.knHalfJ * dt) * wt;
      bonds_.normalForce[k] = normal;
      bonds_.shearForce[k] = shear;
      bonds_.twistMoment[k] = twist;
      bonds_.bendMoment[k] = bend;
      // breakage (PHYSICS.md section 5), in loads: sigma A = -Fn + |Mt| 2 R A / J against
      // sigma_c A, tau A = |Ft| + |Mn| R A / J against tau_c A. The L1 norm bounds the Euclidean
      // one from above, so the square roots are taken only when a bond is near its strength.
      const double sigmaBound = -normal + bend.lpNorm<1>() * bt.bendArm;
      const double tauBound = shear.lpNorm<1>() + std::abs(twist) * bt.twistArm;
      if (sigmaBound > bt.normalLimit || tauBound > bt.shearLimit) {
        const double sigmaA = -normal + bend.norm() * bt.bendArm;
        const double tauA = shear.norm() + std::abs(twist) * bt.twistArm;
        if (sigmaA > bt.normalLimit || tauA > bt.shearLimit) {
          bonds_.broken[k] = 1;  // counted after the pass; the pair collides from the next rebuild
          continue;
        }
      }
      // force on b: along +axis for compression (normalForce > 0 pushes b away from a); the
      // torques about the sphere centres, with the end-of-step centre c = (x_a + x_b)/2
      const Vec3 fb = normal * axis + shear;
      const Vec3 mb = twist * axis + bend;
      const Vec3 half = (0.5 * geo.len) * axis;  // c - x_a = half, c - x_b = -half
      bondSphereForce_[b] += fb;
      bondSphereTorque_[b] += mb - half.cross(fb);
      bondSphereForce_[a] -= fb;
      bondSphereTorque_[a] += -mb - half.cross(fb);
    }
    }  // chunk
  }
}

void Simulation::countBrokenBonds() {
  // a broken bond lets the pair collide: rebuild the neighbour list
  std::size_t broken = 0;
  for (std::size_t k = 0; k < bonds_.size(); ++k) broken += bonds_.broken[k];
  if (broken != brokenBonds_) {
    brokenBonds_ = broken;
    forceRebuild_ = true;
  }
}

}  // namespace pelletdem::solver
