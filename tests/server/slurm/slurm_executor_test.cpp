// server/slurm without a cluster: the sbatch command line (argv, no shell), the batch script,
// the progress file, a refused sbatch, and the commands run without a shell.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "server/manager/watch_fanout.hpp"
#include "server/run/run_record.hpp"
#include "server/slurm/command.hpp"
#include "server/slurm/job_files.hpp"
#include "server/slurm/slurm_executor.hpp"
#include "server/store/memory_run_store.hpp"

namespace {

using namespace pelletdem::server;
namespace fs = std::filesystem;

struct TempDir {
  TempDir() {
    char tmpl[] = "/tmp/pelletdem-slurm-test-XXXXXX";
    path = ::mkdtemp(tmpl);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  fs::path path;
};

TEST(SlurmCommand, ArgumentsReachTheProgramAsTheyAreWithoutAShell) {
  const auto r = slurm::runCommand({"printf", "%s|", "a b", "$(id)", ";rm -rf /"});
  EXPECT_EQ(r.exitCode, 0);
  EXPECT_EQ(r.out, "a b|$(id)|;rm -rf /|");
  const auto missing = slurm::runCommand({"pelletdem-no-such-program"});
  EXPECT_EQ(missing.exitCode, -1);
  EXPECT_NE(missing.describe("sbatch").find("cannot be started"), std::string::npos);
  const auto input = slurm::runCommand({"cat"}, "from stdin");
  EXPECT_EQ(input.out, "from stdin");
  const auto slow = slurm::runCommand({"sleep", "5"}, {}, std::chrono::milliseconds(200));
  EXPECT_TRUE(slow.timedOut);
}

TEST(SlurmExecutor, TheJobIsOneSbatchArgvWithTheOptionsAndTheRunsCommandLine) {
  TempDir dir;
  MemoryRunStore store;
  RunPersistence p(store);
  slurm::SlurmOptions o;
  o.partition = "compute";
  o.account = "pellets";
  o.timeLimit = "01:00:00";
  o.coresPerRun = 4;
  o.sbatchArgs = {"--qos=long", "--mem=4G"};
  o.signalSeconds = 120;
  o.storeRoot = dir.path;
  o.jobProgram = "/opt/pelletdem/bin/pelletdemd";
  slurm::SlurmExecutor e(p, o);
  const std::string id = "r-20260101T000000-00000a";
  const auto a = e.sbatchArgv(id);
  const std::vector<std::string> want = {"sbatch", "--parsable", "--job-name=pd-" + id, "--ntasks=1",
                                         "--cpus-per-task=4", "--output=" + (dir.path / "jobs" / (id + ".log")).string(),
                                         "--open-mode=append", "--partition=compute", "--account=pellets",
                                         "--time=01:00:00", "--signal=B:USR1@120", "--requeue", "--qos=long",
                                         "--mem=4G", (dir.path / "jobs/pelletdem-job.sh").string(),
                                         "/opt/pelletdem/bin/pelletdemd", "--run-job", id, "--store",
                                         dir.path.string(), "--threads-per-run", "4"};
  EXPECT_EQ(a, want);
  std::ifstream script(slurm::jobScriptPath(dir.path));
  std::string text((std::istreambuf_iterator<char>(script)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("exec \"$@\""), std::string::npos);
  EXPECT_NE(text.find("HDF5_USE_FILE_LOCKING=FALSE"), std::string::npos);
}

TEST(SlurmExecutor, ARefusedSbatchEndsTheRunFailedWithItsMessage) {
  TempDir dir;
  MemoryRunStore store;
  RunPersistence p(store);
  slurm::SlurmOptions o;
  o.storeRoot = dir.path;
  o.jobProgram = "/bin/true";
  // an sbatch of our own first on PATH, refusing as Slurm's does
  fs::create_directories(dir.path / "bin");
  std::ofstream(dir.path / "bin/sbatch")
      << "#!/bin/sh\necho 'sbatch: error: Batch job submission failed: Invalid partition name specified' >&2\n"
         "exit 1\n";
  fs::permissions(dir.path / "bin/sbatch", fs::perms::owner_all);
  const std::string path = std::getenv("PATH") ? std::getenv("PATH") : "";
  ::setenv("PATH", ((dir.path / "bin").string() + ":" + path).c_str(), 1);
  slurm::SlurmExecutor e(p, o);
  auto run = std::make_shared<LiveRun>();
  run->run = newRunRecord("r-20260101T000000-00000b", RunState::Queued, {"{}", "tumbling_can", "simple", "", {}},
                          isoNow());
  store.write(run->run);
  e.execute(run);
  EXPECT_EQ(run->state, RunState::Failed);
  ::setenv("PATH", path.c_str(), 1);
  EXPECT_EQ(run->run.error,
            "the Slurm job could not be submitted: sbatch: error: Batch job submission failed: Invalid partition name "
            "specified");
  EXPECT_EQ(store.read(run->run.runId).state, "FAILED");
  EXPECT_FALSE(run->external);
}

TEST(SlurmJobFiles, TheProgressFileRoundTrips) {
  TempDir dir;
  slurm::JobProgress p;
  p.state = "running";
  p.phase = "rotate";
  p.progress = 0.25;
  p.simulatedTime = 1.5;
  p.samples = 150;
  p.startedAt = "2026-01-01T00:00:00.000Z";
  p.node = "node7";
  p.jobId = "123_4";
  p.checkpointTime = 1.25;
  slurm::writeProgress(dir.path / "x.progress", p);
  const auto q = slurm::readProgress(dir.path / "x.progress");
  ASSERT_TRUE(q.has_value());
  EXPECT_EQ(q->state, "running");
  EXPECT_EQ(q->phase, "rotate");
  EXPECT_EQ(q->progress, 0.25);
  EXPECT_EQ(q->simulatedTime, 1.5);
  EXPECT_EQ(q->samples, 150u);
  EXPECT_EQ(q->node, "node7");
  EXPECT_EQ(q->jobId, "123_4");
  EXPECT_EQ(q->checkpointTime, 1.25);
  EXPECT_FALSE(slurm::readProgress(dir.path / "none.progress").has_value());
  std::ofstream(dir.path / "log") << "a\n\nb\nc\n";
  EXPECT_EQ(slurm::lastLines(dir.path / "log", 2), "b | c");
}

}  // namespace
