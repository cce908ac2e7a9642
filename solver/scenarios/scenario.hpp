#pragma once
#include <atomic>
/// Scenario specification in solver terms. The proto schema (proto/pelletdem/v1/scenario.proto)
/// maps one-to-one onto these structs (server/api does the mapping and the validation).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "solver/bonds/bonds.hpp"
#include "solver/force_statistics.hpp"
#include "solver/materials.hpp"

namespace pelletdem::solver::scenarios {

enum class ScenarioKind { TumblingCan, LedgeTest, LiftingCan, BulkDensity, Chute };
const char* scenarioKindName(ScenarioKind k);  ///< "tumbling_can", "ledge_test", ...

struct InteractionSpec {
  std::string materialA, materialB;
  Interaction interaction;
};

/// EN 15210-1 tumbling can (ARCHITECTURE.md, Scenarios).
struct TumblingCanSpec {
  double width = 0.300;         ///< m, the 300 x 300 faces (x and z)
  double height = 0.300;        ///< m
  double depth = 0.125;         ///< m, along the rotation axis (y)
  double baffleLength = 0.230;  ///< m, along the diagonal of the 300 x 300 face
  double baffleWidth = 0.050;   ///< m, along the axis from the front face
  double rpm = 50.0;            ///< rotations per minute
  std::string wallMaterial = "steel";
};

/// Ledge test (paper 2.2): open-top box, one wall a door hinged at its upper edge. The depth and
/// the door's opening speed are not in the paper: our documented choices.
struct LedgeTestSpec {
  double width = 0.22;        ///< m, in the flow direction (x); the acrylic viewing walls' width
  double depth = 0.12;        ///< m, across the flow (y): our choice, 10 pellet diameters
  double height = 0.26;       ///< m, inner height
  double doorHeight = 0.20;   ///< m, the door at x = +width/2, hinged at z = doorHeight
  double fillHeight = 0.145;  ///< m, the bed is struck off at this height before the door opens
  double doorSpeed = 6.0;     ///< rad/s, the door swings outwards up to 90 deg (in ~0.26 s)
  double flowTime = 2.5;      ///< s after the door starts to open
  std::string woodMaterial = "wood";        ///< back wall and door
  std::string acrylicMaterial = "acrylic";  ///< floor and the two viewing walls
};

/// Lifting can test (paper 2.2): a cylinder open at both ends on a base, filled, lifted.
struct LiftingCanSpec {
  double diameter = 0.26;     ///< m
  double height = 0.20;       ///< m
  double fillHeight = 0.145;  ///< m, struck off at this height before lifting
  double liftSpeed = 0.1;     ///< m/s, not in the paper: our choice (slow, steady hand lift)
  double liftHeight = 0.25;   ///< m, the can stops this far above the base
  double restTime = 1.0;      ///< s after the lift ends, for the pile to come to rest
  double baseSize = 0.9;      ///< m, square base plate; pellets that leave it are removed
  int directions = 5;         ///< slope measured in this many directions (paper: 5)
  std::string canMaterial = "steel";
  std::string baseMaterial = "steel";
};

/// Bulk density: pour into a container of known volume, strike off, weigh (EN ISO 17828's
/// 5 L cylinder by default).
struct BulkDensitySpec {
  double diameter = 0.167;    ///< m
  double height = 0.228;      ///< m (5.0 L)
  double overfill = 1.25;     ///< poured mass / (expected bulk density x volume)
  double expectedBulkDensity = 650;  ///< kg/m^3, only sizes the pour
  std::string containerMaterial = "steel";
};

/// Conveyor transfer chutes (paper 2.4): a feed belt over a head pulley, a chute, a receiving
/// belt. x is the flow direction, z up, the receiving belt's surface at z = 0, the pulley's top
/// at x = 0, z = dropHeight. Dimensions the paper does not give are documented choices.
enum class ChuteType { Rockbox, Sloped, Hood, HoodSpoon, Tralix, Custom };
const char* chuteTypeName(ChuteType t);  ///< "rockbox", "sloped", "hood", "hood_spoon", "tralix", "custom"

struct ChuteSpec {
  ChuteType type = ChuteType::Rockbox;
  double beltSpeed = 4.0;       ///< m/s, both belts
  double massFlowRate = 1044;   ///< t/h onto the simulated belt width
  double beltWidth = 1.2;       ///< m, the simulated width (a slice of a wider belt in `quick`)
  double dropHeight = 4.7;      ///< m between the belts (paper: 4.7; 11.2 for the Tralix)
  double feedLength = 2.0;      ///< m of feed belt before the head pulley
  double receivingLength = 5.0; ///< m of receiving belt
  double pulleyRadius = 0.4;    ///< m
  double duration = 5.0;        ///< s of simulated time
  double steadyStart = -1;      ///< s; < 0: detected (moving-mean rule)
  int replicates = 1;           ///< runs with seeds seed, seed+1, ...
  /// The belt width is a slice of an endless belt: periodic across the belt (y) instead of side
  /// walls; belts and chute are extended past both sides by kPeriodicMargin. Drop chutes only
  /// (rockbox, sloped, hood, hood_spoon): a helix or a custom STL does not repeat across the belt.
  bool periodicSides = false;
  std::string customStlPath;    ///< type Custom: a closed STL of the chute (m)
  /// type Custom: the STL's bytes, read by the caller (the server opens the file without
  /// following links); empty: the solver reads customStlPath itself
  std::string customStlData;
  std::string wallMaterial = "steel";
  std::string beltMaterial = "steel";  ///< paper Table 2 gives only steel walls
};

struct ScenarioSpec {
  ScenarioKind kind = ScenarioKind::TumblingCan;
  std::string name;
  std::string pelletModel = "simple";
  std::string pelletMaterial = "pellet";
  NormalLaw normalLaw = NormalLaw::HertzTsuji;  ///< every contact's normal law (PHYSICS.md section 2)
  double normalStiffness = 0;  ///< k_n of every contact under LinearSpringDashpot, N/m (0: unset)
  std::vector<Material> materials;          ///< default: pellet and steel (paper Table 2)
  std::vector<InteractionSpec> interactions;  ///< default: pellet-pellet, pellet-steel
  BondParams bond;
  double sampleMass = 0.5;          ///< kg of pellets filled by mass
  TumblingCanSpec tumblingCan;
  LedgeTestSpec ledgeTest;
  LiftingCanSpec liftingCan;
  BulkDensitySpec bulkDensity;
  ChuteSpec chute;
  double timeStep = 1.73e-5;        ///< s
  /// The scenario gave no time step: the tumbling can then takes the largest stable one where the
  /// pellet model's lightest body needs less than `timeStep` (runTumblingCan; a warning says so)
  bool timeStepDefaulted = false;
  double duration = 30.0;           ///< s of rotation (after the fill has settled)
  double outputInterval = 0.01;     ///< s
  double snapshotInterval = 0;      ///< s between particle snapshots of the measured phase; 0: none
  double settleTime = 0.8;          ///< s max of settling before the clock starts
  double steadyStart = -1;          ///< s from the start of rotation; < 0: one rotation
  std::uint64_t seed = 1;
  int threads = 1;
  /// Run-time only (not in the schema): a live thread count that overrides `threads` from the
  /// next step on (see SimulationConfig::threadBudget).
  const std::atomic<int>* threadBudget = nullptr;
  std::optional<Region> regionOfInterest;
};

/// The paper's defaults (Table 2) for a kind.
ScenarioSpec defaultScenario(ScenarioKind kind);

}  // namespace pelletdem::solver::scenarios
