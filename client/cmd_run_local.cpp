// pelletdem run --local --file SCENARIO.json --out RESULT.h5 [--json] [--threads N]
// Validates the scenario with pelletdem_api (the server's own checks), runs it in this process
// with the solver, shows progress (simulated time, speed, ETA) and writes RESULT.h5 with the
// store's layout. Ctrl-C stops the run and keeps its partial time series (state CANCELLED).
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addRunLocalCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <spdlog/fmt/fmt.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>

#include "client/output.hpp"
#include "server/api/scenario_api.hpp"
#include "server/run/end_of_run.hpp"
#include "server/run/run_record.hpp"
#include "solver/scenarios/scenario_run.hpp"

namespace pelletdem::client {

namespace {

namespace api = ::pelletdem::server::api;
namespace sc = ::pelletdem::solver::scenarios;
using Clock = std::chrono::steady_clock;

std::atomic<bool> gCancel{false};
extern "C" void onInterrupt(int) { gCancel = true; }

/// Progress of the run on stderr: phase, simulated time, speed (simulated s per wall s), ETA.
class LocalObserver : public sc::RunObserver {
 public:
  explicit LocalObserver(double duration) : duration_(duration) {}
  void onPhase(const std::string& phase) override {
    phase_ = phase;
    phaseStart_ = Clock::now();
    phaseSim0_ = -1;
    line_.message("phase " + phase);
  }
  void onSample(const solver::ForceSample& s, double progress) override {
    latest_ = s;
    haveSample_ = true;
    show(progress, s.time);
  }
  void onProgress(double progress, double simulatedTime) override { show(progress, simulatedTime); }
  void clear() { line_.clear(); }

 private:
  void show(double progress, double t) {
    const auto now = Clock::now();
    if (phaseSim0_ < 0) phaseSim0_ = t;
    const double wall = std::chrono::duration<double>(now - phaseStart_).count();
    const double total = std::chrono::duration<double>(now - start_).count();
    const double speed = wall > 0 ? (t - phaseSim0_) / wall : 0;
    const double eta = progress > 0.002 ? total * (1 - progress) / progress : -1;
    std::string text = fmt::format("{} {:3.0f}%  {:<7} t {:.2f}", progressBar(progress), 100 * progress,
                                   phase_, t);
    text += phase_ == "settle" ? " s" : fmt::format("/{:.2f} s", duration_);
    text += fmt::format("  {:.3g} sim-s/s  ETA {}", speed, clockText(eta));
    if (haveSample_)
      text += fmt::format("  Fn {:.4g} N  Ft {:.4g} N", latest_.meanNormalForce, latest_.meanTangentialForce);
    line_.update(progress, text);
  }

