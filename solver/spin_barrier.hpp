#pragma once
/// A barrier for the few threads of one step (mesa_pd-style small contract): the last to arrive
/// releases the others. Waiters spin, then yield: libgomp's barrier cost ~1.4 us on this
/// project's 2-core machine and a fork/join ~3 us, this one ~0.5 us, which is what a small world's
/// step (a 546-sphere can: ~50 us) can afford several times. Yielding after a short spin keeps a
/// thread that waits for a descheduled one (more threads than cores) from burning its slice.
#include <atomic>
#include <thread>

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
      generation_.store(g + 1, std::memory_order_release);
      return;
    }
    for (int spin = 0; generation_.load(std::memory_order_acquire) == g; ++spin) {
      if (spin < kSpins) {
#if defined(__x86_64__) || defined(__i386__)
        __builtin_ia32_pause();
#endif
      } else {
        std::this_thread::yield();
      }
    }
  }

 private:
  static constexpr int kSpins = 4000;  // ~ tens of microseconds, then yield
  int threads_;
  alignas(64) std::atomic<int> count_{0};
  alignas(64) std::atomic<unsigned> generation_{0};
};

}  // namespace pelletdem::solver
