#pragma once
/// Transfer chutes designed against their stream, as a chute designer lays them out: the
/// discharge trajectory off the head pulley first (CEMA's method: where the stream leaves the
/// pulley, then a parabola for its upper and lower edges), then each chute's working surfaces
/// placed against it, then the stream's speed along them (a sliding bed with Coulomb friction
/// and the centripetal load of curved surfaces). Pure geometry and kinematics: reads the
/// ChuteSpec, writes a ChuteLayout; chutes.cpp turns its profiles into meshes, the CLI draws it
/// (`pelletdem chute figure`). Every dimension comes with its reason (ChuteLayout::dimensions).
#include <string>
#include <vector>

#include <Eigen/Core>

#include "solver/scenarios/scenario.hpp"

namespace pelletdem::solver::scenarios {

/// Design values that are not the paper's (documented in docs/physics.md "Chute layouts").
inline constexpr double kDesignBulkDensity = 650.0;  ///< kg/m^3, wood pellets (EN 15103: 600-750)
inline constexpr double kDesignWallFriction = 0.4;   ///< pellet-steel mu_s (paper Table 2)

/// The stream off the head pulley: where it leaves the belt and its two edges in flight.
struct DischargeTrajectory {
  double bedDepth = 0;       ///< m, the bed on the feed belt: rate per width / (bulk density x speed)
  double releaseAngle = 0;   ///< rad past the pulley's top where the bed leaves it (0: at the top)
  Eigen::Vector2d release;   ///< (x, z) m where the bed's lower edge leaves the pulley
  Eigen::Vector2d velocity;  ///< m/s at release
  /// Height of the lower (inner) or upper (outer) edge over x, m (the parabola of each edge).
  [[nodiscard]] double lowerZ(double x) const;
  [[nodiscard]] double upperZ(double x) const;
  /// Horizontal distance at which an edge reaches height z (its descending branch), m.
  [[nodiscard]] double lowerX(double z) const;
  [[nodiscard]] double upperX(double z) const;
  /// The x where the lower edge's slope is `angleRad` below the horizontal.
  [[nodiscard]] double lowerXAtSlope(double angleRad) const;
  [[nodiscard]] double upperXAtSlope(double angleRad) const;
};
DischargeTrajectory dischargeTrajectory(const ChuteSpec& spec);

/// A working surface of the chute as a profile (x, z) in the plane of the belts, extruded
/// across the belt; listed so that its thickness lies to the left of the direction of listing
/// (chutes.cpp thickProfile), i.e. behind the face the stream runs on.
struct ChuteSurface {
  std::string name;
  std::vector<Eigen::Vector2d> profile;
};

/// One dimension of a layout and why it is what it is.
struct LayoutDimension {
  std::string name;
  double value = 0;
  std::string units;
  std::string reason;
};

struct ChuteLayout {
  DischargeTrajectory trajectory;
  std::vector<ChuteSurface> surfaces;  ///< empty for the Tralix (a helix: chutes.cpp) and custom
  /// Where the stream reaches the receiving belt (x, m) and its speed there (m/s, x and z).
  double arrivalX = 0;
  Eigen::Vector2d arrivalVelocity = Eigen::Vector2d::Zero();
  /// The landing zone is the receiving belt up to here (x, m): the arrival point plus the
  /// length over which belt friction brings the stream's horizontal speed to the belt's.
  double landingEnd = 0;
  /// The least receiving belt length for this layout (m): past the landing zone by 0.5 m.
  double minReceivingLength = 0;
  std::vector<LayoutDimension> dimensions;
  /// The stream's path for the figure: flight from the pulley, then along the surfaces.
  std::vector<Eigen::Vector2d> streamPath;
  double flightEnd = 0;  ///< x, m, where the stream's free flight off the pulley ends
};

/// The Tralix's trough (our layout; the paper gives only the 11.2 m drop): two turns of a helical
/// trough whose floor takes the whole belt's stream (belt width + 0.1 m) and whose centre line
/// has radius max(0.8 m, half the width + 0.3 m); it starts 5 cm past the pulley, 4 cm under
/// the stream's lower edge, and ends 0.3 m over the receiving belt, both tangent to +x at
/// x = axisX, so it spans the drop. The outer wall reaches the turn above (a casing); the inner
/// wall is wallHeight high.
struct HelixLayout {
  double axisX = 0.45, axisY = 0;  ///< m: the start's and end's x; axisY = centreRadius
  double centreRadius = 0.8, inner = 0.55, outer = 1.05, wallHeight = 0.35;  ///< m
  double turns = 2.0;
  double zTop = 0, zEnd = 0.3;  ///< m, the floor's start and end heights
};
HelixLayout helixLayout(const ChuteSpec& spec);

/// The layout of spec.type at spec's drop height, belt speed, rate and width (custom: the
/// trajectory only).
ChuteLayout chuteLayout(const ChuteSpec& spec);

/// A bed sliding along a profile (x, z) from speed v0 (m/s): Coulomb friction mu on the normal
/// load of gravity and of the profile's curvature. `underside`: the stream runs under the
/// surface (a hood), held on it by its centripetal load alone; it leaves where that load would
/// pull it off. Returns the speed at the end (or where it left) and how far it got.
struct SlideResult {
  double exitSpeed = 0;       ///< m/s
  Eigen::Vector2d exitDirection = Eigen::Vector2d::UnitX();
  double length = 0;          ///< m slid
  bool stayedOn = true;       ///< false: it left the surface before the end
};
SlideResult slideAlong(const std::vector<Eigen::Vector2d>& path, double v0, double mu, bool underside);

/// The layout as an SVG side view: belts, pulley, surfaces, the stream's edges and path, the
/// zones (feed belt, chute, landing, receiving belt) and the dimensions in a caption.
std::string chuteFigureSvg(const ChuteSpec& spec, const ChuteLayout& layout);

}  // namespace pelletdem::solver::scenarios
