// server/manager/run_persistence on MemoryRunStore: what a run's file gets, a refused write
// that leaves the store and the run as they were reported, the store's health going down and
// back up, the journal, and the end-of-run sink.
#include <gtest/gtest.h>

#include <vector>

#include "server/manager/live_run.hpp"
#include "server/manager/run_persistence.hpp"
#include "server/run/end_of_run.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;

const std::string kId = "r-20260101T000000-00000a";

pelletdem::solver::ForceSample sampleAt(double t) {
  pelletdem::solver::ForceSample s;
  s.time = t;
  return s;
}

/// A running run with `n` samples in memory.
void makeRunning(LiveRun& r, std::size_t n) {
  r.run.runId = kId;
  r.run.state = "RUNNING";
  r.state = RunState::Running;
  r.startedAt = "2026-01-01T00:00:01.000Z";
  r.started = LiveRun::Clock::now();
  r.phase = "rotate";
  r.warnings = {"slow"};
  for (std::size_t i = 0; i < n; ++i) r.samples.push_back(sampleAt(0.01 * static_cast<double>(i)));
}

/// Records the health listener's calls.
struct Health {
  std::vector<bool> told;
  std::function<void(bool)> listener() {
    return [this](bool w) { told.push_back(w); };
  }
};

TEST(RunPersistence, PersistWritesTheRecordWithItsSeriesAndLiveAttributes) {
  MemoryRunStore store;
  RunPersistence p(store);
  LiveRun r;
  makeRunning(r, 3);
  ASSERT_TRUE(p.persist(r));
  const StoredRun f = store.read(kId);
  EXPECT_EQ(f.state, "RUNNING");
  EXPECT_EQ(f.timeseries.size(), 3u);
  EXPECT_EQ(f.attributes.at("started_at"), r.startedAt);
  EXPECT_EQ(f.attributes.at("phase"), "rotate");
  EXPECT_EQ(f.attributes.at("warnings"), "slow");
  EXPECT_GE(f.wallSeconds, 0.0);
  EXPECT_NE(r.lastPersist, LiveRun::Clock::time_point{});
}

TEST(RunPersistence, ARefusedWriteKeepsWhatWasReportedAndMarksTheStoreUnwritable) {
  MemoryRunStore store;
  RunPersistence p(store);
  Health h;
  p.setHealthListener(h.listener());
  EXPECT_EQ(h.told, (std::vector<bool>{true})) << "told at once";
  LiveRun r;
  makeRunning(r, 3);
  ASSERT_TRUE(p.persist(r));  // what a client was told: RUNNING with 3 samples
  r.samples.push_back(sampleAt(0.03));
  r.samples.push_back(sampleAt(0.04));
  MemoryRunStore::Faults f;
  f.full = true;
  store.setFaults(f);
  EXPECT_FALSE(p.persist(r));
  EXPECT_FALSE(p.writable());
  EXPECT_EQ(p.problem(), "No space left on device");
  EXPECT_EQ(h.told, (std::vector<bool>{true, false}));
  // the store holds what it held, and the run in memory is untouched
  EXPECT_EQ(store.read(kId).timeseries.size(), 3u);
  EXPECT_EQ(store.read(kId).state, "RUNNING");
  EXPECT_EQ(r.samples.size(), 5u);
  EXPECT_EQ(r.state, RunState::Running);
  // a second refusal tells nobody again; the probe fails while the store is full
  EXPECT_FALSE(p.persist(r));
  p.probe();
  EXPECT_FALSE(p.writable());
  EXPECT_EQ(h.told.size(), 2u);
  // room again: the probe finds it, the next write carries the whole series
  store.setFaults({});
  p.probe();
  EXPECT_TRUE(p.writable());
  EXPECT_EQ(h.told, (std::vector<bool>{true, false, true}));
  ASSERT_TRUE(p.persist(r));
  EXPECT_EQ(store.read(kId).timeseries.size(), 5u);
}

TEST(RunPersistence, ASuccessfulWriteMarksTheStoreWritableAgain) {
  MemoryRunStore store;
  RunPersistence p(store);
  MemoryRunStore::Faults f;
  f.refuseWrite = [](const StoredRun& r) { return r.state == "QUEUED"; };
  f.problem = "Read-only file system";
  store.setFaults(f);
  StoredRun queued;
  queued.runId = kId;
  queued.state = "QUEUED";
  EXPECT_FALSE(p.write(queued));
  EXPECT_FALSE(p.writable());
  EXPECT_EQ(p.problem(), "Read-only file system");
  queued.state = "CANCELLED";
  EXPECT_TRUE(p.write(queued));
  EXPECT_TRUE(p.writable());
}

