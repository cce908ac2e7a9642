#pragma once
/// The HDF5 results store: one file per run, STORE/runs/<run_id>.h5, with the layout of
/// ARCHITECTURE.md ("HDF5 store"). The only code in pelletdem that knows HDF5.
/// Every write goes to a temporary name in the same folder and is renamed atomically, so a
/// crash can only lose the write in progress, never corrupt a stored file.
#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "server/store/run_state.hpp"
#include "solver/force_statistics.hpp"
#include "solver/scenarios/scenario_run.hpp"

namespace pelletdem::server {

/// Environment failure of the store (unwritable folder, disk full, unreadable file).
class StoreError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A run id that `validRunId` refuses (bad input rather than a broken environment).
class InvalidRunId : public StoreError {
 public:
  explicit InvalidRunId(const std::string& runId);
};

/// `read` of a run that has no file in the store.
class RunNotFound : public StoreError {
 public:
  explicit RunNotFound(const std::string& runId);
};

/// Another process holds the store's lock (ResultsStore with `exclusive`); what() names it.
class StoreLockedError : public StoreError {
 public:
  using StoreError::StoreError;
};

/// Why a store operation failed, in a few words and without paths ("No space left on device",
/// "Read-only file system", ...), for clients and one-line logs.
std::string storeErrorSummary(const std::string& what);

/// A run file that exists but cannot be read: listed as DAMAGED with the reason.
struct DamagedRun {
  std::string runId;
  std::string reason;  ///< without paths
  std::string modifiedAt;  ///< the file's modification time, ISO 8601 UTC
};

/// One entry of the store's journal (STORE/journal): a run's end state made durable before it
/// is published, also when its HDF5 file cannot be written, and the server's notes on a run
/// (its deaths with the server). Fields are strings ("state", "error", "finished_at", ...).
struct JournalRecord {
  std::string runId;
  std::map<std::string, std::string> fields;
};

/// Everything stored about one run. `state` is runStateName of its state (QUEUED, RUNNING,
/// SUCCEEDED, FAILED, CANCELLED, INTERRUPTED; DAMAGED is never written: it names a file that
/// cannot be read).
struct StoredRun {
  std::string runId;
  std::string state;
  std::string scenarioJson;     ///< the scenario, canonical proto JSON
  std::string scenarioKind;     ///< tumbling_can, ledge_test, lifting_can, bulk_density, chute
  std::string pelletModel;      ///< PHYSICS.md section 4 names
  std::string chuteType;        ///< for chutes
  std::string createdAt;        ///< ISO 8601 UTC
  std::string finishedAt;       ///< ISO 8601 UTC, empty while not finished
  std::string solverVersion;
  std::string error;            ///< for FAILED
  double progress = 0;          ///< 0..1
  double wallSeconds = 0;
  std::vector<solver::ForceSample> timeseries;
  /// read()/readAll(): the samples the file holds (readAll without series reads only the
  /// last one into `timeseries`); not written
  std::size_t sampleCount = 0;
  std::optional<solver::ForceSummary> summary;
  std::map<std::string, std::string> attributes;  ///< further root attributes (string)
  /// Particle snapshots (scenario.snapshot_interval): written to /snapshots with the XDMF
  /// sidecar STORE/runs/<run_id>.xdmf; not read back by read()/readAll() (readSnapshots).
  std::vector<solver::scenarios::ParticleSnapshot> snapshots;
};

/// A run's checkpoint: the solver's opaque state plus what decides whether it may be
/// used - the solver version that wrote it and a hash of the complete scenario.
struct StoredCheckpoint {
  std::string solverVersion;
  std::uint64_t scenarioHash = 0;  ///< fnv1a64 of the complete scenario's JSON
  double simulatedTime = 0;        ///< s of the whole run
  std::string state;               ///< solver::scenarios::runScenario's resumeFrom
};

/// FNV-1a 64 of bytes: a checkpoint's scenario hash and its state's checksum.
std::uint64_t fnv1a64(const std::string& text);

/// What the run manager needs of a store: the runs' records and series, the journal, the
/// checkpoints, the lock file's text and a probe of whether it takes writes. ResultsStore keeps
/// them on disk (HDF5); MemoryRunStore (memory_run_store.hpp) in memory, for tests. The
/// contract of each call is ResultsStore's below.
class RunStore {
 public:
  virtual ~RunStore() = default;

