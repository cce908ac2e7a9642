#pragma once
#include <cstdint>
/// The one place of validation and proto <-> solver conversion (ARCHITECTURE.md "Layers").
/// A scenario arrives as proto (gRPC) or as its canonical JSON (a file); it is validated field by
/// field (errors name the field path, e.g. `scenario.tumbling_can.rpm must be > 0, got -5`),
/// completed with the defaults of solver::scenarios::defaultScenario and converted to the
/// solver's ScenarioSpec. Also the proto forms of the solver's results and the comparison table.
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "pelletdem/v1/scenario.pb.h"
#include "pelletdem/v1/service.pb.h"
#include "server/store/results_store.hpp"
#include "server/store/run_state.hpp"
#include "solver/force_statistics.hpp"
#include "solver/scenarios/scenario.hpp"

namespace pelletdem::server::api {

namespace v1 = ::pelletdem::v1;

/// Bad user input: `field` is the path of the offending field ("scenario.tumbling_can.rpm");
/// what() is "<field> <message>". Mapped to INVALID_ARGUMENT at the API.
class ValidationError : public std::invalid_argument {
 public:
  ValidationError(const std::string& field, const std::string& message);
  [[nodiscard]] const std::string& field() const { return field_; }

 private:
  std::string field_;
};

/// A request refused by what it would cost (RESOURCE_EXHAUSTED at the API): a configured
/// limit of AdmissionLimits (pelletdemd --max-spheres ...). `field` names the field that drives
/// the cost; what() says the estimate and the limit.
class CostLimitError : public ValidationError {
 public:
  using ValidationError::ValidationError;
};

/// Limits of validation (documented in docs/service.md).
inline constexpr double kMaxSampleMass = 10.0;  ///< kg (about 3600 pellets of 2.74 g)
inline constexpr double kMaxDuration = 3600.0;  ///< s of simulated time
inline constexpr double kMaxSamples = 1e6;      ///< samples of a run, the default of --max-samples
inline constexpr double kMinTimeStep = 1e-8;    ///< s: 1/40 of the stiffest allowed material's Rayleigh time
inline constexpr int kMaxMaterials = 64;        ///< entries of scenario.materials
/// Bytes of a custom chute's STL file: 64 MiB, about 1.3 million binary triangles (the parser
/// holds the file and its mesh in memory; a chute of this study needs some thousands).
inline constexpr std::uintmax_t kMaxStlBytes = std::uintmax_t{64} << 20;
/// Cells a custom chute's triangles are tested against when they are binned at set-up (the sum
/// over triangles of the cells of each one's bounding box): a few seconds of set-up.
inline constexpr double kMaxWallBinTests = 1e8;

/// The server's limits of admission: what one run may hold and do (pelletdemd options, with
/// these defaults; pelletdemd sizes --max-run-memory to the machine). A scenario whose estimate
/// (CostEstimate) passes one is refused with CostLimitError naming the field that drives it.
struct AdmissionLimits {
  double maxSpheres = 4e6;          ///< spheres in the world at once (--max-spheres)
  double maxSamples = kMaxSamples;  ///< time-series samples of the run (--max-samples)
  double maxSteps = 1e9;            ///< time steps of the run (--max-steps)
  double maxRunMemory = 8.0 * (1ull << 30);  ///< bytes (--max-run-memory)
  std::size_t maxInteractions = 2080;  ///< entries of scenario.interactions (--max-interactions)
  double maxRunSeconds = 172800;    ///< s of wall time (--max-run-seconds; 0: none)
  /// Folder a custom chute's STL must lie in (--stl-dir); empty: any absolute path. Either way
  /// the file is opened without following symbolic links.
  std::string stlDir;
};

/// What a run will hold and do, estimated before it is queued (docs/service.md, admission).
struct CostEstimate {
  double pellets = 0;          ///< most pellets in the world at once
  double spheres = 0;          ///< most spheres in the world at once
  double samples = 0;          ///< time-series samples (chutes: every replicate's)
  double steps = 0;            ///< time steps
  double simulatedSeconds = 0; ///< s of simulated time in all phases
  double memoryBytes = 0;      ///< resident memory of the run (world, series, snapshots, walls)
  double wallBinTests = 0;     ///< cell tests of the set-up's wall binning (custom chutes)
};

/// Escapes what a client sent for a log line or an error message: control characters and
/// bytes >= 0x7f as \n, \t, \xNN, at most `max` characters of the input (then "...").
std::string printable(std::string_view text, std::size_t max = 80);
/// A message for one log line: control characters as \xNN (text already escaped by printable
/// stays as it is), at most `max` characters.
std::string logSafe(std::string_view text, std::size_t max = 2000);

/// Parses a scenario file's text (the proto's canonical JSON mapping; unknown fields refused).
/// Throws ValidationError with field "scenario".
v1::Scenario parseScenarioJson(const std::string& json);
/// Canonical JSON of a scenario (lowerCamelCase names), optionally indented.
std::string scenarioToJson(const v1::Scenario& scenario, bool pretty = false);

/// The kind chosen by `scenario.setup`; throws ValidationError if none is set.
solver::scenarios::ScenarioKind scenarioKind(const v1::Scenario& scenario);

/// A scenario ready to queue: the solver spec, the complete scenario (every default filled in)
/// and its JSON, and the labels of the run.
struct PreparedScenario {
  solver::scenarios::ScenarioSpec spec;  ///< a custom chute's STL bytes in spec.chute.customStlData
  CostEstimate cost;
  double maxRunSeconds = 0;  ///< the run's wall-time limit (scenario.max_run_seconds or the server's; 0: none)
  v1::Scenario complete;
  std::string json;         ///< canonical JSON of `complete`
  std::string kind;         ///< tumbling_can, ledge_test, lifting_can, bulk_density, chute
  std::string pelletModel;  ///< simple, ...
  std::string chuteType;    ///< for chutes, else ""
};

/// Validates every field (throws ValidationError naming it), fills the defaults, converts, and
/// estimates the cost (throws CostLimitError when it passes `limits`). Linear in the request's
/// size. A custom chute's STL is read (readStlFile) and checked here.
PreparedScenario prepareScenario(const v1::Scenario& scenario, const AdmissionLimits& limits = {});
/// Validation only (same checks as prepareScenario).
void validateScenario(const v1::Scenario& scenario, const AdmissionLimits& limits = {});
/// The cost of a validated spec (prepareScenario's estimate; throws nothing).
CostEstimate estimateCost(const solver::scenarios::ScenarioSpec& spec);

/// Reads a custom chute's STL for `field`: an absolute path (or, with `stlDir`, a path inside
/// that folder), every component opened without following symbolic links, a regular file of at
/// most kMaxStlBytes; with `stlDir` the opened file's real path is checked to lie inside it.
/// Throws ValidationError naming `field`; the messages say nothing of the file's content or size.
std::string readStlFile(const std::string& path, const std::string& stlDir, const std::string& field);

/// Sets mu_s, mu_r and/or e on every interaction of the pellet material (the defaults' pairs
/// and the scenario's own), adding entries to `scenario.interactions` as needed. No validation:
/// prepareScenario checks the values later.
void applyInteractionOverrides(v1::Scenario& scenario, std::optional<double> staticFriction,
                               std::optional<double> rollingFriction,
                               std::optional<double> restitution);

/// Resolves `scenario.friction_from` (a no-op without it): `scenarioJsonOf(id)` returns the
/// stored scenario JSON of that run if it exists and SUCCEEDED (throws ValidationError otherwise,
/// naming "scenario.friction_from"); its pellet-pellet mu_s and mu_r are applied as
/// applyInteractionOverrides does. Refused when the scenario sets a pellet friction itself.
void resolveFrictionReference(v1::Scenario& scenario,
                              const std::function<std::string(const std::string& runId)>& scenarioJsonOf);

/// What `scenario.fidelity` scales down for the scenario's kind, as one line
/// (solver::scenarios::fidelityDescription), naming the preset fields the scenario sets itself.
/// Empty without a fidelity.
std::string fidelityNote(const v1::Scenario& scenario);

// ---- results ----

v1::ForceSample toProto(const solver::ForceSample& sample);
v1::ForceSummary toProto(const solver::ForceSummary& summary);
/// RunState <-> the proto enum (server/store/run_state.hpp); UNSPECIFIED and values this build
/// does not know have no RunState (nullopt).
v1::RunState toProto(RunState state);
std::optional<RunState> fromProto(v1::RunState state);
/// A store name ("QUEUED" ..., also with the RUN_STATE_ prefix) -> the proto enum; unknown
/// names map to UNSPECIFIED.
v1::RunState runStateFromName(const std::string& name);
/// The proto enum -> its store name (runStateName); "UNSPECIFIED" for UNSPECIFIED, "" for a
/// value this build does not know.
std::string runStateName(v1::RunState state);

/// Simulated seconds of a complete scenario's measured phase (rotation, flow ...).
double measuredDuration(const v1::Scenario& complete);

/// Short label of a row's parameters, e.g. "mu_s=0.4 mu_r=0.04 e=0.02 duration=3s".
std::string parametersLabel(const v1::Scenario& complete);

/// The comparison table of `runs` (each must be SUCCEEDED with a summary; others are refused
/// with ValidationError naming "run_ids"). With `latestPerKey` the runs are first reduced to
/// the latest finished one of each (scenario kind, pellet model, chute type, parameters).
/// Rows are ordered by kind, pellet model (PHYSICS.md order) and chute type. ratio_to_can
/// divides by the reference row: the latest `simple` tumbling-can row, else the latest
/// tumbling-can row (none: ratio_to_can unset).
v1::GetComparisonTableResponse comparisonTable(const std::vector<StoredRun>& runs,
                                               bool latestPerKey);

}  // namespace pelletdem::server::api
