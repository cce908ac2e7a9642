// The batches' barrier (solver/parallel/spin_barrier.hpp): no thread passes before all have arrived, with
// as many threads as cores and with more (the yield and sleep paths), and its spin budget halves
// after a wait that outlasted it and stays within its bounds.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "solver/parallel/spin_barrier.hpp"

using pelletdem::solver::SpinBarrier;

namespace {

// `threads` threads pass `rounds` barriers; in round r each adds 1 to its counter before the
// barrier and checks after it that every counter has reached r + 1: false on any miss.
bool everyoneArrivesFirst(int threads, int rounds) {
  SpinBarrier barrier(threads);
  std::vector<std::atomic<int>> counter(threads);
  std::atomic<bool> ok{true};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&, t] {
      for (int r = 0; r < rounds; ++r) {
        counter[t].store(r + 1, std::memory_order_relaxed);
        barrier.wait();
        for (int u = 0; u < threads; ++u)
          if (counter[u].load(std::memory_order_relaxed) < r + 1) ok = false;
        barrier.wait();  // (no one starts the next round before all have checked)
      }
    });
  for (auto& th : pool) th.join();
  return ok;
}

}  // namespace

TEST(SpinBarrier, NoThreadPassesBeforeAllArrive) {
  EXPECT_TRUE(everyoneArrivesFirst(2, 20000));
  // more threads than this machine's cores: waiters yield and sleep while others are off a core
  const int over = 2 * static_cast<int>(std::max(2u, std::thread::hardware_concurrency()));
  EXPECT_TRUE(everyoneArrivesFirst(over, 300));
}

TEST(SpinBarrier, ALongWaitHalvesTheSpinBudget) {
  SpinBarrier barrier(2);
  ASSERT_EQ(barrier.spins(), SpinBarrier::kMaxSpins);
  // the second thread comes 50 ms late: far past the ~0.2 ms budget of the first
  std::thread late([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    barrier.wait();
  });
  barrier.wait();
  late.join();
  EXPECT_EQ(barrier.spins(), SpinBarrier::kMaxSpins / 2);
  // the budget carries over to a new barrier, within its bounds
  EXPECT_EQ(SpinBarrier(2, barrier.spins()).spins(), SpinBarrier::kMaxSpins / 2);
  EXPECT_EQ(SpinBarrier(2, 1).spins(), SpinBarrier::kMinSpins);
  EXPECT_EQ(SpinBarrier(2, 1 << 30).spins(), SpinBarrier::kMaxSpins);
}
