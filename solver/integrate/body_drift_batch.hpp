#pragma once
/// Symmetric tops' half kick and drift a batch at a time, across bodies (SIMD lanes).
///
/// A symmetric top (two equal principal moments: the 3-sphere and 35-sphere pellets) turns in
/// closed form between the kicks (Simulation::turnSymmetricTop, docs/physics.md); every lane
/// performs the scalar code's operations in the scalar code's order (Eigen's order where the
/// scalar code uses Eigen), with every branch a select and no fused multiply-adds, so its results
/// are the scalar path's to the bit (tests/solver: SymmetricTopBatch.*). The caller gathers the
/// bodies and scatters the results, and places the spheres itself.
#include <limits>

namespace pelletdem::solver {

struct SymmetricTopBatch {
  static constexpr int kLanes = 16;
  // inputs; v, L, x and q are outputs as well (after the kick and the drift)
  alignas(64) double mass[kLanes];                              ///< kg
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes];        ///< total force, N
  alignas(64) double tx[kLanes], ty[kLanes], tz[kLanes];        ///< total torque, N m
  alignas(64) double vx[kLanes], vy[kLanes], vz[kLanes];        ///< velocity, m/s
  alignas(64) double Lx[kLanes], Ly[kLanes], Lz[kLanes];        ///< angular momentum, kg m^2/s
  alignas(64) double px[kLanes], py[kLanes], pz[kLanes];        ///< position, m
  alignas(64) double qw[kLanes], qx[kLanes], qy[kLanes], qz[kLanes];  ///< orientation
  alignas(64) double ex[kLanes], ey[kLanes], ez[kLanes];        ///< the symmetry axis (world) at the start
  alignas(64) double invPerp[kLanes], invAxial[kLanes];         ///< 1 / I_perp, 1 / I_axial, 1/(kg m^2)
  alignas(64) double axis[kLanes];                              ///< the body axis k: 0, 1 or 2
  /// A body of up to kSpheres spheres has them placed in its lane (sphereCount: how many; 0: the
  /// caller places them): the local offsets in, their positions and velocities out, and, when
  /// tracked, their displacements since the rebuild folded into the lane's largest |d|^2 and
  /// box of d (Simulation::Displacements).
  static constexpr int kSpheres = 3;
  alignas(64) double sphereCount[kLanes];
  alignas(64) double ox[kSpheres][kLanes], oy[kSpheres][kLanes], oz[kSpheres][kLanes];  ///< body frame, m
  alignas(64) double x0x[kSpheres][kLanes], x0y[kSpheres][kLanes], x0z[kSpheres][kLanes];  ///< at the rebuild, m
  // outputs
  alignas(64) double sx[kSpheres][kLanes], sy[kSpheres][kLanes], sz[kSpheres][kLanes];     ///< sphere positions, m
  alignas(64) double svx[kSpheres][kLanes], svy[kSpheres][kLanes], svz[kSpheres][kLanes];  ///< their velocities, m/s
  alignas(64) double dMax2[kLanes];                                                       ///< m^2
  alignas(64) double dLoX[kLanes], dLoY[kLanes], dLoZ[kLanes], dHiX[kLanes], dHiY[kLanes], dHiZ[kLanes];  ///< m
  alignas(64) double r[9][kLanes];                              ///< the new rotation, column-major
  alignas(64) double wx[kLanes], wy[kLanes], wz[kLanes];        ///< the new angular velocity, rad/s
  /// nonzero: the lane turned by 0.1 rad or more in a step (or is not finite): its outputs are
  /// not to be used, the scalar path (library cos and sin) takes the body instead
  alignas(64) double fallback[kLanes];
};

/// Whether the four-body functions below run on this CPU (AVX2). They require it (elsewhere they
/// throw std::logic_error): the caller checks once and otherwise goes body by body.
bool fourBodyTransposes();
/// Four consecutive bodies' records, for the transposing gather and scatter below: each pointer
/// is the first body's record (its first sphere's, for the spheres' arrays); the other three
/// bodies' records follow it, and their spheres, kSpheres a body, follow its spheres.
struct FourTopsIn {
  const double* mass;                                    ///< 1 a body
  const double *force, *torque, *velocity, *angularMomentum, *position, *inverseInertia;  ///< 3 a body
  const double* orientation;                             ///< 4 a body: Eigen's coefficients x, y, z, w
  const double* rotation;                                ///< 9 a body, column-major
  const double *localOffset, *positionAtRebuild;         ///< 3 a sphere (positionAtRebuild: tracked only)
};
struct FourTopsOut {
  double *velocity, *angularMomentum, *position, *angularVelocity;  ///< 3 a body
  double* orientation;                                               ///< 4 a body (x, y, z, w)
  double* rotation;                                                  ///< 9 a body, column-major
  double *sphereX, *sphereV;                                         ///< 3 a sphere
};
/// Lanes [n, n + 4) (n a multiple of 4) from four consecutive symmetric tops about the same body
/// axis k with kSpheres spheres each: what Simulation::putSymmetricTop puts lane by lane, moved by
/// AVX2 loads and 4 x 4 transposes (no arithmetic: the same bits).
void putFourSymmetricTops(SymmetricTopBatch& b, int n, int k, const FourTopsIn& in, bool track);
/// The inverse for lanes [n, n + 4) none of which fell back: the outputs that
/// Simulation::kickAndDriftBodies writes lane by lane (velocity, angular momentum, position,
/// orientation, rotation, angular velocity, the spheres' positions and velocities), by transposes
/// and stores.
void takeFourSymmetricTops(const SymmetricTopBatch& b, int n, const FourTopsOut& out);

