// server/api: the one place of validation. Every bad request is refused with a ValidationError
// naming its field path (the service maps it to INVALID_ARGUMENT); good ones are completed with
// the solver's defaults and converted to the spec.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "server/api/scenario_api.hpp"
#include "solver/walls/mesh.hpp"
#include "solver/scenarios/chutes.hpp"
#include "solver/scenarios/fidelity.hpp"

using namespace pelletdem;
using server::api::ValidationError;
namespace api = server::api;
namespace sc = solver::scenarios;

namespace {

struct BadCase {
  const char* name;
  const char* json;
  const char* field;    ///< ValidationError::field()
  const char* message;  ///< a substring of what()
};

const BadCase kBad[] = {
    {"NegativeRpm", R"({"tumblingCan": {"rpm": -5}})", "scenario.tumbling_can.rpm",
     "scenario.tumbling_can.rpm must be > 0, got -5"},
    {"RpmTooHigh", R"({"tumblingCan": {"rpm": 700}})", "scenario.tumbling_can.rpm", "must be <= 600, got 700"},
    {"NegativeBondRadius", R"({"bond": {"radius": -0.001}, "tumblingCan": {}})", "scenario.bond.radius",
     "must be > 0, got -0.001"},
    {"NegativeCanWidth", R"({"tumblingCan": {"width": -0.3}})", "scenario.tumbling_can.width", "must be > 0.05"},
    {"ZeroTimeStep", R"({"timeStep": 0, "tumblingCan": {}})", "scenario.time_step", "must be >= 1e-08, got 0"},
    {"SubnormalTimeStep", R"({"timeStep": 1e-320, "tumblingCan": {}})", "scenario.time_step",
     "must be >= 1e-08, got 1e-320"},
    {"SubnormalSettleTime", R"({"settleTime": 1e-320, "tumblingCan": {}})", "scenario.settle_time",
     "must be 0 or a normal number (at least 2.2250738585072014e-308 in magnitude), got 1e-320"},
    {"HugeTimeStep", R"({"timeStep": 0.01, "tumblingCan": {}})", "scenario.time_step", "must be < 0.001"},
    {"UnknownPelletModel", R"({"pelletModel": "cube", "tumblingCan": {}})", "scenario.pellet_model",
     "must be one of simple, simple_bonded, advanced"},
    {"FrictionAboveTen", R"({"interactions": [{"materialA": "pellet", "materialB": "pellet",
       "staticFriction": 12}], "tumblingCan": {}})",
     "scenario.interactions[0].static_friction", "must be <= 10, got 12"},
    {"NegativeRollingFriction", R"({"interactions": [{"materialA": "pellet", "materialB": "steel",
       "rollingFriction": -0.1}], "tumblingCan": {}})",
     "scenario.interactions[0].rolling_friction", "must be >= 0, got -0.1"},
    {"ZeroRestitution", R"({"interactions": [{"materialA": "pellet", "materialB": "steel",
       "restitution": 0}], "tumblingCan": {}})",
     "scenario.interactions[0].restitution", "must be > 0, got 0"},
    {"MissingCan", R"({"duration": 1})", "scenario", "must set one of tumbling_can, ledge_test"},
    {"MalformedJson", R"({"tumblingCan": )", "scenario", "is not valid JSON"},
    {"NotAnObject", R"([1, 2])", "scenario", "is not valid"},
    {"UnknownField", R"({"tumblingCan": {"rpmx": 5}})", "scenario.tumbling_can.rpmx",
     "is not a field of the scenario schema"},
    {"UnknownTopLevelField", R"({"foo": 1, "tumblingCan": {}})", "scenario.foo", "is not a field"},
    {"WrongType", R"({"tumblingCan": {"rpm": "fast"}})", "scenario.tumbling_can.rpm", "has an invalid value"},
    {"NegativeSeed", R"({"seed": -1, "tumblingCan": {}})", "scenario.seed", "has an invalid value"},
    {"FrictionFromNotARunId", R"({"frictionFrom": "../etc", "tumblingCan": {}})", "scenario.friction_from",
     "must be a run id"},
    {"TwoKinds", R"({"tumblingCan": {}, "chute": {"type": "rockbox"}})", "scenario", "already set"},
    {"BillionPelletSample", R"({"sampleMass": 2.74e6, "tumblingCan": {}})", "scenario.sample_mass",
     "must be <= 10, got 2740000"},
    {"ZeroSampleMass", R"({"sampleMass": 0, "tumblingCan": {}})", "scenario.sample_mass", "must be > 0"},
    {"NotFinite", R"({"tumblingCan": {"rpm": "NaN"}})", "scenario.tumbling_can.rpm", "must be a finite number"},
    {"PoissonHalf", R"({"materials": [{"name": "pellet", "poissonRatio": 0.5}], "tumblingCan": {}})",
     "scenario.materials[0].poisson_ratio", "must be < 0.5, got 0.5"},
    {"NegativeDensity", R"({"materials": [{"name": "pellet", "density": -1389}], "tumblingCan": {}})",
     "scenario.materials[0].density", "must be >= 1, got -1389"},
    {"NewMaterialIncomplete", R"({"materials": [{"name": "oak", "youngsModulus": 1e10,
       "poissonRatio": 0.3}], "tumblingCan": {}})",
     "scenario.materials[0].density", "is required for the new material 'oak'"},
    {"BadMaterialName", R"({"materials": [{"name": "../x", "density": 1}], "tumblingCan": {}})",
     "scenario.materials[0].name", "must be 1-64 characters"},
    {"DuplicateMaterial", R"({"materials": [{"name": "pellet"}, {"name": "pellet"}], "tumblingCan": {}})",
     "scenario.materials[1].name", "repeats material 'pellet'"},
    {"UnknownInteractionMaterial", R"({"interactions": [{"materialA": "pellet", "materialB": "glass"}],
       "tumblingCan": {}})",
     "scenario.interactions[0].material_b", "must name a material (pellet, steel), got 'glass'"},
    {"DuplicateInteraction", R"({"interactions": [{"materialA": "pellet", "materialB": "steel"},
       {"materialA": "steel", "materialB": "pellet"}], "tumblingCan": {}})",
     "scenario.interactions[1]", "repeats the pair steel-pellet"},
    {"UnknownWallMaterial", R"({"tumblingCan": {"wallMaterial": "glass"}})",
     "scenario.tumbling_can.wall_material", "must name a material"},
    {"WallWithoutInteraction", R"({"materials": [{"name": "glass", "density": 2500,
       "youngsModulus": 6e10, "poissonRatio": 0.22}], "tumblingCan": {"wallMaterial": "glass"}})",
     "scenario.interactions", "has no pellet-glass pair"},
    {"UnknownPelletMaterial", R"({"pelletMaterial": "glass", "tumblingCan": {}})",
     "scenario.pellet_material", "must name a material"},
    {"BaffleWiderThanCan", R"({"tumblingCan": {"depth": 0.1, "baffleWidth": 0.2}})",
     "scenario.tumbling_can.baffle_width", "must be < depth (0.1), got 0.2"},
    {"OutputIntervalBelowTimeStep", R"({"outputInterval": 1e-6, "tumblingCan": {}})",
     "scenario.output_interval", "must be >= time_step"},
    {"OutputIntervalAboveDuration", R"({"duration": 0.1, "outputInterval": 0.5, "tumblingCan": {}})",
     "scenario.output_interval", "must be <= duration (0.1), got 0.5"},
    {"DurationTooLong", R"({"duration": 1e5, "tumblingCan": {}})", "scenario.duration", "must be <= 3600"},
    {"NegativeDuration", R"({"duration": -1, "tumblingCan": {}})", "scenario.duration", "must be > 0, got -1"},
    {"SteadyStartAfterEnd", R"({"duration": 2, "steadyStart": 3, "tumblingCan": {}})",
     "scenario.steady_start", "must be < 2, got 3"},
    {"NegativeSettleTime", R"({"settleTime": -0.1, "tumblingCan": {}})", "scenario.settle_time",
     "must be >= 0, got -0.1"},
    {"TooManyThreads", R"({"threads": 1000, "tumblingCan": {}})", "scenario.threads", "must be <= 256"},
    {"EmptyRegion", R"({"regionOfInterest": {"min": {"x": 0.1}, "max": {"x": 0.0}}, "tumblingCan": {}})",
     "scenario.region_of_interest.max.x", "must be > 0.1, got 0"},
    {"RegionWithoutMax", R"({"regionOfInterest": {"min": {}}, "tumblingCan": {}})",
     "scenario.region_of_interest.max", "is required"},
    {"UnknownChuteType", R"({"chute": {"type": "funnel"}})", "scenario.chute.type",
     "must be one of rockbox, sloped, hood, hood_spoon, tralix, custom"},
    {"CustomChuteWithoutStl", R"({"chute": {"type": "custom"}})", "scenario.chute.custom_stl_path",
     "must be the absolute path of an .stl file"},
    {"CustomChuteMissingStl", R"({"chute": {"type": "custom", "customStlPath": "/nonexistent/c.stl"}})",
     "scenario.chute.custom_stl_path", "names no regular file the server can read without following a symbolic link"},
    {"CustomChuteRelativeStl", R"({"chute": {"type": "custom", "customStlPath": "c.stl"}})",
     "scenario.chute.custom_stl_path", "must be the absolute path of an .stl file, got 'c.stl'"},
    {"CustomChuteDotDot", R"({"chute": {"type": "custom", "customStlPath": "/tmp/../etc/c.stl"}})",
     "scenario.chute.custom_stl_path", "must not contain '..'"},
    {"ChuteReplicates", R"({"chute": {"type": "sloped", "replicates": 11}})", "scenario.chute.replicates",
     "must be <= 10, got 11"},
    {"MissingChuteType", R"({"chute": {}})", "scenario.chute.type", "got ''"},
    {"PeriodicTralix", R"({"chute": {"type": "tralix", "periodicSides": true}})", "scenario.chute.periodic_sides",
     "must be false for type tralix: only rockbox, sloped, hood and hood_spoon repeat across the belt"},
    {"NegativeBeltSpeed", R"({"chute": {"type": "rockbox", "beltSpeed": -4}})", "scenario.chute.belt_speed",
     "must be >= 0.1, got -4"},
    {"TinyMassFlowRate", R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": 0.01}})",
     "scenario.chute.mass_flow_rate", "must be >= 0.1"},
    {"SubnormalMassFlowRate", R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": 1e-320}})",
     "scenario.chute.mass_flow_rate", "must be 0 or a normal number (at least 2.2250738585072014e-308 in magnitude), got 1e-320"},
    {"FeedBeltTooShortForTheRate",
     R"({"fidelity": "quick", "chute": {"type": "hood", "beltWidth": 0.1, "massFlowRate": 87, "feedLength": 1}})",
     "scenario.chute.feed_length", " m for mass_flow_rate 87 t/h over belt_width 0.1 m at belt_speed 4 m/s (got 1)"},
    {"UnknownNormalLaw", R"({"normalLaw": "linear", "tumblingCan": {}})", "scenario.normal_law",
     "must be one of hertz_tsuji, hertz_tsuji_clamped, linear_spring_dashpot; got 'linear'"},
    {"LinearLawWithoutStiffness", R"({"normalLaw": "linear_spring_dashpot", "tumblingCan": {}})",
     "scenario.normal_stiffness", "is required with normal_law linear_spring_dashpot"},
    {"LinearLawNegativeStiffness", R"({"normalLaw": "linear_spring_dashpot", "normalStiffness": -1, "tumblingCan": {}})",
     "scenario.normal_stiffness", "must be > 0, got -1"},
    {"StiffnessWithoutTheLinearLaw", R"({"normalStiffness": 1e5, "tumblingCan": {}})", "scenario.normal_stiffness",
     "applies to normal_law linear_spring_dashpot only"},
    {"RestitutionAboveOne",
     R"({"interactions": [{"materialA": "pellet", "materialB": "steel", "restitution": 1.5}], "tumblingCan": {}})",
     "scenario.interactions[0].restitution", "must be <= 1"},
    {"RestitutionZero",
     R"({"interactions": [{"materialA": "pellet", "materialB": "pellet", "restitution": 0}], "tumblingCan": {}})",
     "scenario.interactions[0].restitution", "must be > 0"},
    {"SliceTooNarrowForThePellets",
     R"({"fidelity": "quick", "pelletModel": "distribution", "chute": {"type": "hood", "beltWidth": 0.05, "massFlowRate": 40}})",
     "scenario.chute.belt_width", "must be >= 0.06 m with periodic_sides for pellet_model distribution (got 0.05)"},
    {"LedgeFillAboveDoor", R"({"ledgeTest": {"doorHeight": 0.2, "fillHeight": 0.25}})",
     "scenario.ledge_test.fill_height", "must be < 0.2, got 0.25"},
    {"LiftingCanNoDirections", R"({"liftingCan": {"directions": 0}})", "scenario.lifting_can.directions",
     "must be >= 1, got 0"},
    {"BulkDensityUnderfill", R"({"bulkDensity": {"overfill": 0.5}})", "scenario.bulk_density.overfill",
     "must be >= 1, got 0.5"},
    // ranges of the solver's own set-up checks: once accepted here, failed at set-up
    {"BulkDensityOverfillAboveTheSolvers", R"({"bulkDensity": {"overfill": 4}})", "scenario.bulk_density.overfill",
     "must be <= 3, got 4"},
    {"BulkDensityExpectedDensityTooLow", R"({"bulkDensity": {"expectedBulkDensity": 20}})",
     "scenario.bulk_density.expected_bulk_density", "must be > 50, got 20"},
    {"BulkDensityTinyContainer", R"({"bulkDensity": {"diameter": 0.04}})", "scenario.bulk_density.diameter",
     "must be > 0.05, got 0.04"},
    {"LiftingCanLiftBelowTheFill", R"({"liftingCan": {"fillHeight": 0.145, "liftHeight": 0.1}})",
     "scenario.lifting_can.lift_height", "must be >= fill_height + 0.01 m (0.155), got 0.1"},
    {"LiftingCanShallowFill", R"({"liftingCan": {"fillHeight": 0.01}})", "scenario.lifting_can.fill_height",
     "must be > 0.02, got 0.01"},
    {"LedgeNarrowBox", R"({"ledgeTest": {"depth": 0.02}})", "scenario.ledge_test.depth", "must be > 0.03, got 0.02"},
    {"SampleSmallerThanAPellet", R"({"sampleMass": 1e-30, "tumblingCan": {}})", "scenario.sample_mass",
     "kg (one simple pellet), got 1e-30"},
    {"SampleDoesNotFitTheCan", R"({"sampleMass": 10, "tumblingCan": {"width": 0.2, "height": 0.2, "depth": 0.1, "baffleLength": 0}})",
     "scenario.sample_mass", "pellets, which do not fit the tumbling can (room for"},
    {"MaxRunSecondsAboveTheServers", R"({"maxRunSeconds": 1e9, "tumblingCan": {}})", "scenario.max_run_seconds",
     "must be <= 172800 (the server's --max-run-seconds), got 1000000000"},
    {"ControlCharactersAreEscaped", R"({"pelletModel": "a\nFORGED", "tumblingCan": {}})", "scenario.pellet_model",
     "got 'a\\nFORGED'"},
    {"UnknownFidelity", R"({"fidelity": "fast", "tumblingCan": {}})", "scenario.fidelity",
     "must be quick or paper, got 'fast'"},
    {"LongName", nullptr, "scenario.name", "must be at most 128 characters"},
};

