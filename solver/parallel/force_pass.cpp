// The schedule: which thread does which stage on which range, and between which barriers.
// step() forks per pass; advanceBatch keeps one region over many steps with two spin barriers a
// step; the load balance moves the ranges from measured busy times (rebalanceThreads).
// Reads and writes nothing of the physics itself: it calls the stages on their ranges.
// Pre: lists current at the start of a pass. Post: results do not depend on the team size.
#include "solver/simulation.hpp"

#include "solver/integrate/body_drift_batch.hpp"
#include "solver/parallel/section_timer.hpp"
#include "solver/parallel/spin_barrier.hpp"
#include "solver/parallel/thread_balance.hpp"

#include <algorithm>
#include <chrono>

#include <omp.h>

namespace pelletdem::solver {



void Simulation::startBusyTimings(int nt) {
  if (busyTeam_ == nt) return;  // (going on: the same team, the same shares)
  // the timings of another team, or of the shares before a rebalance, are void
  for (ThreadSlot& slot : batchSlots_) slot.busySeconds = 0, slot.driftSeconds = 0, slot.measured = 0;
  busyTeam_ = nt;
}

void Simulation::rebalanceThreads() {
  // (between batches, so no thread's share changes inside one; the threads' pair lists are
  // built anew after every rebuild)
  const int nt = busyTeam_;
  if (nt < 2 || nt != teamSize() || batchSlots_.size() < static_cast<std::size_t>(nt)) {
    busyTeam_ = 0;  // (the next batch starts its timings afresh)
    return;
  }
  std::vector<double> busy(nt), drift(nt);
  for (int t = 0; t < nt; ++t) {
    if (batchSlots_[t].measured < 32) return;  // too few steps yet: go on measuring
    busy[t] = batchSlots_[t].busySeconds;
    drift[t] = batchSlots_[t].driftSeconds;
  }
  busyTeam_ = 0;
  for (std::vector<double>* split : {&threadSplit_, &driftSplit_}) {
    if (split->size() == static_cast<std::size_t>(nt) + 1) continue;
    split->assign(nt + 1, 0.0);
    for (int t = 0; t <= nt; ++t) (*split)[t] = static_cast<double>(t) / nt;
  }
  threadSplit_ = rebalancedSplit(threadSplit_, busy);
  driftSplit_ = rebalancedSplit(driftSplit_, drift);  // (unchanged where a time is not positive)
}

Simulation::ThreadRange Simulation::threadRange(int me, int nt) const {
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  ThreadRange r{threadBodyStart(me, nt), threadBodyStart(me + 1, nt), 0, 0};
  r.slo = r.lo < nb ? bodies_.firstSphere[r.lo] : ns;
  r.shi = r.hi < nb ? bodies_.firstSphere[r.hi] : ns;
  return r;
}

void Simulation::forcePhase1(int me, int nt, bool haveBonds) {
  crossPairForces(me, nt);
  if (haveBonds) bondForces();
}

std::uint8_t Simulation::forcePhase2(const ThreadRange& r, const ThreadPairs& tp, WallWork& walls, double halfDt,
                                     bool refresh, bool haveBonds) {
  // (the walls' contacts are the range's own, as the drift before and the reduction after: in
  // phase 1 they made it uneven where the walls' contacts crowd in one thread's range, the
  // chute's belts, and the barrier after it waited for them)
  wallForces(r.slo, r.shi, walls);
  ownPairForces(r, tp);
  addWallContacts(walls);
  return reduceBodies(r, halfDt, refresh, haveBonds);
}

void Simulation::forcePass(double halfDt, bool timed) {
  // One parallel region for the whole pass (fork/join and barriers dominate small systems);
  // the two phases of the force stages with one barrier between them.
  std::swap(wallSlots_, wallSlotsPrev_);
  std::swap(wallCount_, wallCountPrev_);
  const bool haveBonds = bonds_.size() > 0;
  const int team = teamSize();
  const bool buildPairs = threadPairsStale(team);
  int given = team;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
    if (me == 0) given = nt;  // (fewer threads than asked for: the lists are those of nt)
    const ThreadRange r = threadRange(me, nt);
    placeWallView(wallWork_[me], me, time_);  // (nothing writes the walls in this region)
    if (buildPairs || nt != team) {  // (the same for every thread)
      buildThreadPairs(threadPairs_[me], r);
#pragma omp barrier
    }
    // (the drift of this step started the timings of this team: firstHalfStep; only phase 2's
    // work depends on the shares)
    const bool timeMe = timed && busyTeam_ == nt;
    forcePhase1(me, nt, haveBonds);
#pragma omp barrier
    {
      const SectionTimer timer(timeMe ? &batchSlots_[me].busySeconds : nullptr);
      if (escapeStops(forcePhase2(r, threadPairs_[me], wallWork_[me], halfDt, true, haveBonds)))
        escapeFlag_.store(true, std::memory_order_relaxed);
    }
    if (timeMe) ++batchSlots_[me].measured;
  }
  threadPairsTeam_ = given;
  if (haveBonds) countBrokenBonds();
}

