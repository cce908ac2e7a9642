// server/run: the one-file write of `pelletdem run --local` (writeRunFile, RunFileSink) and the
// warnings attribute.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"

namespace {

namespace fs = std::filesystem;
using namespace pelletdem::server;

struct TempDir {
  fs::path dir;
  TempDir() {
    std::string t = (fs::temp_directory_path() / "pelletdem-runfile-XXXXXX").string();
    if (!::mkdtemp(t.data())) throw std::runtime_error("mkdtemp");
    dir = t;
  }
  ~TempDir() { fs::remove_all(dir); }
};

StoredRun finishedRun(std::size_t samples) {
  StoredRun r = newRunRecord("local-20260101T000000-00000a", RunState::Succeeded,
                             {"{}", "tumbling_can", "simple", "", {}}, "2026-01-01T00:00:00.000Z");
  r.timeseries.resize(samples);
  for (std::size_t i = 0; i < samples; ++i) r.timeseries[i].time = 0.01 * static_cast<double>(i);
  return r;
}

/// The run a file holds, read through a store that holds it.
StoredRun readBack(const fs::path& file, const std::string& runId, const fs::path& scratch) {
  ResultsStore store(scratch);
  fs::copy_file(file, store.pathOf(runId));
  return store.read(runId);
}

std::vector<std::string> namesIn(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

TEST(RunFile, WritesOneFileInAFolderItMakesAndLeavesNoTemporary) {
  TempDir t;
  const StoredRun run = finishedRun(3);
  const fs::path out = t.dir / "results" / "can.h5";
  writeRunFile(run, out);
  EXPECT_EQ(namesIn(t.dir / "results"), (std::vector<std::string>{"can.h5"}));
  const StoredRun back = readBack(out, run.runId, t.dir / "scratch");
  EXPECT_EQ(back.state, "SUCCEEDED");
  EXPECT_EQ(back.scenarioKind, "tumbling_can");
  ASSERT_EQ(back.timeseries.size(), 3u);
  EXPECT_DOUBLE_EQ(back.timeseries[2].time, 0.02);
}

TEST(RunFile, ARunWithSnapshotsGetsASidecarNamingItsFile) {
  TempDir t;
  StoredRun run = finishedRun(1);
  pelletdem::solver::scenarios::ParticleSnapshot s;
  s.position = {{0, 0, 0.1}};
  s.velocity = {{0, 0, 0}};
  s.angularVelocity = {{0, 0, 0}};
  s.orientation = {Eigen::Vector4d(1, 0, 0, 0)};
  s.radius = {0.003};
  s.pellet = {0};
  s.compressiveForce = {0};
  run.snapshots = {s};
  writeRunFile(run, t.dir / "can.h5");
  EXPECT_EQ(namesIn(t.dir), (std::vector<std::string>{"can.h5", "can.xdmf"}));
  std::stringstream xdmf;
  xdmf << std::ifstream(t.dir / "can.xdmf").rdbuf();
  EXPECT_NE(xdmf.str().find("can.h5:"), std::string::npos) << "the sidecar names the file, not the temporary";
}

TEST(RunFile, AFailedWriteThrowsRunFileErrorAndLeavesNothing) {
  TempDir t;
  StoredRun run = finishedRun(1);
  run.runId = "not a run id";
  EXPECT_THROW(writeRunFile(run, t.dir / "can.h5"), RunFileError);
  EXPECT_TRUE(namesIn(t.dir).empty());
}

TEST(RunFile, AFolderThatCannotBeMadeThrowsAFilesystemError) {
  TempDir t;
  std::ofstream(t.dir / "plain") << "x";
  EXPECT_THROW(writeRunFile(finishedRun(1), t.dir / "plain" / "sub" / "can.h5"), fs::filesystem_error);
}

TEST(RunFile, TheLocalSinkWritesTheFileAndHasNoJournal) {
  TempDir t;
  RunFileSink sink(t.dir / "can.h5");
  StoredRun run = finishedRun(2);
  run.state = "CANCELLED";
  const FinishedRunWrite w = writeFinishedRun(sink, run);
  EXPECT_TRUE(w.stored);
  EXPECT_EQ(w.state, RunState::Cancelled);
  EXPECT_EQ(readBack(t.dir / "can.h5", run.runId, t.dir / "scratch").timeseries.size(), 2u);
}

TEST(RunFile, WarningsAreOneALineAndEmptyLinesAreDropped) {
  EXPECT_EQ(warningsAttribute({"time step capped", "few pellets"}), "time step capped\nfew pellets");
  EXPECT_EQ(warningsAttribute({}), "");
  EXPECT_EQ(warningsFromAttribute("a\n\nb\n"), (std::vector<std::string>{"a", "b"}));
  EXPECT_TRUE(warningsFromAttribute("").empty());
}

}  // namespace