class BadScenario : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadScenario, IsRefusedWithItsFieldPath) {
  const BadCase& c = GetParam();
  const std::string json =
      c.json ? c.json : R"({"name": ")" + std::string(200, 'n') + R"(", "tumblingCan": {}})";
  try {
    api::prepareScenario(api::parseScenarioJson(json));
    FAIL() << "accepted: " << json;
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), c.field) << e.what();
    EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos)
        << "message: " << e.what() << "\nexpected to contain: " << c.message;
    EXPECT_EQ(std::string(e.what()).rfind(c.field, 0), 0u) << "what() starts with the field";
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "one line";
  }
}

INSTANTIATE_TEST_SUITE_P(Table, BadScenario, ::testing::ValuesIn(kBad),
                         [](const auto& info) { return std::string(info.param.name); });

// Limits: a custom chute's STL over 64 MiB is refused at validation, with the field and
// the limit named, before anything reads it (a sparse file: no 64 MiB written).
TEST(PrepareScenario, OversizedStlIsRefused) {
  const std::filesystem::path stl =
      std::filesystem::temp_directory_path() / ("pelletdem-big-" + std::to_string(::getpid()) + ".stl");
  { std::ofstream(stl) << "solid x\n"; }
  std::filesystem::resize_file(stl, api::kMaxStlBytes + 1);
  try {
    api::prepareScenario(api::parseScenarioJson(R"({"chute": {"type": "custom", "customStlPath": ")" +
                                                stl.string() + R"("}})"));
    ADD_FAILURE() << "accepted";
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "scenario.chute.custom_stl_path");
    EXPECT_NE(std::string(e.what()).find("names a file larger than the 64 MiB allowed"), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find("67108865"), std::string::npos) << "the size is not told: " << e.what();
  }
  std::filesystem::remove(stl);
}

