// server/run_manager.cpp in process, with a real store and the real solver: what the watchdog
// does to a run that passes its memory (the process's resident memory comes from a probe the
// test controls: a run's true growth cannot be made to pass its admitted estimate on purpose),
// and what a restart makes of the journal.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <thread>

#include "server/api/scenario_api.hpp"
#include "server/run_manager.hpp"
#include "server/simulation_service.hpp"
#include "server/store/results_store.hpp"

namespace {

namespace fs = std::filesystem;
using namespace pelletdem::server;
using namespace std::chrono_literals;

/// 36 pellets, 60 s of tumbling: runs until it is stopped.
const char* kLong = R"({"tumblingCan": {}, "timeStep": 1e-5, "settleTime": 0.05, "duration": 60,
  "sampleMass": 0.1})";

struct TempStore {
  fs::path dir;
  TempStore() {
    std::string t = (fs::temp_directory_path() / "pelletdem-rm-XXXXXX").string();
    if (!::mkdtemp(t.data())) throw std::runtime_error("mkdtemp");
    dir = t;
  }
  ~TempStore() { fs::remove_all(dir); }
};

template <class P>
RunSnapshot waitFor(RunManager& m, const std::string& id, P pred, std::chrono::seconds timeout = 60s) {
  const auto end = std::chrono::steady_clock::now() + timeout;
  RunSnapshot s = m.get(id);
  while (!pred(s) && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(20ms);
    s = m.get(id);
  }
  return s;
}

TEST(RunManager, RunPastItsMemoryLimitEndsFailedWithTheReason) {
  TempStore t;
  ResultsStore store(t.dir / "store", true);
  std::atomic<double> resident{100e6};
  RunManager::Options o;
  o.maxRunMemory = 50e6;
  o.residentBytes = [&] { return resident.load(); };
  RunManager m(store, o);
  const auto prepared = api::prepareScenario(api::parseScenarioJson(kLong));
  ASSERT_LT(prepared.cost.memoryBytes, o.maxRunMemory) << "admitted";
  const std::string id = m.submit(runRequest(prepared, {})).stored.runId;
  auto s = waitFor(m, id, [](const RunSnapshot& s) { return s.state == RunState::Running && s.sampleCount > 0; });
  ASSERT_EQ(s.state, RunState::Running);
  resident = 400e6;  // the process grew by 300 MB since the run started, all of it charged to it
  s = waitFor(m, id, [](const RunSnapshot& s) { return isTerminal(s.state); }, 20s);
  EXPECT_EQ(s.state, RunState::Failed);
  EXPECT_NE(s.stored.error.find("used about 300 MB of memory, more than --max-run-memory 50 MB"), std::string::npos)
      << s.stored.error;
  EXPECT_GT(s.sampleCount, 0u) << "the partial series is kept";
  m.shutdown();
  // durable: the file and the journal say so
  EXPECT_EQ(store.read(id).state, "FAILED");
  bool journaled = false;
  for (const auto& r : store.readJournal()) journaled = journaled || (r.runId == id && r.fields.at("state") == "FAILED");
  EXPECT_TRUE(journaled);
}

TEST(RunManager, JournaledEndStateWinsOverAnOlderFile) {
  TempStore t;
  const fs::path root = t.dir / "store";
  {
    ResultsStore store(root, true);
    StoredRun r;
    r.runId = "r-20260101T000000-000001";
    r.state = "RUNNING";  // the file of its start: the end could not be written
    r.scenarioJson = "{}";
    r.createdAt = "2026-01-01T00:00:00.000Z";
    store.write(r);
    store.appendJournal({r.runId, {{"state", "FAILED"}, {"error", "the result could not be stored (No space left on device)"},
                                   {"finished_at", "2026-01-01T00:01:00.000Z"}}});
  }
  ResultsStore store(root, true);
  RunManager m(store, {});
  const RunSnapshot s = m.get("r-20260101T000000-000001");
  EXPECT_EQ(s.state, RunState::Failed);  // not INTERRUPTED, so not requeued
  EXPECT_EQ(s.stored.error, "the result could not be stored (No space left on device)");
  EXPECT_EQ(store.read("r-20260101T000000-000001").state, "FAILED");  // and its file now says so
  EXPECT_TRUE(store.readJournal().empty());  // compacted: the file holds it
}

}  // namespace
