// server/manager/recovery on MemoryRunStore: what a restart makes of the runs the last server
// left open, of its journal and of its last heartbeat.
#include <gtest/gtest.h>

#include "server/manager/recovery.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;

const std::string kA = "r-20260101T000000-00000a", kB = "r-20260101T000000-00000b";

void put(MemoryRunStore& store, const std::string& id, const std::string& state,
         std::map<std::string, std::string> attributes = {}) {
  StoredRun r;
  r.runId = id;
  r.state = state;
  r.createdAt = "2026-01-01T00:00:00.000Z";
  r.attributes = std::move(attributes);
  r.timeseries.resize(2);
  r.timeseries[1].time = 0.02;
  store.write(r);
}

TEST(Recovery, TheJournalsEndStateWinsOverAnOpenFileAndIsCompacted) {
  MemoryRunStore store;
  put(store, kA, "RUNNING");
  store.appendJournal({kA, {{"state", "CANCELLED"}, {"finished_at", "2026-01-01T00:00:03.000Z"}}});
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0);
  ASSERT_EQ(runs.size(), 1u);
  const LiveRun& a = *runs.at(kA);
  EXPECT_EQ(a.state, RunState::Cancelled);
  EXPECT_EQ(a.run.finishedAt, "2026-01-01T00:00:03.000Z");
  EXPECT_TRUE(a.samplesOnDisk);
  EXPECT_EQ(a.diskSampleCount, 2u);
  ASSERT_TRUE(a.diskLatest.has_value());
  EXPECT_DOUBLE_EQ(a.diskLatest->time, 0.02);
  EXPECT_EQ(store.read(kA).state, "CANCELLED");
  EXPECT_EQ(store.read(kA).timeseries.size(), 2u) << "rewritten with its stored series";
  EXPECT_TRUE(store.readJournal().empty()) << "its file holds the end state now";
}

TEST(Recovery, AnOutsideExecutorsOpenRunsStayOpenAndExternalAndTheirFilesAreNotWritten) {
  MemoryRunStore store;
  put(store, kA, "RUNNING", {{"executor", "slurm"}});
  put(store, kB, "QUEUED", {{"executor", "slurm"}});
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0, "slurm");
  EXPECT_EQ(runs.at(kA)->state, RunState::Running);
  EXPECT_TRUE(runs.at(kA)->external) << "its job may still run: the executor adopts it";
  EXPECT_EQ(runs.at(kB)->state, RunState::Queued);
  EXPECT_TRUE(runs.at(kB)->external);
  EXPECT_EQ(store.read(kA).state, "RUNNING") << "the job writes its file, not the restart";
  runs.at(kA)->run.error = "in memory only";
  EXPECT_TRUE(p.persist(*runs.at(kA)));
  EXPECT_EQ(store.read(kA).error, "") << "nor anyone else while the job has it";

  // a server on the local executor does not follow jobs: they are INTERRUPTED as its own
  auto local = recoverRuns(p, 5.0);
  EXPECT_EQ(local.at(kA)->state, RunState::Interrupted);
  EXPECT_FALSE(local.at(kA)->external);
}

TEST(Recovery, AnEndStateTheStoreCannotTakeStaysInTheJournal) {
  MemoryRunStore store;
  put(store, kA, "RUNNING");
  store.appendJournal({kA, {{"state", "FAILED"}, {"error", "boom"}, {"finished_at", "t"}}});
  MemoryRunStore::Faults f;
  f.refuseWrite = [](const StoredRun&) { return true; };
  store.setFaults(f);
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0);
  EXPECT_EQ(runs.at(kA)->state, RunState::Failed);
  EXPECT_EQ(runs.at(kA)->run.error, "boom");
  ASSERT_EQ(store.readJournal().size(), 1u);
  EXPECT_EQ(store.readJournal()[0].fields.at("error"), "boom");
}

TEST(Recovery, ARunThatStalledTheLastServerInItsSetUpEndsFailed) {
  MemoryRunStore store("pelletdemd pid 1\nheartbeat x\nrun " + kA + " setup 9.0\nrun " + kB + " rotate 1.0\n");
  put(store, kA, "RUNNING");
  put(store, kB, "RUNNING");
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0);
  EXPECT_EQ(runs.at(kA)->state, RunState::Failed);
  EXPECT_NE(runs.at(kA)->run.error.find("died during this run's set-up, 9 s without progress"), std::string::npos)
      << runs.at(kA)->run.error;
  EXPECT_EQ(runs.at(kB)->state, RunState::Interrupted) << "it showed progress: resumable";
  EXPECT_EQ(runs.at(kB)->run.error, "the server stopped while the run was RUNNING");
  EXPECT_EQ(runs.at(kB)->run.attributes.count("stalled_deaths"), 0u);
  // journaled before its file was written; the next restart compacts it away
  const auto j = store.readJournal();
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0].runId, kA);
  EXPECT_EQ(j[0].fields.at("state"), "FAILED");
  EXPECT_EQ(store.read(kA).state, "FAILED");
}

TEST(Recovery, TheSecondStalledDeathInARowEndsARunFailed) {
  MemoryRunStore store("pelletdemd pid 1\nrun " + kA + " rotate 6.0\n");
  put(store, kA, "RUNNING");
  {
    RunPersistence p(store);
    auto runs = recoverRuns(p, 5.0);
    EXPECT_EQ(runs.at(kA)->state, RunState::Interrupted) << "once: resumed";
    EXPECT_EQ(store.read(kA).attributes.at("stalled_deaths"), "1");
  }
  // resumed, stalled again and the server died again
  put(store, kA, "RUNNING", {{"stalled_deaths", "1"}});
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0);
  EXPECT_EQ(runs.at(kA)->state, RunState::Failed);
  EXPECT_NE(runs.at(kA)->run.error.find("died twice in a row"), std::string::npos);
  EXPECT_EQ(store.read(kA).attributes.count("stalled_deaths"), 0u);
}

TEST(Recovery, QueuedRunsAreInterruptedFinishedOnesKeptAndUnreadableOnesDamaged) {
  MemoryRunStore store;
  put(store, kA, "QUEUED");
  put(store, kB, "SUCCEEDED");
  store.addDamaged({"r-20260101T000000-00000c", "truncated", "2026-01-01T00:00:05.000Z"});
  const auto writesBefore = store.writes().size();
  RunPersistence p(store);
  auto runs = recoverRuns(p, 5.0);
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(runs.at(kA)->state, RunState::Interrupted);
  EXPECT_EQ(runs.at(kA)->run.error, "the server stopped while the run was QUEUED");
  EXPECT_FALSE(runs.at(kA)->run.finishedAt.empty());
  EXPECT_EQ(runs.at(kB)->state, RunState::Succeeded);
  EXPECT_EQ(runs.at(kB)->simulatedTime, 0.02) << "a finished run's status shows where its series ends";
  const LiveRun& c = *runs.at("r-20260101T000000-00000c");
  EXPECT_EQ(c.state, RunState::Damaged);
  EXPECT_EQ(c.run.error, "the run's file cannot be read: truncated");
  EXPECT_EQ(c.run.createdAt, "2026-01-01T00:00:05.000Z");
  EXPECT_EQ(store.writes().size(), writesBefore + 1) << "only the QUEUED one is written again";
}

}  // namespace