TEST(PrepareScenario, FillsTheSolverDefaults) {
  const auto p = api::prepareScenario(api::parseScenarioJson(R"({"tumblingCan": {}})"));
  const sc::ScenarioSpec d = sc::defaultScenario(sc::ScenarioKind::TumblingCan);
  EXPECT_EQ(p.kind, "tumbling_can");
  EXPECT_EQ(p.pelletModel, d.pelletModel);
  EXPECT_EQ(p.spec.kind, sc::ScenarioKind::TumblingCan);
  EXPECT_EQ(p.spec.timeStep, d.timeStep);
  EXPECT_EQ(p.spec.duration, d.duration);
  EXPECT_EQ(p.spec.sampleMass, d.sampleMass);
  EXPECT_EQ(p.spec.tumblingCan.rpm, d.tumblingCan.rpm);
  EXPECT_EQ(p.spec.materials.size(), d.materials.size());
  EXPECT_EQ(p.spec.interactions.size(), d.interactions.size());
  EXPECT_EQ(p.spec.bond.radius, d.bond.radius);
  EXPECT_FALSE(p.spec.regionOfInterest.has_value());
  // the complete scenario carries every default, and round-trips to the same spec
  EXPECT_TRUE(p.complete.has_time_step());
  EXPECT_TRUE(p.complete.tumbling_can().has_rpm());
  const auto again = api::prepareScenario(api::parseScenarioJson(p.json));
  EXPECT_EQ(again.json, p.json);
}

