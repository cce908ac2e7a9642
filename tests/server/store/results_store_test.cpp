// Tests of the HDF5 results store. The file layout (ARCHITECTURE.md "HDF5 store") is checked
// with the raw HDF5 C API, not with the store's own reader.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "server/store/results_store.hpp"

using pelletdem::server::InvalidRunId;
using pelletdem::server::ResultsStore;
using pelletdem::server::RunNotFound;
using pelletdem::server::StoredRun;
using pelletdem::server::StoredCheckpoint;
using pelletdem::server::fnv1a64;
using pelletdem::server::StoreError;
using pelletdem::server::DamagedRun;
using pelletdem::server::StoreLockedError;
using pelletdem::server::storeErrorSummary;
using pelletdem::solver::ForceSample;
using pelletdem::solver::ForceSummary;
namespace fs = std::filesystem;

namespace {

/// A fresh folder per test, removed afterwards.
class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::path(::testing::TempDir()) / "pelletdem-store-XXXXXX").string();
    ASSERT_NE(::mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
  }
  void TearDown() override {
    std::error_code ec;
    fs::permissions(dir_, fs::perms::owner_all, fs::perm_options::add, ec);
    if (fs::exists(dir_ / "store" / "runs"))
      fs::permissions(dir_ / "store" / "runs", fs::perms::owner_all, fs::perm_options::add, ec);
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

ForceSample sample(int i) {
  ForceSample s;
  s.time = 0.01 * (i + 1);
  s.meanNormalForce = 1.5 + i;
  s.meanTangentialForce = 0.25 + 0.5 * i;
  s.particles = 100 + i;
  s.contacts = 300 + 2 * i;
  s.meanContactNormalForce = 2.0 + 0.1 * i;
  s.contactNormalP50 = 1.0 + i;
  s.contactNormalP95 = 5.0 + i;
  s.contactNormalP99 = 9.0 + i;
  s.contactNormalMax = 20.0 + i;
  s.meanAngularVelocity = 3.0 + 0.01 * i;
  s.brokenBonds = 5'000'000'000ULL + i;  // beyond 32 bits
  s.kineticEnergy = 0.125 * (i + 1);
  s.domainParticles = 100 + i;
  s.domainMeanNormalForce = 0.5 + i;
  s.domainMeanTangentialForce = 0.0625 + i;
  s.tangentialVectorMean = 0.03125 * (i + 1);
  s.touchingMeanNormalForce = 1.5 + i;
  s.touchingMeanTangentialForce = 0.1875 + i;
  s.touchingFraction = 0.25;
  s.mobilisationMean = 0.375;
  s.coulombFraction = 0.0625;
  for (int z = 0; z < pelletdem::solver::kMaxZones; ++z) {
    s.zonePellets[z] = static_cast<std::uint32_t>(10 * z + i);
    s.zoneMeanNormalForce[z] = 0.25 * z + i;
  }
  return s;
}

StoredRun fullRun(const std::string& id, int samples = 5) {
  StoredRun r;
  r.runId = id;
  r.state = "SUCCEEDED";
  r.scenarioJson = R"({"tumblingCan":{"rpm":50},"name":"grüße"})";
  r.scenarioKind = "chute";
  r.pelletModel = "simple_bonded";
  r.chuteType = "hood_spoon";
  r.createdAt = "2024-05-01T10:00:00Z";
  r.finishedAt = "2024-05-01T10:05:00Z";
  r.solverVersion = "0.1.0";
  r.error = "";
  r.progress = 1.0;
  r.wallSeconds = 301.5;
  for (int i = 0; i < samples; ++i) r.timeseries.push_back(sample(i));
  ForceSummary s;
  s.windowStart = 1.2;
  s.windowEnd = 30.0;
  s.normal = {2.5, 2.25, 2.75, 14};
  s.tangential = {0.75, 0.7, 0.8, 14};
  s.tangentialToNormal = 0.3;
  s.extras = {{"angle_of_repose_deg", 31.5}, {"bulk_density", 650.25}};
  r.summary = s;
  r.attributes = {{"seed", "42"}, {"fidelity", "quick"}};
  return r;
}

void expectSameSample(const ForceSample& a, const ForceSample& b) {
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.meanNormalForce, b.meanNormalForce);
  EXPECT_EQ(a.meanTangentialForce, b.meanTangentialForce);
  EXPECT_EQ(a.particles, b.particles);
  EXPECT_EQ(a.contacts, b.contacts);
  EXPECT_EQ(a.meanContactNormalForce, b.meanContactNormalForce);
  EXPECT_EQ(a.contactNormalP50, b.contactNormalP50);
  EXPECT_EQ(a.contactNormalP95, b.contactNormalP95);
  EXPECT_EQ(a.contactNormalP99, b.contactNormalP99);
  EXPECT_EQ(a.contactNormalMax, b.contactNormalMax);
  EXPECT_EQ(a.meanAngularVelocity, b.meanAngularVelocity);
  EXPECT_EQ(a.brokenBonds, b.brokenBonds);
  EXPECT_EQ(a.kineticEnergy, b.kineticEnergy);
}

