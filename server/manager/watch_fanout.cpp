#include "server/manager/watch_fanout.hpp"

#include <algorithm>

namespace pelletdem::server {

void Subscription::notify() {
  std::lock_guard lock(mutex_);
  if (active_ && wake_) wake_();
}

void Subscription::cancel() {
  std::lock_guard lock(mutex_);
  active_ = false;
}

namespace {
void dropGone(std::vector<std::weak_ptr<Subscription>>& v) {
  v.erase(std::remove_if(v.begin(), v.end(), [](const auto& w) { return w.expired(); }), v.end());
}

/// The snapshot a Sample, Progress or later State event carries: the live figures without the
/// stored record (caller holds r.m).
RunSnapshot lightSnapshotOf(const LiveRun& r) {
  RunSnapshot s;
  s.state = r.state;
  s.stored.progress = r.run.progress;
  s.phase = r.phase;
  s.simulatedTime = r.simulatedTime;
  s.threads = r.state == RunState::Running ? r.share.threads.load() : 0;
  s.duration = r.request.duration;
  s.sampleCount = sampleCountOf(r);
  s.latestSample = latestSampleOf(r);
  if (r.state == RunState::Running) {
    const double elapsed = std::chrono::duration<double>(LiveRun::Clock::now() - r.started).count();
    const double p = r.run.progress;
    if (p > 0.002) s.etaSeconds = elapsed * (1 - p) / p;
  } else if (isTerminal(r.state)) {
    s.etaSeconds = 0;
  }
  return s;
}
}  // namespace

std::shared_ptr<Subscription> subscribeWatcher(LiveRun& run, std::function<void()> wake) {
  auto sub = std::make_shared<Subscription>(std::move(wake));
  std::lock_guard lock(run.m);
  // a finished run is never notified again, and each expired weak_ptr kept its Subscription's
  // memory (~150 bytes a WatchRun) for the server's life
  dropGone(run.subscribers);
  run.subscribers.push_back(sub);
  return sub;
}

void notifyWatchers(LiveRun& run) {
  std::vector<std::shared_ptr<Subscription>> subs;
  {
    std::lock_guard lock(run.m);
    dropGone(run.subscribers);
    for (const auto& w : run.subscribers)
      if (auto s = w.lock()) subs.push_back(std::move(s));
  }
  for (const auto& s : subs) s->notify();
}

bool nextWatchEvent(const LiveRun& run, WatchCursor& c, WatchEvent& ev, const StoredSampleReader& readStored) {
  if (!c.finishedSent) {
    // a finished run's samples come from its file, a chunk at a time (a long series is never
    // read whole for a watcher)
    bool onDisk;
    std::size_t count;
    {
      std::lock_guard lock(run.m);
      onDisk = run.samplesOnDisk;
      count = run.diskSampleCount;
    }
    const std::size_t have = c.storedSamples ? c.storedFrom + c.storedSamples->size() : 0;
    if (onDisk && c.started && c.nextSample < count && (!c.storedSamples || c.nextSample >= have)) {
      c.storedFrom = c.nextSample;
      c.storedSamples = std::make_shared<const std::vector<solver::ForceSample>>(readStored(c.nextSample, kWatchChunk));
    }
  }
  std::lock_guard lock(run.m);
  const bool fromDisk = run.samplesOnDisk;
  const std::size_t sampleCount = sampleCountOf(run);
  auto sampleAt = [&](std::size_t i) -> const solver::ForceSample* {
    if (!fromDisk) return i < run.samples.size() ? &run.samples[i] : nullptr;
    if (!c.storedSamples || i < c.storedFrom || i >= c.storedFrom + c.storedSamples->size()) return nullptr;
    return &(*c.storedSamples)[i - c.storedFrom];
  };
  if (c.finishedSent) return false;
  if (!c.started) {
    c.started = true;
    c.replayEnd = sampleCount;
    c.lastState = run.state;
    c.seenVersion = run.version;
    ev = WatchEvent{WatchEvent::Type::State, snapshotOf(run, false), std::nullopt, 0, false};
    return true;
  }
  if (c.nextSample < sampleCount) {
    if (const solver::ForceSample* at = sampleAt(c.nextSample)) {
      const std::size_t i = c.nextSample++;
      ev = WatchEvent{WatchEvent::Type::Sample, lightSnapshotOf(run), *at, i, i < c.replayEnd};
      return true;
    }
    c.nextSample = sampleCount;  // (the file holds fewer than it said: the rest is not replayed)
  }
  if (run.state != c.lastState) {
    c.lastState = run.state;
    c.seenVersion = run.version;
    ev = WatchEvent{WatchEvent::Type::State, lightSnapshotOf(run), std::nullopt, 0, false};
    return true;
  }
  if (isTerminal(run.state)) {
    c.finishedSent = true;
    ev = WatchEvent{WatchEvent::Type::Finished, snapshotOf(run, false), std::nullopt, 0, false};
    return true;
  }
  if (run.version != c.seenVersion) {
    c.seenVersion = run.version;
    ev = WatchEvent{WatchEvent::Type::Progress, lightSnapshotOf(run), std::nullopt, 0, false};
    return true;
  }
  return false;
}

}  // namespace pelletdem::server
