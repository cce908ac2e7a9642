#pragma once
/// A barrier for the few threads of one step (mesa_pd-style small contract): the last to arrive
/// releases the others. Waiters spin, then yield, then sleep: libgomp's barrier cost ~1.4 us on
/// this project's 2-core machine and a fork/join ~3 us, this one ~0.5 us, which is what a small
/// world's step (a 546-sphere can: ~50 us) can afford several times.
/// With more threads than cores (two runs of two threads on two cores) the thread waited for may
/// not be running: a waiter that spun its whole budget in vain yields its core a few times, then
/// sleeps on the generation (futex), and the budget adapts: halved after a wait that outlasted
/// it, doubled back (to ~0.2 ms) after one that did not. Alone on its cores a step's waits end
/// within a few microseconds, well inside the budget, which stays at its maximum.
#include <sched.h>

#include <algorithm>
#include <atomic>

namespace pelletdem::solver {

class SpinBarrier {
 public:
  static constexpr int kMaxSpins = 10000;  // ~0.2 ms of pauses
  static constexpr int kMinSpins = 64;     // ~1 us

  explicit SpinBarrier(int threads = 1, int spins = kMaxSpins)
      : threads_(threads), spins_(std::clamp(spins, kMinSpins, kMaxSpins)) {}
  /// Not while any thread waits.
  void reset(int threads) {
    threads_ = threads;
    count_.store(0, std::memory_order_relaxed);
  }
  /// The spin budget now (to start the next barrier of the same threads with it).
  [[nodiscard]] int spins() const { return spins_.load(std::memory_order_relaxed); }
  /// Returns when all `threads` have called it; every write before any thread's call is visible
  /// to every thread after it.
  void wait() {
    if (threads_ <= 1) return;
    const unsigned g = generation_.load(std::memory_order_relaxed);
    if (count_.fetch_add(1, std::memory_order_acq_rel) == threads_ - 1) {
      count_.store(0, std::memory_order_relaxed);
      generation_.store(g + 1, std::memory_order_seq_cst);
      // a sleeper counted itself before its last look at the generation: it sees g + 1, or it
      // is counted here (both seq_cst), so no wake-up is lost
      if (sleepers_.load(std::memory_order_seq_cst) > 0) generation_.notify_all();
      return;
    }
    const int budget = spins_.load(std::memory_order_relaxed);
    for (int spin = 0; spin < budget; ++spin) {
      if (generation_.load(std::memory_order_acquire) != g) {
        // (the budget's line is written only when it changes: it is read by every waiter)
        if (budget < kMaxSpins && spin < budget / 2) spins_.store(std::min(2 * budget, kMaxSpins), std::memory_order_relaxed);
        return;
      }
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();  // ~20 ns here
#endif
    }
    if (budget > kMinSpins) spins_.store(std::max(budget / 2, kMinSpins), std::memory_order_relaxed);
    for (int y = 0; y < kYields; ++y) {
      if (generation_.load(std::memory_order_acquire) != g) return;
      sched_yield();
    }
    sleepers_.fetch_add(1, std::memory_order_seq_cst);
    while (generation_.load(std::memory_order_seq_cst) == g) generation_.wait(g, std::memory_order_seq_cst);
    sleepers_.fetch_sub(1, std::memory_order_relaxed);
  }

 private:
  static constexpr int kYields = 16;
  int threads_;
  alignas(64) std::atomic<int> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
  alignas(64) std::atomic<int> sleepers_{0};
  alignas(64) std::atomic<int> spins_;
};

}  // namespace pelletdem::solver