void expectSameRun(const StoredRun& a, const StoredRun& b) {
  EXPECT_EQ(a.runId, b.runId);
  EXPECT_EQ(a.state, b.state);
  EXPECT_EQ(a.scenarioJson, b.scenarioJson);
  EXPECT_EQ(a.scenarioKind, b.scenarioKind);
  EXPECT_EQ(a.pelletModel, b.pelletModel);
  EXPECT_EQ(a.chuteType, b.chuteType);
  EXPECT_EQ(a.createdAt, b.createdAt);
  EXPECT_EQ(a.finishedAt, b.finishedAt);
  EXPECT_EQ(a.solverVersion, b.solverVersion);
  EXPECT_EQ(a.error, b.error);
  EXPECT_EQ(a.progress, b.progress);
  EXPECT_EQ(a.wallSeconds, b.wallSeconds);
  EXPECT_EQ(a.attributes, b.attributes);
  ASSERT_EQ(a.timeseries.size(), b.timeseries.size());
  for (std::size_t i = 0; i < a.timeseries.size(); ++i) expectSameSample(a.timeseries[i], b.timeseries[i]);
  ASSERT_EQ(a.summary.has_value(), b.summary.has_value());
  if (!a.summary) return;
  const ForceSummary &x = *a.summary, &y = *b.summary;
  EXPECT_EQ(x.windowStart, y.windowStart);
  EXPECT_EQ(x.windowEnd, y.windowEnd);
  EXPECT_EQ(x.normal.mean, y.normal.mean);
  EXPECT_EQ(x.normal.low, y.normal.low);
  EXPECT_EQ(x.normal.high, y.normal.high);
  EXPECT_EQ(x.normal.batches, y.normal.batches);
  EXPECT_EQ(x.tangential.mean, y.tangential.mean);
  EXPECT_EQ(x.tangential.low, y.tangential.low);
  EXPECT_EQ(x.tangential.high, y.tangential.high);
  EXPECT_EQ(x.tangentialToNormal, y.tangentialToNormal);
  EXPECT_EQ(x.extras, y.extras);
}

// ---- raw HDF5 C API readers (independent of the store's reader) ----

std::string rawStringAttr(hid_t obj, const char* name) {
  EXPECT_GT(H5Aexists(obj, name), 0) << "missing attribute " << name;
  if (H5Aexists(obj, name) <= 0) return "<missing>";
  const hid_t a = H5Aopen(obj, name, H5P_DEFAULT);
  const hid_t t = H5Aget_type(a);
  EXPECT_EQ(H5Tget_class(t), H5T_STRING) << name;
  std::string out;
  if (H5Tis_variable_str(t) > 0) {
    const hid_t mem = H5Tcopy(H5T_C_S1);
    H5Tset_size(mem, H5T_VARIABLE);
    H5Tset_cset(mem, H5T_CSET_UTF8);
    char* p = nullptr;
    EXPECT_GE(H5Aread(a, mem, &p), 0);
    out = p ? p : "";
    H5free_memory(p);
    H5Tclose(mem);
  } else {
    std::string buf(H5Tget_size(t) + 1, '\0');
    const hid_t mem = H5Tcopy(H5T_C_S1);
    H5Tset_size(mem, buf.size());
    EXPECT_GE(H5Aread(a, mem, buf.data()), 0);
    out = buf.c_str();
    H5Tclose(mem);
  }
  H5Tclose(t);
  H5Aclose(a);
  return out;
}

double rawDoubleAttr(hid_t obj, const char* name) {
  EXPECT_GT(H5Aexists(obj, name), 0) << "missing attribute " << name;
  if (H5Aexists(obj, name) <= 0) return -1e300;
  const hid_t a = H5Aopen(obj, name, H5P_DEFAULT);
  double v = 0;
  EXPECT_GE(H5Aread(a, H5T_NATIVE_DOUBLE, &v), 0) << name;
  H5Aclose(a);
  return v;
}

/// Reads a 1-D dataset converted to double; checks its `units` attribute.
std::vector<double> rawColumn(hid_t group, const char* name, const char* units,
                              H5T_class_t cls) {
  EXPECT_GT(H5Lexists(group, name, H5P_DEFAULT), 0) << "missing dataset /timeseries/" << name;
  if (H5Lexists(group, name, H5P_DEFAULT) <= 0) return {};
  const hid_t d = H5Dopen2(group, name, H5P_DEFAULT);
  const hid_t t = H5Dget_type(d);
  EXPECT_EQ(H5Tget_class(t), cls) << name;
  H5Tclose(t);
  const hid_t s = H5Dget_space(d);
  EXPECT_EQ(H5Sget_simple_extent_ndims(s), 1) << name;
  hsize_t n = 0;
  H5Sget_simple_extent_dims(s, &n, nullptr);
  H5Sclose(s);
  std::vector<double> v(n);
  if (n) {
    EXPECT_GE(H5Dread(d, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), 0);
  }
  EXPECT_EQ(rawStringAttr(d, "units"), units) << name;
  H5Dclose(d);
  return v;
}

std::set<std::string> fileNames(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

}  // namespace

TEST_F(StoreTest, RoundTripKeepsEveryField) {
  ResultsStore store(dir_ / "store");
  const StoredRun run = fullRun("run-001_A");
  store.write(run);
  EXPECT_TRUE(store.exists("run-001_A"));
  EXPECT_EQ(store.pathOf("run-001_A"), dir_ / "store" / "runs" / "run-001_A.h5");
  expectSameRun(store.read("run-001_A"), run);
  // only the final file is left, no temporary
  EXPECT_EQ(fileNames(dir_ / "store" / "runs"), std::set<std::string>{"run-001_A.h5"});
}

