// server/run_manager.cpp on MemoryRunStore: a run's life, cancels, an end-of-run write the store
// refuses and what a restart finds, in process with the real solver and no files.
#include <gtest/gtest.h>

#include <chrono>
#include <regex>
#include <thread>

#include "server/api/scenario_api.hpp"
#include "server/run_manager.hpp"
#include "server/simulation_service.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;
using namespace std::chrono_literals;

/// 36 pellets, 0.1 s of tumbling (about 10 samples): a fraction of a second.
const char* kShort = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 0.1,
  "steadyStart": 0.02, "sampleMass": 0.1})";
/// 36 pellets, 60 s of tumbling: runs until it is stopped.
const char* kLong = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 60,
  "sampleMass": 0.1})";

RunRequest request(const char* scenario) {
  return runRequest(api::prepareScenario(api::parseScenarioJson(scenario)), {});
}

template <class P>
RunSnapshot waitFor(RunManager& m, const std::string& id, P pred, std::chrono::seconds timeout = 60s) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  RunSnapshot s = m.get(id);
  while (!pred(s) && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(5ms);
    s = m.get(id);
  }
  return s;
}
bool finished(const RunSnapshot& s) { return isTerminal(s.state); }
bool sampling(const RunSnapshot& s) { return s.state == RunState::Running && s.sampleCount > 0; }

/// The journal's records of a run, oldest first: "STATE error".
std::vector<std::string> journalOf(const MemoryRunStore& store, const std::string& id) {
  std::vector<std::string> out;
  for (const auto& r : store.readJournal())
    if (r.runId == id) out.push_back(r.fields.at("state") + (r.fields.count("error") ? " " + r.fields.at("error") : ""));
  return out;
}

/// Samples [0, all) as served, with the total the manager reports.
std::vector<pelletdem::solver::ForceSample> served(const RunManager& m, const std::string& id, std::size_t* total) {
  RunState state;
  return m.timeSeries(id, 0, 1u << 20, total, &state);
}

TEST(RunManagerMemory, RunGoesQueuedRunningSucceededAndItsSamplesAreServed) {
  MemoryRunStore store;
  RunManager m(store, {});
  const RunSnapshot queued = m.submit(request(kShort));
  EXPECT_EQ(queued.state, RunState::Queued);
  EXPECT_EQ(queued.stored.state, "QUEUED");
  const std::string id = queued.stored.runId;
  EXPECT_TRUE(std::regex_match(id, std::regex("r-[0-9]{8}T[0-9]{6}-[0-9a-f]{6}"))) << id;
  EXPECT_TRUE(std::regex_match(queued.stored.createdAt,
                               std::regex("[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}\\.[0-9]{3}Z")));
  const RunSnapshot s = waitFor(m, id, finished);
  ASSERT_EQ(s.state, RunState::Succeeded) << s.stored.error;
  EXPECT_EQ(s.stored.progress, 1.0);
  ASSERT_TRUE(s.stored.summary.has_value());
  EXPECT_GT(s.stored.summary->normal.mean, 0);
  EXPECT_EQ(s.stored.attributes.at("pellets"), "36");
  // its file was written QUEUED at submit, RUNNING at the start, SUCCEEDED at the end
  std::vector<std::string> states;
  for (const auto& w : store.writes())
    if (w.runId == id && (states.empty() || states.back() != w.state)) states.push_back(w.state);
  EXPECT_EQ(states, (std::vector<std::string>{"QUEUED", "RUNNING", "SUCCEEDED"}));
  // the samples served are the stored ones, all of them
  const StoredRun file = store.read(id);
  EXPECT_EQ(file.state, "SUCCEEDED");
  EXPECT_GE(file.timeseries.size(), 9u);
  std::size_t total = 0;
  const auto samples = served(m, id, &total);
  EXPECT_EQ(total, file.timeseries.size());
  ASSERT_EQ(samples.size(), file.timeseries.size());
  for (std::size_t i = 0; i < samples.size(); ++i) EXPECT_EQ(samples[i].time, file.timeseries[i].time);
  EXPECT_EQ(s.sampleCount, total);
  EXPECT_EQ(m.get(id, true).stored.timeseries.size(), total);
  EXPECT_EQ(file.attributes.at("started_at"), s.startedAt);
  EXPECT_TRUE(journalOf(store, id).empty()) << "SUCCEEDED is not journaled: its file holds it";
  // a watcher of the finished run: its state, every sample replayed, the end
  WatchCursor c;
  WatchEvent ev;
  std::size_t replayed = 0;
  std::vector<WatchEvent::Type> kinds;
  while (m.nextEvent(id, c, ev)) {
    if (ev.type == WatchEvent::Type::Sample) {
      EXPECT_EQ(ev.sampleIndex, replayed);
      ++replayed;
    } else {
      kinds.push_back(ev.type);
    }
  }
  EXPECT_EQ(replayed, total);
  EXPECT_EQ(kinds, (std::vector<WatchEvent::Type>{WatchEvent::Type::State, WatchEvent::Type::Finished}));
  EXPECT_TRUE(c.finishedSent);
}

