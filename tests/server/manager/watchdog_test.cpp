// server/manager/watchdog, one look at a time (no thread): the wall-time limit, the memory
// charge shared by admitted estimate, a memory stop that is ignored, and the heartbeat.
#include <gtest/gtest.h>

#include <atomic>
#include <regex>

#include "server/manager/watchdog.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;
using namespace std::chrono_literals;
using Clock = LiveRun::Clock;

std::shared_ptr<LiveRun> running(const std::string& id, double estimate, double rssAtStart) {
  auto r = std::make_shared<LiveRun>();
  r->run.runId = id;
  r->state = RunState::Running;
  r->started = Clock::now();
  r->lastEvent = r->started;
  r->phase = "rotate";
  r->request.memoryEstimate = estimate;
  r->rssAtStart = rssAtStart;
  return r;
}

struct Fixture {
  MemoryRunStore store;
  RunPersistence persistence{store};
  std::atomic<double> resident{100e6};
  std::vector<std::string> notified;
  int exits = 0;
  Watchdog dog;
  explicit Fixture(double maxRunMemory)
      : dog({maxRunMemory, [this] { return resident.load(); }, 0.1, 5.0, [this] { ++exits; }}, persistence,
            [this](LiveRun& r) { notified.push_back(r.run.runId); }) {}
};

TEST(Watchdog, ARunPastItsWallTimeIsStoppedWithTheReason) {
  Fixture f(0);
  auto r = running("a", 1, 0);
  r->request.maxRunSeconds = 2;
  f.dog.watch(r);
  f.dog.look(r->started + 1s);
  EXPECT_FALSE(r->cancel.load());
  f.dog.look(r->started + 3s);
  EXPECT_TRUE(r->cancel.load());
  EXPECT_EQ(r->failReason,
            "ran past its wall-time limit of 2 s (scenario.max_run_seconds or --max-run-seconds); stopped with its "
            "partial series");
  EXPECT_FALSE(r->memoryStop);
  EXPECT_EQ(f.notified, (std::vector<std::string>{"a"}));
  f.dog.look(r->started + 4s);
  EXPECT_EQ(f.notified.size(), 1u) << "stopped once";
}

TEST(Watchdog, TheProcesssGrowthIsChargedByAdmittedEstimate) {
  Fixture f(50e6);
  auto small = running("small", 10e6, 100e6), large = running("large", 30e6, 120e6);
  f.dog.watch(small);
  f.dog.watch(large);
  f.resident = 160e6;  // 60 MB since the earliest start: 15 MB and 45 MB
  f.dog.look(Clock::now());
  EXPECT_FALSE(small->cancel.load());
  EXPECT_FALSE(large->cancel.load());
  f.resident = 180e6;  // 80 MB: 20 MB and 60 MB
  f.dog.look(Clock::now());
  EXPECT_FALSE(small->cancel.load());
  EXPECT_TRUE(large->cancel.load());
  EXPECT_TRUE(large->memoryStop);
  EXPECT_EQ(large->failReason.rfind("used about 60 MB of memory, more than --max-run-memory 50 MB", 0), 0u)
      << large->failReason;
}

TEST(Watchdog, AnIgnoredMemoryStopIsJournaledAndEndsTheProcess) {
  Fixture f(50e6);
  auto r = running("r-20260101T000000-00000a", 1, 0);
  f.dog.watch(r);
  f.dog.look(Clock::now());
  ASSERT_TRUE(r->memoryStop);
  const auto asked = r->stopAsked;
  f.dog.look(asked + 4s);
  EXPECT_EQ(f.exits, 0) << "within its grace";
  f.dog.look(asked + 6s);
  EXPECT_EQ(f.exits, 1);
  const auto j = f.store.readJournal();
  ASSERT_EQ(j.size(), 1u);
  EXPECT_EQ(j[0].fields.at("state"), "FAILED");
  EXPECT_NE(j[0].fields.at("error").find("it did not stop within 5 s, so the server exits"), std::string::npos);
}

TEST(Watchdog, FinishingAndForgottenRunsAreLeftAlone) {
  Fixture f(0);
  auto r = running("a", 1, 0);
  r->request.maxRunSeconds = 1;
  r->finishing = true;  // its worker writes its end state
  f.dog.watch(r);
  f.dog.look(r->started + 5s);
  EXPECT_FALSE(r->cancel.load());
  r->finishing = false;
  f.dog.forget(r);
  EXPECT_TRUE(f.dog.watched().empty());
  f.dog.look(r->started + 5s);
  EXPECT_FALSE(r->cancel.load());
}

TEST(Watchdog, TheHeartbeatNamesTheHolderAndEachRunningRunsPhase) {
  Fixture f(0);
  auto a = running("a", 1, 0), b = running("b", 1, 0);
  b->inSetup = true;
  f.dog.watch(a);
  f.dog.watch(b);
  f.dog.setHolder("pelletdemd pid 7, listening on x");
  const std::string text = f.store.lockText();
  EXPECT_TRUE(std::regex_match(text, std::regex("pelletdemd pid 7, listening on x\nheartbeat [0-9T:.Z-]+\n"
                                                "run a rotate [0-9.]+\nrun b setup [0-9.]+\n")))
      << text;
}

}  // namespace