TEST_F(StoreTest, LayoutMatchesTheContractReadWithTheRawCApi) {
  ResultsStore store(dir_ / "store");
  const StoredRun run = fullRun("layout", 7);
  store.write(run);
  const hid_t f = H5Fopen(store.pathOf("layout").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  // root attributes
  EXPECT_EQ(rawStringAttr(f, "run_id"), "layout");
  EXPECT_EQ(rawStringAttr(f, "state"), "SUCCEEDED");
  EXPECT_EQ(rawStringAttr(f, "scenario_json"), run.scenarioJson);
  EXPECT_EQ(rawStringAttr(f, "created_at"), run.createdAt);
  EXPECT_EQ(rawStringAttr(f, "finished_at"), run.finishedAt);
  EXPECT_EQ(rawStringAttr(f, "solver_version"), "0.1.0");
  EXPECT_EQ(rawStringAttr(f, "pellet_model"), "simple_bonded");
  EXPECT_EQ(rawStringAttr(f, "scenario_kind"), "chute");
  EXPECT_EQ(rawStringAttr(f, "chute_type"), "hood_spoon");
  EXPECT_EQ(rawStringAttr(f, "error"), "");
  EXPECT_EQ(rawDoubleAttr(f, "progress"), 1.0);
  EXPECT_EQ(rawDoubleAttr(f, "wall_seconds"), 301.5);
  EXPECT_EQ(rawStringAttr(f, "seed"), "42");
  EXPECT_EQ(rawStringAttr(f, "fidelity"), "quick");

  // /timeseries: every ForceSample field, [n], with units
  const hid_t ts = H5Gopen2(f, "timeseries", H5P_DEFAULT);
  ASSERT_GE(ts, 0);
  struct Col {
    const char* name;
    const char* units;
    H5T_class_t cls;
    double (*get)(const ForceSample&);
  };
  const std::vector<Col> cols = {
      {"time", "s", H5T_FLOAT, [](const ForceSample& s) { return s.time; }},
      {"mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.meanNormalForce; }},
      {"mean_tangential_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.meanTangentialForce; }},
      {"particles", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.particles); }},
      {"contacts", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.contacts); }},
      {"mean_contact_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.meanContactNormalForce; }},
      {"contact_normal_p50", "N", H5T_FLOAT, [](const ForceSample& s) { return s.contactNormalP50; }},
      {"contact_normal_p95", "N", H5T_FLOAT, [](const ForceSample& s) { return s.contactNormalP95; }},
      {"contact_normal_p99", "N", H5T_FLOAT, [](const ForceSample& s) { return s.contactNormalP99; }},
      {"contact_normal_max", "N", H5T_FLOAT, [](const ForceSample& s) { return s.contactNormalMax; }},
      {"mean_angular_velocity", "rad/s", H5T_FLOAT, [](const ForceSample& s) { return s.meanAngularVelocity; }},
      {"broken_bonds", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.brokenBonds); }},
      {"kinetic_energy", "J", H5T_FLOAT, [](const ForceSample& s) { return s.kineticEnergy; }},
      {"domain_particles", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.domainParticles); }},
      {"domain_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.domainMeanNormalForce; }},
      {"domain_mean_tangential_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.domainMeanTangentialForce; }},
      {"tangential_vector_mean", "N", H5T_FLOAT, [](const ForceSample& s) { return s.tangentialVectorMean; }},
      {"touching_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.touchingMeanNormalForce; }},
      {"touching_mean_tangential_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.touchingMeanTangentialForce; }},
      {"touching_fraction", "1", H5T_FLOAT, [](const ForceSample& s) { return s.touchingFraction; }},
      {"mobilisation_mean", "1", H5T_FLOAT, [](const ForceSample& s) { return s.mobilisationMean; }},
      {"coulomb_fraction", "1", H5T_FLOAT, [](const ForceSample& s) { return s.coulombFraction; }},
      // a chute's zones (the run here has pellets in them)
      {"zone_feed_belt_pellets", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.zonePellets[0]); }},
      {"zone_feed_belt_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.zoneMeanNormalForce[0]; }},
      {"zone_free_fall_pellets", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.zonePellets[1]); }},
      {"zone_free_fall_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.zoneMeanNormalForce[1]; }},
      {"zone_chute_pellets", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.zonePellets[2]); }},
      {"zone_chute_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.zoneMeanNormalForce[2]; }},
      {"zone_landing_pellets", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.zonePellets[3]); }},
      {"zone_landing_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.zoneMeanNormalForce[3]; }},
      {"zone_receiving_belt_pellets", "1", H5T_INTEGER, [](const ForceSample& s) { return double(s.zonePellets[4]); }},
      {"zone_receiving_belt_mean_normal_force", "N", H5T_FLOAT, [](const ForceSample& s) { return s.zoneMeanNormalForce[4]; }},
  };
  H5G_info_t info;
  ASSERT_GE(H5Gget_info(ts, &info), 0);
  EXPECT_EQ(info.nlinks, cols.size()) << "unexpected extra or missing /timeseries columns";
  for (const auto& c : cols) {
    const std::vector<double> v = rawColumn(ts, c.name, c.units, c.cls);
    ASSERT_EQ(v.size(), run.timeseries.size()) << c.name;
    for (std::size_t i = 0; i < v.size(); ++i) EXPECT_EQ(v[i], c.get(run.timeseries[i])) << c.name << "[" << i << "]";
  }
  // 64-bit counter kept exactly
  {
    const hid_t d = H5Dopen2(ts, "broken_bonds", H5P_DEFAULT);
    std::vector<std::uint64_t> b(run.timeseries.size());
    ASSERT_GE(H5Dread(d, H5T_NATIVE_UINT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, b.data()), 0);
    EXPECT_EQ(b[3], 5'000'000'003ULL);
    H5Dclose(d);
  }
  H5Gclose(ts);

  // /summary attributes
  const hid_t s = H5Gopen2(f, "summary", H5P_DEFAULT);
  ASSERT_GE(s, 0);
  EXPECT_EQ(rawDoubleAttr(s, "mean_normal_force"), 2.5);
  EXPECT_EQ(rawDoubleAttr(s, "normal_ci95_low"), 2.25);
  EXPECT_EQ(rawDoubleAttr(s, "normal_ci95_high"), 2.75);
  EXPECT_EQ(rawDoubleAttr(s, "mean_tangential_force"), 0.75);
  EXPECT_EQ(rawDoubleAttr(s, "tangential_ci95_low"), 0.7);
  EXPECT_EQ(rawDoubleAttr(s, "tangential_ci95_high"), 0.8);
  EXPECT_EQ(rawDoubleAttr(s, "window_start"), 1.2);
  EXPECT_EQ(rawDoubleAttr(s, "window_end"), 30.0);
  EXPECT_EQ(rawDoubleAttr(s, "tangential_to_normal"), 0.3);
  EXPECT_EQ(rawDoubleAttr(s, "batches"), 14);
  EXPECT_EQ(rawDoubleAttr(s, "angle_of_repose_deg"), 31.5);
  EXPECT_EQ(rawDoubleAttr(s, "bulk_density"), 650.25);
  H5Gclose(s);
  EXPECT_GE(H5Fclose(f), 0);
}