  virtual void write(const StoredRun& run) const = 0;
  /// One run with its series (an outside executor's job wrote it).
  [[nodiscard]] virtual StoredRun read(const std::string& runId) const = 0;
  [[nodiscard]] virtual std::vector<StoredRun> readAll(std::vector<std::string>* skipped = nullptr,
                                                       std::vector<DamagedRun>* damaged = nullptr,
                                                       bool withSeries = true) const = 0;
  [[nodiscard]] virtual std::vector<solver::ForceSample> readSeries(const std::string& runId, std::size_t from,
                                                                    std::size_t count, std::size_t* total) const = 0;
  [[nodiscard]] virtual bool exists(const std::string& runId) const = 0;
  virtual void probeWritable() const = 0;

  virtual void appendJournal(const JournalRecord& record) const = 0;
  [[nodiscard]] virtual std::vector<JournalRecord> readJournal() const = 0;
  virtual void rewriteJournal(const std::vector<JournalRecord>& keep) const = 0;

  virtual void setLockText(const std::string& text) const = 0;
  [[nodiscard]] virtual const std::string& previousLockText() const = 0;

  virtual void writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint) const = 0;
  [[nodiscard]] virtual std::optional<StoredCheckpoint> readCheckpoint(const std::string& runId) const = 0;
  virtual void removeCheckpoint(const std::string& runId) const = 0;

  /// Where the store is, for log lines (ResultsStore: its folder).
  [[nodiscard]] virtual std::string location() const = 0;
};

class ResultsStore : public RunStore {
 public:
  /// Opens (creating if needed) the store folder; removes stale temporary files. With
  /// `exclusive` it first takes the store's lock (STORE/pelletdemd.lock, flock, held for this
  /// object's life: one server per store) and throws StoreLockedError naming the holder (the
  /// lock file's first line) if another process has it. Without `removeTemporaries` no
  /// temporary is touched (a Slurm job, and a server whose jobs write into the store from other
  /// machines: those are removed per run, once its job has ended).
  explicit ResultsStore(std::filesystem::path root, bool exclusive = false, bool removeTemporaries = true);
  ~ResultsStore();
  ResultsStore(const ResultsStore&) = delete;
  ResultsStore& operator=(const ResultsStore&) = delete;

  /// Writes the whole run atomically: `temporaryPathOf(id)` is written, flushed, closed and
  /// fsynced, renamed to `pathOf(id)`, and the folder fsynced. Throws InvalidRunId for a bad id,
  /// StoreError for reserved attribute names and every I/O failure (the temporary is removed).
  void write(const StoredRun& run) const override;
  /// Reads one run; throws InvalidRunId, RunNotFound if missing, StoreError if unreadable.
  [[nodiscard]] StoredRun read(const std::string& runId) const override;
  /// Reads every run file; unreadable files are skipped and reported in `skipped`, and those
  /// with a valid run id as name also in `damaged`. Without time series (`withSeries` false)
  /// only their sample counts are read (StoredRun::attributes["samples"]).
  [[nodiscard]] std::vector<StoredRun> readAll(std::vector<std::string>* skipped = nullptr,
                                               std::vector<DamagedRun>* damaged = nullptr,
                                               bool withSeries = true) const override;
  /// Samples [from, from + count) of a run's stored series (fewer at its end) and in `*total`
  /// the number stored; reads only that range. Throws as read().
  [[nodiscard]] std::vector<solver::ForceSample> readSeries(const std::string& runId, std::size_t from,
                                                            std::size_t count, std::size_t* total) const override;
  /// Writes, syncs and removes a small probe file: throws StoreError if the store cannot be
  /// written (full, read-only, gone).
  void probeWritable() const override;

