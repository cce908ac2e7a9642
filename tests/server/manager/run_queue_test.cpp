// server/manager/run_queue: first in first out, reserved places, admission, cancellation and
// the stop that wakes every waiting worker.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <future>
#include <thread>

#include "server/manager/live_run.hpp"
#include "server/manager/run_queue.hpp"

namespace {

using namespace pelletdem::server;
using namespace std::chrono_literals;

std::shared_ptr<LiveRun> run(const std::string& id) {
  auto r = std::make_shared<LiveRun>();
  r->run.runId = id;
  return r;
}

TEST(RunQueue, RunsLeaveInTheOrderTheyCame) {
  RunQueue q(8);
  const auto a = run("a"), b = run("b"), c = run("c");
  q.push(a);
  q.push(b);
  q.push(c);
  EXPECT_EQ(q.size(), 3u);
  EXPECT_EQ(q.take(), a);
  EXPECT_EQ(q.take(), b);
  EXPECT_EQ(q.take(), c);
  EXPECT_EQ(q.size(), 0u);
}

TEST(RunQueue, AReservedPlaceHoldsItsOrderAndTheWorkersBehindIt) {
  RunQueue q(8);
  q.reserve();  // a submit whose file is being written
  const auto later = run("later");
  q.push(later);
  auto taken = std::async(std::launch::async, [&] { return q.take(); });
  EXPECT_EQ(taken.wait_for(50ms), std::future_status::timeout) << "the reserved front is not passed";
  const auto first = run("first");
  ASSERT_TRUE(q.fill(first));
  EXPECT_EQ(taken.get(), first);
  EXPECT_EQ(q.take(), later);
}

TEST(RunQueue, TheFirstReservedPlaceIsFilledWhicheverFileIsWrittenFirst) {
  RunQueue q(8);
  q.reserve();
  q.reserve();
  const auto x = run("x"), y = run("y");
  ASSERT_TRUE(q.fill(y));  // the second submit's file was written first
  ASSERT_TRUE(q.fill(x));
  EXPECT_EQ(q.take(), y);
  EXPECT_EQ(q.take(), x);
}

TEST(RunQueue, UnreserveGivesThePlaceUp) {
  RunQueue q(1);
  q.reserve();
  EXPECT_THROW(q.reserve(), QueueFullError);
  q.unreserve();
  EXPECT_EQ(q.size(), 0u);
  const auto a = run("a");
  q.push(a);
  EXPECT_EQ(q.take(), a);
}

TEST(RunQueue, AdmissionRefusesAFullQueueCountingReservedPlaces) {
  RunQueue q(2);
  q.push(run("a"));
  q.reserve();
  try {
    q.push(run("c"));
    FAIL() << "a third run was admitted";
  } catch (const QueueFullError& e) {
    EXPECT_STREQ(e.what(), "the run queue is full (2 runs waiting; --max-queue)");
  }
  EXPECT_THROW(q.reserve(), QueueFullError);
  EXPECT_EQ(q.size(), 2u);
}

TEST(RunQueue, CancelTakesAWaitingRunOutAndLeavesTheOrder) {
  RunQueue q(8);
  const auto a = run("a"), b = run("b"), c = run("c");
  q.push(a);
  q.push(b);
  q.push(c);
  EXPECT_TRUE(q.remove(b));
  EXPECT_FALSE(q.remove(b)) << "not queued any more";
  EXPECT_EQ(q.take(), a);
  EXPECT_EQ(q.take(), c);
  EXPECT_FALSE(q.remove(a)) << "taken by a worker: the cancel goes to the running run";
}

TEST(RunQueue, StopDropsTheWaitingRunsWakesEveryWorkerAndRefusesMore) {
  RunQueue q(8);
  std::atomic<int> woken{0};
  std::vector<std::thread> workers;
  for (int i = 0; i < 3; ++i)
    workers.emplace_back([&] {
      if (!q.take()) ++woken;
    });
  std::this_thread::sleep_for(20ms);
  q.reserve();
  q.stop();
  for (auto& w : workers) w.join();
  EXPECT_EQ(woken.load(), 3);
  EXPECT_TRUE(q.stopped());
  EXPECT_EQ(q.size(), 0u);
  EXPECT_FALSE(q.fill(run("late"))) << "its place went with the stop";
  EXPECT_THROW(q.push(run("x")), ShuttingDownError);
  EXPECT_THROW(q.reserve(), ShuttingDownError);
  EXPECT_EQ(q.take(), nullptr);
  q.stop();  // idempotent
}

TEST(RunQueue, StopWithRunsWaitingHandsNoneOut) {
  RunQueue q(8);
  q.push(run("a"));
  q.stop();
  EXPECT_EQ(q.take(), nullptr);
}

}  // namespace
