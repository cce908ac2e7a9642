#include "server/store/memory_run_store.hpp"

#include <algorithm>

namespace pelletdem::server {

namespace {
void checkId(const std::string& runId) {
  if (!ResultsStore::validRunId(runId)) throw InvalidRunId(runId);
}
}  // namespace

MemoryRunStore::MemoryRunStore(std::string previousLockText) : previousLockText_(std::move(previousLockText)) {}

void MemoryRunStore::write(const StoredRun& run) const {
  checkId(run.runId);
  std::lock_guard lock(m_);
  const bool refused = faults_.full || (faults_.refuseWrite && faults_.refuseWrite(run));
  writes_.push_back({run.runId, run.state, run.timeseries.size(), refused});
  if (refused) throw StoreError("cannot write run '" + run.runId + "': " + faults_.problem);
  StoredRun copy = run;
  copy.snapshots.clear();
  copy.sampleCount = copy.timeseries.size();
  runs_[run.runId] = std::move(copy);
}

std::vector<StoredRun> MemoryRunStore::readAll(std::vector<std::string>* skipped, std::vector<DamagedRun>* damaged,
                                               bool withSeries) const {
  std::lock_guard lock(m_);
  std::vector<StoredRun> out;
  for (const auto& [id, run] : runs_) {
    out.push_back(run);
    if (!withSeries && !run.timeseries.empty()) out.back().timeseries = {run.timeseries.back()};
  }
  for (const auto& d : damaged_) {
    if (skipped) skipped->push_back("run '" + d.runId + "': " + d.reason);
    if (damaged) damaged->push_back(d);
  }
  return out;
}

std::vector<solver::ForceSample> MemoryRunStore::readSeries(const std::string& runId, std::size_t from,
                                                            std::size_t count, std::size_t* total) const {
  checkId(runId);
  std::lock_guard lock(m_);
  const auto it = runs_.find(runId);
  if (it == runs_.end()) throw RunNotFound(runId);
  const auto& ts = it->second.timeseries;
  if (total) *total = ts.size();
  if (from >= ts.size()) return {};
  const std::size_t end = from + std::min(count, ts.size() - from);
  return {ts.begin() + static_cast<std::ptrdiff_t>(from), ts.begin() + static_cast<std::ptrdiff_t>(end)};
}

bool MemoryRunStore::exists(const std::string& runId) const {
  std::lock_guard lock(m_);
  return runs_.count(runId) > 0;
}

void MemoryRunStore::probeWritable() const {
  std::lock_guard lock(m_);
  if (faults_.full) throw StoreError("cannot write the probe: " + faults_.problem);
}

void MemoryRunStore::appendJournal(const JournalRecord& record) const {
  std::lock_guard lock(m_);
  if (faults_.refuseJournal) throw StoreError("cannot append to the journal: " + faults_.problem);
  journal_.push_back(record);
}

std::vector<JournalRecord> MemoryRunStore::readJournal() const {
  std::lock_guard lock(m_);
  return journal_;
}

void MemoryRunStore::rewriteJournal(const std::vector<JournalRecord>& keep) const {
  std::lock_guard lock(m_);
  if (faults_.full) throw StoreError("cannot rewrite the journal: " + faults_.problem);
  journal_ = keep;
}

void MemoryRunStore::setLockText(const std::string& text) const {
  std::lock_guard lock(m_);
  lockText_ = text;
}

void MemoryRunStore::writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint) const {
  checkId(runId);
  std::lock_guard lock(m_);
  if (faults_.full) throw StoreError("cannot write the checkpoint: " + faults_.problem);
  checkpoints_[runId] = checkpoint;
}

std::optional<StoredCheckpoint> MemoryRunStore::readCheckpoint(const std::string& runId) const {
  checkId(runId);
  std::lock_guard lock(m_);
  const auto it = checkpoints_.find(runId);
  if (it == checkpoints_.end()) return std::nullopt;
  return it->second;
}

void MemoryRunStore::removeCheckpoint(const std::string& runId) const {
  std::lock_guard lock(m_);
  checkpoints_.erase(runId);
}

StoredRun MemoryRunStore::read(const std::string& runId) const {
  checkId(runId);
  std::lock_guard lock(m_);
  const auto it = runs_.find(runId);
  if (it == runs_.end()) throw RunNotFound(runId);
  return it->second;
}

std::string MemoryRunStore::lockText() const {
  std::lock_guard lock(m_);
  return lockText_;
}

void MemoryRunStore::reopen() {
  std::lock_guard lock(m_);
  previousLockText_ = lockText_;
}

std::vector<MemoryRunStore::WriteAttempt> MemoryRunStore::writes() const {
  std::lock_guard lock(m_);
  return writes_;
}

void MemoryRunStore::setFaults(Faults faults) {
  std::lock_guard lock(m_);
  faults_ = std::move(faults);
}

void MemoryRunStore::addDamaged(DamagedRun run) {
  std::lock_guard lock(m_);
  damaged_.push_back(std::move(run));
}

}  // namespace pelletdem::server
