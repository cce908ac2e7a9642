// server/manager/watch_fanout: the order of a watcher's events, watchers at their own pace (a
// slow one lags and misses nothing), a finished run replayed from its file in chunks, and
// watchers that went away (never woken again, dropped from the run).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "server/manager/live_run.hpp"
#include "server/manager/watch_fanout.hpp"

namespace {

using namespace pelletdem::server;
using namespace std::chrono_literals;
using Type = WatchEvent::Type;

pelletdem::solver::ForceSample sampleAt(double t) {
  pelletdem::solver::ForceSample s;
  s.time = t;
  return s;
}

/// A running run with `n` samples.
std::shared_ptr<LiveRun> runningRun(std::size_t n) {
  auto r = std::make_shared<LiveRun>();
  r->run.runId = "r-1";
  r->state = RunState::Running;
  r->run.state = "RUNNING";
  r->started = LiveRun::Clock::now();
  for (std::size_t i = 0; i < n; ++i) r->samples.push_back(sampleAt(0.01 * static_cast<double>(i)));
  return r;
}

/// The reader of a run that has no file (none of these runs is finished on disk unless said).
const StoredSampleReader kNoFile = [](std::size_t, std::size_t) -> std::vector<pelletdem::solver::ForceSample> {
  ADD_FAILURE() << "the store is read for a run whose samples are in memory";
  return {};
};

/// Every event available now.
std::vector<WatchEvent> drain(const LiveRun& r, WatchCursor& c, const StoredSampleReader& read = kNoFile) {
  std::vector<WatchEvent> out;
  WatchEvent ev;
  while (nextWatchEvent(r, c, ev, read)) out.push_back(ev);
  return out;
}

std::vector<Type> types(const std::vector<WatchEvent>& evs) {
  std::vector<Type> t;
  for (const auto& e : evs) t.push_back(e.type);
  return t;
}

void addSample(LiveRun& r, double t) {
  std::lock_guard lock(r.m);
  r.samples.push_back(sampleAt(t));
  ++r.version;
}

void finish(LiveRun& r) {
  std::lock_guard lock(r.m);
  r.state = RunState::Succeeded;
  r.run.state = "SUCCEEDED";
  ++r.version;
}

TEST(WatchFanout, EventsComeStateReplayLiveProgressStateAndFinished) {
  auto r = runningRun(2);
  WatchCursor c;
  auto evs = drain(*r, c);
  ASSERT_EQ(types(evs), (std::vector<Type>{Type::State, Type::Sample, Type::Sample}));
  EXPECT_EQ(evs[0].snapshot.state, RunState::Running);
  EXPECT_EQ(evs[0].snapshot.sampleCount, 2u);
  EXPECT_EQ(evs[0].snapshot.stored.runId, "r-1") << "the first State carries the whole snapshot";
  EXPECT_TRUE(evs[1].replay);
  EXPECT_EQ(evs[2].sampleIndex, 1u);
  EXPECT_TRUE(drain(*r, c).empty()) << "nothing new";

  addSample(*r, 0.02);
  evs = drain(*r, c);
  ASSERT_EQ(types(evs), (std::vector<Type>{Type::Sample, Type::Progress}));
  EXPECT_FALSE(evs[0].replay);
  EXPECT_EQ(evs[0].sampleIndex, 2u);
  EXPECT_EQ(evs[0].sample->time, 0.02);

  finish(*r);
  evs = drain(*r, c);
  ASSERT_EQ(types(evs), (std::vector<Type>{Type::State, Type::Finished}));
  EXPECT_EQ(evs[0].snapshot.state, RunState::Succeeded);
  EXPECT_EQ(evs[1].snapshot.etaSeconds, 0);
  EXPECT_TRUE(c.finishedSent);
  EXPECT_TRUE(drain(*r, c).empty()) << "the stream is over";
}

TEST(WatchFanout, ASlowWatcherLagsButGetsEverySampleAndTheLatestProgressOnce) {
  auto r = runningRun(0);
  WatchCursor fast, slow;
  drain(*r, fast);
  drain(*r, slow);  // its initial State, then it reads nothing for a while
  std::size_t fastSamples = 0;
  for (int i = 0; i < 20; ++i) {
    addSample(*r, i);
    {
      std::lock_guard lock(r->m);
      r->run.progress = 0.01 * i;
      ++r->version;
    }
    for (const auto& e : drain(*r, fast)) fastSamples += e.type == Type::Sample;
  }
  EXPECT_EQ(fastSamples, 20u);
  const auto evs = drain(*r, slow);
  ASSERT_EQ(evs.size(), 21u) << "20 samples and one progress for all that changed meanwhile";
  for (std::size_t i = 0; i < 20; ++i) {
    EXPECT_EQ(evs[i].type, Type::Sample);
    EXPECT_EQ(evs[i].sampleIndex, i);
    EXPECT_FALSE(evs[i].replay);
  }
  EXPECT_EQ(evs[20].type, Type::Progress);
  EXPECT_DOUBLE_EQ(evs[20].snapshot.stored.progress, 0.19);
}

TEST(WatchFanout, AFinishedRunIsReplayedFromItsFileAChunkAtATime) {
  auto r = runningRun(0);
  r->state = RunState::Succeeded;
  r->samplesOnDisk = true;
  r->diskSampleCount = kWatchChunk + 10;
  std::vector<std::pair<std::size_t, std::size_t>> reads;
  const StoredSampleReader file = [&](std::size_t from, std::size_t count) {
    reads.emplace_back(from, count);
    std::vector<pelletdem::solver::ForceSample> out;
    for (std::size_t i = from; i < std::min(from + count, r->diskSampleCount); ++i)
      out.push_back(sampleAt(static_cast<double>(i)));
    return out;
  };
  WatchCursor c;
  const auto evs = drain(*r, c, file);
  ASSERT_EQ(evs.size(), kWatchChunk + 12);
  EXPECT_EQ(evs.front().type, Type::State);
  for (std::size_t i = 0; i < kWatchChunk + 10; ++i) {
    ASSERT_EQ(evs[i + 1].type, Type::Sample);
    EXPECT_EQ(evs[i + 1].sample->time, static_cast<double>(i));
    EXPECT_TRUE(evs[i + 1].replay);
  }
  EXPECT_EQ(evs.back().type, Type::Finished);
  EXPECT_EQ(reads, (std::vector<std::pair<std::size_t, std::size_t>>{{0, kWatchChunk}, {kWatchChunk, kWatchChunk}}));
}

TEST(WatchFanout, AFileHoldingFewerSamplesThanCountedEndsTheReplayThere) {
  auto r = runningRun(0);
  r->state = RunState::Failed;
  r->samplesOnDisk = true;
  r->diskSampleCount = 5;
  const StoredSampleReader file = [](std::size_t from, std::size_t) {
    std::vector<pelletdem::solver::ForceSample> out;
    for (std::size_t i = from; i < 3; ++i) out.push_back(sampleAt(static_cast<double>(i)));
    return out;
  };
  WatchCursor c;
  const auto evs = drain(*r, c, file);
  EXPECT_EQ(types(evs), (std::vector<Type>{Type::State, Type::Sample, Type::Sample, Type::Sample, Type::Finished}));
}

TEST(WatchFanout, EveryLiveWatcherIsWokenWithoutTheRunsLockHeld) {
  auto r = runningRun(1);
  std::vector<WatchCursor> cursors(3);
  std::vector<std::size_t> events(3, 0);
  std::vector<std::shared_ptr<Subscription>> subs;
  for (std::size_t i = 0; i < 3; ++i)
    subs.push_back(subscribeWatcher(*r, [&, i] {
      // a watcher pulls from its wake (the service's reactor does): the run's lock is free
      events[i] += drain(*r, cursors[i]).size();
    }));
  notifyWatchers(*r);
  EXPECT_EQ(events, (std::vector<std::size_t>{2, 2, 2}));
}

TEST(WatchFanout, AWatcherThatWentAwayIsNeverWokenAndIsDropped) {
  auto r = runningRun(0);
  std::atomic<int> kept{0}, cancelled{0}, dropped{0};
  auto keep = subscribeWatcher(*r, [&] { ++kept; });
  auto cancel = subscribeWatcher(*r, [&] { ++cancelled; });
  auto drop = subscribeWatcher(*r, [&] { ++dropped; });
  notifyWatchers(*r);
  cancel->cancel();  // its stream ended
  drop.reset();      // its reactor is gone
  notifyWatchers(*r);
  EXPECT_EQ(kept.load(), 2);
  EXPECT_EQ(cancelled.load(), 1);
  EXPECT_EQ(dropped.load(), 1);
  {
    std::lock_guard lock(r->m);
    EXPECT_EQ(r->subscribers.size(), 2u) << "the expired registration is dropped";
  }
  cancel.reset();
  auto again = subscribeWatcher(*r, [] {});
  std::lock_guard lock(r->m);
  EXPECT_EQ(r->subscribers.size(), 2u) << "a new watcher drops the gone ones first";
}

TEST(WatchFanout, CancelReturnsOnlyOnceARunningWakeIsDone) {
  std::atomic<bool> inWake{false}, wakeDone{false};
  Subscription sub([&] {
    inWake = true;
    std::this_thread::sleep_for(100ms);  // a slow watcher
    wakeDone = true;
  });
  std::thread notifier([&] { sub.notify(); });
  while (!inWake.load()) std::this_thread::sleep_for(1ms);
  sub.cancel();
  EXPECT_TRUE(wakeDone.load()) << "the watcher may be deleted once cancel() returns";
  notifier.join();
  wakeDone = false;
  sub.notify();
  EXPECT_FALSE(wakeDone.load()) << "no wake after cancel";
}

}  // namespace
