#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "solver/pellet_models.hpp"
#include "solver/scenarios/chutes.hpp"
#include "solver/scenarios/fidelity.hpp"
#include "solver/scenarios/scenario_run.hpp"
#include "solver/simulation.hpp"

using namespace pelletdem::solver;
using namespace pelletdem::solver::scenarios;

namespace {
const ChuteType kTypes[] = {ChuteType::Rockbox, ChuteType::Sloped, ChuteType::Hood, ChuteType::HoodSpoon,
                            ChuteType::Tralix};
}

// Every generated part is a closed surface (each edge shared by exactly two triangles, opposite
// directions) with outward normals (positive enclosed volume).
TEST(ChuteGeometry, EveryPartIsClosedWithOutwardNormals) {
  for (ChuteType t : kTypes)
    for (bool periodic : {false, true}) {
      if (periodic && !chuteRepeatsAcrossBelt(t)) continue;
      ChuteSpec c;
      c.type = t;
      c.periodicSides = periodic;  // parts reach past the slice's sides
      if (t == ChuteType::Tralix) c.dropHeight = 11.2;
      for (const auto& p : transferParts(c)) {
        EXPECT_TRUE(p.mesh.isClosed()) << chuteTypeName(t) << " / " << p.name << " periodic " << periodic;
        EXPECT_GT(p.mesh.signedVolume(), 0.0) << chuteTypeName(t) << " / " << p.name << " periodic " << periodic;
      }
    }
}

// The chute region (whose pellets are "in the chute", from just past the head pulley) reaches
// along the belt as far as the chute does: the sloped face ends at x = 4.4 m, and its stream meets it near 3.25 m.
TEST(ChuteGeometry, TheChuteRegionSpansEveryDropChute) {
  for (ChuteType t : kTypes) {
    if (t == ChuteType::Tralix) continue;  // (its region is the helix's)
    ChuteSpec c;
    c.type = t;
    const Region r = chuteRegion(c);
    for (const auto& p : chuteParts(c))
      for (const auto& v : p.mesh.vertices) EXPECT_LE(v.x(), r.max.x()) << chuteTypeName(t) << " / " << p.name;
  }
  ChuteSpec sloped;
  sloped.type = ChuteType::Sloped;
  EXPECT_GT(chuteRegion(sloped).max.x(), 4.4);
}

// A chute written as STL and read back is the same closed mesh; it is accepted as a custom chute.
TEST(ChuteGeometry, UserStlRoundTripsAndBadStlsAreRefused) {
  const auto dir = std::filesystem::temp_directory_path() / "pelletdem_chute_test";
  std::filesystem::create_directories(dir);
  ChuteSpec c;
  c.type = ChuteType::HoodSpoon;
  const TriangleMesh hood = chuteParts(c).front().mesh;
  const std::string path = (dir / "hood.stl").string();
  writeStl(hood, path, "hood");
  const TriangleMesh back = readStl(path);
  ASSERT_EQ(back.triangles.size(), hood.triangles.size());
  ASSERT_EQ(back.vertices.size(), hood.vertices.size());
  EXPECT_TRUE(back.isClosed());
  EXPECT_NEAR(back.signedVolume(), hood.signedVolume(), 1e-6 * hood.signedVolume());
  ChuteSpec custom;
  custom.type = ChuteType::Custom;
  custom.customStlPath = path;
  EXPECT_EQ(chuteParts(custom).size(), 1u);
  // open surface: one triangle removed
  TriangleMesh open = hood;
  open.triangles.pop_back();
  writeStl(open, (dir / "open.stl").string());
  custom.customStlPath = (dir / "open.stl").string();
  EXPECT_THROW(chuteParts(custom), SetupError);
  // not an STL at all
  std::ofstream((dir / "junk.stl").string()) << "this is not a mesh";
  custom.customStlPath = (dir / "junk.stl").string();
  EXPECT_THROW(chuteParts(custom), SetupError);
  std::filesystem::remove_all(dir);
}

