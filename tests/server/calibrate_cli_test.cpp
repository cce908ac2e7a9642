// `pelletdem calibrate` end to end: the real pelletdemd (port 0, temporary store, 2 workers)
// driven by the real pelletdem client, with a base scenario that shrinks both calibration tests
// (sphere_equivalent pellets, a small box and can, short flow / rest times); and the refused
// option values (one line, exit 1, naming the option) that fail before any server is reached.
#include <gtest/gtest.h>

#include <cmath>
#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/server/process_harness.hpp"

namespace {

using namespace pelletdem::testing;

/// The two sub-runs made cheap (~40 s a point on 2 cores): a smaller box and can, one sphere
/// per pellet, short flow / rest times. Small enough to be fast, big enough for an angle fit.
const char* kBase = R"({"pelletModel": "sphere_equivalent",
  "ledgeTest": {"width": 0.16, "depth": 0.06, "height": 0.20, "doorHeight": 0.16, "fillHeight": 0.11,
                "flowTime": 1.0},
  "liftingCan": {"diameter": 0.20, "height": 0.16, "fillHeight": 0.13, "restTime": 0.3}})";

const google::protobuf::Value* field(const google::protobuf::Struct& s, const std::string& k) {
  const auto it = s.fields().find(k);
  return it == s.fields().end() ? nullptr : &it->second;
}

void expectPoint(const google::protobuf::Struct& p) {
  for (const char* k : {"mu_s", "mu_r", "ledge_angle_deg", "lifting_can_angle_deg"}) {
    const auto* v = field(p, k);
    ASSERT_NE(v, nullptr) << k;
    EXPECT_TRUE(v->has_number_value()) << k << " is not a number";
  }
  const auto* within = field(p, "within_both");
  ASSERT_NE(within, nullptr);
  EXPECT_TRUE(within->has_bool_value());
  const auto* rank = field(p, "rank_sum");
  ASSERT_NE(rank, nullptr);
  if (within->bool_value()) {
    ASSERT_TRUE(rank->has_number_value());
    EXPECT_EQ(rank->number_value(), static_cast<int>(rank->number_value()));
    EXPECT_GE(rank->number_value(), 2);
  } else {
    EXPECT_TRUE(rank->has_null_value());
  }
  const auto* ids = field(p, "run_ids");
  ASSERT_NE(ids, nullptr);
  ASSERT_TRUE(ids->has_struct_value());
  for (const char* k : {"ledge", "lifting_can"}) {
    const auto* id = field(ids->struct_value(), k);
    ASSERT_NE(id, nullptr) << k;
    EXPECT_EQ(id->string_value().rfind("r-", 0), 0u) << k;
  }
}

TEST(Calibrate, TinySweepOnTheService) {
  const fs::path dir = tempDir("calibrate");
  std::ofstream(dir / "base.json") << kBase;
  // a queue of one: the 4 sub-runs exceed what the server queues at once (2 running + 1 queued);
  // a sweep is admitted by its own limit (--max-sweep-runs), not the queue's
  Daemon d(dir / "store", {"--workers", "2", "--threads-per-run", "1", "--max-queue", "1"});
  const Result r = cli(d.address(), {"calibrate", "--mu-s", "0.3:0.4:0.1", "--mu-r", "0.04:0.04:0.01", "--file",
                                     (dir / "base.json").string(), "--format", "json"},
                       240s);
  ASSERT_EQ(r.rc, 0) << r.err;
  // a progress line per finished sub-run
  EXPECT_NE(r.err.find("[4/4] "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("ledge mu_s=0.30 mu_r=0.04 -> "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("lifting-can mu_s=0.40 mu_r=0.04 -> "), std::string::npos) << r.err;
  google::protobuf::Struct doc;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &doc).ok()) << r.out;
  const auto* points = field(doc, "points");
  ASSERT_NE(points, nullptr) << r.out;
  ASSERT_TRUE(points->has_list_value());
  ASSERT_EQ(points->list_value().values_size(), 2) << r.out;
  std::vector<double> muS;
  bool seenOutside = false;
  for (const auto& p : points->list_value().values()) {
    ASSERT_TRUE(p.has_struct_value());
    expectPoint(p.struct_value());
    muS.push_back(field(p.struct_value(), "mu_s")->number_value());
    // best first: no point inside both after one outside
    const bool within = field(p.struct_value(), "within_both")->bool_value();
    if (!within) seenOutside = true;
    EXPECT_FALSE(within && seenOutside) << r.out;
  }
  std::sort(muS.begin(), muS.end());
  EXPECT_DOUBLE_EQ(muS[0], 0.3);
  EXPECT_DOUBLE_EQ(muS[1], 0.4);
  const auto* best = field(doc, "best");
  ASSERT_NE(best, nullptr) << r.out;
  if (best->has_struct_value()) {
    expectPoint(best->struct_value());
    EXPECT_TRUE(field(best->struct_value(), "within_both")->bool_value());
  } else {
    EXPECT_TRUE(best->has_null_value());
  }
  // the same sweep again: every sub-run is in the store already, nothing is run, same table
  const Result again = cli(d.address(), {"calibrate", "--mu-s", "0.3:0.4:0.1", "--mu-r", "0.04:0.04:0.01", "--file",
                                         (dir / "base.json").string(), "--format", "json"},
                           60s);
  ASSERT_EQ(again.rc, 0) << again.err;
  EXPECT_NE(again.err.find("4 of 4 sub-runs reused from the store"), std::string::npos) << again.err;
  EXPECT_NE(again.err.find("deg, reused (run "), std::string::npos) << again.err;
  google::protobuf::Struct docAgain;  // the same table (the printer's key order is a map's)
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(again.out, &docAgain).ok()) << again.out;
  EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(doc, docAgain)) << again.out << "\n" << r.out;
  fs::remove_all(dir);
}

