#pragma once
/// Walls: triangle meshes with a prescribed rigid motion, placed at a time, and the sphere-wall
/// contact records the wall stage (walls/wall_stage.cpp) writes and the next step reads.
#include <cstdint>
#include <string>
#include <vector>

#include "solver/core/state_archive.hpp"
#include "solver/walls/mesh.hpp"
#include "solver/materials.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// A wall: a triangle mesh with its own material and a prescribed rigid motion.
struct Wall {
  std::string name;
  TriangleMesh mesh;  ///< in the wall's rest position
  MaterialId material = 0;
  WallMotion motion;
  // state at the current time
  std::vector<Vec3> worldVertices;
  /// per triangle, from worldVertices: its corners, their mesh indices and its unit normal (zero
  /// if degenerate) side by side: the plane test and the closest point of every wall candidate
  /// read one record instead of the triangle's indices, then three vertices through them
  struct WorldTriangle {
    Vec3 a, b, c;  ///< corners, m (a: the plane's anchor)
    Vec3 normal;
    // the edges' normals in the plane, pointing in (normal x edge; zero if degenerate): a point
    // that projects strictly inside has its closest point on the face (the plane's foot)
    Vec3 inAB, inBC, inCA;
    std::uint32_t ia, ib, ic;  ///< mesh vertex indices of a, b, c
  };
  std::vector<WorldTriangle> worldTriangles;
  Mat3 rotation = Mat3::Identity();
  Vec3 translation = Vec3::Zero();
  Vec3 angularVelocity = Vec3::Zero();  ///< rad/s, world
  Vec3 velocity = Vec3::Zero();         ///< m/s of the translation
  std::vector<Vec3> verticesAtRebuild;
};

/// One wall contact of a sphere (at most kMaxWallContacts per sphere).
struct WallContact {
  WallId wall = 0;
  std::uint32_t triangle = 0;
  Vec3 normal = Vec3::Zero();    ///< wall -> sphere
  Vec3 spring = Vec3::Zero();    ///< tangential history, m
  Vec3 force = Vec3::Zero();     ///< on the sphere, N
  Vec3 point = Vec3::Zero();     ///< contact point, m
  double normalForce = 0;        ///< N
  double tangentialForce = 0;    ///< N
};
inline constexpr int kMaxWallContacts = 6;

// plain records of Eigen vectors and numbers: checkpointed as their bytes
template <>
struct ArchivedAsBytes<WallContact> : std::true_type {};
static_assert(sizeof(WallContact) == 2 * sizeof(std::uint32_t) + 4 * sizeof(Vec3) + 2 * sizeof(double),
              "WallContact has padding: its digest would hash undefined bytes");
template <>
struct DigestedAsBytes<WallContact> : std::true_type {};
template <>
struct ArchivedAsBytes<WallMotion> : std::true_type {};

/// Renews w.worldTriangles from w.worldVertices (their planes and edge normals). Pre:
/// worldVertices placed. Post: one record per mesh triangle.
void refreshWorldPlanes(Wall& w);

/// Whether p lies at least `reach` from the plane of triangle `tri` (then no point of the
/// triangle is nearer than `reach`): the test before the closest point.
inline bool beyondPlane(const Wall::WorldTriangle& tri, const Vec3& p, double reach) {
  const double s = (p - tri.a).dot(tri.normal);
  return s * s >= reach * reach;
}

}  // namespace pelletdem::solver