namespace {

// Three spheres touching: a pair contact (0, 1) and a wall contact of sphere 2; a second
// snapshot without contacts.
std::vector<pelletdem::solver::scenarios::ParticleSnapshot> snapshotsWithContacts() {
  using pelletdem::solver::Vec3;
  pelletdem::solver::scenarios::ParticleSnapshot s;
  s.time = 0.25;
  s.position = {Vec3(0, 0, 0.003), Vec3(0.006, 0, 0.003), Vec3(0.02, 0, 0.003)};
  s.velocity = s.angularVelocity = {Vec3(0.1, 0, 0), Vec3(0, 0.2, 0), Vec3(0, 0, 0.3)};
  s.orientation.assign(3, Eigen::Vector4d(1, 0, 0, 0));
  s.radius = {0.003, 0.003, 0.003};
  s.pellet = {0, 1, 2};
  s.compressiveForce = {1.5, 1.5, 0.75};
  s.wallVertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  s.wallTriangles = {{0, 1, 2}};
  s.wallOfTriangle = {0};
  s.wallNames = {"floor"};
  s.contactEnds = {s.position[0], s.position[1], s.position[2], Vec3(0.02, 0, 0)};
  s.contactSpheres = {{0, 1}, {2, -1}};
  s.contactWall = {-1, 0};
  s.contactNormalForce = {1.5, 0.75};
  s.contactTangentialForce = {Vec3(0, 0, 0.25), Vec3(0.125, 0, 0)};
  pelletdem::solver::scenarios::ParticleSnapshot later = s;
  later.time = 0.5;
  later.contactEnds.clear();
  later.contactSpheres.clear();
  later.contactWall.clear();
  later.contactNormalForce.clear();
  later.contactTangentialForce.clear();
  return {s, later};
}

// A run of snapshotsWithContacts() written to `store`.
StoredRun writeSnapshotRun(ResultsStore& store, const std::string& id) {
  StoredRun run = fullRun(id, 2);
  run.snapshots = snapshotsWithContacts();
  store.write(run);
  return run;
}

}  // namespace