// Replicates per point. Two seeds of one point: four sub-runs, the point's angle per
// test is the mean of its two runs' angles (read back from the server) with their spread.
TEST(Calibrate, ReplicatesAverageSeedsPerPoint) {
  const fs::path dir = tempDir("calibrate-rep");
  std::ofstream(dir / "base.json") << kBase;
  Daemon d(dir / "store", {"--workers", "2", "--threads-per-run", "1"});
  const Result r = cli(d.address(), {"calibrate", "--mu-s", "0.4:0.4:0.1", "--mu-r", "0.04:0.04:0.01", "--file",
                                     (dir / "base.json").string(), "--replicates", "2", "--format", "json"},
                       240s);
  ASSERT_EQ(r.rc, 0) << r.err;
  EXPECT_NE(r.err.find("[4/4] "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("x 2 seeds"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("ledge mu_s=0.40 mu_r=0.04 seed+1 -> "), std::string::npos) << r.err;
  google::protobuf::Struct doc;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &doc).ok()) << r.out;
  const auto& point = field(doc, "points")->list_value().values(0).struct_value();
  expectPoint(point);
  EXPECT_EQ(field(point, "replicates")->number_value(), 2);
  const auto& ids = field(point, "replicate_run_ids")->struct_value();
  for (const auto& [test, key] : {std::pair<std::string, std::string>{"ledge", "ledge_angle_deg"},
                                  {"lifting_can", "lifting_can_angle_deg"}}) {
    const auto& list = field(ids, test)->list_value();
    ASSERT_EQ(list.values_size(), 2) << test;
    std::vector<double> a;
    std::vector<std::string> seeds;
    for (const auto& id : list.values()) {
      const Result st = cli(d.address(), {"status", id.string_value(), "--json"});
      ASSERT_EQ(st.rc, 0) << st.err;
      google::protobuf::Struct run;
      ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(st.out, &run).ok()) << st.out;
      a.push_back(field(field(field(run, "summary")->struct_value(), "extras")->struct_value(),
                        "angle_of_repose_deg")
                      ->number_value());
      const auto* seed = field(field(run, "scenario")->struct_value(), "seed");
      ASSERT_NE(seed, nullptr) << st.out;
      seeds.push_back(seed->string_value());
    }
    EXPECT_NE(list.values(0).string_value(), list.values(1).string_value());
    // seed, seed + 1 (each pour shifts every pellet off its slot by the seed's draws, for every
    // model: the replicates are different runs)
    EXPECT_EQ(std::stoull(seeds[1]), std::stoull(seeds[0]) + 1) << test;
    EXPECT_NE(a[0], a[1]) << test;
    EXPECT_NEAR(field(point, key)->number_value(), 0.5 * (a[0] + a[1]), 1e-9) << test;
    const double sd = std::abs(a[0] - a[1]) / std::sqrt(2.0);
    EXPECT_NEAR(field(point, key.substr(0, key.size() - 4) + "_sd_deg")->number_value(), sd, 1e-9) << test;
  }
  fs::remove_all(dir);
}

TEST(Calibrate, BadOptionsAreOneLineNamingTheOption) {
  // refused before any server is contacted (127.0.0.1:1 is never reachable)
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--mu-s", "0.5:0.2:0.1"}, "--mu-s"},      // stop < start
      {{"--mu-r", "0:0.05:0"}, "--mu-r"},         // step 0
      {{"--mu-r", "0:0.05:-0.01"}, "--mu-r"},     // negative step
      {{"--mu-s", "0.2:0.5"}, "--mu-s"},          // two fields
      {{"--mu-s", "a:b:c"}, "--mu-s"},            // not numbers
      {{"--ledge", "43:40:41"}, "--ledge"},       // LOW > HIGH
      {{"--lifting-can", "20:30"}, "--lifting-can"},
      {{"--mu-s", "0:1:0.001"}, "--max-points"},  // 1001 x 6 points
      {{"--replicates", "0"}, "--replicates"},
      {{"--replicates", "11"}, "--replicates"},
  };
  for (const auto& [args, option] : cases) {
    std::vector<std::string> a = {"calibrate"};
    a.insert(a.end(), args.begin(), args.end());
    const Result r = cli("127.0.0.1:1", a, 30s);
    EXPECT_EQ(r.rc, 1) << args[1];
    EXPECT_EQ(lines(r.err), 1) << r.err;
    EXPECT_EQ(r.err.rfind("pelletdem: error: ", 0), 0u) << r.err;
    EXPECT_NE(r.err.find(option), std::string::npos) << r.err;
  }
  // the grid-size refusal names both grids
  const Result big = cli("127.0.0.1:1", {"calibrate", "--mu-s", "0:1:0.01", "--max-points", "10"}, 30s);
  EXPECT_EQ(big.rc, 1);
  EXPECT_NE(big.err.find("--mu-s"), std::string::npos) << big.err;
  EXPECT_NE(big.err.find("--mu-r"), std::string::npos) << big.err;
}

}  // namespace
