#pragma once
/// The throughput benchmark cases that mirror the LIGGGHTS baseline (shared/bench/README.md and
/// shared/bench/liggghts/*): the same geometry, materials, contact model, time step, skin,
/// preparation and timed segment, so that sphere-steps per second compare like with like.
///
/// Common to all cases: spheres rho 1389 kg/m^3, E 1e8 Pa, nu 0.1; steel walls E 7e10 Pa, nu 0.3;
/// every pair restitution 0.1, static friction 0.4, rolling friction 0.04 (constant directional
/// torque); Hertz-Mindlin; gravity 9.81 m/s^2 in -z; dt 1.73e-5 s; Verlet skin 0.25 x diameter.
///  - drum-179 / drum-6000: closed box 0.3 (x) x 0.125 (y) x 0.3 (z) m centred at the origin, six
///    planar faces (12 triangles), no baffle. N spheres placed at rest without overlap in
///    x +-0.14, y +-0.055, z -0.14..0 (centres at least a radius inside), settled with the box
///    still, then the box rotates about +y through its centre at 50 rpm (period 1.2 s).
///    drum-179: 179 x 15.568 mm, timed 100,000 steps; drum-6000: 6000 x 6 mm, timed 20,000 steps;
///    preparation 20,000 steps.
///  - drum-pellets: the same box and rotation with 500 rigid 3-sphere pellets (the paper's simple
///    pellet: 12 mm spheres with centres 5 mm apart, 22 mm long; 1500 spheres) placed on a lattice
///    of 23 mm cells filling the box from the floor, random orientations, settled 34,700 steps
///    (0.6 s); timed 20,000 steps. Not a LIGGGHTS throughput case: it compares the contacts of
///    clumps with LIGGGHTS' multisphere (bench/liggghts-contacts.sh, which pours its 500).
///  - stream: open bin 0.6 x 0.3 x 1.0 m (floor z = 0, walls x = +-0.3, y = +-0.15), a 45 degree
///    plate from (x -0.25, z 0.75) down to (x 0.10, z 0.40) across the width; 12 mm spheres
///    poured at 20,000 per second: 666 every 1926 steps (the first at step 0), placed without
///    overlap in the box x -0.22..-0.02, y -0.13..0.13, z 0.88..0.98 moving 3 m/s downwards.
///    Preparation 57,804 steps (1.0 s), timed 20,000 steps with the pour running.
/// The solver does no I/O: this file only builds worlds and times steps.
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "solver/simulation.hpp"

namespace pelletdem::solver::bench {

enum class BenchCase { Drum179, Drum6000, Stream, DrumPellets };

/// "drum-179", "drum-6000", "stream", "drum-pellets".
const std::vector<std::string>& benchCaseNames();
const char* benchCaseName(BenchCase c);
/// Throws SetupError listing the names.
BenchCase parseBenchCase(const std::string& name);

/// The fixed parameters of a case (the LIGGGHTS inputs' values).
struct BenchCaseSpec {
  BenchCase which = BenchCase::Drum179;
  std::uint64_t prepSteps = 0;   ///< untimed preparation (settle or pour)
  std::uint64_t timedSteps = 0;  ///< the benchmark segment
  double diameter = 0;           ///< m
  double skin = 0;               ///< m, 0.25 x diameter (rounded as in run-baseline.sh)
  std::uint32_t spheres = 0;     ///< drums: the fill; stream: 0 (it grows)
  std::uint32_t pellets = 0;     ///< drum-pellets: the fill in pellets (0: spheres)
};
BenchCaseSpec benchCaseSpec(BenchCase c);

inline constexpr double kBenchTimeStep = 1.73e-5;            ///< s
/// Every pair's interaction (restitution, static and rolling friction): the LIGGGHTS inputs'.
inline constexpr Interaction kBenchInteraction{0.1, 0.4, 0.04};
inline constexpr double kBenchDrumPeriod = 1.2;              ///< s, 50 rpm
inline constexpr std::uint32_t kStreamBatch = 666;           ///< spheres per insertion
inline constexpr std::uint64_t kStreamInsertEvery = 1926;    ///< steps between insertions

/// Spheres the pour has inserted once `stepCount` steps have run (batches at steps
/// 0, 1926, 3852, ...; a batch at step k is in place before step k + 1 runs).
std::uint64_t streamSpheresInsertedBy(std::uint64_t stepCount);

/// Builds a case's world in its starting state (drums: the fill at rest, box still; stream:
/// the empty bin with the first batch in place and the pour attached as a step hook).
std::unique_ptr<Simulation> makeBenchWorld(BenchCase c, int threads);

/// Ends the preparation: drums start rotating at 50 rpm from now; the stream keeps pouring.
void startBenchSegment(BenchCase c, Simulation& sim);

struct BenchOptions {
  int threads = 1;
  std::optional<std::uint64_t> prepSteps;   ///< override (quick checks only)
  std::optional<std::uint64_t> timedSteps;  ///< override (quick checks only)
};

struct BenchResult {
  std::string caseName;
  double spheres = 0;             ///< mean sphere count over the timed steps
  std::uint64_t steps = 0;        ///< timed steps
  int threads = 1;
  double seconds = 0;             ///< wall-clock time of the timed steps
  double sphereStepsPerSecond = 0;
  std::uint64_t prepSteps = 0;
  double prepSeconds = 0;
  std::uint32_t spheresAtStart = 0, spheresAtEnd = 0;
  std::uint64_t neighborRebuilds = 0;  ///< during the timed steps
};

/// Builds the world, runs the untimed preparation, then times the benchmark segment (wall
/// clock, steady_clock). `progress` (optional) is told the phase ("prep" / "timed") and the
/// fraction done, about every 1 % of each phase.
BenchResult runBench(BenchCase c, const BenchOptions& options,
                     const std::function<void(const char*, double)>& progress = {});

// ---- scaling: cost per step against the sphere count ----

/// Two worlds of N spheres (6 mm, the drum-6000 materials and time step), built on a lattice so
/// that any N up to millions is set up in O(N): the box is the drum-6000 box (0.3 x 0.125 x
/// 0.3 m) scaled by (N / 6000)^(1/3) in every direction.
///  - dense: a simple cubic lattice of spacing 0.9995 d (3 um overlaps) filling the box from
///    the floor up, under gravity: every sphere touches its 6 lattice neighbours (a random dense
///    packing has about 6 too: 3 pair contacts per sphere), rare rebuilds;
///  - flowing: spacing 1.5 d over the whole box, random velocities of up to 1 m/s in each
///    direction and no gravity (a granular gas: few contacts, frequent neighbour rebuilds).
enum class ScalingCase { Dense, Flowing };
const char* scalingCaseName(ScalingCase c);  ///< "scale-dense", "scale-flow"

struct ScalingResult {
  std::string caseName;
  std::uint32_t spheres = 0;
  std::uint64_t steps = 0;  ///< timed
  int threads = 1;
  double seconds = 0;
  double secondsPerStep = 0;
  double nanosecondsPerSphereStep = 0;
  double contactsPerSphere = 0;  ///< active sphere-sphere contacts at the end / spheres
  std::uint64_t neighborRebuilds = 0;
};

/// Builds the N-sphere world, runs `prepSteps` untimed steps, then times `steps` steps.
/// Throws SetupError for N < 100 or N > 20,000,000.
ScalingResult runScaling(ScalingCase c, std::uint32_t spheres, int threads, std::uint64_t prepSteps,
                         std::uint64_t steps);

}  // namespace pelletdem::solver::bench