// A valid linear spring-dashpot scenario passes the boundary with its stiffness, and its complete
// scenario carries both and round-trips.
TEST(PrepareScenario, AcceptsTheLinearLawWithItsStiffness) {
  const auto p = api::prepareScenario(
      api::parseScenarioJson(R"({"normalLaw": "linear_spring_dashpot", "normalStiffness": 2e5, "tumblingCan": {}})"));
  EXPECT_EQ(p.spec.normalLaw, pelletdem::solver::NormalLaw::LinearSpringDashpot);
  EXPECT_EQ(p.spec.normalStiffness, 2e5);
  EXPECT_EQ(p.complete.normal_law(), "linear_spring_dashpot");
  EXPECT_EQ(p.complete.normal_stiffness(), 2e5);
  const auto again = api::prepareScenario(api::parseScenarioJson(p.json));
  EXPECT_EQ(again.json, p.json);
}

TEST(PrepareScenario, TakesTheFieldsGiven) {
  const auto p = api::prepareScenario(api::parseScenarioJson(R"({
      "pellet_model": "advanced_bonded", "duration": 3, "seed": "42", "threads": 2,
      "materials": [{"name": "pellet", "density": 1200}],
      "interactions": [{"materialA": "steel", "materialB": "pellet", "staticFriction": 0.3}],
      "regionOfInterest": {"min": {"x": -1, "y": -1, "z": -1}, "max": {"x": 1, "y": 1, "z": 0}},
      "tumblingCan": {"rpm": 40, "baffleLength": 0}})"));
  EXPECT_EQ(p.spec.pelletModel, "advanced_bonded");
  EXPECT_EQ(p.spec.duration, 3);
  EXPECT_EQ(p.spec.seed, 42u);
  EXPECT_EQ(p.spec.threads, 2);
  EXPECT_EQ(p.spec.tumblingCan.rpm, 40);
  EXPECT_EQ(p.spec.tumblingCan.baffleLength, 0);
  ASSERT_EQ(p.spec.materials.size(), 2u);
  EXPECT_EQ(p.spec.materials[0].density, 1200);
  EXPECT_EQ(p.spec.materials[0].youngsModulus, 1e8);  // merged, not replaced
  bool found = false;
  for (const auto& i : p.spec.interactions)
    if (i.materialA == "pellet" && i.materialB == "steel") {
      found = true;
      EXPECT_EQ(i.interaction.staticFriction, 0.3);
      EXPECT_EQ(i.interaction.rollingFriction, 0.04);
    }
  EXPECT_TRUE(found);
  ASSERT_TRUE(p.spec.regionOfInterest.has_value());
  EXPECT_EQ(p.spec.regionOfInterest->max.z(), 0);
}

TEST(PrepareScenario, CalibrationKindsMapToTheirSpecs) {
  const auto l = api::prepareScenario(api::parseScenarioJson(R"({"ledgeTest": {"fillHeight": 0.14}})"));
  EXPECT_EQ(l.kind, "ledge_test");
  EXPECT_EQ(l.spec.ledgeTest.fillHeight, 0.14);
  EXPECT_EQ(l.complete.ledge_test().wood_material(), "wood");
  const auto c = api::prepareScenario(api::parseScenarioJson(R"({"liftingCan": {"liftSpeed": 0.05}})"));
  EXPECT_EQ(c.spec.liftingCan.liftSpeed, 0.05);
  EXPECT_EQ(c.complete.lifting_can().directions(), 5u);
  const auto b = api::prepareScenario(api::parseScenarioJson(R"({"bulkDensity": {}})"));
  EXPECT_EQ(b.kind, "bulk_density");
  const auto ch = api::prepareScenario(api::parseScenarioJson(R"({"chute": {"type": "hood_spoon"}})"));
  EXPECT_EQ(ch.kind, "chute");
  EXPECT_EQ(ch.chuteType, "hood_spoon");
  EXPECT_EQ(ch.spec.chute.type, sc::ChuteType::HoodSpoon);
  EXPECT_EQ(ch.spec.chute.dropHeight, 4.7);
  EXPECT_EQ(api::measuredDuration(ch.complete), ch.spec.chute.duration);
  const auto tx = api::prepareScenario(api::parseScenarioJson(R"({"chute": {"type": "tralix"}})"));
  EXPECT_EQ(tx.spec.chute.dropHeight, 11.2);  // the paper's Tralix drop
  const auto low = api::prepareScenario(
      api::parseScenarioJson(R"({"chute": {"type": "tralix", "dropHeight": 6, "duration": 2}})"));
  EXPECT_EQ(low.spec.chute.dropHeight, 6);
  EXPECT_EQ(low.complete.chute().duration(), 2);
}