/// Four consecutive bodies of kSpheres spheres each, their spheres consecutive: the force
/// phase's reduction (Simulation::reduceBody): f = m g + sum F, t = sum (T + (x_s - x) x F) over
/// each body's spheres in order; then, where halfDt > 0, the second half kick v += halfDt/m f,
/// L += halfDt t. Each lane performs reduceBody's operations in its order, without fused
/// multiply-adds: the same bits. Pointers as FourTopsIn's (the spheres' force, torque and
/// position: their first sphere's); `gravity`, `escapeMin`, `escapeMax` 3 values. Returns the
/// bodies' state bits as Simulation::stateBits takes them, or'ed: 2 if a position or velocity
/// is not finite, 1 if a finite body is outside [escapeMin, escapeMax], else 0.
struct FourBodiesReduce {
  const double *mass, *position;                   ///< the bodies'
  const double *sphereForce, *sphereTorque, *spherePosition;
  double *force, *torque, *velocity, *angularMomentum;  ///< out (velocity, angular momentum: in and out)
};
int reduceFourBodies(const FourBodiesReduce& r, const double* gravity, double halfDt, const double* escapeMin,
                     const double* escapeMax);

/// Four consecutive point spheres (one isotropic sphere at the centre of mass: the drums, the
/// equivalent spheres, the spheres of bonded pellets), their spheres consecutive: the half kick
/// and drift of Simulation::kickAndDriftBodies' point-sphere branch, lane by lane with its
/// operations (v += (dt/2)/m f, x += dt v, L += dt/2 t, w = L / I, the sphere at x with v), and,
/// tracked, the spheres' displacements since the rebuild into the lanes of a FourDisplacements.
struct FourPointSpheres {
  const double *mass, *force, *torque, *inverseInertia;            ///< the bodies' (inverseInertia: x, y, z)
  double *velocity, *position, *angularMomentum, *angularVelocity;  ///< in and out (angularVelocity: out)
  double *sphereX, *sphereV;                                        ///< out
  const double* positionAtRebuild;                                  ///< the spheres' (tracked only)
};
/// The spheres' displacements since the rebuild that four-wide drifts tracked, lane by lane: the
/// largest squared length (dx dx + dy dy) + dz dz, as Vec3::squaredNorm adds them, and the
/// box of the displacements. Merged into the sweep's (Simulation::Displacements) after it: a
/// maximum or a minimum of finite values is the same in any order. (A NaN is passed over, as
/// std::max(max2, NaN) passes it: a non-finite state is the escape check's.)
struct FourDisplacements {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  alignas(32) double max2[4] = {0, 0, 0, 0};
  alignas(32) double lo[3][4] = {{kInf, kInf, kInf, kInf}, {kInf, kInf, kInf, kInf}, {kInf, kInf, kInf, kInf}};
  alignas(32) double hi[3][4] = {{-kInf, -kInf, -kInf, -kInf}, {-kInf, -kInf, -kInf, -kInf}, {-kInf, -kInf, -kInf, -kInf}};
};
/// (`track` null: not tracked)
void driftFourPointSpheres(const FourPointSpheres& p, double dt, FourDisplacements* track);
/// Their reduction (forcePhase2's point-sphere branch): f = m g + F, t = T; where halfDt > 0 the
/// second half kick (and, with `refresh`, w = L / I and the sphere's velocity); the state bits
/// as reduceFourBodies returns them.
struct FourPointSpheresReduce {
  const double *mass, *position, *sphereForce, *sphereTorque, *inverseInertia;
  double *force, *torque, *velocity, *angularMomentum, *angularVelocity, *sphereV;  ///< out (v, L: in and out)
};
int reduceFourPointSpheres(const FourPointSpheresReduce& r, const double* gravity, double halfDt, bool refresh,
                           const double* escapeMin, const double* escapeMax);

/// Lanes [0, n) of `b`: v += dt/2 f/m, L += dt/2 t, x += dt v, then the closed-form turn over
/// dt (the quaternion renormalised), the rotation matrix and the angular velocity of the end of
/// the drift, and the spheres of the lanes with sphereCount > 0 (tracked: their displacements
/// since the rebuild, x0; untracked, x0 is not read and dMax2 ... dHiZ are not written).
/// AVX2 where the CPU has it (as evaluatePairContacts), else the baseline.
void driftSymmetricTops(SymmetricTopBatch& b, int n, double dt, bool track);
/// The baseline code path whatever the CPU (tests: both paths give the same bits).
void driftSymmetricTopsBaseline(SymmetricTopBatch& b, int n, double dt, bool track);

}  // namespace pelletdem::solver