TEST_F(StoreTest, SnapshotsAreCompressedAndCarryTheForceNetwork) {
  ResultsStore store(dir_ / "store");
  const StoredRun run = writeSnapshotRun(store, "snaps");
  const hid_t f = H5Fopen(store.pathOf("snaps").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  // every non-empty snapshot dataset chunked and deflated, each with its units
  for (const char* name : {"position", "velocity", "orientation", "compressive_force", "wall_vertices", "contact_ends",
                           "contact_lines", "contact_spheres", "contact_wall", "contact_normal_force",
                           "contact_tangential_force"}) {
    const hid_t d = H5Dopen2(f, (std::string("snapshots/00000/") + name).c_str(), H5P_DEFAULT);
    ASSERT_GE(d, 0) << name;
    const hid_t dcpl = H5Dget_create_plist(d);
    EXPECT_EQ(H5Pget_layout(dcpl), H5D_CHUNKED) << name;
    EXPECT_GT(H5Pget_filter_by_id2(dcpl, H5Z_FILTER_DEFLATE, nullptr, nullptr, nullptr, 0, nullptr, nullptr), -1)
        << name << " is not deflated";
    H5Pclose(dcpl);
    EXPECT_NE(rawStringAttr(d, "units"), "<missing>") << name;
    H5Dclose(d);
  }
  {
    const hid_t d = H5Dopen2(f, "snapshots/00000/contact_spheres", H5P_DEFAULT);
    std::int32_t v[4] = {};
    ASSERT_GE(H5Dread(d, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, v), 0);
    EXPECT_EQ((std::vector<std::int32_t>(v, v + 4)), (std::vector<std::int32_t>{0, 1, 2, -1}));
    H5Dclose(d);
    EXPECT_EQ(rawColumn(f, "snapshots/00000/contact_normal_force", "N", H5T_FLOAT), (std::vector<double>{1.5, 0.75}));
    EXPECT_TRUE(rawColumn(f, "snapshots/00001/contact_normal_force", "N", H5T_FLOAT).empty());
  }
  EXPECT_GE(H5Fclose(f), 0);

  const auto back = store.readSnapshots("snaps");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].contactEnds, run.snapshots[0].contactEnds);
  EXPECT_EQ(back[0].contactSpheres, run.snapshots[0].contactSpheres);
  EXPECT_EQ(back[0].contactWall, run.snapshots[0].contactWall);
  EXPECT_EQ(back[0].contactNormalForce, run.snapshots[0].contactNormalForce);
  EXPECT_EQ(back[0].contactTangentialForce, run.snapshots[0].contactTangentialForce);
  EXPECT_EQ(back[0].position, run.snapshots[0].position);
  EXPECT_EQ(back[0].wallNames, (std::vector<std::string>{"floor"}));
  EXPECT_TRUE(back[1].contactNormalForce.empty());

  // the sidecar: a line per contact; a snapshot without contacts has no contacts grid
  std::stringstream xdmf;
  xdmf << std::ifstream(store.xdmfPathOf("snaps")).rdbuf();
  EXPECT_NE(xdmf.str().find("<Grid Name=\"contacts_00000\""), std::string::npos);
  EXPECT_NE(xdmf.str().find("TopologyType=\"Polyline\" NumberOfElements=\"2\" NodesPerElement=\"2\""),
            std::string::npos);
  EXPECT_EQ(xdmf.str().find("contacts_00001"), std::string::npos);
}