// A pellet resting on a moving belt is carried at belt speed (within 1 % after 1.5 s).
TEST(Conveyor, BeltCarriesRestingPelletAtBeltSpeed) {
  SimulationConfig cfg;
  cfg.domainMin = Vec3(-1, -1, -0.5);
  cfg.domainMax = Vec3(10, 1, 1);
  Simulation sim(cfg);
  const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  const MaterialId s = sim.materials().add({"steel", 7800, 7e10, 0.3});
  sim.materials().setInteraction(p, p, {0.02, 0.4, 0.04});
  sim.materials().setInteraction(p, s, {0.02, 0.4, 0.04});
  WallMotion belt;
  belt.surfaceVelocity = Vec3(4.0, 0, 0);
  sim.addWall("belt", boxMesh(Vec3(-1, -0.5, -0.02), Vec3(10, 0.5, 0)), s, belt);
  const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
  // lying flat along the belt (axis along x: it cannot roll) just above it, at rest
  const BodyIndex b = sim.addClump(t, Vec3(0, 0, 0.0061), Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitY())), p);
  sim.run(1.5, 0);
  EXPECT_NEAR(sim.bodies().velocity[b].x(), 4.0, 0.04);
  EXPECT_NEAR(sim.bodies().velocity[b].z(), 0.0, 0.01);
}

// Periodic sides: a pellet sliding across a belt slice comes back through the other side and keeps
// resting on the belt (its wall contacts are found after every wrap).
TEST(Conveyor, PelletCrossesThePeriodicSidesOfABeltSliceOnTheBelt) {
  SimulationConfig cfg;
  cfg.domainMin = Vec3(-1, -0.05, -0.5);
  cfg.domainMax = Vec3(10, 0.05, 1);
  cfg.periodic = {false, true, false};
  cfg.escape = SimulationConfig::EscapePolicy::Fail;
  Simulation sim(cfg);
  const MaterialId p = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  const MaterialId s = sim.materials().add({"steel", 7800, 7e10, 0.3});
  sim.materials().setInteraction(p, p, {0.02, 0.4, 0.04});
  sim.materials().setInteraction(p, s, {0.02, 0.0, 0.0});  // frictionless: the sideways speed stays
  WallMotion belt;
  belt.surfaceVelocity = Vec3(4.0, 0, 0);
  // as the chutes extend their belts past a periodic slice
  sim.addWall("belt", boxMesh(Vec3(-1, -0.05 - kPeriodicMargin, -0.02), Vec3(10, 0.05 + kPeriodicMargin, 0)), s, belt);
  const TemplateId t = sim.addClumpTemplate(ClumpTemplate::fromSpheres("simple", threeSpherePellet(0.022), 1389));
  const BodyIndex b = sim.addClump(t, Vec3(0, 0.0, 0.0061), Quat(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitY())), p,
                                   Vec3(0.0, 0.5, 0.0));
  double lowest = 1e9, travelled = 0, lastY = 0;
  for (int k = 0; k < 100; ++k) {
    sim.run(sim.time() + 0.01, 0);
    const Vec3& x = sim.bodies().position[b];
    lowest = std::min(lowest, x.z());
    double dy = x.y() - lastY;
    dy -= 0.1 * std::round(dy / 0.1);
    travelled += dy;
    lastY = x.y();
  }
  EXPECT_GT(lowest, 0.0055) << "the pellet sank into the belt at a side";
  EXPECT_NEAR(travelled, 0.5, 0.01);  // 1 s at 0.5 m/s: five times across the 0.1 m slice
  EXPECT_NEAR(sim.bodies().velocity[b].y(), 0.5, 0.01);
  EXPECT_EQ(sim.removedBodies(), 0u);
}

// Periodic sides only where the chute repeats across the belt; the quick preset follows that.
TEST(ChuteRun, PeriodicSidesOnlyForChutesThatRepeatAcrossTheBelt) {
  for (ChuteType t : kTypes) {
    ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
    spec.chute.type = t;
    applyFidelity(spec, Fidelity::Quick);
    EXPECT_EQ(spec.chute.periodicSides, t != ChuteType::Tralix) << chuteTypeName(t);
    bool sideWalls = false;
    for (const auto& p : transferParts(spec.chute)) sideWalls = sideWalls || p.name == "side_wall" || p.name == "feed_skirt";
    EXPECT_EQ(sideWalls, !spec.chute.periodicSides) << chuteTypeName(t);
  }
  ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
  spec.chute.type = ChuteType::Tralix;
  spec.chute.periodicSides = true;
  try {
    runScenario(spec);
    FAIL() << "a periodic Tralix was accepted";
  } catch (const SetupError& e) {
    EXPECT_NE(std::string(e.what()).find("scenario.chute.periodic_sides"), std::string::npos) << e.what();
  }
}

