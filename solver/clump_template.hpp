#pragma once
/// A rigid clump of overlapping spheres, stored once and shared by all its instances
/// (DEM-Engine's clump template). Mass properties come from the union of the spheres at the
/// material's density, integrated numerically (never the sum of the spheres).
#include <string>
#include <vector>

#include "solver/vec.hpp"

namespace pelletdem::solver {

struct SphereSpec {
  Vec3 centre;    ///< m, in the template's frame
  double radius;  ///< m
};

/// Mass properties of a union of spheres: volume, centre of volume, inertia tensor per unit
/// density about that centre.
struct UnionProperties {
  double volume = 0;             ///< m^3
  Vec3 centroid = Vec3::Zero();  ///< m
  Mat3 inertiaPerDensity = Mat3::Zero();  ///< m^5, about the centroid
};

/// Integrates the union of `spheres` exactly along z and on a `resolution` x `resolution` grid of
/// (x, y) columns (midpoint rule); relative error ~1e-4 at the default resolution.
UnionProperties integrateUnion(const std::vector<SphereSpec>& spheres, int resolution = 400);

/// Principal moments closer than this fraction of the largest are made equal by
/// ClumpTemplate::fromSpheres (the grid integration is not more accurate; the 35-sphere pellet's
/// two transverse moments, equal by its symmetry, come out 1.2e-6 apart).
inline constexpr double kEqualMomentsTolerance = 1e-5;

struct ClumpTemplate {
  std::string name;
  /// Sphere centres relative to the centre of mass, in the principal frame.
  std::vector<SphereSpec> spheres;
  double mass = 0;                            ///< kg
  /// kg m^2, about the principal axes, ascending; two (or three) are exactly equal for a
  /// symmetric top (or an isotropic body), see kEqualMomentsTolerance
  Vec3 principalInertia = Vec3::Zero();
  double volume = 0;                          ///< m^3 of the union
  /// Rotation from the principal frame to the frame the spheres were given in.
  Quat principalToInput = Quat::Identity();
  Vec3 comInInput = Vec3::Zero();             ///< centre of mass in the input frame, m
  double boundingRadius = 0;                  ///< max |centre| + radius, m

  /// Builds a template from spheres in any frame; `density` in kg/m^3.
  static ClumpTemplate fromSpheres(std::string name, const std::vector<SphereSpec>& spheres,
                                   double density);
};

}  // namespace pelletdem::solver