  /// Appends a record to STORE/journal and syncs it (the file keeps 1 MiB allocated ahead, so
  /// that a full disk still takes records). Throws StoreError.
  void appendJournal(const JournalRecord& record) const override;
  /// Every record of the journal, oldest first (a torn last line is ignored).
  [[nodiscard]] std::vector<JournalRecord> readJournal() const override;
  /// Replaces the journal by `keep` (atomically: temporary, sync, rename). Throws StoreError.
  void rewriteJournal(const std::vector<JournalRecord>& keep) const override;

  /// Replaces the lock file's text (exclusive stores only): the holder on its first line, then
  /// whatever the server keeps there (its heartbeat). Not synced: it outlives a crash of the
  /// process, which is what it is for.
  void setLockText(const std::string& text) const override;
  /// The lock file's text as the previous holder left it (exclusive stores; "" if none).
  [[nodiscard]] const std::string& previousLockText() const override { return previousLockText_; }
  [[nodiscard]] bool exists(const std::string& runId) const override;
  /// The particle snapshots of a run's file (empty if it has none); throws as read().
  [[nodiscard]] std::vector<solver::scenarios::ParticleSnapshot> readSnapshots(const std::string& runId) const;
  /// STORE/runs/<run_id>.xdmf (exists only for runs with snapshots).
  [[nodiscard]] std::filesystem::path xdmfPathOf(const std::string& runId) const;
  /// STORE/runs/<run_id>.h5; throws InvalidRunId.
  [[nodiscard]] std::filesystem::path pathOf(const std::string& runId) const;
  /// STORE/runs/.<run_id>.<pid>.h5.tmp, where `write` puts the file before renaming it (unique
  /// per writing process); throws InvalidRunId.
  [[nodiscard]] std::filesystem::path temporaryPathOf(const std::string& runId) const;
  [[nodiscard]] const std::filesystem::path& root() const { return root_; }
  /// root() as text.
  [[nodiscard]] std::string location() const override { return root_.string(); }

  /// Writes a run's checkpoint atomically (temporary, fsync, rename, folder fsync) to
  /// STORE/checkpoints/<run_id>.ckpt; the previous one stays intact until the rename. Throws
  /// InvalidRunId, StoreError.
  void writeCheckpoint(const std::string& runId, const StoredCheckpoint& checkpoint) const override;
  /// The run's checkpoint, nullopt if it has none; throws StoreError if the file is damaged
  /// (bad header, truncated, checksum mismatch) - the caller then starts the run again.
  [[nodiscard]] std::optional<StoredCheckpoint> readCheckpoint(const std::string& runId) const override;
  /// Removes a run's checkpoint (no error if it has none).
  void removeCheckpoint(const std::string& runId) const override;
  /// STORE/checkpoints/<run_id>.ckpt; throws InvalidRunId.
  [[nodiscard]] std::filesystem::path checkpointPathOf(const std::string& runId) const;

  /// A run id is 1-64 characters of [A-Za-z0-9_-]; anything else is refused before any path
  /// is built from it.
  static bool validRunId(const std::string& runId);

 private:
  [[nodiscard]] StoredRun readRun(const std::string& runId, bool withSeries) const;
  void open(bool exclusive, bool removeTemporaries);

  std::filesystem::path root_;
  int lockFd_ = -1;
  std::string previousLockText_;
};

/// The name of snapshot k: its group under /snapshots and the suffix of its exports ("00042").
std::string snapshotName(std::size_t k);
/// Snapshots of an HDF5 run file at `path` (any file of the store's layout).
std::vector<solver::scenarios::ParticleSnapshot> readSnapshotsFile(const std::filesystem::path& path);
/// The XDMF 3 text describing the snapshots of `h5Name` (the HDF5 file's name, relative to the
/// XDMF file): a temporal collection of the walls, one of the contacts (Polyline, a line per
/// contact with its forces), then one of the particles (Polyvertex with radius, velocity,
/// angular_velocity, orientation, compressive_force, pellet_id).
std::string xdmfText(const std::string& h5Name, const std::vector<solver::scenarios::ParticleSnapshot>& snapshots,
                     const std::string& pelletModel);

}  // namespace pelletdem::server