TEST(PrepareScenario, FidelityPresetSitsBetweenDefaultsAndFieldsGiven) {
  const v1::Scenario quick = api::parseScenarioJson(R"({"fidelity": "quick", "tumblingCan": {}})");
  const auto q = api::prepareScenario(quick);
  sc::ScenarioSpec expect = sc::defaultScenario(sc::ScenarioKind::TumblingCan);
  sc::applyFidelity(expect, sc::Fidelity::Quick);
  EXPECT_EQ(q.spec.duration, expect.duration);
  EXPECT_EQ(q.spec.settleTime, expect.settleTime);
  EXPECT_EQ(q.complete.fidelity(), "quick");
  EXPECT_EQ(api::fidelityNote(quick).rfind("quick: 2 s of rotation", 0), 0u) << api::fidelityNote(quick);
  EXPECT_EQ(api::fidelityNote(quick).find("kept as given"), std::string::npos);
  v1::Scenario given = api::parseScenarioJson(R"({"fidelity": "quick", "duration": 7, "tumblingCan": {}})");
  EXPECT_EQ(api::prepareScenario(given).spec.duration, 7);
  EXPECT_NE(api::fidelityNote(given).find("kept as given: duration"), std::string::npos);
  const auto p = api::prepareScenario(api::parseScenarioJson(R"({"fidelity": "paper", "tumblingCan": {}})"));
  EXPECT_EQ(p.spec.duration, 30);
  const auto tx = api::prepareScenario(
      api::parseScenarioJson(R"({"fidelity": "quick", "chute": {"type": "tralix", "replicates": 2}})"));
  sc::ScenarioSpec tralix = sc::defaultScenario(sc::ScenarioKind::Chute);
  tralix.chute.type = sc::ChuteType::Tralix;
  sc::applyFidelity(tralix, sc::Fidelity::Quick);
  EXPECT_EQ(tx.spec.chute.duration, tralix.chute.duration);
  EXPECT_EQ(tx.spec.chute.beltWidth, tralix.chute.beltWidth);
  EXPECT_EQ(tx.spec.chute.dropHeight, 11.2);
  EXPECT_EQ(tx.spec.chute.replicates, 2);
  EXPECT_FALSE(tx.spec.chute.periodicSides);  // the helix needs its side walls
  // drop chutes are periodic slices at both fidelities (the Tralix is not); a scenario may choose
  const auto hood = api::prepareScenario(api::parseScenarioJson(R"({"fidelity": "quick", "chute": {"type": "hood"}})"));
  EXPECT_TRUE(hood.spec.chute.periodicSides);
  EXPECT_TRUE(hood.complete.chute().periodic_sides());
  const auto whole = api::prepareScenario(
      api::parseScenarioJson(R"({"fidelity": "quick", "chute": {"type": "hood", "periodicSides": false}})"));
  EXPECT_FALSE(whole.spec.chute.periodicSides);
  EXPECT_NE(api::fidelityNote(api::parseScenarioJson(R"({"fidelity": "quick", "chute": {"type": "hood", "periodicSides": false}})"))
                .find("kept as given: chute.periodic_sides"),
            std::string::npos);
  const auto paper = api::prepareScenario(api::parseScenarioJson(R"({"fidelity": "paper", "chute": {"type": "hood"}})"));
  EXPECT_TRUE(paper.spec.chute.periodicSides);
  EXPECT_NEAR(paper.spec.chute.massFlowRate / paper.spec.chute.beltWidth, 1044.0 / 1.2, 1e-9);  // the paper's rate per metre
}

TEST(ApplyInteractionOverrides, SetsEveryPelletPair) {
  v1::Scenario s;
  s.mutable_tumbling_can();
  api::applyInteractionOverrides(s, 0.3, std::nullopt, 0.5);
  const auto p = api::prepareScenario(s);
  ASSERT_EQ(p.spec.interactions.size(), 2u);
  for (const auto& i : p.spec.interactions) {
    EXPECT_EQ(i.interaction.staticFriction, 0.3);
    EXPECT_EQ(i.interaction.rollingFriction, 0.04);
    EXPECT_EQ(i.interaction.restitution, 0.5);
  }
}

server::StoredRun storedRun(const std::string& id, const std::string& model, double fn,
                            const std::string& finished, double duration = 3,
                            const std::string& state = "SUCCEEDED") {
  v1::Scenario s;
  s.mutable_tumbling_can();
  s.set_pellet_model(model);
  s.set_duration(duration);
  const auto p = api::prepareScenario(s);
  server::StoredRun r;
  r.runId = id;
  r.state = state;
  r.scenarioJson = p.json;
  r.scenarioKind = p.kind;
  r.pelletModel = model;
  r.createdAt = finished;
  r.finishedAt = finished;
  solver::ForceSummary sum;
  sum.normal = {fn, fn * 0.9, fn * 1.1, 10};
  sum.tangential = {fn / 6, fn / 7, fn / 5, 10};
  sum.tangentialToNormal = 1.0 / 6;
  if (state == "SUCCEEDED") r.summary = sum;
  return r;
}

TEST(ComparisonTable, LatestRunPerRowWithRatioToTheSimpleCan) {
  const std::vector<server::StoredRun> runs = {
      storedRun("r-old", "simple", 1.0, "2025-01-01T00:00:00.000Z"),
      storedRun("r-new", "simple", 2.0, "2025-01-02T00:00:00.000Z"),
      storedRun("r-adv", "advanced", 3.0, "2025-01-01T00:00:00.000Z"),
      storedRun("r-long", "simple", 5.0, "2025-01-01T00:00:00.000Z", 30),  // other parameters
      storedRun("r-run", "sphere_equivalent", 0, "", 3, "RUNNING"),
  };
  const auto t = api::comparisonTable(runs, true);
  ASSERT_EQ(t.rows_size(), 3);
  // simple rows first (PHYSICS.md order), the two parameter sets apart, each its latest run
  EXPECT_EQ(t.rows(0).pellet_model(), "simple");
  EXPECT_EQ(t.rows(1).pellet_model(), "simple");
  EXPECT_EQ(t.rows(0).run_id() == "r-new" ? t.rows(1).run_id() : t.rows(0).run_id(), "r-long");
  EXPECT_EQ(t.rows(2).run_id(), "r-adv");
  EXPECT_EQ(t.reference_run_id(), "r-new");  // the latest simple tumbling-can row
  EXPECT_DOUBLE_EQ(t.rows(2).ratio_to_can(), 1.5);
  EXPECT_EQ(t.rows(2).parameters(), "mu_s=0.4 mu_r=0.04 e=0.02 duration=3s");
  EXPECT_DOUBLE_EQ(t.rows(2).normal_ci95_high(), 3.3);
}