// A short, sparse sloped run on the quick preset's slice: the inserted mass per second matches
// the requested rate within 2 %, pellets that leave the domain are removed and counted, and the
// counts balance.
TEST(ChuteRun, InsertionRateAndRemovalBalance) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
  spec.chute.type = ChuteType::Sloped;
  applyFidelity(spec, Fidelity::Quick);
  spec.chute.massFlowRate = 10;  // t/h (a sixth of the preset's: a short test)
  spec.chute.duration = 1.6;
  spec.chute.receivingLength = 1.0;  // the stream lands past its end and leaves within the run
  spec.threads = 1;
  const ScenarioResult r = runScenario(spec);
  const auto& e = r.summary.extras;
  const double rate = e.at("inserted_mass_kg") / e.at("feed_time_s");  // kg/s
  EXPECT_NEAR(rate, 10.0 / 3.6, 0.02 * 10.0 / 3.6);
  EXPECT_GT(e.at("removed_bodies"), 0.0);
  EXPECT_EQ(e.at("inserted_pellets"), e.at("pellets_in_domain_end") + e.at("removed_bodies"));
  EXPECT_GT(r.samples.size(), 100u);
  EXPECT_GE(r.summary.windowStart, 0.0);
}

// The feeder stacks a batch in lattice layers; at the paper's rate per metre of belt width the
// stack is tall and its top must land and settle before the head pulley: the presets' belts
// are long enough, a dense slice on the quick preset's belt is refused with the least length.
TEST(ChuteRun, FeedBeltMustLetEachBatchLandBeforeTheHead) {
  ScenarioSpec spec = defaultScenario(ScenarioKind::Chute);
  spec.chute.type = ChuteType::Hood;
  spec.threads = 1;
  for (Fidelity f : {Fidelity::Quick, Fidelity::Paper})
    for (const std::string& model : pelletModelNames()) {
      ScenarioSpec s = spec;
      applyFidelity(s, f);
      const FeedInsertion ins = feedInsertion(s.chute, makePelletModel(model), 1389);
      EXPECT_LT(ins.minFeedLength, s.chute.feedLength) << fidelityName(f) << " " << model;
      EXPECT_GE(ins.layers, 1);
    }
  applyFidelity(spec, Fidelity::Quick);
  spec.chute.beltWidth = 0.1;
  spec.chute.feedLength = 1.0;
  spec.chute.massFlowRate = 10;
  const FeedInsertion sparse = feedInsertion(spec.chute, makePelletModel("simple"), 1389);
  spec.chute.massFlowRate = 87;  // the paper's 1044 t/h per 1.2 m
  const FeedInsertion dense = feedInsertion(spec.chute, makePelletModel("simple"), 1389);
  EXPECT_LE(sparse.layers, 2);
  EXPECT_GE(dense.layers, 10);  // ~8.7 times the mass per metre of width
  EXPECT_GT(dense.minFeedLength, spec.chute.feedLength);
  try {
    runScenario(spec);
    FAIL() << "a dense slice on a " << spec.chute.feedLength << " m feed belt was accepted";
  } catch (const SetupError& e) {
    EXPECT_NE(std::string(e.what()).find("scenario.chute.feed_length must be >= "), std::string::npos) << e.what();
  }
}

TEST(SteadyState, DetectsTheStartOfAPlateau) {
  std::vector<ForceSample> s;
  for (int k = 1; k <= 300; ++k) {
    ForceSample x;
    x.time = 0.01 * k;
    x.domainMeanNormalForce = x.time < 1.0 ? x.time : 1.0 + 0.01 * ((k % 2) ? 1 : -1);
    s.push_back(x);
  }
  const double t = detectSteadyStart(s);
  EXPECT_GT(t, 0.85);
  EXPECT_LT(t, 1.05);
}