  double duration_;
  std::string phase_;
  Clock::time_point start_ = Clock::now(), phaseStart_ = Clock::now();
  double phaseSim0_ = -1;
  solver::ForceSample latest_;
  bool haveSample_ = false;
  ProgressLine line_;
};

struct RunLocalOptions {
  bool local = false, json = false;
  std::string file, out;
  int threads = 0;
};

void runLocal(const RunLocalOptions& o) {
  if (!o.local) throw CommandError("run needs --local (remote runs: pelletdem submit)");
  // the result is written beside --out and renamed onto it: a device or a folder there would be
  // replaced (--out /dev/null turned the machine's /dev/null into a file), so only a regular
  // file or a new name is taken, before anything runs
  {
    std::error_code ec;
    const auto st = std::filesystem::symlink_status(o.out, ec);
    if (!ec && std::filesystem::exists(st) && !std::filesystem::is_regular_file(st))
      throw CommandError("--out " + o.out + " is not a regular file: name a new or an existing HDF5 file");
  }
  std::ifstream in(o.file, std::ios::binary);
  if (!in) throw CommandError("cannot read " + o.file + ": " + std::strerror(errno));
  std::ostringstream text;
  text << in.rdbuf();
  api::PreparedScenario p;
  try {
    const v1::Scenario s = api::parseScenarioJson(text.str());
    if (s.has_friction_from())
      throw api::ValidationError("scenario.friction_from",
                                 "names a run of a server's store: submit the scenario (pelletdem submit), or set "
                                 "the frictions in scenario.interactions for a local run");
    p = api::prepareScenario(s);
  } catch (const api::ValidationError& e) {
    throw CommandError(o.file + ": " + e.what());
  }
  if (o.threads > 0) p.spec.threads = o.threads;

  server::StoredRun run =
      server::newRunRecord(server::newRunId("local"), server::RunState::Running,
                           {p.json, p.kind, p.pelletModel, p.chuteType, {{"mode", "local"}}},
                           server::isoNow(server::TimestampPrecision::Seconds));
  run.attributes["started_at"] = run.createdAt;

  gCancel = false;
  auto previous = std::signal(SIGINT, onInterrupt);
  LocalObserver observer(api::measuredDuration(p.complete));
  const auto t0 = Clock::now();
  server::RunOutcome outcome;
  try {
    outcome.result = sc::runScenario(p.spec, &observer, &gCancel);
  } catch (const std::exception& e) {
    outcome.error = e.what();
  }
  std::signal(SIGINT, previous);
  observer.clear();
  server::finishRunRecord(run, outcome, server::isoNow(server::TimestampPrecision::Seconds),
                          std::chrono::duration<double>(Clock::now() - t0).count());
  const auto& result = outcome.result;
  const std::vector<std::string> warnings = result ? result->warnings : std::vector<std::string>{};
  try {
    server::RunFileSink sink(o.out);
    server::writeFinishedRun(sink, run);
  } catch (const server::RunFileError& e) {
    throw CommandError("cannot write " + o.out + ": " + e.what());
  }

  v1::Run view;
  view.set_run_id(run.runId);
  view.set_state(api::runStateFromName(run.state));
  view.set_scenario_kind(run.scenarioKind);
  view.set_pellet_model(run.pelletModel);
  view.set_chute_type(run.chuteType);
  view.set_progress(run.progress);
  view.set_wall_seconds(run.wallSeconds);
  view.set_created_at(run.createdAt);
  view.set_finished_at(run.finishedAt);
  view.set_error(run.error);
  view.set_samples(static_cast<std::uint32_t>(run.timeseries.size()));
  view.set_duration(api::measuredDuration(p.complete));
  if (run.summary) *view.mutable_summary() = api::toProto(*run.summary);
  for (const auto& w : warnings) view.add_warnings(w);
  *view.mutable_scenario() = p.complete;
  if (o.json) {
    JsonValue j = runJson(view);
    j["out"] = jsonString(o.out);
    if (result) {
      j["pellets"] = jsonNumber(result->pellets);
      j["spheres"] = jsonNumber(result->spheres);
      j["steps"] = jsonNumber(static_cast<double>(result->steps));
      j["sample_mass_kg"] = jsonNumber(result->sampleMassKg);
    }
    std::printf("%s\n", jsonText(j).c_str());
  } else {
    std::printf("%s", summaryText(view).c_str());
    if (result)
      std::printf("  %u pellets, %u spheres, %.4g kg, %llu steps\n", result->pellets, result->spheres,
                  result->sampleMassKg, static_cast<unsigned long long>(result->steps));
    std::printf("  written to %s\n", o.out.c_str());
  }
  std::fflush(stdout);
  if (run.state != server::runStateName(server::RunState::Succeeded))
    throw CommandError("run " + run.state + (run.error.empty() ? "" : ": " + run.error));
}

}  // namespace

void addRunLocalCommand(CLI::App& app) {
  auto o = std::make_shared<RunLocalOptions>();
  auto* c = app.add_subcommand("run", "run a scenario in this process, no server (--local)");
  c->add_flag("--local", o->local, "run in this process")->required();
  c->add_option("--file", o->file, "scenario JSON (the proto's canonical JSON mapping)")->required();
  c->add_option("--out", o->out, "result file (HDF5, the store's layout)")->required();
  c->add_option("--threads", o->threads, "OpenMP threads (default: the scenario's, else 1)");
  c->add_flag("--json", o->json, "print the result as JSON");
  c->callback([o] { runLocal(*o); });
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
