#pragma once
/// A RunStore in memory, for tests of the run manager without files or processes. It keeps
/// ResultsStore's contract where the manager depends on it (a write replaces a run's record
/// whole; ids are checked; readAll without series holds the count and the last sample; the
/// journal is a list; snapshots are taken but not read back) and fails on demand.
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/store/results_store.hpp"

namespace pelletdem::server {

class MemoryRunStore : public RunStore {
 public:
  /// `previousLockText`: what the last holder left in the lock file (its heartbeat).
  explicit MemoryRunStore(std::string previousLockText = "");

  void write(const StoredRun& run) const override;
  [[nodiscard]] std::vector<StoredRun> readAll(std::vector<std::string>* skipped = nullptr,
                                               std::vector<DamagedRun>* damaged = nullptr,
                                               bool withSeries = true) const override;
  [[nodiscard]] std::vector<solver::ForceSample> readSeries(const std::string& runId, std::size_t from,
                                                            std::size_t count, std::size_t* total) const override;
  [[nodiscard]] bool exists(const std::string& runId) const override;
  void probeWritable() const override;
  void appendJournal(const JournalRecord& record) const override;
  [[nodiscard]] std::vector<JournalRecord> readJournal() const override;
  void rewriteJournal(const std::vector<JournalRecord>& keep) const override;
  void setLockText(const std::string& text) const override;
  [[nodiscard]] const std::string& previousLockText() const override { return previousLockText_; }
  void writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint) const override;
  [[nodiscard]] std::optional<StoredCheckpoint> readCheckpoint(const std::string& runId) const override;
  void removeCheckpoint(const std::string& runId) const override;
  [[nodiscard]] std::string location() const override { return "(memory)"; }

  /// The stored record of a run with its series (sampleCount set); throws RunNotFound.
  [[nodiscard]] StoredRun read(const std::string& runId) const override;
  /// The lock text as the current holder last set it.
  [[nodiscard]] std::string lockText() const;
  /// Makes the store look to the next holder as a restart finds it: the current lock text
  /// becomes previousLockText() (a new RunManager reads the last heartbeat from it).
  void reopen();

  /// One write the store was asked for, taken or refused.
  struct WriteAttempt {
    std::string runId, state;
    std::size_t samples = 0;
    bool refused = false;
  };
  [[nodiscard]] std::vector<WriteAttempt> writes() const;

  /// Faults on demand, with `problem` as the StoreError's text: write() refuses the runs
  /// `refuseWrite` returns true for; `full` refuses every write and probe (the journal keeps
  /// taking records, as ResultsStore's preallocated one does); `refuseJournal` refuses the
  /// journal.
  struct Faults {
    std::function<bool(const StoredRun&)> refuseWrite;
    bool full = false;
    bool refuseJournal = false;
    std::string problem = "No space left on device";
  };
  void setFaults(Faults faults);
  /// A run file that cannot be read: readAll reports it in `skipped` and `damaged`.
  void addDamaged(DamagedRun run);

 private:
  mutable std::mutex m_;
  mutable std::map<std::string, StoredRun> runs_;  // without snapshots
  mutable std::vector<JournalRecord> journal_;
  mutable std::map<std::string, StoredCheckpoint> checkpoints_;
  mutable std::string lockText_;
  mutable std::vector<WriteAttempt> writes_;
  std::vector<DamagedRun> damaged_;
  std::string previousLockText_;
  Faults faults_;
};

}  // namespace pelletdem::server
