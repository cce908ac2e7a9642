#pragma once
/// The world's stores: one array per component (STYLE.md practice 1), spheres grouped by body.
/// Each store names its columns once (forEachColumn): growth, renumbering and the checkpoint
/// walk that one list.
#include <cstdint>
#include <vector>

#include "solver/materials.hpp"
#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Spheres: one entry per sphere, grouped by body (a body's spheres are contiguous).
struct SphereStore {
  std::vector<Vec3> position;      ///< m, world
  std::vector<Vec3> velocity;      ///< m/s, of the sphere centre
  std::vector<double> radius;      ///< m
  std::vector<BodyIndex> body;
  std::vector<std::uint32_t> pellet;  ///< pellet id (statistics); bonded spheres share one
  std::vector<MaterialId> material;
  std::vector<Vec3> localOffset;   ///< centre relative to the body's centre of mass, body frame
  std::vector<Vec3> force;         ///< N, total this step
  std::vector<Vec3> torque;        ///< N m about the sphere centre, total this step
  /// The column list, in the checkpoint's order: f(name, column) for each. Growth (grow), the
  /// renumbering (core/reorder.cpp) and the checkpoint (core/checkpoint.cpp) all walk it, so a
  /// column is added here once.
  template <class Self, class F>
  static void forEachColumn(Self& s, F&& f) {
    f("position", s.position);
    f("velocity", s.velocity);
    f("radius", s.radius);
    f("body", s.body);
    f("pellet", s.pellet);
    f("material", s.material);
    f("localOffset", s.localOffset);
    f("force", s.force);
    f("torque", s.torque);
  }
  /// n entries more in every column (value-initialised; the builder writes them).
  void grow(std::size_t n) {
    forEachColumn(*this, [n](const char*, auto& column) { column.resize(column.size() + n); });
  }
  [[nodiscard]] std::size_t size() const { return position.size(); }
};

/// Rigid bodies: single spheres, clumps, or one sphere of a bonded pellet.
struct BodyStore {
  std::vector<Vec3> position;          ///< centre of mass, m
  std::vector<Vec3> velocity;          ///< m/s
  std::vector<Quat> orientation;       ///< body (principal) frame -> world
  /// `orientation` as a matrix, kept with it for bodies of unequal principal inertia (their
  /// drift and second half kick use it; it was converted four times per step)
  std::vector<Mat3> rotation;
  std::vector<Vec3> angularMomentum;   ///< kg m^2/s, world frame
  std::vector<Vec3> angularVelocity;   ///< rad/s, world frame
  std::vector<double> mass;            ///< kg
  std::vector<Vec3> principalInertia;  ///< kg m^2
  std::vector<Vec3> inverseInertia;    ///< 1 / principalInertia, 1/(kg m^2) (the step divides no more)
  std::vector<std::uint32_t> firstSphere, sphereCount;
  std::vector<Vec3> force, torque;     ///< totals this step (gravity included), world
  /// How the body moves (derived from the inertia and the spheres, like inverseInertia): one
  /// isotropic sphere at the centre of mass (kPointSphere), other isotropic bodies, symmetric
  /// tops (kSymmetricTop + the axis 0-2) and bodies of three different moments.
  enum Motion : std::uint8_t { kGeneral = 0, kPointSphere = 1, kIsotropic = 2, kSymmetricTop = 3 };
  std::vector<std::uint8_t> motion;
  /// How a column is kept: Saved (checkpointed and renumbered), Derived (renumbered, derived
  /// again on load: from the orientation, the inertia, the spheres) or Index (checkpointed, and
  /// derived again by a renumbering: firstSphere).
  enum class Column : std::uint8_t { Saved, Derived, Index };
  /// The column list, the saved ones in the checkpoint's order: f(name, column, kind) for each.
  /// Growth (grow), the renumbering (core/reorder.cpp) and the checkpoint (core/checkpoint.cpp)
  /// all walk it, so a column is added here once.
  template <class Self, class F>
  static void forEachColumn(Self& s, F&& f) {
    f("position", s.position, Column::Saved);
    f("velocity", s.velocity, Column::Saved);
    f("orientation", s.orientation, Column::Saved);
    f("rotation", s.rotation, Column::Derived);
    f("angularMomentum", s.angularMomentum, Column::Saved);
    f("angularVelocity", s.angularVelocity, Column::Saved);
    f("mass", s.mass, Column::Saved);
    f("principalInertia", s.principalInertia, Column::Saved);
    f("inverseInertia", s.inverseInertia, Column::Derived);
    f("firstSphere", s.firstSphere, Column::Index);
    f("sphereCount", s.sphereCount, Column::Saved);
    f("force", s.force, Column::Saved);
    f("torque", s.torque, Column::Saved);
    f("motion", s.motion, Column::Derived);
  }
  /// n entries more in every column (value-initialised; the builder writes them).
  void grow(std::size_t n) {
    forEachColumn(*this, [n](const char*, auto& column, Column) { column.resize(column.size() + n); });
  }
  [[nodiscard]] std::size_t size() const { return position.size(); }
};

}  // namespace pelletdem::solver