TEST_F(StoreTest, SnapshotsOfAFileWithoutTheForceNetworkReadWithoutContacts) {
  ResultsStore store(dir_ / "store");
  const StoredRun run = writeSnapshotRun(store, "older");
  // the layout before the force network: no contact_* datasets
  const hid_t f = H5Fopen(store.pathOf("older").c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  for (const char* snap : {"snapshots/00000/", "snapshots/00001/"})
    for (const char* name : {"contact_ends", "contact_lines", "contact_spheres", "contact_wall", "contact_normal_force",
                             "contact_tangential_force"})
      ASSERT_GE(H5Ldelete(f, (std::string(snap) + name).c_str(), H5P_DEFAULT), 0);
  ASSERT_GE(H5Fclose(f), 0);
  const auto back = store.readSnapshots("older");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_TRUE(back[0].contactNormalForce.empty());
  EXPECT_EQ(back[0].compressiveForce, run.snapshots[0].compressiveForce);
}

TEST_F(StoreTest, RunWithoutSummaryOrSamples) {
  ResultsStore store(dir_ / "store");
  StoredRun run;
  run.runId = "queued1";
  run.state = "QUEUED";
  run.scenarioJson = "{}";
  run.createdAt = "2024-05-01T10:00:00Z";
  store.write(run);
  const StoredRun back = store.read("queued1");
  expectSameRun(back, run);
  EXPECT_FALSE(back.summary.has_value());
  const hid_t f = H5Fopen(store.pathOf("queued1").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_EQ(H5Lexists(f, "summary", H5P_DEFAULT), 0);
  const hid_t ts = H5Gopen2(f, "timeseries", H5P_DEFAULT);
  EXPECT_EQ(rawColumn(ts, "time", "s", H5T_FLOAT).size(), 0u);
  EXPECT_EQ(rawColumn(ts, "broken_bonds", "1", H5T_INTEGER).size(), 0u);
  H5Gclose(ts);
  H5Fclose(f);
}

TEST_F(StoreTest, LongScenarioJsonBeyondTheObjectHeaderLimit) {
  // a scenario with an embedded STL can exceed HDF5's 64 KiB compact attribute limit
  ResultsStore store(dir_ / "store");
  StoredRun run = fullRun("big-json");
  run.scenarioJson = "{\"stl\":\"" + std::string(300'000, 'x') + "\"}";
  store.write(run);
  EXPECT_EQ(store.read("big-json").scenarioJson, run.scenarioJson);
}

TEST_F(StoreTest, RewriteReplacesTheWholeFile) {
  ResultsStore store(dir_ / "store");
  StoredRun run = fullRun("r1", 10);
  run.state = "RUNNING";
  run.summary.reset();
  store.write(run);
  run = fullRun("r1", 3);
  store.write(run);
  expectSameRun(store.read("r1"), run);
}

TEST_F(StoreTest, ReadAllReturnsEveryRunAndReportsUnreadableFiles) {
  ResultsStore store(dir_ / "store");
  store.write(fullRun("c"));
  store.write(fullRun("a"));
  store.write(fullRun("b"));
  { std::ofstream(dir_ / "store" / "runs" / "broken.h5") << "not an HDF5 file"; }
  { std::ofstream(dir_ / "store" / "runs" / "notes.txt") << "ignored"; }
  std::vector<std::string> skipped;
  const auto all = store.readAll(&skipped);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].runId, "a");
  EXPECT_EQ(all[1].runId, "b");
  EXPECT_EQ(all[2].runId, "c");
  expectSameRun(all[1], fullRun("b"));
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_NE(skipped[0].find("broken"), std::string::npos) << skipped[0];
  EXPECT_EQ(store.readAll().size(), 3u);  // skipped list optional
}

TEST_F(StoreTest, MissingAndCorruptRunsGiveStoreErrorsWithoutHdf5Noise) {
  ResultsStore store(dir_ / "store");
  EXPECT_THROW((void)store.read("nope"), RunNotFound);
  EXPECT_FALSE(store.exists("nope"));
  { std::ofstream(store.pathOf("junk")) << "garbage garbage garbage"; }
  ::testing::internal::CaptureStderr();
  try {
    (void)store.read("junk");
    ADD_FAILURE() << "no error for a corrupt file";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("junk.h5"), std::string::npos) << e.what();
  }
  // HDF5's own error stack is silenced: the StoreError is the only report
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

TEST_F(StoreTest, UnwritableFolderGivesStoreError) {
  // a store below a regular file cannot be created (works as root too)
  { std::ofstream(dir_ / "plainfile") << "x"; }
  EXPECT_THROW(ResultsStore(dir_ / "plainfile" / "store"), StoreError);

  ResultsStore store(dir_ / "store");
  const fs::path runs = dir_ / "store" / "runs";
  if (::geteuid() != 0) {
    // permissions: refused by the kernel for a normal user
    fs::permissions(runs, fs::perms::owner_read | fs::perms::owner_exec);
    EXPECT_THROW(store.write(fullRun("x")), StoreError);
    EXPECT_THROW(ResultsStore(dir_ / "store"), StoreError);
    fs::permissions(runs, fs::perms::owner_all);
  }
  // root ignores permissions: take the folder away under a live store instead
  fs::remove_all(runs);
  { std::ofstream(runs) << "x"; }
  ::testing::internal::CaptureStderr();
  try {
    store.write(fullRun("x"));
    ADD_FAILURE() << "write into a missing folder succeeded";
  } catch (const StoreError& e) {
    EXPECT_NE(std::string(e.what()).find(".h5.tmp"), std::string::npos) << e.what();
  }
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

TEST_F(StoreTest, InvalidRunIdsAreRefusedBeforeAnyPathIsBuilt) {
  ResultsStore store(dir_ / "store");
  const std::vector<std::string> bad = {"../x", "", std::string(65, 'a'), "a/b", "a.b", "a b",
                                        "..",   "/etc/passwd", std::string("a\0b", 3), "é"};
  for (const auto& id : bad) {
    EXPECT_FALSE(ResultsStore::validRunId(id)) << id;
    StoredRun run = fullRun("ok");
    run.runId = id;
    EXPECT_THROW(store.write(run), InvalidRunId) << id;
    EXPECT_THROW((void)store.read(id), InvalidRunId) << id;
    EXPECT_THROW((void)store.pathOf(id), InvalidRunId) << id;
    EXPECT_FALSE(store.exists(id)) << id;
    EXPECT_THROW(store.writeCheckpoint(id, StoredCheckpoint{"v", 1, 0.5, "state"}), InvalidRunId) << id;
    EXPECT_THROW((void)store.readCheckpoint(id), InvalidRunId) << id;
  }
  EXPECT_TRUE(ResultsStore::validRunId(std::string(64, 'a')));
  EXPECT_TRUE(ResultsStore::validRunId("Run-2024_05-01"));
  // nothing was written anywhere
  EXPECT_TRUE(fs::is_empty(dir_ / "store" / "runs"));
  EXPECT_TRUE(fs::is_empty(dir_ / "store" / "checkpoints"));
  EXPECT_EQ(fileNames(dir_), std::set<std::string>{"store"});
  EXPECT_EQ(fileNames(dir_ / "store"), (std::set<std::string>{"checkpoints", "runs"}));
}

// A checkpoint reads back as written; a truncated or altered file is reported, never
// handed to the solver; a stale temporary is removed when the store opens.
TEST_F(StoreTest, CheckpointsRoundTripAndDamageIsDetected) {
  ResultsStore store(dir_ / "store");
  EXPECT_FALSE(store.readCheckpoint("r1").has_value());
  std::string state(100000, '\0');
  for (std::size_t i = 0; i < state.size(); ++i) state[i] = static_cast<char>(i * 7919 % 251);
  store.writeCheckpoint("r1", StoredCheckpoint{"1.2.3", fnv1a64("{}"), 4.25, state});
  store.writeCheckpoint("r1", StoredCheckpoint{"1.2.3", fnv1a64("{}"), 4.5, state});  // replaces it
  const auto c = store.readCheckpoint("r1");
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(c->solverVersion, "1.2.3");
  EXPECT_EQ(c->scenarioHash, fnv1a64("{}"));
  EXPECT_NE(fnv1a64("{}"), fnv1a64("{ }"));
  EXPECT_EQ(c->simulatedTime, 4.5);
  EXPECT_EQ(c->state, state);
  EXPECT_EQ(fileNames(dir_ / "store" / "checkpoints"), std::set<std::string>{"r1.ckpt"});
  const fs::path path = store.checkpointPathOf("r1");
  const auto size = fs::file_size(path);
  {  // one byte of the state altered: the checksum catches it
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size - 10));
    f.put('x');
  }
  EXPECT_THROW((void)store.readCheckpoint("r1"), StoreError);
  fs::resize_file(path, size / 2);  // truncated
  EXPECT_THROW((void)store.readCheckpoint("r1"), StoreError);
  fs::resize_file(path, 3);  // not even a header
  EXPECT_THROW((void)store.readCheckpoint("r1"), StoreError);
  store.removeCheckpoint("r1");
  EXPECT_FALSE(store.readCheckpoint("r1").has_value());
  std::ofstream(dir_ / "store" / "checkpoints" / ".r2.ckpt.tmp") << "half";
  ResultsStore reopened(dir_ / "store");
  EXPECT_TRUE(fs::is_empty(dir_ / "store" / "checkpoints"));
}