Simulation::Displacements Simulation::firstHalfStep(double dt, bool timed) {
  // first half kick + drift + sphere update; returns the spheres' displacements since the last
  // rebuild
  const bool track = !forceRebuild_ && positionAtRebuild_.size() == spheres_.size();
  const int team = teamSize();
  if (batchSlots_.size() < static_cast<std::size_t>(team)) batchSlots_.resize(team);
  int given = 1;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
    if (timed) {  // (the same for every thread)
#pragma omp single
      startBusyTimings(nt);
    }
    Displacements moved;
    {
      const SectionTimer timer(timed ? &batchSlots_[me].driftSeconds : nullptr);
      kickAndDriftBodies(threadBodyStart(me, nt, true), threadBodyStart(me + 1, nt, true), dt, track, moved);
    }
    batchSlots_[me].moved = moved;
    if (me == 0) given = nt;
  }
  if (!track) return Displacements::infinite();
  Displacements all;
  for (int t = 0; t < given; ++t) all.merge(batchSlots_[t].moved);
  return all;
}

std::size_t Simulation::threadBodyStart(int t, int nt, bool drift) const {
  // about spheres / nt spheres a thread, or the balanced shares (a body's spheres are contiguous
  // and in body order: firstSphere ascends)
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  if (t <= 0) return 0;
  if (t >= nt) return nb;
  const std::vector<double>& split = drift ? driftSplit_ : threadSplit_;
  const auto target = split.size() == static_cast<std::size_t>(nt) + 1
                          ? static_cast<std::uint32_t>(split[t] * static_cast<double>(ns))
                          : static_cast<std::uint32_t>(ns * static_cast<std::size_t>(t) / static_cast<std::size_t>(nt));
  return static_cast<std::size_t>(
      std::lower_bound(bodies_.firstSphere.begin(), bodies_.firstSphere.end(), target) - bodies_.firstSphere.begin());
}

std::uint64_t Simulation::advanceBatchTrialled(std::uint64_t maxSteps, double endTime, double nextSample,
                                               const std::atomic<bool>* cancel) {
  using Clock = std::chrono::steady_clock;
  const int full = fullTeam();
  if (!teamTrialApplies(full)) {
    teamTrials_.stop();
    return advanceBatch(maxSteps, endTime, nextSample, cancel);
  }
  const auto start = Clock::now();
  const std::uint64_t limit = teamTrials_.begin(maxSteps, full, start);
  const std::uint64_t steps = advanceBatch(limit, endTime, nextSample, cancel);
  const auto end = Clock::now();
  teamTrials_.end(steps, std::chrono::duration<double>(end - start).count(), end);
  return steps;
}