TEST(RunManagerMemory, CancelEndsAQueuedRunAtOnceAndARunningOneWithItsSeries) {
  MemoryRunStore store;
  RunManager::Options o;
  o.workers = 1;
  RunManager m(store, o);
  const std::string running = m.submit(request(kLong)).stored.runId;
  ASSERT_EQ(waitFor(m, running, sampling).state, RunState::Running);
  const std::string queued = m.submit(request(kShort)).stored.runId;  // behind the running one
  const RunSnapshot q = m.cancel(queued);
  EXPECT_EQ(q.state, RunState::Cancelled);
  EXPECT_TRUE(q.cancelRequested);
  EXPECT_EQ(store.read(queued).state, "CANCELLED");
  EXPECT_EQ(journalOf(store, queued), (std::vector<std::string>{"CANCELLED"}));
  EXPECT_THROW(m.cancel(queued), WrongStateError);

  const RunSnapshot asked = m.cancel(running);
  EXPECT_TRUE(asked.cancelRequested);
  const RunSnapshot s = waitFor(m, running, finished, 20s);
  ASSERT_EQ(s.state, RunState::Cancelled) << s.stored.error;
  EXPECT_FALSE(s.stored.summary.has_value());
  EXPECT_GT(s.sampleCount, 0u) << "the partial series is kept";
  std::size_t total = 0;
  served(m, running, &total);
  EXPECT_EQ(total, s.sampleCount);
  EXPECT_EQ(store.read(running).timeseries.size(), total);
  EXPECT_EQ(store.read(running).state, "CANCELLED");
  EXPECT_EQ(journalOf(store, running), (std::vector<std::string>{"CANCELLED "}));
  EXPECT_THROW(m.cancel(running), WrongStateError);
  EXPECT_THROW(m.cancel("r-nonesuch"), RunNotFoundError);
}

