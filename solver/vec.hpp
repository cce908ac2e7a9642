#pragma once
/// Basic geometric types of the solver (SI units throughout).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace pelletdem::solver {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

using MaterialId = std::uint16_t;
using BodyIndex = std::uint32_t;
using SphereIndex = std::uint32_t;
using TemplateId = std::uint32_t;
using WallId = std::uint32_t;

inline constexpr std::uint32_t kInvalidIndex = 0xffffffffu;

/// The Hamilton product a b, always inline: Eigen 3.4's `a * b` is an out-of-line call in the
/// drift's loops. Its operations are those of Eigen's SSE2 kernel for doubles
/// (Geometry/arch/Geometry_SIMD.h: two products summed, then the swapped pair added or
/// subtracted), so the result is Eigen's to the bit (tests/solver/vec_test.cpp).
/// The same product on plain coefficients (w, x, y, z), for code without Eigen types (the SIMD
/// lanes of SymmetricTopBatch): one formula for both.
struct QuatCoeffs {
  double w, x, y, z;
};
__attribute__((always_inline)) inline QuatCoeffs hamiltonProduct(const QuatCoeffs& a, const QuatCoeffs& b) {
  return {(a.w * b.w - a.y * b.y) - (a.z * b.z + a.x * b.x), (a.w * b.x + a.y * b.z) - (a.z * b.y - a.x * b.w),
          (a.w * b.y + a.y * b.w) + (a.z * b.x - a.x * b.z), (a.w * b.z - a.y * b.x) + (a.z * b.w + a.x * b.y)};
}
__attribute__((always_inline)) inline Quat quatProduct(const Quat& a, const Quat& b) {
  const QuatCoeffs p = hamiltonProduct({a.w(), a.x(), a.y(), a.z()}, {b.w(), b.x(), b.y(), b.z()});
  return Quat(p.w, p.x, p.y, p.z);  // (Quat's constructor: w, x, y, z)
}

/// Thrown for invalid set-up (bad parameter, inconsistent world). The message names the field.
class SetupError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Thrown when a running simulation detects a broken invariant (non-finite state, escape).
class SimulationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace pelletdem::solver