TEST_F(StoreTest, ReservedAttributeNamesAreRefused) {
  ResultsStore store(dir_ / "store");
  StoredRun run = fullRun("r");
  run.attributes["state"] = "SUCCEEDED";
  EXPECT_THROW(store.write(run), StoreError);
  run = fullRun("r");
  run.summary->extras["mean_normal_force"] = 1;
  EXPECT_THROW(store.write(run), StoreError);
  EXPECT_TRUE(fs::is_empty(dir_ / "store" / "runs"));
}

TEST_F(StoreTest, LeftOverTemporaryIsRemovedOnOpenAndNeverRead) {
  const fs::path runs = dir_ / "store" / "runs";
  {
    ResultsStore store(dir_ / "store");
    store.write(fullRun("done"));
  }
  // a write that died: half a file under the temporary names
  { std::ofstream(runs / ".done.h5.tmp") << "\x89HDF\r\n\x1a\n half"; }
  { std::ofstream(runs / ".other.h5.tmp") << "half"; }
  ResultsStore store(dir_ / "store");
  EXPECT_EQ(fileNames(runs), std::set<std::string>{"done.h5"});
  EXPECT_FALSE(store.exists("other"));
  std::vector<std::string> skipped;
  const auto all = store.readAll(&skipped);
  ASSERT_EQ(all.size(), 1u);
  expectSameRun(all[0], fullRun("done"));
  EXPECT_TRUE(skipped.empty());
}

TEST_F(StoreTest, KilledWriteLeavesThePreviousVersionIntact) {
  const fs::path root = dir_ / "store";
  ResultsStore store(root);
  const StoredRun v1 = fullRun("victim", 20);
  store.write(v1);

  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  // the child's temporary (its name carries the writer's pid)
  const fs::path tmp = root / "runs" / (".victim." + std::to_string(child) + ".h5.tmp");
  if (child == 0) {
    // child: rewrite the run with a large time series (~100 MB) and get killed half-way
    int rc = 0;
    try {
      StoredRun big = fullRun("victim", 0);
      big.state = "RUNNING";
      big.timeseries.resize(1'000'000, sample(1));
      ResultsStore(root).write(big);
      rc = 3;  // finished before the kill: the test could not kill it mid-write
    } catch (...) {
      rc = 4;
    }
    ::_exit(rc);
  }
  // parent: wait until the temporary has data in it, then SIGKILL the writer
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  bool sawTemp = false;
  while (std::chrono::steady_clock::now() < deadline) {
    std::error_code ec;
    if (fs::exists(tmp, ec) && fs::file_size(tmp, ec) > (1u << 20)) {
      sawTemp = true;
      break;
    }
    int status = 0;
    if (::waitpid(child, &status, WNOHANG) == child) {
      FAIL() << "writer ended before it could be killed, status " << status;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(sawTemp) << "temporary file never appeared";
  ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;

  // the half file exists only under the temporary name; the final name holds version 1
  EXPECT_TRUE(fs::exists(tmp));
  expectSameRun(store.read("victim"), v1);
  // raw check: the final file is a complete HDF5 file with v1's 20 samples
  const hid_t f = H5Fopen(store.pathOf("victim").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(f, 0);
  EXPECT_EQ(rawStringAttr(f, "state"), "SUCCEEDED");
  const hid_t ts = H5Gopen2(f, "timeseries", H5P_DEFAULT);
  EXPECT_EQ(rawColumn(ts, "time", "s", H5T_FLOAT).size(), 20u);
  H5Gclose(ts);
  H5Fclose(f);

  // reopening the store (server restart) clears the stale temporary
  ResultsStore reopened(root);
  EXPECT_FALSE(fs::exists(tmp));
  std::vector<std::string> skipped;
  const auto all = reopened.readAll(&skipped);
  ASSERT_EQ(all.size(), 1u);
  expectSameRun(all[0], v1);
  EXPECT_TRUE(skipped.empty());
}

// ---- one server per store, the journal, range reads, damaged files, a silent HDF5 ----

TEST_F(StoreTest, OneServerPerStoreTheLockNamesItsHolder) {
  const fs::path root = dir_ / "store";
  {
    ResultsStore first(root, true);
    first.setLockText("pelletdemd pid 4242, listening on 127.0.0.1:1234\nrun r-x rotate 0.1\n");
    try {
      ResultsStore second(root, true);
      ADD_FAILURE() << "a second holder took the lock";
    } catch (const StoreLockedError& e) {
      EXPECT_NE(std::string(e.what()).find("is in use by pelletdemd pid 4242, listening on 127.0.0.1:1234"),
                std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("one server per store"), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "one line: " << e.what();
    }
    // a reader without the lock leaves a living writer's temporary alone (the parent process
    // stands for the writer: it lives)
    { std::ofstream(root / "runs" / (".r-live." + std::to_string(::getppid()) + ".h5.tmp")) << "half"; }
    ResultsStore reader(root);
    EXPECT_TRUE(fs::exists(root / "runs" / (".r-live." + std::to_string(::getppid()) + ".h5.tmp")));
  }
  // released with its holder; the next one reads what the last one left (its heartbeat)
  ResultsStore next(root, true);
  EXPECT_NE(next.previousLockText().find("run r-x rotate 0.1"), std::string::npos) << next.previousLockText();
  EXPECT_FALSE(fs::exists(root / "runs" / (".r-live." + std::to_string(::getppid()) + ".h5.tmp")));
}

TEST_F(StoreTest, JournalRoundTripsAndSurvivesATornLine) {
  ResultsStore store(dir_ / "store", true);
  store.appendJournal({"r-a", {{"state", "FAILED"}, {"error", "quote \" backslash \\ newline \n tab \t"}}});
  store.appendJournal({"r-b", {{"state", "CANCELLED"}}});
  { std::ofstream(dir_ / "store" / "journal", std::ios::app) << "{\"run_id\":\"r-c\",\"sta"; }  // a torn append
  auto all = store.readJournal();
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].runId, "r-a");
  EXPECT_EQ(all[0].fields.at("error"), "quote \" backslash \\ newline \n tab \t");
  EXPECT_EQ(all[1].fields.at("state"), "CANCELLED");
  store.rewriteJournal({all[1]});
  all = store.readJournal();
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].runId, "r-b");
  // room is kept allocated ahead of the journal's end (a full disk still takes records)
  struct stat st {};
  ASSERT_EQ(::stat((dir_ / "store" / "journal").c_str(), &st), 0);
  EXPECT_GE(st.st_blocks * 512, st.st_size + (1 << 19));
}

