#include "server/run/end_of_run.hpp"

#include <fstream>
#include <system_error>

namespace pelletdem::server {

namespace fs = std::filesystem;

FinishedRunWrite writeFinishedRun(FinishedRunSink& sink, StoredRun& run) {
  FinishedRunWrite w;
  w.state = runStateFromName(run.state).value_or(RunState::Failed);
  auto journalEnd = [&] {
    sink.journal(run.runId, {{"state", run.state}, {"error", run.error}, {"finished_at", run.finishedAt}});
  };
  if (w.state == RunState::Failed || w.state == RunState::Cancelled) journalEnd();
  w.stored = sink.write(run);
  if (w.stored) return w;
  // The whole record could not be written: the run is FAILED with the reason, journaled, and
  // its smaller record may still fit.
  w.state = RunState::Failed;
  run.state = runStateName(w.state);
  run.error = "the result could not be stored (" + sink.problem() + ")";
  run.summary.reset();
  std::vector<solver::ForceSample>().swap(run.timeseries);
  std::vector<solver::scenarios::ParticleSnapshot>().swap(run.snapshots);
  journalEnd();
  w.recordStored = sink.write(run);
  return w;
}

void writeRunFile(const StoredRun& run, const fs::path& out) {
  const fs::path dir = out.has_parent_path() ? out.parent_path() : fs::path(".");
  fs::create_directories(dir);
  const fs::path tmp = dir / (".pelletdem-run-" + run.runId);
  try {
    {
      ResultsStore store(tmp);
      store.write(run);
      fs::rename(store.pathOf(run.runId), out);
      if (!run.snapshots.empty()) {
        // the sidecar names the HDF5 file: OUT.xdmf beside OUT, naming OUT's file name
        fs::path xdmf = out;
        xdmf.replace_extension(".xdmf");
        const fs::path xtmp = dir / (".pelletdem-run-" + run.runId + ".xdmf");
        std::ofstream(xtmp, std::ios::binary) << xdmfText(out.filename().string(), run.snapshots, run.pelletModel);
        fs::rename(xtmp, xdmf);
      }
    }
    fs::remove_all(tmp);
  } catch (const std::exception& e) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    throw RunFileError(e.what());
  }
}

}  // namespace pelletdem::server
