// server/manager/run_execution on MemoryRunStore with the real solver (a 36-pellet can for
// 0.1 s): a run's life on its worker, the thread share and the watchdog's list it holds while
// it runs, a set-up that throws, a run cancelled before its worker took it, and the checkpoint
// a resumed run picks.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <tuple>

#include "server/manager/run_execution.hpp"
#include "server/manager/watch_fanout.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;
namespace sc = pelletdem::solver::scenarios;

const std::string kId = "r-20260101T000000-00000a";

/// What RunManager gives executeRun, on a MemoryRunStore; no watchdog thread.
struct Fixture {
  MemoryRunStore store;
  RunPersistence persistence{store};
  WorkerPool pool{{2, 1, true}};
  Watchdog watchdog{{0, [] { return 0.0; }, 0.1, 5.0, {}}, persistence, [](LiveRun&) {}};
  ExecutionContext context{persistence, pool, watchdog, 2.0, 0, [] { return 0.0; }};
};

std::shared_ptr<LiveRun> queuedRun(const std::string& scenarioJson = "{}") {
  auto r = std::make_shared<LiveRun>();
  r->run.runId = kId;
  r->run.state = "QUEUED";
  r->run.scenarioJson = scenarioJson;
  sc::ScenarioSpec& s = r->request.spec;
  s = sc::defaultScenario(sc::ScenarioKind::TumblingCan);
  s.timeStep = 1e-5;
  s.settleTime = 0.05;
  s.duration = 0.1;
  s.steadyStart = 0.02;
  s.sampleMass = 0.1;
  r->request.duration = 0.1;
  return r;
}

std::vector<std::string> statesWritten(const MemoryRunStore& store) {
  std::vector<std::string> out;
  for (const auto& w : store.writes()) out.push_back(w.state);
  return out;
}

TEST(RunExecution, AQueuedRunRunsToItsEndAndPublishesWhatItsFileHolds) {
  Fixture f;
  auto r = queuedRun();
  std::atomic<int> wakes{0};
  std::atomic<int> maxThreads{0};
  auto sub = subscribeWatcher(*r, [&] {
    ++wakes;
    maxThreads = std::max(maxThreads.load(), r->share.threads.load());
  });
  executeRun(r, f.context);
  EXPECT_EQ(r->state, RunState::Succeeded) << r->run.error;
  EXPECT_EQ(statesWritten(f.store), (std::vector<std::string>{"RUNNING", "SUCCEEDED"}));
  const StoredRun file = f.store.read(kId);
  EXPECT_GE(file.timeseries.size(), 9u);
  ASSERT_TRUE(file.summary.has_value());
  EXPECT_EQ(file.attributes.at("pellets"), "36");
  // the record keeps only the count and the latest sample: the series is in the file
  EXPECT_TRUE(r->samplesOnDisk);
  EXPECT_TRUE(r->samples.empty());
  EXPECT_EQ(r->diskSampleCount, file.timeseries.size());
  EXPECT_EQ(r->diskLatest->time, file.timeseries.back().time);
  EXPECT_EQ(r->phase, "rotate");
  EXPECT_FALSE(r->finishing);
  // while it ran it held the idle worker's thread too, and gave it back
  EXPECT_EQ(maxThreads.load(), 2);
  EXPECT_EQ(f.pool.lentCount(), 0u);
  EXPECT_TRUE(f.watchdog.watched().empty());
  EXPECT_GE(wakes.load(), 10) << "a wake per sample at least";
}

TEST(RunExecution, ARunNoLongerQueuedIsLeftAsItIs) {
  Fixture f;
  auto r = queuedRun();
  r->state = RunState::Cancelled;  // cancelled after its worker took it from the queue
  r->run.state = "CANCELLED";
  executeRun(r, f.context);
  EXPECT_EQ(r->state, RunState::Cancelled);
  EXPECT_TRUE(f.store.writes().empty());
}

TEST(RunExecution, ASetUpThatThrowsEndsFailedAndJournaled) {
  Fixture f;
  auto r = queuedRun();
  r->request.materialize = [](sc::ScenarioSpec&) { throw std::runtime_error("the chute's STL is gone"); };
  executeRun(r, f.context);
  EXPECT_EQ(r->state, RunState::Failed);
  EXPECT_EQ(r->run.error, "invalid set-up: the chute's STL is gone");
  EXPECT_EQ(f.store.read(kId).state, "FAILED");
  const auto j = f.store.readJournal();
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0].fields.at("error"), r->run.error);
}

TEST(RunExecution, AResumedRunStartsAgainWhenItsCheckpointDoesNotFit) {
  for (const auto& [version, scenario, from] :
       {std::tuple{std::string("0.0.1"), std::string("{}"), std::string("start (checkpoint of solver 0.0.1)")},
        std::tuple{std::string(PELLETDEM_VERSION), std::string("{\"other\":1}"),
                   std::string("start (checkpoint of another scenario)")}}) {
    Fixture f;
    StoredCheckpoint c;
    c.solverVersion = version;
    c.scenarioHash = fnv1a64(scenario);
    c.state = "not a state";
    f.store.writeCheckpoint(kId, c);
    auto r = queuedRun("{}");
    r->resume = true;
    executeRun(r, f.context);
    EXPECT_EQ(r->state, RunState::Succeeded) << r->run.error;
    EXPECT_EQ(r->run.attributes.at("resumed_from"), from);
    EXPECT_FALSE(f.store.readCheckpoint(kId).has_value()) << "a finished run's checkpoint is removed";
  }
  Fixture f;
  auto r = queuedRun();
  r->resume = true;
  executeRun(r, f.context);
  EXPECT_EQ(r->run.attributes.at("resumed_from"), "start (no checkpoint)");
}

}  // namespace
