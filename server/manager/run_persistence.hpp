#pragma once
/// Persistence: every call the run manager makes to its RunStore, and the store's health.
///
/// Reads a LiveRun (under its lock) to write its file; writes to it only the bookkeeping of
/// its writes (lastPersist, lastWriteSeconds). A refused write or journal record marks the
/// store unwritable with the reason (a few words, no paths: storeErrorSummary); a write that
/// succeeds again, or probe(), marks it writable; the health listener hears of each change.
/// A refused write changes nothing else: the run in memory and the store keep what they had.
///
/// Thread-safe. Locks, innermost last: the store lock (one store call at a time: HDF5 is not
/// built thread-safe; never held while a run's lock is taken), then the health lock (the
/// reason and the listener; never held while calling the listener). Callers may hold a run's
/// lock while calling write(), journal(), readSamples() and the checkpoint calls, but not
/// while calling persist() (it takes the run's lock itself).
/// Checkpoints and the lock file are their own files: those calls take no store lock.
#include <atomic>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "server/manager/live_run.hpp"
#include "server/run/end_of_run.hpp"
#include "server/store/results_store.hpp"

namespace pelletdem::server {

class RunPersistence {
 public:
  explicit RunPersistence(RunStore& store) : store_(store) {}
  RunPersistence(const RunPersistence&) = delete;
  RunPersistence& operator=(const RunPersistence&) = delete;

  /// Writes the run's file: its record with its live attributes (storedCopyOf), with its
  /// in-memory series, or with the series its file holds already when it keeps them on disk.
  /// A DAMAGED run, a RUNNING one a shutdown stored as abandoned, and one an outside executor
  /// holds (LiveRun::external: its job writes the file) are left as they are (true). False (logged, the store marked unwritable) if the store refused it.
  bool persist(LiveRun& run);
  /// Writes a stored copy; false (logged, the store marked unwritable) if the store refused it.
  bool write(const StoredRun& copy);
  /// Writes a stored copy at the end of the process (a shutdown's abandoned run): a refusal
  /// is logged only.
  void writeLast(const StoredRun& copy);
  /// Appends a journal record (an end state, before it is published); false (logged, the
  /// store marked unwritable) if not.
  bool journal(const std::string& runId, const std::map<std::string, std::string>& fields);
  /// Samples [from, from + count) of a run's stored series, `*total` the number stored; none
  /// (total 0) for a run that has no file. Throws (logged) if the file cannot be read.
  std::vector<solver::ForceSample> readSamples(const std::string& runId, std::size_t from, std::size_t count,
                                               std::size_t* total) const;
  [[nodiscard]] bool exists(const std::string& runId) const;
  /// One run's stored record with its series (what an outside job wrote). Throws RunNotFound,
  /// StoreError.
  [[nodiscard]] StoredRun read(const std::string& runId) const;

  /// Every run file (without series) and the journal, as a restart reads them.
  struct Contents {
    std::vector<StoredRun> runs;
    std::vector<std::string> skipped;
    std::vector<DamagedRun> damaged;
    std::vector<JournalRecord> journal;
  };
  [[nodiscard]] Contents readAll() const;
  /// Replaces the journal by `keep`; false (logged) if it could not.
  bool rewriteJournal(const std::vector<JournalRecord>& keep);

  void writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint);
  [[nodiscard]] std::optional<StoredCheckpoint> readCheckpoint(const std::string& runId) const;
  void removeCheckpoint(const std::string& runId);
  void setLockText(const std::string& text);
  [[nodiscard]] const std::string& previousLockText() const { return store_.previousLockText(); }
  [[nodiscard]] std::string location() const { return store_.location(); }

  /// Whether the store takes writes (false after a refused write until one succeeds).
  [[nodiscard]] bool writable() const { return writable_.load(); }
  /// Why the last write was refused ("I/O error" if it did not say).
  [[nodiscard]] std::string problem() const;
  /// Tries a probe write when the store is unwritable; marks it writable if the probe succeeds.
  void probe();
  /// Told (on the thread that noticed) whenever writable() changes, and once at once.
  void setHealthListener(std::function<void(bool writable)> listener);

  /// The end-of-run sink of the server's runs (writeFinishedRun): journal() and write().
  FinishedRunSink& finishedRunSink() { return sink_; }

 private:
  void setWritable(bool writable, const std::string& why = {});

  struct Sink : FinishedRunSink {
    explicit Sink(RunPersistence& p) : p(p) {}
    bool journal(const std::string& runId, const std::map<std::string, std::string>& fields) override {
      return p.journal(runId, fields);
    }
    bool write(const StoredRun& run) override { return p.write(run); }
    std::string problem() override { return p.problem(); }
    RunPersistence& p;
  };

  RunStore& store_;
  mutable std::mutex storeMutex_;
  std::atomic<bool> writable_{true};
  mutable std::mutex healthMutex_;
  std::string problem_;                 // under healthMutex_
  std::function<void(bool)> listener_;  // under healthMutex_
  Sink sink_{*this};
};

}  // namespace pelletdem::server
