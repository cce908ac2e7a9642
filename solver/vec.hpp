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
__attribute__((always_inline)) inline Quat quatProduct(const Quat& a, const Quat& b) {
  const double ax = a.x(), ay = a.y(), az = a.z(), aw = a.w();
  const double bx = b.x(), by = b.y(), bz = b.z(), bw = b.w();
  return Quat((aw * bw - ay * by) - (az * bz + ax * bx),  // (Quat's constructor: w, x, y, z)
              (aw * bx + ay * bz) - (az * by - ax * bw), (aw * by + ay * bw) + (az * bx - ax * bz),
              (aw * bz - ay * bx) + (az * bw + ax * by));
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
