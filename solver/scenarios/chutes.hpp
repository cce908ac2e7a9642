#pragma once
/// Conveyor transfer chutes: parametric geometry (closed solids with outward normals, exportable
/// as STL), mass-flow insertion onto the feed belt, removal of pellets that leave, per-region
/// force statistics and steady-state detection.
#include <atomic>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "solver/walls/mesh.hpp"
#include "solver/pellet_models.hpp"
#include "solver/scenarios/chute_layout.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/scenarios/scenario_run.hpp"

namespace pelletdem::solver::scenarios {

/// One part of a transfer: its mesh, material role and surface motion.
struct ChutePart {
  std::string name;
  TriangleMesh mesh;
  bool belt = false;          ///< carries the belt material
  WallMotion motion;          ///< surface velocity for belts and the pulley
};

/// A 2D polyline (x, z) thickened by `thickness` to one side and extruded over y in [y0, y1]:
/// a closed prism with outward normals.
TriangleMesh thickProfile(const std::vector<Eigen::Vector2d>& polyline, double thickness, double y0,
                          double y1);
/// An axis-aligned closed box with outward normals.
TriangleMesh boxMesh(const Vec3& lo, const Vec3& hi);
/// A closed cylinder along y (pulley) with outward normals.
TriangleMesh cylinderAlongY(const Vec3& centre, double radius, double y0, double y1, int segments = 48);

/// With periodic sides, how far belts, pulley and chute reach past each side of the belt slice,
/// m: pellets are wrapped back into the slice only at a neighbour-list rebuild and stick out by
/// their own length (up to 2 bounding radii from the first sphere of a bonded pellet).
inline constexpr double kPeriodicMargin = 0.06;
/// Whether a chute type may run with periodic sides (it repeats across the belt).
bool chuteRepeatsAcrossBelt(ChuteType t);

/// The chute itself (without belts and pulley), as one closed mesh per part.
std::vector<ChutePart> chuteParts(const ChuteSpec& spec);
/// Everything of the transfer: belts, pulley, skirts and the chute.
std::vector<ChutePart> transferParts(const ChuteSpec& spec);
/// Merged chute mesh for STL export.
TriangleMesh chuteMesh(const ChuteSpec& spec);
/// The region whose pellets are "in the chute": between the belts and over the chute.
Region chuteRegion(const ChuteSpec& spec);
/// The chute type by name; throws SetupError listing the allowed names.
ChuteType chuteTypeFromName(const std::string& name);

/// The feeder's lattice over the feed belt: each batch fills 0.3 m of belt (interval = 0.3 m /
/// belt speed) with pellets lying flat (their axis horizontal, at a random azimuth and roll), on
/// a lattice of one bounding-sphere diameter along and across the belt and one pellet thickness
/// (`thickness`, m) plus 1 mm in height, layer by layer from the belt up (layerSize slots a
/// layer, z-major). Lying flat, a layer is a pellet's thickness, not its length: the stack of a
/// batch is half as tall as a cubic lattice's and its top pellets fall half as far.
struct FeederLattice {
  std::vector<Vec3> slots;  ///< m
  std::size_t layerSize = 0;
  double interval = 0;      ///< s between batches
};
FeederLattice feederLattice(const ChuteSpec& spec, double boundingRadius, double thickness);
/// A pellet model's thickness lying flat (twice the largest distance of a sphere's surface from
/// the pellet's axis, the model frame's z), m.
double lyingThickness(const PelletModel& model);
/// A pellet lying flat: its axis (the model frame's z) horizontal at a random azimuth, rolled
/// about it at random.
Quat lyingFlatOrientation(std::mt19937_64& rng);

/// How a rate stacks on the feed belt. A batch's pellets fill layers of the lattice; at a high
/// rate per metre of belt width the stack is tall (the lattice of lying pellets holds ~30 %
/// solid, the bed on the belt ~55 %), and its top pellets fall for a while, carried along at belt speed. They must
/// land, and settle over kFeedSettleLength, before the head pulley, or the stream leaves in
/// pulses, one per batch (every quantity of a run then oscillates at 1 / interval).
struct FeedInsertion {
  int layers = 0;               ///< lattice layers a batch needs
  double pelletsPerBatch = 0;   ///< mean
  double topHeight = 0;         ///< m, the top layer's centres above their resting height
  double landingTravel = 0;     ///< m along the belt while the top layer falls
  double minFeedLength = 0;     ///< m of feed belt this needs
};
inline constexpr double kFeedSettleLength = 0.1;  ///< m of belt between landing and the head
/// The chutes' Verlet skin in largest sphere radii (SimulationConfig::skinPerRadius): their
/// falling stream rebuilt the lists every ~40 steps at the default 0.5, a fifth of the run's
/// time. Measured within one run of the 0.8 s quick sloped slice on 2 threads, the skin switched
/// every 7 rebuilds (an A/A run read 1.01): 0.6 and 0.7 1.01-1.02x faster than 0.5; 0.9 1.15x
/// slower (every step scans more candidates), 2026-12. Local displacement bounds (the spread of
/// the displacements in regions of 2-8 cells) would have saved only ~10 % of the rebuilds: the
/// stream's impacts move neighbours apart as fast as the whole.
inline constexpr double kChuteSkinPerRadius = 0.6;
/// (density: the pellet material's, kg/m^3)
FeedInsertion feedInsertion(const ChuteSpec& spec, const PelletModel& model, double density);
/// Whether spec.chute.feed_length is too short for its rate and pellets (feedInsertion with the
/// pellet material's density): then what the field is told after its name, the least length and
/// why. The one check of it, at the API boundary and in runChute.
std::optional<std::string> feedLengthProblem(const ScenarioSpec& spec);

/// Whether a periodic slice (spec.chute.periodic_sides) is too narrow for its pellets: it must
/// hold two pellet lengths side by side across it, and three neighbour-grid cells (the solver's
/// least period: 3 x (the largest sphere's diameter + the chutes' skin)). Then what the field
/// belt_width is told after its name. The one check of it, at the API boundary and in runChute.
std::optional<std::string> sliceWidthProblem(const ScenarioSpec& spec);

/// Steady state of a series (documented rule): the first time t at which the means of `field`
/// (default: the domain's mean compressive force, the paper's statistic) over the windows
/// [t, t + w] and [t + w, t + 2w] (w = 0.25 s) differ by less than 5 % and stay so for every
/// later such pair; if none, the last 40 % of the series.
double detectSteadyStart(const std::vector<ForceSample>& samples, double window = 0.25,
                         double tolerance = 0.05,
                         double ForceSample::*field = &ForceSample::domainMeanNormalForce);

/// The chute's zones (PHYSICS.md section 8; docs/physics.md "Zones"): feed_belt, free_fall,
/// chute, landing, receiving_belt, from the parts of `parts` (transferParts) that a pellet's
/// contact network reaches and where it is.
ZoneRules chuteZones(const ChuteSpec& spec, const std::vector<ChutePart>& parts);
/// The chutes' zone names in zone order (/timeseries/zone_<name>_*, summary zone_<name>_*).
const std::vector<std::string>& chuteZoneNames();

ScenarioResult runChute(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel,
                        const std::string* resumeFrom = nullptr);

}  // namespace pelletdem::solver::scenarios