TEST_F(StoreTest, ReadSeriesReadsARange) {
  ResultsStore store(dir_ / "store");
  store.write(fullRun("long", 25000));
  std::size_t total = 0;
  const auto page = store.readSeries("long", 10000, 10000, &total);
  EXPECT_EQ(total, 25000u);
  ASSERT_EQ(page.size(), 10000u);
  const auto all = store.read("long").timeseries;
  EXPECT_EQ(page.front().time, all[10000].time);
  EXPECT_EQ(page.back().kineticEnergy, all[19999].kineticEnergy);
  EXPECT_EQ(page.back().zonePellets[1], all[19999].zonePellets[1]);  // a zone column: its element
  EXPECT_EQ(page.front().zoneMeanNormalForce[0], all[10000].zoneMeanNormalForce[0]);
  EXPECT_EQ(store.readSeries("long", 24990, 10000, &total).size(), 10u);
  EXPECT_TRUE(store.readSeries("long", 25000, 10, &total).empty());
  // without series: the count and the last sample only
  const auto light = store.readAll(nullptr, nullptr, false);
  ASSERT_EQ(light.size(), 1u);
  EXPECT_EQ(light[0].sampleCount, 25000u);
  ASSERT_EQ(light[0].timeseries.size(), 1u);
  EXPECT_EQ(light[0].timeseries[0].time, all.back().time);
}

TEST_F(StoreTest, DamagedFilesAreReportedWithAReasonWithoutPaths) {
  ResultsStore store(dir_ / "store");
  store.write(fullRun("good"));
  { std::ofstream(store.pathOf("broken")) << "not hdf5 at all"; }
  std::vector<DamagedRun> damaged;
  const auto all = store.readAll(nullptr, &damaged);
  ASSERT_EQ(all.size(), 1u);
  ASSERT_EQ(damaged.size(), 1u);
  EXPECT_EQ(damaged[0].runId, "broken");
  EXPECT_NE(damaged[0].reason.find("not an HDF5 file"), std::string::npos) << damaged[0].reason;
  EXPECT_EQ(damaged[0].reason.find(dir_.string()), std::string::npos) << damaged[0].reason;
  EXPECT_EQ(damaged[0].modifiedAt.size(), 24u) << damaged[0].modifiedAt;
}

TEST_F(StoreTest, Hdf5StaysSilentOnEveryThread) {
  // Debian's HDF5 is thread-safe: each thread has its own error stack and printing setting
  ResultsStore store(dir_ / "store");
  { std::ofstream(store.pathOf("junk")) << "garbage garbage garbage"; }
  ::testing::internal::CaptureStderr();
  std::thread t([&] {
    try {
      (void)store.read("junk");
    } catch (const StoreError& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
    }
  });
  t.join();
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
}

TEST(StoreErrorSummary, SaysWhyWithoutPaths) {
  EXPECT_EQ(storeErrorSummary("run 'x': cannot flush '/srv/store/runs/.x.1.h5.tmp' (HDF5: file write failed (No "
                              "space left on device))"),
            "No space left on device");
  EXPECT_EQ(storeErrorSummary("cannot create '/a/b': Read-only file system"), "Read-only file system");
  EXPECT_EQ(storeErrorSummary("something else"), "I/O error");
}
