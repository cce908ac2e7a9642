#include "server/manager/watchdog.hpp"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "server/run/run_record.hpp"

namespace pelletdem::server {

using Clock = LiveRun::Clock;

Watchdog::Watchdog(Options options, RunPersistence& persistence, std::function<void(LiveRun&)> notify)
    : options_(std::move(options)), persistence_(persistence), notify_(std::move(notify)) {
  if (!options_.exitProcess)
    options_.exitProcess = [] {
      std::fflush(nullptr);
      std::_Exit(4);
    };
}

Watchdog::~Watchdog() { stop(); }

void Watchdog::start() { thread_ = std::thread([this] { loop(); }); }

void Watchdog::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Watchdog::watch(std::shared_ptr<LiveRun> run) {
  std::lock_guard lock(mutex_);
  runs_.push_back(std::move(run));
}

void Watchdog::forget(const std::shared_ptr<LiveRun>& run) {
  std::lock_guard lock(mutex_);
  runs_.erase(std::remove(runs_.begin(), runs_.end(), run), runs_.end());
}

std::vector<std::shared_ptr<LiveRun>> Watchdog::watched() const {
  std::lock_guard lock(mutex_);
  return runs_;
}

void Watchdog::loop() {
  auto lastBeat = Clock::now() - std::chrono::hours(1), lastProbe = Clock::now();
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      if (cv_.wait_for(lock, std::chrono::duration<double>(options_.period), [&] { return stop_; })) return;
    }
    look(Clock::now());
    const auto now = Clock::now();
    if (now - lastBeat >= std::chrono::milliseconds(500)) {
      heartbeat();
      lastBeat = now;
    }
    if (!persistence_.writable() && now - lastProbe >= std::chrono::seconds(2)) {
      lastProbe = now;
      persistence_.probe();
    }
  }
}

void Watchdog::look(Clock::time_point now) {
  const std::vector<std::shared_ptr<LiveRun>> running = watched();
  if (running.empty()) return;
  // memory: the growth since the earliest running run started, shared by admitted estimate
  double rss = 0, base = 0, weights = 0;
  if (options_.maxRunMemory > 0) {
    rss = options_.residentBytes();
    base = rss;
    for (const auto& r : running) {
      base = std::min(base, r->rssAtStart);
      weights += std::max(r->request.memoryEstimate, 1.0);
    }
  }
  for (const auto& r : running) {
    std::string stop;
    bool memory = false;
    {
      std::lock_guard lock(r->m);
      if (r->state != RunState::Running || r->finishing) continue;
      if (!r->failReason.empty()) {
        // stopped for its memory and still computing: the machine comes first
        if (r->memoryStop && now - r->stopAsked > std::chrono::duration<double>(options_.memoryStopGrace)) {
          const std::string why = r->failReason + "; it did not stop within " +
                                  formatSeconds(options_.memoryStopGrace) + " s, so the server exits";
          spdlog::critical("run {}: {}", r->run.runId, why);
          persistence_.journal(r->run.runId,
                               {{"state", runStateName(RunState::Failed)}, {"error", why}, {"finished_at", isoNow()}});
          options_.exitProcess();
        }
        continue;
      }
      const double elapsed = std::chrono::duration<double>(now - r->started).count();
      if (r->request.maxRunSeconds > 0 && elapsed > r->request.maxRunSeconds) {
        stop = "ran past its wall-time limit of " + formatSeconds(r->request.maxRunSeconds) +
               " s (scenario.max_run_seconds or --max-run-seconds); stopped with its partial series";
      } else if (options_.maxRunMemory > 0) {
        const double charge = (rss - base) * std::max(r->request.memoryEstimate, 1.0) / weights;
        if (charge > options_.maxRunMemory) {
          char buf[160];
          std::snprintf(buf, sizeof buf,
                        "used about %.0f MB of memory, more than --max-run-memory %.0f MB (admitted "
                        "with an estimate of %.0f MB); stopped with its partial series",
                        charge / 1e6, options_.maxRunMemory / 1e6, r->request.memoryEstimate / 1e6);
          stop = buf;
          memory = true;
        }
      }
      if (stop.empty()) continue;
      r->failReason = stop;
      r->memoryStop = memory;
      r->stopAsked = now;
      r->cancel = true;
      ++r->version;
    }
    spdlog::warn("run {}: {}", r->run.runId, stop);
    notify_(*r);
  }
}

void Watchdog::heartbeat() {
  // a restart after a crash reads it (recoverRuns)
  std::string text;
  std::vector<std::shared_ptr<LiveRun>> running;
  {
    std::lock_guard lock(mutex_);
    text = holder_.empty() ? "pelletdemd pid " + std::to_string(::getpid()) : holder_;
    running = runs_;
  }
  text += "\nheartbeat " + isoNow() + "\n";
  const auto now = Clock::now();
  for (const auto& r : running) {
    std::lock_guard lock(r->m);
    if (r->state != RunState::Running) continue;
    char line[160];
    std::snprintf(line, sizeof line, "run %s %s %.1f\n", r->run.runId.c_str(),
                  r->inSetup ? "setup" : (r->phase.empty() ? "-" : r->phase.c_str()),
                  std::chrono::duration<double>(now - r->lastEvent).count());
    text += line;
  }
  persistence_.setLockText(text);
}

void Watchdog::setHolder(std::string text) {
  {
    std::lock_guard lock(mutex_);
    holder_ = std::move(text);
  }
  heartbeat();
}

}  // namespace pelletdem::server
