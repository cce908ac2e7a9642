#pragma once
/// A barrier for the few threads of one step (mesa_pd-style small contract): the last to arrive
/// releases the others. Waiters spin, then sleep: libgomp's barrier cost ~1.4 us on this
/// project's 2-core machine and a fork/join ~3 us, this one ~0.5 us, which is what a small
/// world's step (a 546-sphere can: ~50 us) can afford several times. After ~0.2 ms of spinning a
/// waiter sleeps on the generation (futex) so that, with more threads than cores (two runs of two
/// threads on two cores), it leaves its core to the thread it waits for.
#include <atomic>

namespace pelletdem::solver {

class SpinBarrier {
 public:
  explicit SpinBarrier(int threads = 1) : threads_(threads) {}
  /// Not while any thread waits.
  void reset(int threads) {
    threads_ = threads;
    count_.store(0, std::memory_order_relaxed);
  }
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
    for (int spin = 0; spin < kSpins; ++spin) {
      if (generation_.load(std::memory_order_acquire) != g) return;
#if defined(__x86_64__) || defined(__i386__)
      __builtin_ia32_pause();  // ~20 ns here
#endif
    }
    sleepers_.fetch_add(1, std::memory_order_seq_cst);
    while (generation_.load(std::memory_order_seq_cst) == g) generation_.wait(g, std::memory_order_seq_cst);
    sleepers_.fetch_sub(1, std::memory_order_relaxed);
  }

 private:
  static constexpr int kSpins = 10000;  // ~0.2 ms, then sleep
  int threads_;
  alignas(64) std::atomic<int> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
  alignas(64) std::atomic<int> sleepers_{0};
};

}  // namespace pelletdem::solver
