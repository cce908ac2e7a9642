#pragma once
/// The end-of-run write, the same for the server's runs (into its store, with the journal) and
/// `pelletdem run --local` (one result file): a finished run's record goes to a sink.
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>

#include "server/store/results_store.hpp"
#include "server/store/run_state.hpp"

namespace pelletdem::server {

/// Where a finished run's record goes.
class FinishedRunSink {
 public:
  virtual ~FinishedRunSink() = default;
  /// Makes an end state durable ahead of the run's file (the store's journal: "state", "error",
  /// "finished_at"); false if it could not.
  virtual bool journal(const std::string& runId, const std::map<std::string, std::string>& fields) = 0;
  /// Writes the run's file; false if it was refused (problem() says why). May throw instead.
  virtual bool write(const StoredRun& run) = 0;
  /// Why the last write was refused, in a few words without paths.
  virtual std::string problem() = 0;
};

/// What the end-of-run write did.
struct FinishedRunWrite {
  RunState state = RunState::Failed;  ///< the end state as written
  bool stored = false;                ///< the file holds the whole record
  /// (not `stored`) the smaller record, without series and snapshots, was written
  bool recordStored = false;
};

/// Writes a finished run (its state one of runStateName's terminal ones). FAILED and CANCELLED
/// go to the journal first, so they are durable even when the file cannot be written; then
/// the record is written with its series and snapshots. If that write is refused the run
/// becomes FAILED ("the result could not be stored (<problem>)", no summary), is journaled,
/// and its record is written again without series and snapshots (a full disk may take the
/// smaller file). `run` ends as it was last written (the series and snapshots are dropped from
/// it in the second case).
FinishedRunWrite writeFinishedRun(FinishedRunSink& sink, StoredRun& run);

/// A failed writeRunFile; what() is the failure's own message.
class RunFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Writes `run` as one file with the store's layout at `out`, outside any store: through a
/// ResultsStore in a temporary folder beside it and an atomic rename, so the file is never seen
/// half-written; with snapshots also OUT.xdmf (OUT with the extension .xdmf) beside it, naming
/// OUT's file name. Throws std::filesystem::filesystem_error if the folder of `out` cannot be
/// made, RunFileError if the write fails (the temporary folder is removed).
void writeRunFile(const StoredRun& run, const std::filesystem::path& out);

/// The sink of `pelletdem run --local`: writeRunFile to `out` (throws as that); no journal.
class RunFileSink : public FinishedRunSink {
 public:
  explicit RunFileSink(std::filesystem::path out) : out_(std::move(out)) {}
  bool journal(const std::string& /*runId*/, const std::map<std::string, std::string>& /*fields*/) override {
    return true;
  }
  bool write(const StoredRun& run) override {
    writeRunFile(run, out_);
    return true;
  }
  std::string problem() override { return {}; }

 private:
  std::filesystem::path out_;
};

}  // namespace pelletdem::server
