#pragma once
/// Sphere-sphere Hertz-Mindlin contacts evaluated a batch at a time, across contacts (SIMD lanes).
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
  alignas(64) double youngs[kLanes], normalDamping[kLanes], shear[kLanes], tangentialDamping[kLanes];
  alignas(64) double staticFriction[kLanes], rollingFriction[kLanes];
  // outputs
  alignas(64) double fx[kLanes], fy[kLanes], fz[kLanes];     ///< force on i (j gets -f), N
  alignas(64) double tix[kLanes], tiy[kLanes], tiz[kLanes];  ///< torque on i about its centre, N m
  alignas(64) double tjx[kLanes], tjy[kLanes], tjz[kLanes];  ///< torque on j about its centre, N m
  alignas(64) double fn[kLanes];   ///< |Fn| >= 0, N
  alignas(64) double ft2[kLanes];  ///< |Ft|^2, N^2
};

/// Evaluates lanes [0, n) of `b` (n <= kLanes) with the history advancing over `historyDt` s
/// (0: the set-up evaluation, history stays). Pre: each lane's spheres overlap.
/// Where the CPU has AVX2 (chosen once, at the first call) it runs 4 lanes at a time, else the
/// build's baseline (x86-64: SSE2, 2 lanes).
void evaluatePairContacts(PairContactBatch& b, int n, double historyDt);
/// The baseline code path whatever the CPU (tests: both paths give the same bits).
void evaluatePairContactsBaseline(PairContactBatch& b, int n, double historyDt);
/// Whether evaluatePairContacts takes the AVX2 path on this CPU.
bool pairContactsUseAvx2();

}  // namespace pelletdem::solver
