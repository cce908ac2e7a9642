#pragma once
/// Sphere-sphere and sphere-wall Hertz-Mindlin contacts evaluated a batch at a time, across
/// contacts (SIMD lanes).
///
/// The same contact law as HertzMindlin::evaluate + HertzMindlin::rollingTorqueCapped and the
/// same arms and torques as a pair contact needs them (PHYSICS.md sections 2 and 3), written lane
/// by lane in structure-of-arrays form with every branch a select, so that the compiler evaluates
/// four contacts in one AVX2 instruction stream (or two with SSE2). Every lane performs the scalar
/// kernel's operations in the scalar kernel's order, without fused multiply-adds, so its results
/// are the scalar kernel's to the bit (tests/solver: PairContactBatch.MatchesTheScalarKernelBitForBit).
/// The caller gathers the inputs (its pair list, positions, velocities) and scatters the outputs
/// in its own order: the sums are then the same for any batch size.
#include <cstdint>

#include "solver/materials.hpp"

namespace pelletdem::solver {

struct PairContactBatch {
  static constexpr int kLanes = 16;  // ~5 KB (16 measured ~3 % faster than 32 or 64 on drum-6000)
  // inputs, one entry per contact (lane)
  alignas(64) double dx[kLanes], dy[kLanes], dz[kLanes];  ///< x_i - x_j (j's nearest image), m
  alignas(64) double dist2[kLanes];                       ///< |d|^2 < (r_i + r_j)^2, m^2
  alignas(64) double ri[kLanes], rj[kLanes];              ///< radii, m
  alignas(64) double vix[kLanes], viy[kLanes], viz[kLanes];  ///< sphere velocities, m/s
  alignas(64) double vjx[kLanes], vjy[kLanes], vjz[kLanes];
  alignas(64) double wix[kLanes], wiy[kLanes], wiz[kLanes];  ///< body angular velocities, rad/s
  alignas(64) double wjx[kLanes], wjy[kLanes], wjz[kLanes];
  alignas(64) double sx[kLanes], sy[kLanes], sz[kLanes];  ///< tangential spring (history), m: in and out
  alignas(64) double effRadius[kLanes], effMass[kLanes], rollCapRate[kLanes];  ///< R* m, m* kg, kg m^2/s
  // the pair's ContactParams
  alignas(64) double normalStiffness[kLanes], normalDamping[kLanes], tangentialStiffness[kLanes], tangentialDamping[kLanes];
  alignas(64) double staticFriction[kLanes], rollingFriction[kLanes], normalFloor[kLanes];
  // outputs
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes];     ///< force on i (j gets -f), N
  alignas(64) double ftx[kLanes], fty[kLanes], ftz[kLanes];  ///< its tangential part, N
  alignas(64) double tix[kLanes], tiy[kLanes], tiz[kLanes];  ///< torque on i about its centre, N m
  alignas(64) double tjx[kLanes], tjy[kLanes], tjz[kLanes];  ///< torque on j about its centre, N m
  alignas(64) double fn[kLanes];   ///< |Fn|, N
  alignas(64) double ft2[kLanes];  ///< |Ft|^2, N^2
};

/// Evaluates lanes [0, n) of `b` (n <= kLanes) with the history advancing over `historyDt` s
/// (0: the set-up evaluation, history stays). Pre: each lane's spheres overlap.
using PairContactKernel = void (*)(PairContactBatch& b, int n, double historyDt);
/// The pair kernel of `law` on this CPU, chosen once per pass (contact/contact_laws.hpp): the
/// AVX-512 path (8 lanes at a time) or the AVX2 one (4) where the CPU has them, else the build's
/// baseline (x86-64: SSE2, 2 lanes); `baseline`: the baseline whatever the CPU (tests: every
/// path gives the same bits).
PairContactKernel pairContactKernel(NormalLaw law, bool baseline = false);
/// pairContactKernel(HertzTsuji) and its baseline, called once.
void evaluatePairContacts(PairContactBatch& b, int n, double historyDt);
void evaluatePairContactsBaseline(PairContactBatch& b, int n, double historyDt);
/// Whether evaluatePairContacts takes the AVX2 path on this CPU.
bool pairContactsUseAvx2();
/// Whether the batched kernels (contacts, walls, the symmetric tops' drift) take the AVX-512
/// path on this CPU (8 lanes; like the AVX2 path, no fused multiply-adds: the same bits).
bool batchKernelsUseAvx512();