// A run with snapshots is the same row as one without (snapshots change no force): the table
// keeps the latest; a fidelity preset is in the row's parameter text.
TEST(ComparisonTable, SnapshotsMakeNoRowOfTheirOwnAndTheFidelityIsShown) {
  server::StoredRun plain = storedRun("r-plain", "simple", 1.0, "2025-01-01T00:00:00.000Z");
  server::StoredRun snaps = storedRun("r-snaps", "simple", 2.0, "2025-01-02T00:00:00.000Z");
  {
    v1::Scenario s;
    s.mutable_tumbling_can();
    s.set_pellet_model("simple");
    s.set_duration(3);
    s.set_snapshot_interval(0.5);
    snaps.scenarioJson = api::prepareScenario(s).json;
  }
  server::StoredRun quick = storedRun("r-quick", "advanced", 3.0, "2025-01-01T00:00:00.000Z");
  {
    v1::Scenario s;
    s.mutable_tumbling_can();
    s.set_pellet_model("advanced");
    s.set_fidelity("quick");
    quick.scenarioJson = api::prepareScenario(s).json;
  }
  const auto t = api::comparisonTable({plain, snaps, quick}, true);
  ASSERT_EQ(t.rows_size(), 2);
  EXPECT_EQ(t.rows(0).run_id(), "r-snaps");  // the latest of the two simple runs
  EXPECT_EQ(t.rows(0).parameters(), "mu_s=0.4 mu_r=0.04 e=0.02 duration=3s");
  EXPECT_EQ(t.rows(1).parameters(), "fidelity=quick mu_s=0.4 mu_r=0.04 e=0.02 duration=2s");
}

TEST(ComparisonTable, NamedRunsMustHaveSucceeded) {
  const std::vector<server::StoredRun> runs = {
      storedRun("r-run", "simple", 0, "", 3, "RUNNING")};
  try {
    api::comparisonTable(runs, false);
    FAIL();
  } catch (const ValidationError& e) {
    EXPECT_EQ(e.field(), "run_ids");
    EXPECT_NE(std::string(e.what()).find("RUNNING"), std::string::npos);
  }
  const auto t = api::comparisonTable({storedRun("r-a", "advanced", 3.0, "2025")}, false);
  ASSERT_EQ(t.rows_size(), 1);
  EXPECT_TRUE(t.reference_run_id() == "r-a");  // the only tumbling-can row
}

TEST(RunState, NamesRoundTrip) {
  for (const char* n : {"QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED", "INTERRUPTED", "DAMAGED"})
    EXPECT_EQ(api::runStateName(api::runStateFromName(n)), n);
  EXPECT_EQ(api::runStateFromName("bogus"), v1::RUN_STATE_UNSPECIFIED);
  EXPECT_EQ(api::runStateFromName("RUN_STATE_FAILED"), v1::RUN_STATE_FAILED);
  EXPECT_EQ(api::runStateName(v1::RUN_STATE_UNSPECIFIED), "UNSPECIFIED");
}

TEST(RunState, EveryStateMapsToTheProtoValueOfItsName) {
  // one RunState per proto value but UNSPECIFIED, each named as the proto names it
  EXPECT_EQ(static_cast<std::size_t>(v1::RunState_descriptor()->value_count()), server::kRunStates.size() + 1);
  for (server::RunState s : server::kRunStates) {
    EXPECT_EQ(v1::RunState_Name(api::toProto(s)), std::string("RUN_STATE_") + server::runStateName(s));
    EXPECT_EQ(api::fromProto(api::toProto(s)), s);
    EXPECT_EQ(server::runStateFromName(server::runStateName(s)), s);
  }
  EXPECT_EQ(api::fromProto(v1::RUN_STATE_UNSPECIFIED), std::nullopt);
  EXPECT_EQ(server::runStateFromName("bogus"), std::nullopt);
}


// ---- admission by cost, no subnormal anywhere, files, escaping ----

/// The smallest valid scenario that reaches `field` (a field of the kind's message, of a
/// material, an interaction, the bond or the region).
v1::Scenario baseFor(const google::protobuf::FieldDescriptor* kindField) {
  v1::Scenario s;
  if (!kindField) {
    s.mutable_tumbling_can();
  } else if (kindField->name() == "chute") {
    s.set_fidelity("quick");
    s.mutable_chute()->set_type("hood");
  } else {
    s.GetReflection()->MutableMessage(&s, kindField);
  }
  return s;
}

