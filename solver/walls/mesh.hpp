#pragma once
/// Triangle-mesh walls: geometry, prescribed rigid motion, STL input/output, and the closest
/// point of a triangle to a sphere centre with the feature (face, edge, vertex) it lies on.
#include <algorithm>
#include <array>
#include <cstdint>
#include <iosfwd>
#include <string>
#include <vector>

#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Indexed triangle mesh; vertices are welded so that shared edges and vertices are known.
struct TriangleMesh {
  std::vector<Vec3> vertices;                      ///< m
  std::vector<std::array<std::uint32_t, 3>> triangles;

  void addTriangle(const Vec3& a, const Vec3& b, const Vec3& c);
  /// Adds quad a-b-c-d (in order around its edge) as two triangles.
  void addQuad(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d);
  void append(const TriangleMesh& other);
  /// Merges vertices closer than `tolerance` (m) and drops degenerate triangles.
  void weld(double tolerance = 1e-9);
  [[nodiscard]] Vec3 normal(std::size_t t) const;  ///< unit, right-handed a->b->c
  [[nodiscard]] double area() const;
  /// Every edge shared by exactly two triangles with consistent orientation.
  [[nodiscard]] bool isClosed() const;
  [[nodiscard]] double signedVolume() const;  ///< > 0 for a closed mesh with outward normals
};

/// Reads ASCII or binary STL; throws SetupError ("<what>: not an STL file ...") on bad input.
TriangleMesh readStl(const std::string& path);
TriangleMesh readStlFromString(const std::string& data, const std::string& what = "stl");
void writeStl(const TriangleMesh& mesh, const std::string& path, const std::string& name = "mesh");
void writeStl(const TriangleMesh& mesh, std::ostream& out, const std::string& name = "mesh");

/// Prescribed rigid motion of a wall. All motions compose as: rotate about `axis` through
/// `origin` by angle(t), then translate by velocity * (t - start).
struct WallMotion {
  enum class Kind { Fixed, Rotation, Translation, Hinge };
  Kind kind = Kind::Fixed;
  Vec3 origin = Vec3::Zero();       ///< m, a point on the rotation / hinge axis
  Vec3 axis = Vec3::UnitZ();        ///< unit rotation axis
  double angularVelocity = 0;       ///< rad/s (rotation, hinge)
  Vec3 velocity = Vec3::Zero();     ///< m/s (translation)
  double startTime = 0;             ///< s, motion starts here
  double stopTime = 1e300;          ///< s, motion stops here (hinge: e.g. door fully open)
  double maxAngle = 1e300;          ///< rad, hinge stops turning at this angle
  /// Tangential velocity of the surface itself (conveyor belt), m/s, in the mesh's frame. The
  /// geometry does not move; contacts see the surface moving.
  Vec3 surfaceVelocity = Vec3::Zero();
  /// Surface spinning about an axis through `surfaceOrigin` (a head pulley), rad/s, mesh frame:
  /// contacts see the surface moving at surfaceOmega x (p - surfaceOrigin); geometry static.
  Vec3 surfaceOmega = Vec3::Zero();
  Vec3 surfaceOrigin = Vec3::Zero();  ///< m, mesh frame

  [[nodiscard]] double angleAt(double t) const;
  [[nodiscard]] Vec3 displacementAt(double t) const;
  [[nodiscard]] double currentAngularSpeed(double t) const;
  [[nodiscard]] Vec3 currentVelocity(double t) const;
};

/// Where on a triangle the closest point lies.
enum class TriangleFeature : std::uint8_t { Face, Edge, Vertex };

struct ClosestPoint {
  Vec3 point;
  TriangleFeature feature;
  /// Feature's mesh vertex indices: edge (v0, v1), vertex (v0), face (unused).
  std::uint32_t v0, v1;
};

/// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection 5.1.5).
/// `ia, ib, ic` are the mesh indices of a, b, c, reported for edge and vertex features.
/// (Inline: the wall contact search calls it for every candidate within reach of its plane.)
inline ClosestPoint closestPointOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c,
                                           std::uint32_t ia, std::uint32_t ib, std::uint32_t ic) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return {a, TriangleFeature::Vertex, ia, ia};
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return {b, TriangleFeature::Vertex, ib, ib};
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double v = d1 / (d1 - d3);
    return {a + v * ab, TriangleFeature::Edge, std::min(ia, ib), std::max(ia, ib)};
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return {c, TriangleFeature::Vertex, ic, ic};
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double w = d2 / (d2 - d6);
    return {a + w * ac, TriangleFeature::Edge, std::min(ia, ic), std::max(ia, ic)};
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return {b + w * (c - b), TriangleFeature::Edge, std::min(ib, ic), std::max(ib, ic)};
  }
  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom, w = vc * denom;
  return {a + ab * v + ac * w, TriangleFeature::Face, kInvalidIndex, kInvalidIndex};
}

}  // namespace pelletdem::solver
