// server/run: run ids, timestamps, the record completed from an outcome and the end-of-run
// write over a sink that refuses what the test says.
#include <gtest/gtest.h>

#include <functional>
#include <regex>
#include <set>

#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"

namespace {

using namespace pelletdem::server;
namespace sc = pelletdem::solver::scenarios;

TEST(RunRecord, IdsAndTimestampsHaveTheirFormats) {
  EXPECT_TRUE(std::regex_match(newRunId("r"), std::regex("r-[0-9]{8}T[0-9]{6}-[0-9a-f]{6}")));
  EXPECT_TRUE(std::regex_match(newRunId("local"), std::regex("local-[0-9]{8}T[0-9]{6}-[0-9a-f]{6}")));
  EXPECT_TRUE(ResultsStore::validRunId(newRunId("local")));
  std::set<std::string> ids;
  for (int i = 0; i < 100; ++i) ids.insert(newRunId("r"));
  EXPECT_GT(ids.size(), 95u);  // 24 random bits each
  const auto t = std::chrono::system_clock::time_point(std::chrono::milliseconds(1740830400123));
  EXPECT_EQ(isoTimestamp(t), "2025-03-01T12:00:00.123Z");
  EXPECT_EQ(isoTimestamp(t, TimestampPrecision::Seconds), "2025-03-01T12:00:00Z");
  EXPECT_EQ(isoNow().size(), 24u);
  EXPECT_EQ(isoNow(TimestampPrecision::Seconds).size(), 20u);
}

TEST(RunRecord, NewRecordCarriesTheLabels) {
  const StoredRun r = newRunRecord("r-1", RunState::Queued,
                                   {"{}", "chute", "simple", "ctype", {{"friction_from", "r-0"}}}, "2025");
  EXPECT_EQ(r.runId, "r-1");
  EXPECT_EQ(r.state, "QUEUED");
  EXPECT_EQ(r.scenarioJson, "{}");
  EXPECT_EQ(r.scenarioKind, "chute");
  EXPECT_EQ(r.pelletModel, "simple");
  EXPECT_EQ(r.chuteType, "ctype");
  EXPECT_EQ(r.attributes.at("friction_from"), "r-0");
  EXPECT_EQ(r.createdAt, "2025");
  EXPECT_EQ(r.solverVersion, PELLETDEM_VERSION);
}

sc::ScenarioResult result(bool cancelled, std::size_t samples) {
  sc::ScenarioResult r;
  r.cancelled = cancelled;
  r.samples.resize(samples);
  r.summary.normal.mean = 1.5;
  r.pellets = 3;
  r.spheres = 9;
  r.steps = 1000;
  r.warnings = {"first", "second"};
  r.snapshots.resize(2);
  return r;
}

TEST(RunRecord, OutcomesEndInTheirStates) {
  {
    StoredRun run;
    RunOutcome o;
    o.result = result(false, 4);
    EXPECT_EQ(finishRunRecord(run, o, "t1", 2.5), RunState::Succeeded);
    EXPECT_EQ(run.state, "SUCCEEDED");
    EXPECT_EQ(run.progress, 1.0);
    ASSERT_TRUE(run.summary);
    EXPECT_EQ(run.summary->normal.mean, 1.5);
    EXPECT_EQ(run.timeseries.size(), 4u);
    EXPECT_EQ(run.snapshots.size(), 2u);
    EXPECT_TRUE(o.result->snapshots.empty()) << "moved, not copied";
    EXPECT_EQ(run.attributes.at("pellets"), "3");
    EXPECT_EQ(run.attributes.at("spheres"), "9");
    EXPECT_EQ(run.attributes.at("steps"), "1000");
    EXPECT_EQ(run.attributes.at("warnings"), "first\nsecond");
    EXPECT_EQ(warningsFromAttribute(run.attributes.at("warnings")), (std::vector<std::string>{"first", "second"}));
    EXPECT_EQ(run.finishedAt, "t1");
    EXPECT_EQ(run.wallSeconds, 2.5);
  }
  {
    StoredRun run;
    RunOutcome o;
    o.error = "simulation failed: boom";
    EXPECT_EQ(finishRunRecord(run, o, "t", 1), RunState::Failed);
    EXPECT_EQ(run.error, "simulation failed: boom");
    EXPECT_FALSE(run.summary);
    EXPECT_EQ(run.attributes.count("pellets"), 0u);
  }
  {
    StoredRun run;
    run.timeseries.resize(5);  // more than the result holds: kept
    RunOutcome o;
    o.result = result(true, 3);
    EXPECT_EQ(finishRunRecord(run, o, "t", 1), RunState::Cancelled);
    EXPECT_EQ(run.state, "CANCELLED");
    EXPECT_EQ(run.timeseries.size(), 5u);
    EXPECT_FALSE(run.summary);
    EXPECT_EQ(run.progress, 0.0);
  }
  {
    StoredRun run;
    RunOutcome o;
    o.result = result(true, 3);
    o.interrupted = true;
    EXPECT_EQ(finishRunRecord(run, o, "t", 1), RunState::Interrupted);
    EXPECT_EQ(run.error, "interrupted by a server shutdown");
  }
  {
    StoredRun run;
    RunOutcome o;
    o.result = result(true, 3);
    o.interrupted = true;
    o.stopReason = "ran past its wall-time limit";
    EXPECT_EQ(finishRunRecord(run, o, "t", 1), RunState::Failed);
    EXPECT_EQ(run.error, "ran past its wall-time limit");
  }
  {
    StoredRun run;
    RunOutcome o;
    o.result = result(false, 3);
    o.stopReason = "asked too late";  // the run had finished: its result stands
    EXPECT_EQ(finishRunRecord(run, o, "t", 1), RunState::Succeeded);
  }
}

/// Records what it is asked; refuses writes while `refuse` says so.
struct FakeSink : FinishedRunSink {
  std::function<bool(const StoredRun&)> refuse = [](const StoredRun&) { return false; };
  std::vector<std::string> calls;
  std::vector<StoredRun> written;
  bool journal(const std::string& runId, const std::map<std::string, std::string>& fields) override {
    calls.push_back("journal " + runId + " " + fields.at("state") + " " + fields.at("error"));
    return true;
  }
  bool write(const StoredRun& run) override {
    calls.push_back("write " + run.state + " " + std::to_string(run.timeseries.size()));
    if (refuse(run)) return false;
    written.push_back(run);
    return true;
  }
  std::string problem() override { return "No space left on device"; }
};

StoredRun finished(const char* state) {
  StoredRun r;
  r.runId = "r-1";
  r.state = state;
  r.timeseries.resize(7);
  r.snapshots.resize(1);
  r.summary.emplace();
  return r;
}

TEST(RunRecord, EndOfRunWriteJournalsFailedAndCancelledFirst) {
  for (const char* state : {"SUCCEEDED", "FAILED", "CANCELLED", "INTERRUPTED"}) {
    FakeSink sink;
    StoredRun run = finished(state);
    const auto w = writeFinishedRun(sink, run);
    EXPECT_TRUE(w.stored);
    EXPECT_EQ(w.state, runStateFromName(state));
    const bool journaled = std::string(state) == "FAILED" || std::string(state) == "CANCELLED";
    ASSERT_EQ(sink.calls.size(), journaled ? 2u : 1u) << state;
    if (journaled) {
      EXPECT_EQ(sink.calls[0], std::string("journal r-1 ") + state + " ");
    }
    EXPECT_EQ(sink.calls.back(), std::string("write ") + state + " 7");
    EXPECT_EQ(run.timeseries.size(), 7u);
  }
}

TEST(RunRecord, RefusedEndOfRunWriteEndsFailedWithTheReason) {
  FakeSink sink;
  sink.refuse = [](const StoredRun& r) { return !r.timeseries.empty(); };  // only the smaller record fits
  StoredRun run = finished("SUCCEEDED");
  const auto w = writeFinishedRun(sink, run);
  EXPECT_FALSE(w.stored);
  EXPECT_TRUE(w.recordStored);
  EXPECT_EQ(w.state, RunState::Failed);
  EXPECT_EQ(run.state, "FAILED");
  EXPECT_EQ(run.error, "the result could not be stored (No space left on device)");
  EXPECT_FALSE(run.summary);
  EXPECT_TRUE(run.timeseries.empty());
  EXPECT_TRUE(run.snapshots.empty());
  EXPECT_EQ(sink.calls, (std::vector<std::string>{
                            "write SUCCEEDED 7",
                            "journal r-1 FAILED the result could not be stored (No space left on device)",
                            "write FAILED 0"}));
  FakeSink none;
  none.refuse = [](const StoredRun&) { return true; };
  StoredRun again = finished("CANCELLED");
  const auto w2 = writeFinishedRun(none, again);
  EXPECT_FALSE(w2.stored);
  EXPECT_FALSE(w2.recordStored);
  EXPECT_EQ(none.calls.front(), "journal r-1 CANCELLED ");
}

}  // namespace