/// The material pair's parameters into lane `l` of either batch.
template <class Batch>
inline void putContactParams(Batch& b, int l, const ContactParams& p) {
  b.normalStiffness[l] = p.normalStiffness;
  b.normalDamping[l] = p.normalDamping;
  b.tangentialStiffness[l] = p.tangentialStiffness;
  b.tangentialDamping[l] = p.tangentialDamping;
  b.staticFriction[l] = p.staticFriction;
  b.rollingFriction[l] = p.rollingFriction;
  b.normalFloor[l] = p.normalFloor;
}

/// Sphere-wall contacts, a batch at a time: HertzMindlin::evaluate, the force on the sphere
/// (fn n + Ft), its moment about the centre and HertzMindlin::rollingTorque against the wall,
/// lane by lane as the scalar code evaluates one contact (Simulation::wallForces works out the
/// geometry, the contact's side and history, and the relative velocity; tests/solver:
/// WallContactBatch.MatchesTheScalarKernelBitForBit).
struct WallContactBatch {
  static constexpr int kLanes = 16;
  alignas(64) double nx[kLanes], ny[kLanes], nz[kLanes];     ///< unit normal wall -> sphere
  alignas(64) double overlap[kLanes];                        ///< > 0, m
  alignas(64) double rvx[kLanes], rvy[kLanes], rvz[kLanes];  ///< sphere's contact point minus the wall's, m/s
  alignas(64) double rox[kLanes], roy[kLanes], roz[kLanes];  ///< body's angular velocity minus the wall's, rad/s
  alignas(64) double lx[kLanes], ly[kLanes], lz[kLanes];     ///< contact point minus the sphere's centre, m
  alignas(64) double sx[kLanes], sy[kLanes], sz[kLanes];     ///< tangential spring (history), m: in and out
  alignas(64) double effRadius[kLanes], effMass[kLanes];     ///< the sphere's radius (m) and body mass (kg)
  alignas(64) double rollInertia[kLanes];                    ///< inertia resisting rolling, kg m^2
  alignas(64) double normalStiffness[kLanes], normalDamping[kLanes], tangentialStiffness[kLanes], tangentialDamping[kLanes];
  alignas(64) double staticFriction[kLanes], rollingFriction[kLanes], normalFloor[kLanes];
  // outputs
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes];     ///< force on the sphere, N
  alignas(64) double tx[kLanes], ty[kLanes], tz[kLanes];     ///< its moment (l x f) about the centre, N m
  alignas(64) double rx[kLanes], ry[kLanes], rz[kLanes];     ///< rolling-friction torque, N m
  alignas(64) double fn[kLanes];                             ///< |Fn|, N
  alignas(64) double ft[kLanes];                             ///< |Ft|, N
  std::uint32_t slot[kLanes];                                ///< the caller's, untouched
};

/// Evaluates lanes [0, n) of `b` with the history advancing over `historyDt` s (0: the set-up
/// evaluation) and the rolling torque capped for a time step of `timeStep` s. Pre: each lane
/// overlaps. AVX2 where the CPU has it, as evaluatePairContacts.
using WallContactKernel = void (*)(WallContactBatch& b, int n, double historyDt, double timeStep);
/// The wall kernel of `law`, as pairContactKernel.
WallContactKernel wallContactKernel(NormalLaw law, bool baseline = false);
void evaluateWallContacts(WallContactBatch& b, int n, double historyDt, double timeStep);
void evaluateWallContactsBaseline(WallContactBatch& b, int n, double historyDt, double timeStep);

}  // namespace pelletdem::solver
