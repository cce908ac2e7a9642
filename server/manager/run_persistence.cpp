#include "server/manager/run_persistence.hpp"

#include <spdlog/spdlog.h>

#include <limits>

namespace pelletdem::server {

using Clock = LiveRun::Clock;

bool RunPersistence::persist(LiveRun& run) {
  StoredRun copy;
  bool onDisk;
  {
    std::lock_guard lock(run.m);
    if (run.abandoned && run.state == RunState::Running) return true;
    if (run.state == RunState::Damaged) return true;  // its file is left as it is
    // a job elsewhere writes its file (the executor writes it once the job has ended)
    if (run.external) return true;
    copy = storedCopyOf(run, run.state == RunState::Running, Clock::now());
    onDisk = run.samplesOnDisk;
    run.lastPersist = Clock::now();
  }
  if (onDisk) {
    // a finished run keeps its series in its file only: the new file carries it over
    try {
      std::lock_guard lock(storeMutex_);
      std::size_t total = 0;
      copy.timeseries = store_.readSeries(copy.runId, 0, std::numeric_limits<std::size_t>::max(), &total);
    } catch (const RunNotFound&) {
    } catch (const std::exception& e) {
      spdlog::error("run {}: its stored series cannot be read: {}", copy.runId, e.what());
      return false;
    }
  }
  const auto t0 = Clock::now();
  const bool ok = write(copy);
  std::lock_guard lock(run.m);
  run.lastWriteSeconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return ok;
}

bool RunPersistence::write(const StoredRun& copy) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.write(copy);
  } catch (const std::exception& e) {
    const std::string why = storeErrorSummary(e.what());
    spdlog::error("run {}: cannot store ({}): {}", copy.runId, why, e.what());
    setWritable(false, why);
    return false;
  }
  if (!writable_.load()) setWritable(true);
  return true;
}

void RunPersistence::writeLast(const StoredRun& copy) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.write(copy);
  } catch (const std::exception& e) {
    spdlog::error("run {}: cannot store: {}", copy.runId, e.what());
  }
}

bool RunPersistence::journal(const std::string& runId, const std::map<std::string, std::string>& fields) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.appendJournal({runId, fields});
    return true;
  } catch (const std::exception& e) {
    const std::string why = storeErrorSummary(e.what());
    spdlog::error("run {}: journal not written ({}): {}", runId, why, e.what());
    setWritable(false, why);
    return false;
  }
}

StoredRun RunPersistence::read(const std::string& runId) const {
  std::lock_guard lock(storeMutex_);
  return store_.read(runId);
}

std::vector<solver::ForceSample> RunPersistence::readSamples(const std::string& runId, std::size_t from,
                                                             std::size_t count, std::size_t* total) const {
  try {
    std::lock_guard lock(storeMutex_);
    return store_.readSeries(runId, from, count, total);
  } catch (const RunNotFound&) {
    if (total) *total = 0;  // (its first write failed: nothing stored)
    return {};
  } catch (const std::exception& e) {
    spdlog::error("run {}: cannot read its stored series: {}", runId, e.what());
    throw;
  }
}

bool RunPersistence::exists(const std::string& runId) const { return store_.exists(runId); }

RunPersistence::Contents RunPersistence::readAll() const {
  Contents c;
  std::lock_guard lock(storeMutex_);
  // without their series: a finished run's samples are read from its file when asked for
  c.runs = store_.readAll(&c.skipped, &c.damaged, false);
  c.journal = store_.readJournal();
  return c;
}

bool RunPersistence::rewriteJournal(const std::vector<JournalRecord>& keep) {
  try {
    std::lock_guard lock(storeMutex_);
    store_.rewriteJournal(keep);
    return true;
  } catch (const std::exception& e) {
    spdlog::error("store: journal not compacted: {}", storeErrorSummary(e.what()));
    return false;
  }
}

void RunPersistence::writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint) {
  store_.writeCheckpoint(runId, checkpoint);
}

std::optional<StoredCheckpoint> RunPersistence::readCheckpoint(const std::string& runId) const {
  return store_.readCheckpoint(runId);
}

void RunPersistence::removeCheckpoint(const std::string& runId) { store_.removeCheckpoint(runId); }

void RunPersistence::setLockText(const std::string& text) { store_.setLockText(text); }

std::string RunPersistence::problem() const {
  std::lock_guard lock(healthMutex_);
  return problem_;
}

void RunPersistence::probe() {
  if (writable_.load()) return;
  try {
    std::lock_guard lock(storeMutex_);
    store_.probeWritable();
  } catch (const std::exception&) {
    return;
  }
  setWritable(true);
}

void RunPersistence::setWritable(bool writable, const std::string& why) {
  std::function<void(bool)> listener;
  {
    std::lock_guard lock(healthMutex_);
    if (!writable) problem_ = why.empty() ? "I/O error" : why;
    if (writable_.exchange(writable) == writable) return;
    listener = listener_;
  }
  if (writable)
    spdlog::info("store {}: writable again", store_.location());
  else
    spdlog::error("store {}: cannot be written ({}): new runs are refused, health NOT_SERVING", store_.location(),
                  why);
  if (listener) listener(writable);
}

void RunPersistence::setHealthListener(std::function<void(bool)> listener) {
  {
    std::lock_guard lock(healthMutex_);
    listener_ = listener;
  }
  if (listener) listener(writable_.load());
}

}  // namespace pelletdem::server