TEST(RunManagerMemory, RefusedEndOfRunWriteEndsFailedServingWhatTheStoreHolds) {
  MemoryRunStore store;
  // the end is refused, with its series and without: the store keeps the last RUNNING write
  MemoryRunStore::Faults f;
  f.refuseWrite = [](const StoredRun& r) { return r.state == "SUCCEEDED" || r.state == "FAILED"; };
  store.setFaults(f);
  RunManager::Options o;
  o.persistInterval = 0.001;  // a RUNNING write at (nearly) every sample
  RunManager m(store, o);
  const std::string id = m.submit(request(kShort)).stored.runId;
  const RunSnapshot s = waitFor(m, id, finished);
  ASSERT_EQ(s.state, RunState::Failed);
  const std::string why = "the result could not be stored (No space left on device)";
  EXPECT_EQ(s.stored.error, why);
  EXPECT_FALSE(s.stored.summary.has_value());
  const StoredRun file = store.read(id);
  EXPECT_EQ(file.state, "RUNNING");
  EXPECT_GT(file.timeseries.size(), 0u) << "a RUNNING write with samples was stored";
  // published with the state: the count the store holds, not the count the run computed
  std::size_t total = 0;
  const auto samples = served(m, id, &total);
  EXPECT_EQ(s.sampleCount, file.timeseries.size());
  EXPECT_EQ(total, file.timeseries.size());
  EXPECT_EQ(samples.size(), total);
  ASSERT_TRUE(s.latestSample.has_value());
  EXPECT_EQ(s.latestSample->time, file.timeseries.back().time);
  EXPECT_EQ(journalOf(store, id), (std::vector<std::string>{"FAILED " + why}));
  const auto writes = store.writes();
  ASSERT_GE(writes.size(), 2u);
  EXPECT_EQ(writes[writes.size() - 2].state, "SUCCEEDED");
  EXPECT_TRUE(writes[writes.size() - 2].refused);
  EXPECT_EQ(writes.back().state, "FAILED");
  EXPECT_EQ(writes.back().samples, 0u) << "the smaller record, without its series";
  EXPECT_TRUE(writes.back().refused);
  m.shutdown();

  // a restart: the journal's FAILED wins over the RUNNING file; the same samples are served
  store.setFaults({});
  store.reopen();
  RunManager again(store, {});
  const RunSnapshot r = again.get(id);
  EXPECT_EQ(r.state, RunState::Failed);
  EXPECT_EQ(r.stored.error, why);
  EXPECT_EQ(r.sampleCount, total);
  EXPECT_EQ(store.read(id).state, "FAILED");
  EXPECT_TRUE(store.readJournal().empty());
}

TEST(RunManagerMemory, RefusedSeriesLeavesTheSmallerRecordAndServesNoSamples) {
  MemoryRunStore store;
  MemoryRunStore::Faults f;
  f.refuseWrite = [](const StoredRun& r) { return r.state == "SUCCEEDED"; };
  f.problem = "Read-only file system";
  store.setFaults(f);
  RunManager m(store, {});
  const std::string id = m.submit(request(kShort)).stored.runId;
  const RunSnapshot s = waitFor(m, id, finished);
  ASSERT_EQ(s.state, RunState::Failed);
  EXPECT_EQ(s.stored.error, "the result could not be stored (Read-only file system)");
  const StoredRun file = store.read(id);
  EXPECT_EQ(file.state, "FAILED");
  EXPECT_EQ(file.error, s.stored.error);
  EXPECT_TRUE(file.timeseries.empty());
  EXPECT_FALSE(file.summary.has_value());
  std::size_t total = 99;
  EXPECT_TRUE(served(m, id, &total).empty());
  EXPECT_EQ(total, 0u);
  EXPECT_EQ(s.sampleCount, 0u);
}

