#pragma once
#include <chrono>

namespace pelletdem::solver {


// The load balance's timing of one section of a thread's work (rebalanceThreads): the seconds
// from its construction to its destruction added to *into; nothing when into is null (a step
// that is not timed).
class SectionTimer {
 public:
  explicit SectionTimer(double* into) : into_(into) {
    if (into_) start_ = std::chrono::steady_clock::now();
  }
  ~SectionTimer() {
    if (into_) *into_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  SectionTimer(const SectionTimer&) = delete;
  SectionTimer& operator=(const SectionTimer&) = delete;

 private:
  double* into_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace pelletdem::solver