/// Every double field of the scenario schema, reached by reflection (a field added later is
/// walked too): set to a subnormal number in a scenario that is valid otherwise, it is refused
/// with that field's path.
TEST(PrepareScenario, SubnormalIsRefusedInEveryNumericField) {
  using FD = google::protobuf::FieldDescriptor;
  const auto* scenario = v1::Scenario::descriptor();
  int walked = 0;
  // (message, path, how to reach it in a scenario)
  std::function<void(const google::protobuf::Descriptor*, const std::string&, const FD*,
                     const std::function<google::protobuf::Message*(v1::Scenario&)>&)>
      walk = [&](const google::protobuf::Descriptor* d, const std::string& path, const FD* kind,
                 const std::function<google::protobuf::Message*(v1::Scenario&)>& reach) {
        for (int k = 0; k < d->field_count(); ++k) {
          const FD* f = d->field(k);
          const bool isKind = d == scenario && f->containing_oneof() != nullptr;
          if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
            const std::string sub = path + "." + f->name() + (f->is_repeated() ? "[0]" : "");
            walk(f->message_type(), sub, isKind ? f : kind, [reach, f](v1::Scenario& s) {
              google::protobuf::Message* m = reach(s);
              const auto* r = m->GetReflection();
              google::protobuf::Message* child = f->is_repeated() ? r->AddMessage(m, f) : r->MutableMessage(m, f);
              // what the checks need around the field under test
              if (f->message_type() == v1::Material::descriptor())
                static_cast<v1::Material*>(child)->set_name("pellet");
              if (f->message_type() == v1::Interaction::descriptor()) {
                static_cast<v1::Interaction*>(child)->set_material_a("pellet");
                static_cast<v1::Interaction*>(child)->set_material_b("pellet");
              }
              if (f->message_type() == v1::Region::descriptor()) {
                auto* r2 = static_cast<v1::Region*>(child);
                r2->mutable_min()->set_x(-1), r2->mutable_min()->set_y(-1), r2->mutable_min()->set_z(-1);
                r2->mutable_max()->set_x(1), r2->mutable_max()->set_y(1), r2->mutable_max()->set_z(1);
              }
              return child;
            });
            continue;
          }
          if (f->cpp_type() != FD::CPPTYPE_DOUBLE && f->cpp_type() != FD::CPPTYPE_FLOAT) continue;
          for (const double sub : {std::numeric_limits<double>::denorm_min(), 1e-310, -1e-320}) {
            v1::Scenario s = baseFor(kind);
            google::protobuf::Message* m = reach(s);
            if (f->cpp_type() == FD::CPPTYPE_DOUBLE) {
              if (f->is_repeated())
                m->GetReflection()->AddDouble(m, f, sub);
              else
                m->GetReflection()->SetDouble(m, f, sub);
            } else {
              m->GetReflection()->SetFloat(m, f, static_cast<float>(sub));
            }
            const std::string want = path + "." + f->name() + (f->is_repeated() ? "[0]" : "");
            try {
              api::prepareScenario(s);
              ADD_FAILURE() << want << " = " << sub << " accepted";
            } catch (const ValidationError& e) {
              EXPECT_EQ(e.field(), want) << e.what();
              EXPECT_NE(std::string(e.what()).find("e-3"), std::string::npos) << "names the value: " << e.what();
            }
          }
          ++walked;
        }
      };
  walk(scenario, "scenario", nullptr, [](v1::Scenario& s) -> google::protobuf::Message* { return &s; });
  EXPECT_GE(walked, 58);  // the numeric fields of the schema today
}

TEST(PrepareScenario, TinyRateChuteIsRefused) {
  for (const char* rate : {"0.01", "1e-300"}) {
    try {
      api::prepareScenario(api::parseScenarioJson(std::string(R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": )") +
                                                  rate + "}}"));
      ADD_FAILURE() << rate << " t/h accepted";
    } catch (const ValidationError& e) {
      EXPECT_EQ(e.field(), "scenario.chute.mass_flow_rate") << e.what();
      EXPECT_NE(std::string(e.what()).find("must be >= 0.1314 t/h (one simple pellet per 0.075 s batch"),
                std::string::npos) << e.what();
    }
  }
  // the least rate is the model's: a batch of 0.3 m of belt holds one pellet
  const auto ok = api::prepareScenario(
      api::parseScenarioJson(R"({"fidelity": "quick", "chute": {"type": "hood", "massFlowRate": 0.2}})"));
  EXPECT_GE(ok.cost.pellets, 1);
}

TEST(PrepareScenario, ChuteSampleCapCountsTheChutesDuration) {
  // 6e7 samples over the chute's 600 s (the cap looked at the top-level duration, here 1 s: 1e5
  // samples, accepted)
  try {
    api::prepareScenario(api::parseScenarioJson(
        R"({"fidelity": "quick", "timeStep": 1e-5, "outputInterval": 1e-5, "duration": 1, "chute": {"type": "hood", "duration": 600}})"));
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_EQ(e.field(), "scenario.output_interval") << e.what();
    EXPECT_NE(std::string(e.what()).find("gives 6e+07 samples (600 s measured every 1e-05 s); at most 1e+06"),
              std::string::npos) << e.what();
  }
  // replicates count: 3 x 4e5 samples
  try {
    api::prepareScenario(api::parseScenarioJson(
        R"({"fidelity": "quick", "outputInterval": 2e-5, "chute": {"type": "hood", "duration": 8, "replicates": 3}})"));
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("x 3 replicates"), std::string::npos) << e.what();
  }
  // a can with the same numbers is refused as before
  EXPECT_THROW(api::prepareScenario(api::parseScenarioJson(
                   R"({"timeStep": 1e-5, "outputInterval": 1e-5, "duration": 600, "tumblingCan": {}})")),
               api::CostLimitError);
}

TEST(PrepareScenario, CostLimitsNameTheFieldThatDrivesThem) {
  api::AdmissionLimits tight;
  tight.maxSpheres = 1e5;
  try {
    api::prepareScenario(api::parseScenarioJson(R"({"fidelity": "paper", "chute": {"type": "sloped"}})"), tight);
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_EQ(e.field(), "scenario.chute.mass_flow_rate") << e.what();
    EXPECT_NE(std::string(e.what()).find("spheres at once"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("(--max-spheres)"), std::string::npos) << e.what();
  }
  try {
    api::prepareScenario(api::parseScenarioJson(R"({"timeStep": 1e-7, "duration": 600, "tumblingCan": {}})"));
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_EQ(e.field(), "scenario.time_step") << e.what();
    EXPECT_NE(std::string(e.what()).find("(--max-steps)"), std::string::npos) << e.what();
  }
  api::AdmissionLimits small;
  small.maxRunMemory = 100e6;
  try {
    api::prepareScenario(api::parseScenarioJson(R"({"fidelity": "paper", "chute": {"type": "rockbox"}})"), small);
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("(--max-run-memory)"), std::string::npos) << e.what();
  }
  // the paper's own set-ups pass the defaults
  for (const char* ok : {R"({"tumblingCan": {}, "pelletModel": "advanced_bonded"})", R"({"fidelity": "paper", "chute": {"type": "tralix"}})",
                         R"({"ledgeTest": {}})", R"({"liftingCan": {}})", R"({"bulkDensity": {}})"})
    EXPECT_NO_THROW(api::prepareScenario(api::parseScenarioJson(ok))) << ok;
}