TEST(RunManagerMemory, RestartFindsInterruptedRunsAndResumesOne) {
  const auto prepared = api::prepareScenario(api::parseScenarioJson(kShort));
  const std::string crashed = "r-20260101T000000-000001", waiting = "r-20260101T000000-000002";
  // the store as a server that died left it: one run RUNNING (its heartbeat shows progress),
  // one QUEUED, one file that cannot be read
  MemoryRunStore store("pelletdemd pid 1\nheartbeat 2026-01-01T00:00:09.000Z\nrun " + crashed + " rotate 0.4\n");
  for (const auto& [id, state] : {std::pair{crashed, "RUNNING"}, std::pair{waiting, "QUEUED"}}) {
    StoredRun r;
    r.runId = id;
    r.state = state;
    r.scenarioJson = prepared.json;
    r.scenarioKind = prepared.kind;
    r.pelletModel = prepared.pelletModel;
    r.createdAt = "2026-01-01T00:00:00.000Z";
    if (id == crashed) {
      r.timeseries.resize(3);
      for (int i = 0; i < 3; ++i) r.timeseries[i].time = 0.01 * (i + 1);
    }
    store.write(r);
  }
  store.addDamaged({"r-20260101T000000-000003", "not an HDF5 file", "2026-01-01T00:00:05.000Z"});
  {
    RunManager m(store, {});
    const RunSnapshot c = m.get(crashed);
    EXPECT_EQ(c.state, RunState::Interrupted);
    EXPECT_EQ(c.stored.error, "the server stopped while the run was RUNNING");
    EXPECT_FALSE(c.stored.finishedAt.empty());
    EXPECT_EQ(c.sampleCount, 3u);
    std::size_t total = 0;
    EXPECT_EQ(served(m, crashed, &total).size(), 3u);
    EXPECT_EQ(store.read(crashed).state, "INTERRUPTED");
    EXPECT_EQ(store.read(crashed).timeseries.size(), 3u) << "rewritten with its series";
    const RunSnapshot w = m.get(waiting);
    EXPECT_EQ(w.state, RunState::Interrupted);
    EXPECT_EQ(w.stored.error, "the server stopped while the run was QUEUED");
    const RunSnapshot d = m.get("r-20260101T000000-000003");
    EXPECT_EQ(d.state, RunState::Damaged);
    EXPECT_EQ(d.stored.error, "the run's file cannot be read: not an HDF5 file");
    EXPECT_THROW(served(m, "r-20260101T000000-000003", &total), WrongStateError);
    EXPECT_THROW(m.cancel(crashed), WrongStateError);

    // resumed: from the start (it has no checkpoint), to the end
    const RunSnapshot q = m.resume(crashed, runRequest(prepared, {}));
    EXPECT_EQ(q.state, RunState::Queued);
    const RunSnapshot s = waitFor(m, crashed, finished);
    ASSERT_EQ(s.state, RunState::Succeeded) << s.stored.error;
    EXPECT_EQ(s.stored.attributes.at("resumes"), "1");
    EXPECT_EQ(s.stored.attributes.at("resumed_from"), "start (no checkpoint)");
    EXPECT_EQ(s.stored.error, "");
    served(m, crashed, &total);
    EXPECT_EQ(total, store.read(crashed).timeseries.size());
    EXPECT_GE(total, 9u);
    EXPECT_THROW(m.resume(crashed, runRequest(prepared, {})), WrongStateError);
  }
}

TEST(RunManagerMemory, ShutdownStoresARunningRunInterruptedAndARestartFindsIt) {
  MemoryRunStore store;
  std::string id;
  std::size_t stored = 0;
  {
    RunManager m(store, {});
    id = m.submit(request(kLong)).stored.runId;
    ASSERT_EQ(waitFor(m, id, sampling).state, RunState::Running);
    EXPECT_TRUE(m.shutdown());
    const RunSnapshot s = m.get(id);
    EXPECT_EQ(s.state, RunState::Interrupted);
    EXPECT_EQ(s.stored.error, "interrupted by a server shutdown");
    stored = store.read(id).timeseries.size();
    EXPECT_GT(stored, 0u);
    EXPECT_EQ(s.sampleCount, stored);
    EXPECT_THROW(m.submit(request(kShort)), ShuttingDownError);
  }
  store.reopen();
  RunManager again(store, {});
  const RunSnapshot r = again.get(id);
  EXPECT_EQ(r.state, RunState::Interrupted);
  EXPECT_EQ(r.stored.error, "interrupted by a server shutdown");
  EXPECT_EQ(r.sampleCount, stored);
  std::size_t total = 0;
  served(again, id, &total);
  EXPECT_EQ(total, stored);
  EXPECT_TRUE(journalOf(store, id).empty()) << "INTERRUPTED is not journaled: it can be resumed";
}

}  // namespace