TEST(RunPersistence, ARefusedJournalRecordMarksTheStoreUnwritable) {
  MemoryRunStore store;
  RunPersistence p(store);
  EXPECT_TRUE(p.journal(kId, {{"state", "CANCELLED"}}));
  MemoryRunStore::Faults f;
  f.refuseJournal = true;
  store.setFaults(f);
  EXPECT_FALSE(p.journal(kId, {{"state", "FAILED"}}));
  EXPECT_FALSE(p.writable());
  ASSERT_EQ(store.readJournal().size(), 1u);
  EXPECT_EQ(store.readJournal()[0].fields.at("state"), "CANCELLED");
}

TEST(RunPersistence, AFinishedRunsFileCarriesItsStoredSeriesOver) {
  MemoryRunStore store;
  RunPersistence p(store);
  LiveRun r;
  makeRunning(r, 4);
  ASSERT_TRUE(p.persist(r));
  r.state = RunState::Interrupted;
  r.run.state = "INTERRUPTED";
  releaseFinished(r);  // its samples live in its file only
  ASSERT_TRUE(r.samples.empty());
  r.run.error = "the server stopped while the run was RUNNING";
  ASSERT_TRUE(p.persist(r));
  const StoredRun f = store.read(kId);
  EXPECT_EQ(f.state, "INTERRUPTED");
  EXPECT_EQ(f.error, r.run.error);
  EXPECT_EQ(f.timeseries.size(), 4u);
}

TEST(RunPersistence, DamagedAndAbandonedRunsAreLeftAsTheyAre) {
  MemoryRunStore store;
  RunPersistence p(store);
  LiveRun damaged;
  damaged.run.runId = kId;
  damaged.state = RunState::Damaged;
  EXPECT_TRUE(p.persist(damaged));
  LiveRun abandoned;
  makeRunning(abandoned, 1);
  abandoned.abandoned = true;  // a shutdown stored it INTERRUPTED already
  EXPECT_TRUE(p.persist(abandoned));
  EXPECT_TRUE(store.writes().empty());
}

TEST(RunPersistence, SamplesOfARunWithoutAFileAreNone) {
  MemoryRunStore store;
  RunPersistence p(store);
  std::size_t total = 7;
  EXPECT_TRUE(p.readSamples(kId, 0, 10, &total).empty());
  EXPECT_EQ(total, 0u);
  LiveRun r;
  makeRunning(r, 5);
  ASSERT_TRUE(p.persist(r));
  const auto some = p.readSamples(kId, 3, 10, &total);
  EXPECT_EQ(total, 5u);
  ASSERT_EQ(some.size(), 2u);
  EXPECT_DOUBLE_EQ(some[0].time, 0.03);
}

TEST(RunPersistence, TheEndOfRunSinkJournalsAndWritesTheSmallerRecordWhenRefused) {
  MemoryRunStore store;
  RunPersistence p(store);
  MemoryRunStore::Faults f;
  f.refuseWrite = [](const StoredRun& r) { return !r.timeseries.empty(); };  // the series does not fit
  store.setFaults(f);
  StoredRun run;
  run.runId = kId;
  run.state = "SUCCEEDED";
  run.timeseries = {sampleAt(0), sampleAt(0.01)};
  run.summary.emplace();
  const FinishedRunWrite w = writeFinishedRun(p.finishedRunSink(), run);
  EXPECT_FALSE(w.stored);
  EXPECT_TRUE(w.recordStored);
  EXPECT_EQ(w.state, RunState::Failed);
  EXPECT_EQ(run.error, "the result could not be stored (No space left on device)");
  const StoredRun file = store.read(kId);
  EXPECT_EQ(file.state, "FAILED");
  EXPECT_TRUE(file.timeseries.empty());
  ASSERT_EQ(store.readJournal().size(), 1u);
  EXPECT_EQ(store.readJournal()[0].fields.at("state"), "FAILED");
  EXPECT_TRUE(p.writable()) << "the smaller record was taken";
}

}  // namespace
