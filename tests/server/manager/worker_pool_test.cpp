// server/manager/worker_pool: the threads of idle workers lent to the runs that asked for no
// thread count and given back when a run ends; workers that exit when their work says so, and
// a join that waits only as long as it is told.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "server/manager/worker_pool.hpp"

namespace {

using namespace pelletdem::server;
using namespace std::chrono_literals;

TEST(WorkerPool, ARunGetsItsOwnCountCappedAtThreadsPerRun) {
  WorkerPool pool({2, 4, true});
  EXPECT_EQ(pool.ownThreads(std::nullopt, "r"), 4);
  EXPECT_EQ(pool.ownThreads(2, "r"), 2);
  EXPECT_EQ(pool.ownThreads(9, "r"), 4);
  EXPECT_EQ(pool.ownThreads(0, "r"), 1);
}

TEST(WorkerPool, IdleWorkersLendTheirThreadsAndGetThemBack) {
  WorkerPool pool({2, 4, true});  // 8 threads in all
  ThreadShare a, b;
  EXPECT_EQ(pool.lend(a, 4, true, "a"), 8) << "alone: the idle worker's 4 threads too";
  EXPECT_EQ(pool.lend(b, 2, false, "b"), 2) << "it asked for 2: it gets 2";
  EXPECT_EQ(a.threads.load(), 6) << "the 2 that b leaves unused";
  EXPECT_EQ(pool.lentCount(), 2u);
  pool.giveBack(b);
  EXPECT_EQ(a.threads.load(), 8);
  pool.giveBack(a);
  EXPECT_EQ(pool.lentCount(), 0u);
}

TEST(WorkerPool, TheSpareIsSharedAndItsRemainderGoesToTheEarliest) {
  WorkerPool pool({4, 2, true});  // 8 threads in all
  ThreadShare a, b, c;
  pool.lend(a, 2, true, "a");
  pool.lend(b, 2, true, "b");
  pool.lend(c, 2, true, "c");
  // 6 used, 2 spare over three: 1, 1, 0
  EXPECT_EQ(a.threads.load(), 3);
  EXPECT_EQ(b.threads.load(), 3);
  EXPECT_EQ(c.threads.load(), 2);
  pool.giveBack(a);
  EXPECT_EQ(b.threads.load(), 4);
  EXPECT_EQ(c.threads.load(), 4);
}

TEST(WorkerPool, WithoutLendingEveryRunKeepsItsOwn) {
  WorkerPool pool({2, 4, false});
  ThreadShare a;
  EXPECT_EQ(pool.lend(a, 4, true, "a"), 4);
}

TEST(WorkerPool, WorkersRunUntilTheirWorkSaysStopAndJoinWaitsForThem) {
  WorkerPool pool({3, 1, true});
  std::atomic<int> done{0};
  std::atomic<bool> stop{false};
  pool.start([&] {
    if (stop.load()) return false;
    ++done;
    std::this_thread::sleep_for(1ms);
    return true;
  });
  EXPECT_FALSE(pool.empty());
  while (done.load() < 10) std::this_thread::sleep_for(1ms);
  stop = true;
  EXPECT_TRUE(pool.join(10s));
  EXPECT_TRUE(pool.empty());
  EXPECT_TRUE(pool.join(0s)) << "none left";
}

TEST(WorkerPool, JoinGivesUpAfterItsGraceWhileAWorkerIsBusy) {
  WorkerPool pool({2, 1, true});
  std::mutex m;
  std::condition_variable cv;
  bool release = false;
  std::atomic<int> calls{0};
  pool.start([&] {
    if (calls.fetch_add(1) == 0) {  // the first worker's run ignores the stop
      std::unique_lock lock(m);
      cv.wait(lock, [&] { return release; });
    }
    return false;
  });
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(pool.join(100ms));
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 100ms);
  EXPECT_FALSE(pool.empty());
  {
    std::lock_guard lock(m);
    release = true;
  }
  cv.notify_all();
  EXPECT_TRUE(pool.join(10s));
}

}  // namespace