TEST(PrepareScenario, InteractionsBeyondTheLimitAreRefusedAndValidationIsLinear) {
  // 64 materials and every pair of them (2080 interactions): the most the defaults allow
  v1::Scenario s;
  s.mutable_tumbling_can();
  for (int k = 0; k < api::kMaxMaterials; ++k) {
    auto* m = s.add_materials();
    std::string name = "m";
    name += std::to_string(k);
    m->set_name(k == 0 ? std::string("pellet") : k == 1 ? std::string("steel") : name);
    m->set_density(1000), m->set_youngs_modulus(1e8), m->set_poisson_ratio(0.3);
  }
  for (int a = 0; a < api::kMaxMaterials; ++a)
    for (int b = a; b < api::kMaxMaterials; ++b) {
      auto* i = s.add_interactions();
      i->set_material_a(s.materials(a).name());
      i->set_material_b(s.materials(b).name());
      i->set_static_friction(0.3);
    }
  ASSERT_EQ(s.interactions_size(), 2080);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_NO_THROW(api::prepareScenario(s));
  // (quadratic validation took 1 s for 16000 entries; this is well under a tenth of that)
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  // 16000 entries: refused by count, before any is looked at
  for (int k = s.interactions_size(); k < 16000; ++k) *s.add_interactions() = s.interactions(0);
  try {
    api::prepareScenario(s);
    ADD_FAILURE() << "accepted";
  } catch (const api::CostLimitError& e) {
    EXPECT_EQ(e.field(), "scenario.interactions");
    EXPECT_NE(std::string(e.what()).find("has 16000 entries; at most 2080 are allowed (--max-interactions)"),
              std::string::npos) << e.what();
  }
  // and 65 materials by count too
  auto* extra = s.add_materials();
  extra->set_name("one_more");
  EXPECT_THROW(api::prepareScenario(s), ValidationError);
}

/// A closed STL (the built-in hood as one mesh) in a fresh folder.
struct StlFolder {
  std::filesystem::path dir;
  StlFolder() {
    dir = std::filesystem::temp_directory_path() / ("pelletdem-stl-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir / "real");
    sc::ChuteSpec hood;
    hood.type = sc::ChuteType::Hood;
    solver::writeStl(sc::chuteMesh(hood), (dir / "real" / "hood.stl").string());
  }
  ~StlFolder() { std::filesystem::remove_all(dir); }
  std::string json(const std::filesystem::path& p) const {
    return R"({"fidelity": "quick", "chute": {"type": "custom", "customStlPath": ")" + p.string() + R"("}})";
  }
};

TEST(PrepareScenario, CustomStlIsOpenedWithoutFollowingLinks) {
  StlFolder f;
  const auto ok = api::prepareScenario(api::parseScenarioJson(f.json(f.dir / "real" / "hood.stl")));
  EXPECT_FALSE(ok.spec.chute.customStlData.empty());  // read here, handed to the solver
  // a link to a file the server can read, a link to the STL itself, a folder link on the way
  { std::ofstream(f.dir / "secret") << "root:x:0:0:root:/root:/bin/bash\n"; }
  std::filesystem::create_symlink(f.dir / "secret", f.dir / "secret.stl");
  std::filesystem::create_symlink(f.dir / "real" / "hood.stl", f.dir / "link.stl");
  std::filesystem::create_directory_symlink(f.dir / "real", f.dir / "linked");
  for (const auto& p : {f.dir / "secret.stl", f.dir / "link.stl", f.dir / "linked" / "hood.stl"}) {
    try {
      api::prepareScenario(api::parseScenarioJson(f.json(p)));
      ADD_FAILURE() << p << " accepted";
    } catch (const ValidationError& e) {
      EXPECT_EQ(e.field(), "scenario.chute.custom_stl_path");
      EXPECT_NE(std::string(e.what()).find("without following a symbolic link"), std::string::npos) << e.what();
    }
  }
  // a file that is no STL: the message tells nothing of its content or size
  std::filesystem::copy_file(f.dir / "secret", f.dir / "secret2.stl");
  try {
    api::prepareScenario(api::parseScenarioJson(f.json(f.dir / "secret2.stl")));
    ADD_FAILURE() << "accepted";
  } catch (const ValidationError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("does not hold a valid STL mesh"), std::string::npos) << w;
    for (const char* leak : {"root", "bash", "33", "bytes"}) EXPECT_EQ(w.find(leak), std::string::npos) << w;
  }
  // --stl-dir: only files in that folder, resolved after opening
  api::AdmissionLimits limits;
  limits.stlDir = (f.dir / "real").string();
  EXPECT_NO_THROW(api::prepareScenario(api::parseScenarioJson(f.json("hood.stl")), limits));
  EXPECT_NO_THROW(api::prepareScenario(api::parseScenarioJson(f.json(f.dir / "real" / "hood.stl")), limits));
  try {
    api::prepareScenario(api::parseScenarioJson(f.json(f.dir / "secret2.stl")), limits);
    ADD_FAILURE() << "accepted";
  } catch (const ValidationError& e) {
    EXPECT_NE(std::string(e.what()).find("must name a file in the server's --stl-dir"), std::string::npos) << e.what();
  }
  std::filesystem::create_symlink(f.dir / "secret2.stl", f.dir / "real" / "inside.stl");
  EXPECT_THROW(api::prepareScenario(api::parseScenarioJson(f.json("inside.stl")), limits), ValidationError);
}

TEST(Printable, EscapesControlCharactersAndTruncates) {
  EXPECT_EQ(api::printable("r-1\n2026-01-01 info FORGED"), "r-1\\n2026-01-01 info FORGED");
  EXPECT_EQ(api::printable(std::string("a\0b\x1b[31m\xff", 9)), "a\\x00b\\x1b[31m\\xff");
  EXPECT_EQ(api::printable(std::string(100, 'x'), 10), std::string(10, 'x') + "...");
}

}  // namespace