std::uint64_t Simulation::advanceBatch(std::uint64_t maxSteps, double endTime, double nextSample,
                                       const std::atomic<bool>* cancel) {
  // The stages of step() with their data split the same way, but the threads stay in one
  // region: per step two spin barriers instead of two fork/joins and three OpenMP barriers
  // (~11 us a step on this machine, a fifth of a small can's step). Each thread reduces its
  // balanced share of the bodies (threadSplit_: their cost is where the contacts are) and drifts
  // the same bodies for the next step at once, their data hot: the drift reads only the bodies'
  // own reduced forces, so no barrier stands between the reduction and the drift (a barrier
  // there waits for the jitter of both: drum-6000 on two threads spent 5 % of its time in it),
  // and the balance times the two together.
  // Who writes what between which barriers (B1 after the drift, B3 after phase 1): thread 0
  // alone swaps the wall slots, advances the clock, moves the walls and samples the stop
  // conditions between B1 and B3 (every phase-2 reader of the slots and walls is past B1), and
  // counts broken bonds (written in phase 1) after its phase 2; every thread reads those after
  // the next barrier, before thread 0 can write them again.
  // A step whose escape bits stop the run (escapeStops: a non-finite state, or an escape under
  // Fail) is known only to the threads whose bodies raised them: they do not drift and raise
  // escapeFlag_, the others have drifted theirs when all see it after B1; the run then fails
  // with the error step() gives (handleEscapes over the ranges that raised it, at the step's
  // time), the drifted bodies one drift further (a failed run's state is not used on).
  const double dt = config_.timeStep;
  const double halfDt = 0.5 * dt;
  const int team = teamSize();
  const bool haveBonds = bonds_.size() > 0;
  if (batchSlots_.size() < static_cast<std::size_t>(team)) batchSlots_.resize(team);
  const bool buildPairs = threadPairsStale(team);
  int given = team;
  SpinBarrier barrier(team, barrierSpins_);  // (the spin budget carries over from batch to batch)
  const double startTime = time_;  // (read before thread 0 writes it in the first step)
  bool midStep = false;    // the last drift asks for a rebuild: the step is finished outside
  bool escapeStop = false;  // a step's escape bits stopped the run after some threads drifted
  bool stopAfter = false;   // thread 0's stop decision for the current step
  std::uint64_t steps = 0;
#pragma omp parallel num_threads(team)
  {
    const int nt = omp_get_num_threads(), me = omp_get_thread_num();
#pragma omp single
    {
      barrier.reset(nt);  // (fewer threads than asked for: the barrier counts those given)
      given = nt;
      startBusyTimings(nt);
    }
    const ThreadRange r = threadRange(me, nt);
    ThreadPairs& tp = threadPairs_[me];
    bool buildMine = buildPairs || nt != team;  // (the lists are valid until the next rebuild)
    ThreadSlot& mine = batchSlots_[me];
    // Each thread places its own copies of the moving walls every step (placeWallView), at its
    // own copy of the clock: time_ += dt on every thread gives thread 0's time to the bit, so
    // that a moving wall's triangles, rewritten every step, never cross from one core to the
    // other (drum-179 on 2 threads: 0.80 / 0.87 s against 0.89 / 0.89 s with one shared copy).
    WallWork& walls = wallWork_[me];
    double myTime = startTime;
    placeWallView(walls, me, myTime);
    barrier.wait();  // (thread 0 places walls_ in the first step: every copy is taken)
    // the drift of a step, and (other threads) the walls' copies at its time
    auto drift = [&] {
      Displacements md;
      kickAndDriftBodies(r.lo, r.hi, dt, true, md);
      mine.moved = md;
      myTime += dt;
      if (me != 0) placeWallView(walls, me, myTime);
    };
    drift();
    for (std::uint32_t local = 0;; ++local) {
      barrier.wait();  // B1: the drift is done (and every thread's phase 2 of the step before)
      if (escapeFlag_.load(std::memory_order_relaxed)) {  // (raised before B1, read after it)
        if (me == 0) escapeStop = true;
        break;
      }
      if (me == 0) {
        std::swap(wallSlots_, wallSlotsPrev_);
        std::swap(wallCount_, wallCountPrev_);
        time_ = myTime;
        ++stepCount_;
        updateWalls(time_);
      }
      Displacements moved;
      for (int t = 0; t < nt; ++t) moved.merge(batchSlots_[t].moved);
      if (rebuildDue(moved, &walls)) {
        if (me == 0) {  // the force pass outside swaps them itself
          std::swap(wallSlots_, wallSlotsPrev_);
          std::swap(wallCount_, wallCountPrev_);
          midStep = true;
        }
        break;
      }
      if (me == 0)
        stopAfter = steps + 1 >= maxSteps || (cancel && cancel->load(std::memory_order_relaxed)) ||
                    !(time_ < endTime - 0.5 * dt) || time_ >= nextSample - 0.5 * dt ||
                    (timedHook_ && time_ >= hookDue_ - 0.5 * dt);
      if (buildMine) {  // (the same for every thread)
        buildThreadPairs(tp, r);
        barrier.wait();  // every thread's cross pairs are listed
        buildMine = false;
      }
      forcePhase1(me, nt, haveBonds);
      barrier.wait();  // B3: the cross pairs and bonds are evaluated (and stopAfter is set)
      // the kicked angular velocity and sphere velocities serve only who looks between steps:
      // the next drift sets both afresh, so inside the batch only its last step computes them
      const bool last = stopAfter;
      // every kBalanceEvery-th step's phase 2 and the next drift are timed for the load balance
      // (rebalanceThreads)
      const bool timed = nt > 1 && local % kBalanceEvery == 0;
      {
        const SectionTimer timer(timed ? &mine.busySeconds : nullptr);
        mine.escaped = forcePhase2(r, tp, walls, halfDt, last, haveBonds);
        if (timed) ++mine.measured;
        if (me == 0) {
          ++steps;
          if (haveBonds) countBrokenBonds();
        }
        const bool stops = escapeStops(mine.escaped);
        if (stops) {
          // an unplanned last step: this range's velocities as step() leaves them
          if (!last)
            for (std::size_t b = r.lo; b < r.hi; ++b) refreshVelocities(b);
          escapeFlag_.store(true, std::memory_order_relaxed);
        }
        if (last) break;  // (nobody drifts: the end of the region is the step's end)
        if (!stops) drift();
      }
    }
  }
  threadPairsTeam_ = given;
  barrierSpins_ = barrier.spins();
  if (escapeStop) {
    // the ranges that raised it were not drifted: their first failing body is step()'s
    escapeFlag_.store(false, std::memory_order_relaxed);
    for (int t = 0; t < given; ++t)
      if (escapeStops(batchSlots_[t].escaped)) {
        const ThreadRange rt = threadRange(t, given);
        handleEscapes(rt.lo, rt.hi);
      }
    throw SimulationError("escape bits raised at t = " + std::to_string(time_) + " s, but no body failed the check");
  }
  if (midStep) {
    rebuildOrReorder();
    forcePass(halfDt);
    ++steps;
  }
  if (escapeFlag_.exchange(false, std::memory_order_relaxed)) handleEscapes();
  return steps;
}

}  // namespace pelletdem::solver
