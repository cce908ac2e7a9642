// Remote commands of the pelletdem CLI (ARCHITECTURE.md "CLI contract"): submit, status, watch,
// cancel, table and compare talk to pelletdemd over gRPC. `compare` without --server (or
// PELLETDEM_SERVER) starts an embedded pelletdemd child on loopback with the default store.
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addRemoteCommands(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <fcntl.h>
#include <grpcpp/grpcpp.h>
#include <poll.h>
#include <signal.h>
#include <spdlog/fmt/fmt.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "client/output.hpp"
#include "client/remote_common.hpp"
#include "pelletdem/v1/service.grpc.pb.h"
#include "server/api/scenario_api.hpp"

namespace pelletdem::client {

namespace {

namespace fs = std::filesystem;
namespace api = ::pelletdem::server::api;
using namespace remote;  // Remote, EmbeddedServer, globals() ... (remote_common.hpp)



// ---- scenarios from flags ----

std::string kindLabel(v1::Scenario::SetupCase c) {
  switch (c) {
    case v1::Scenario::kTumblingCan: return "tumbling-can";
    case v1::Scenario::kLedgeTest: return "ledge-test";
    case v1::Scenario::kLiftingCan: return "lifting-can";
    case v1::Scenario::kBulkDensity: return "bulk-density";
    case v1::Scenario::kChute: return "chute";
    case v1::Scenario::SETUP_NOT_SET: break;
  }
  return "(none)";
}

v1::Scenario::SetupCase kindFromLabel(std::string k) {
  std::replace(k.begin(), k.end(), '_', '-');
  for (auto c : {v1::Scenario::kTumblingCan, v1::Scenario::kLedgeTest, v1::Scenario::kLiftingCan,
                 v1::Scenario::kBulkDensity, v1::Scenario::kChute})
    if (kindLabel(c) == k) return c;
  throw CommandError("unknown scenario kind '" + k +
                     "' (tumbling-can, ledge-test, lifting-can, bulk-density, chute)");
}

void setKind(v1::Scenario& s, v1::Scenario::SetupCase c) {
  switch (c) {
    case v1::Scenario::kTumblingCan: s.mutable_tumbling_can(); break;
    case v1::Scenario::kLedgeTest: s.mutable_ledge_test(); break;
    case v1::Scenario::kLiftingCan: s.mutable_lifting_can(); break;
    case v1::Scenario::kBulkDensity: s.mutable_bulk_density(); break;
    case v1::Scenario::kChute: s.mutable_chute(); break;
    case v1::Scenario::SETUP_NOT_SET: break;
  }
}

/// Sets the scenario's fidelity preset (applied by the server, under the fields given) and
/// returns the line that says what it scales down.
std::string applyFidelity(v1::Scenario& s, const std::string& fidelity) {
  if (fidelity.empty()) return "";
  s.set_fidelity(fidelity);
  return api::fidelityNote(s);
}

struct SubmitOptions {
  std::string kind, pellet, chuteType, file, fidelity, frictionFrom;
  double muS = 0, muR = 0, restitution = 0, duration = 0, snapshotInterval = 0;
  std::uint64_t seed = 0;
  CLI::Option *muSOpt = nullptr, *muROpt = nullptr, *eOpt = nullptr, *durationOpt = nullptr,
              *seedOpt = nullptr, *snapshotOpt = nullptr;
  bool watch = false, json = false;
};

// The order of this project's machine's measured cost of a sphere-step on one thread, for the
// estimate `submit` prints (not a promise): rigid pellets 40 ns (the paper-length simple can
// 29 ns, drum-6000 45 ns; a chute's walls and feeder a little more), bonded 3-sphere pellets
// 50 ns (the paper-length simple_bonded can 48 ns), the bonded 35-sphere pellet 230 ns (every
// sphere a body with its bonds: its 2.5 s paper can, 227 ns).
double secondsPerSphereStep(const std::string& pelletModel) {
  if (pelletModel == "advanced_bonded") return 230e-9;
  if (pelletModel.ends_with("_bonded")) return 50e-9;
  return 40e-9;
}

/// The line `submit` prints once the run is queued: the fidelity it runs (or that it runs the
/// scenario's own fields, whose defaults are the paper's full set-up) and the expected work on
/// one thread from the admission's cost estimate. Empty when the scenario does not validate here
/// (the server's answer names the field).
std::string submitExpectation(const v1::Scenario& s) {
  api::PreparedScenario p;
  try {
    p = api::prepareScenario(s);
  } catch (const std::exception&) {
    return "";
  }
  const double seconds = p.cost.steps * p.cost.spheres * secondsPerSphereStep(p.pelletModel);
  const std::string fidelity = s.has_fidelity() ? "fidelity " + s.fidelity()
                                                : "no fidelity given: the scenario's own fields (their defaults are the "
                                                  "paper's full set-up; --fidelity quick scales it down)";
  return fmt::format("submit: {}; {:.3g} s simulated, {:.3g} steps, up to {:.0f} spheres: about {} on one thread",
                     fidelity, p.cost.simulatedSeconds, p.cost.steps, p.cost.spheres, clockText(seconds));
}

v1::Scenario buildScenario(const SubmitOptions& o, std::string* note) {
  v1::Scenario s;
  if (!o.file.empty()) {
    try {
      s = api::parseScenarioJson(readFile(o.file));
    } catch (const api::ValidationError& e) {
      throw CommandError(o.file + ": " + e.what());
    }
  }
  if (!o.kind.empty()) {
    const auto want = kindFromLabel(o.kind);
    if (s.setup_case() == v1::Scenario::SETUP_NOT_SET)
      setKind(s, want);
    else if (s.setup_case() != want)
      throw CommandError(o.file + " describes a " + kindLabel(s.setup_case()) + " scenario, not " +
                         o.kind);
  } else if (s.setup_case() == v1::Scenario::SETUP_NOT_SET) {
    throw CommandError(
        "submit needs a scenario kind (tumbling-can, ledge-test, lifting-can, bulk-density, "
        "chute) or a --file that names one");
  }
  if (!o.pellet.empty()) s.set_pellet_model(o.pellet);
  if (!o.chuteType.empty()) {
    if (s.setup_case() != v1::Scenario::kChute)
      throw CommandError("--chute-type applies to chute scenarios only");
    s.mutable_chute()->set_type(o.chuteType);
  }
  if (o.durationOpt->count()) {
    if (s.setup_case() == v1::Scenario::kChute)
      s.mutable_chute()->set_duration(o.duration);
    else if (s.setup_case() == v1::Scenario::kLedgeTest)
      s.mutable_ledge_test()->set_flow_time(o.duration);
    else
      s.set_duration(o.duration);
  }
  if (o.seedOpt->count()) s.set_seed(o.seed);
  if (!o.frictionFrom.empty()) s.set_friction_from(o.frictionFrom);
  if (o.snapshotOpt->count()) s.set_snapshot_interval(o.snapshotInterval);
  *note = applyFidelity(s, o.fidelity);
  auto opt = [](CLI::Option* op, double v) { return op->count() ? std::optional<double>(v) : std::nullopt; };
  api::applyInteractionOverrides(s, opt(o.muSOpt, o.muS), opt(o.muROpt, o.muR),
                                 opt(o.eOpt, o.restitution));
  return s;
}

// ---- watching ----

std::string progressText(const v1::WatchRunResponse& ev, double duration) {
  std::string t = fmt::format("{} {:3.0f}%  {:<8}", progressBar(ev.progress()), 100 * ev.progress(),
                              ev.phase().empty() ? stateName(ev.state()) : ev.phase());
  if (ev.phase() == "settle" || ev.phase() == "fill" || ev.phase().empty())
    t += fmt::format("  t {:.2f} s", ev.simulated_time());
  else
    t += fmt::format("  t {:.2f}/{:.2f} s", ev.simulated_time(), duration);
  t += "  ETA " + clockText(ev.eta_seconds());
  if (ev.has_sample())
    t += fmt::format("  Fn {:.4g} N  Ft {:.4g} N", ev.sample().mean_normal_force(),
                     ev.sample().mean_tangential_force());
  return t;
}

/// Streams a run to its end with a live progress line; returns the final run.
v1::Run watchRun(Remote& remote, const std::string& id, bool showProgress = true) {
  grpc::ClientContext ctx;
  remote.authorize(ctx);
  v1::WatchRunRequest req;
  req.set_run_id(id);
  auto reader = remote.stub().WatchRun(&ctx, req);
  v1::WatchRunResponse ev;
  ProgressLine line;
  v1::Run final;
  bool finished = false;
  v1::RunState last = v1::RUN_STATE_UNSPECIFIED;
  double duration = 0;
  while (reader->Read(&ev)) {
    if (ev.has_run() && ev.run().duration() > 0) duration = ev.run().duration();
    if (ev.type() == v1::WATCH_EVENT_TYPE_FINISHED) {
      final = ev.run();
      finished = true;
      continue;
    }
    if (ev.state() != last) {
      if (showProgress) line.message(fmt::format("{}: {}", id, stateName(ev.state())));
      last = ev.state();
    }
    if (showProgress && !ev.replay()) line.update(ev.progress(), progressText(ev, duration));
  }
  const grpc::Status st = reader->Finish();
  line.clear();
  if (!st.ok()) remote.fail(st);
  if (!finished) throw CommandError("the stream of run " + id + " ended before the run did");
  return final;
}

/// Prints the summary; a run that did not succeed is an error (one line on stderr).
void finishWatch(const v1::Run& run, bool json) {
  if (json)
    std::printf("%s\n", jsonText(runJson(run, false)).c_str());
  else
    std::printf("%s", summaryText(run).c_str());
  std::fflush(stdout);
  if (run.state() != v1::RUN_STATE_SUCCEEDED)
    throw CommandError("run " + run.run_id() + " ended " + stateName(run.state()) +
                       (run.error().empty() ? "" : ": " + run.error()));
}

// ---- status ----

std::string runText(const v1::Run& r) {
  std::string s;
  auto row = [&](const char* k, const std::string& v) {
    if (!v.empty()) s += fmt::format("{:<10}{}\n", k, v);
  };
  row("run", r.run_id());
  row("state", stateName(r.state()) + (r.cancel_requested() && !terminal(r.state()) ? " (cancel requested)" : ""));
  row("scenario", r.scenario_kind() + (r.chute_type().empty() ? "" : " " + r.chute_type()) + " / " +
                      r.pellet_model());
  row("fidelity", r.scenario().has_fidelity() ? r.scenario().fidelity() : "none (the scenario's own fields)");
  row("snapshots", r.scenario().snapshot_interval() > 0
                       ? fmt::format("every {:.3g} s", r.scenario().snapshot_interval())
                       : "none");
  row("progress", fmt::format("{:.0f}%  phase {}  t {:.3g} s of {:.3g} s{}", 100 * r.progress(),
                              r.phase().empty() ? "-" : r.phase(), r.simulated_time(), r.duration(),
                              r.state() == v1::RUN_STATE_RUNNING ? "  ETA " + clockText(r.eta_seconds()) : ""));
  row("created", r.created_at());
  row("started", r.started_at());
  row("finished", r.finished_at());
  row("wall", clockText(r.wall_seconds()));
  row("samples", std::to_string(r.samples()));
  if (r.threads() > 0) row("threads", std::to_string(r.threads()));
  if (r.checkpoint_time() > 0) row("checkpoint", fmt::format("t {:.4g} s", r.checkpoint_time()));
  if (r.resumes() > 0)
    row("resumed", fmt::format("{} time{}, last from {}{}", r.resumes(), r.resumes() == 1 ? "" : "s",
                               r.resumed_from(), r.resumed_from().rfind("start", 0) == 0 ? "" : " s"));
  if (r.has_latest_sample())
    row("latest", fmt::format("t {:.3f} s  Fn {:.4g} N  Ft {:.4g} N  contacts {}", r.latest_sample().time(),
                              r.latest_sample().mean_normal_force(),
                              r.latest_sample().mean_tangential_force(), r.latest_sample().contacts()));
  if (r.has_summary())
    row("summary", fmt::format("Fn {:.5g} N (95 % CI {:.5g} - {:.5g})  Ft {:.5g} N  Ft/Fn {:.4g}",
                               r.summary().normal().mean(), r.summary().normal().ci95_low(),
                               r.summary().normal().ci95_high(), r.summary().tangential().mean(),
                               r.summary().tangential_to_normal()));
  row("error", r.error());
  for (const auto& w : r.warnings()) row("warning", w);
  return s;
}


// ---- compare ----

struct CompareOptions {
  std::string fidelity = "quick", format = "text", store = defaultStore(), file;
  int workers = 0;
  bool json = false;
  bool noChutes = false;
  bool detach = false;
};

void runCompare(const CompareOptions& o) {
  const std::string format = o.json ? "json" : o.format;
  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = globals().server;
  ProgressLine line;
  if (globals().serverOption->count() == 0) {
    if (o.detach) throw CommandError("--detach needs --server: an embedded server ends with this command");
    const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    const int workers = o.workers > 0 ? o.workers : std::min<int>(hw, static_cast<int>(kCompareModels.size() + kCompareChutes.size()));
    embedded = std::make_unique<EmbeddedServer>(findDaemon(), o.store, workers);
    address = embedded->address();
    line.message(fmt::format("compare: embedded pelletdemd on {} ({} workers), store {}", address,
                             workers, o.store));
  }
  Remote remote(address, embedded != nullptr);
  // the runs go to the server as one sweep (a job array on a Slurm executor), in this order
  v1::SubmitSweepRequest sweepRequest;
  sweepRequest.set_kind(v1::SWEEP_KIND_LIST);
  sweepRequest.set_name("compare-" + o.fidelity);
  sweepRequest.set_no_reuse(true);  // (compare has always run its study afresh)
  std::string note;
  v1::Scenario base;
  if (!o.file.empty()) {
    try {
      base = api::parseScenarioJson(readFile(o.file));
    } catch (const api::ValidationError& e) {
      throw CommandError(o.file + ": " + e.what());
    }
    if (base.setup_case() != v1::Scenario::kTumblingCan && base.setup_case() != v1::Scenario::SETUP_NOT_SET)
      throw CommandError(o.file + " must describe a tumbling-can scenario for compare");
  }
  std::vector<std::string> labels;  // one per run, for progress and failures
  // Longest first (the chutes, then the 35-sphere models, then the 3-sphere and sphere models):
  // the workers finish together, and the last runs borrow the idle workers' threads. Quick
  // preset on 2 cores (docs/results.md): Tralix 25.5 min, rockbox 7.7, hood & spoon 5.8,
  // hood 5.7, sloped 5.2, advanced_bonded 2.7, the others under a quarter of a minute.
  auto submitCan = [&](const std::string& model) {
    v1::Scenario s = base;
    s.mutable_tumbling_can();
    s.set_pellet_model(model);
    s.set_name("compare-" + model + "-" + o.fidelity);
    note = applyFidelity(s, o.fidelity);
    *sweepRequest.add_scenarios() = s;
    labels.push_back(model);
  };
  const std::vector<std::string> heavyCans = {"advanced_bonded", "advanced"};
  if (!o.noChutes) {
    std::string chuteNote;
    const std::vector<std::string> chutesLongestFirst = {"tralix", "rockbox", "hood_spoon", "hood", "sloped"};
    if (!std::is_permutation(chutesLongestFirst.begin(), chutesLongestFirst.end(), kCompareChutes.begin(),
                             kCompareChutes.end()))
      throw std::logic_error("compare: the submission order must list every chute of kCompareChutes");
    for (const auto& type : chutesLongestFirst) {
      v1::Scenario s;
      s.mutable_chute()->set_type(type);
      s.set_pellet_model("simple");
      s.set_name("compare-chute-" + type + "-" + o.fidelity);
      chuteNote = applyFidelity(s, o.fidelity);
      *sweepRequest.add_scenarios() = s;
      labels.push_back("chute " + type);
    }
    line.message("compare: " + chuteNote);
  }
  for (const auto& model : heavyCans) submitCan(model);
  for (const auto& model : kCompareModels)
    if (std::find(heavyCans.begin(), heavyCans.end(), model) == heavyCans.end()) submitCan(model);
  const v1::Sweep sweep = remote.submitSweep(sweepRequest);
  const std::vector<std::string> ids(sweep.run_ids().begin(), sweep.run_ids().end());
  if (o.detach) {
    if (format == "json")
      std::printf("%s\n", jsonText(jsonObject({{"sweep_id", jsonString(sweep.sweep_id())},
                                               {"runs", jsonNumber(sweep.runs())}}))
                              .c_str());
    else
      std::printf("%s\n", sweep.sweep_id().c_str());
    std::fflush(stdout);
    line.message(fmt::format("compare: sweep {} of {} runs on {}; follow it with: pelletdem --server {} sweep watch {}",
                             sweep.sweep_id(), sweep.runs(), address, address, sweep.sweep_id()));
    return;
  }
  line.message("compare: " + note);
  line.message("compare: sweep " + sweep.sweep_id() + ", " + std::to_string(ids.size()) + " runs (" +
               std::to_string(kCompareModels.size()) + " tumbling-can" +
               (o.noChutes ? "" : ", " + std::to_string(kCompareChutes.size()) + " chutes") + ")");

  std::map<std::string, v1::Run> runs;
  const auto t0 = std::chrono::steady_clock::now();
  for (;;) {
    std::size_t done = 0;
    double progress = 0;
    std::string running;
    double longestRunEta = 0;  // the server's ETA of the slowest running run (s)
    for (std::size_t i = 0; i < ids.size(); ++i) {
      auto& r = runs[ids[i]];
      if (!terminal(r.state())) {
        r = remote.get(ids[i]);
        if (terminal(r.state()))
          line.message(fmt::format("  {:<20} {:<11} {}", labels[i], stateName(r.state()),
                                   r.has_summary() ? fmt::format("Fn {:.4g} N  ({} wall)", r.summary().normal().mean(),
                                                                 clockText(r.wall_seconds()))
                                                   : r.error()));
      }
      if (terminal(r.state())) {
        ++done;
        progress += 1;
      } else {
        progress += r.progress();
        if (r.state() == v1::RUN_STATE_RUNNING) longestRunEta = std::max(longestRunEta, r.eta_seconds());
        if (r.state() == v1::RUN_STATE_RUNNING)
          running += fmt::format("{}{} {:.0f}%", running.empty() ? "" : ", ", labels[i],
                                 100 * r.progress());
      }
    }
    progress /= static_cast<double>(ids.size());
    if (done == ids.size()) break;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // runs differ 100-fold in cost, so the mean progress alone misjudges the end: never less
    // than the slowest running run's own ETA
    const double eta = progress > 0.01 ? std::max(elapsed * (1 - progress) / progress, longestRunEta) : -1;
    line.update(progress, fmt::format("compare {} {:3.0f}%  {}/{} done  ETA {}  {}", progressBar(progress),
                                      100 * progress, done, ids.size(), clockText(eta),
                                      running.empty() ? "" : "(" + running + ")"));
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  line.clear();

  std::vector<std::string> ok;
  std::vector<JsonValue> failed;
  std::string failures;
  for (std::size_t i = 0; i < ids.size(); ++i) {
    const v1::Run& r = runs[ids[i]];
    if (r.state() == v1::RUN_STATE_SUCCEEDED) {
      ok.push_back(ids[i]);
    } else {
      failed.push_back(jsonObject({{"run_id", jsonString(ids[i])},
                                   {"label", jsonString(labels[i])},
                                   {"state", jsonString(stateName(r.state()))},
                                   {"error", jsonString(r.error())}}));
      failures += fmt::format("{}{} {}", failures.empty() ? "" : "; ", labels[i], stateName(r.state()));
    }
  }
  v1::GetComparisonTableResponse table;
  if (!ok.empty()) table = remote.table(ok);
  if (format == "json") {
    std::printf("%s", tableText(table, "json",
                                {{"fidelity", jsonString(o.fidelity)},
                                 {"note", jsonString(note)},
                                 {"server", jsonString(address)},
                                 {"store", embedded ? jsonString(o.store) : jsonNull()},
                                 {"failed", jsonList(std::move(failed))}})
                          .c_str());
  } else {
    if (format != "csv")  // csv stays machine-readable; the note went to stderr above
      std::printf("Tumbling can (EN 15210-1), seven pellet models; %s\n\n", note.c_str());
    std::printf("%s", tableText(table, format).c_str());
  }
  std::fflush(stdout);
  if (!failures.empty())
    throw CommandError(fmt::format("{} of {} runs did not succeed: {}", ids.size() - ok.size(),
                                   ids.size(), failures));
}

std::vector<std::string> formats() { return {"text", "csv", "md", "json"}; }

}  // namespace

void addRemoteCommands(CLI::App& app) {
  Globals& g = globals();
  if (const char* s = std::getenv("PELLETDEM_SERVER"); s && *s) g.server = s;
  g.serverOption = app.add_option("--server", g.server,
                                  "pelletdemd address HOST:PORT (default $PELLETDEM_SERVER or "
                                  "127.0.0.1:50051)")
                       ->envname("PELLETDEM_SERVER");
  app.add_option("--tls-ca", g.tlsCa, "PEM root certificates: connect to --server with TLS")
      ->envname("PELLETDEM_TLS_CA");
  app.add_option("--token-file", g.tokenFile, "file whose first line is the server's bearer token")
      ->envname("PELLETDEM_TOKEN_FILE");

  // submit
  {
    auto o = std::make_shared<SubmitOptions>();
    auto* c = app.add_subcommand("submit", "queue a scenario on the server; prints the run id");
    c->fallthrough();
    c->add_option("kind", o->kind, "tumbling-can, ledge-test, lifting-can, bulk-density or chute");
    c->add_option("--pellet", o->pellet, "pellet model (simple, advanced, ..., sphere_equivalent)");
    c->add_option("--chute-type", o->chuteType, "rockbox, sloped, hood, hood_spoon or tralix");
    o->muSOpt = c->add_option("--mu-s", o->muS, "static friction of every pellet interaction");
    o->muROpt = c->add_option("--mu-r", o->muR, "rolling friction of every pellet interaction");
    c->add_option("--friction-from", o->frictionFrom,
                  "RUN: mu_s and mu_r of every pellet interaction from that SUCCEEDED run (e.g. calibrate's best "
                  "point)")
        ->excludes(o->muSOpt)
        ->excludes(o->muROpt);
    o->eOpt = c->add_option("--restitution", o->restitution,
                            "coefficient of restitution of every pellet interaction");
    o->durationOpt = c->add_option("--duration", o->duration, "s of the measured phase");
    o->seedOpt = c->add_option("--seed", o->seed, "random seed of the fill");
    o->snapshotOpt = c->add_option("--snapshot-interval", o->snapshotInterval,
                                   "s between particle snapshots (HDF5 + XDMF sidecar for ParaView; pelletdem export)");
    c->add_option("--fidelity", o->fidelity, "quick (scaled down, says what) or paper")
        ->check(CLI::IsMember({"quick", "paper"}));
    c->add_option("--file", o->file, "scenario JSON (the proto's canonical JSON mapping)");
    c->add_flag("--watch", o->watch, "watch the run to its end");
    c->add_flag("--json", o->json, "print {\"run_id\", \"state\"} (with --watch: the final run)");
    c->callback([o] {
      std::string note;
      const v1::Scenario s = buildScenario(*o, &note);
      if (!note.empty()) std::fprintf(stderr, "%s\n", note.c_str());
      Remote remote(globals().server);
      const v1::Run run = remote.submit(s);
      // (once queued: a refused submit stays one line)
      if (const std::string e = submitExpectation(s); !e.empty()) std::fprintf(stderr, "%s\n", e.c_str());
      // --json: {"run_id", "state"}; with --watch only the final run (which has both)
      if (o->json && !o->watch)
        std::printf("%s\n", jsonText(jsonObject({{"run_id", jsonString(run.run_id())},
                                                 {"state", jsonString(stateName(run.state()))}}),
                                     false)
                                .c_str());
      else if (!o->json)
        std::printf("%s\n", run.run_id().c_str());
      std::fflush(stdout);
      if (o->watch) finishWatch(watchRun(remote, run.run_id()), o->json);
    });
  }

  // status
  {
    auto id = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("status", "one run, or the list of runs");
    c->fallthrough();
    c->add_option("run_id", *id, "run id (none: every run)");
    c->add_flag("--json", *json, "JSON output");
    c->callback([id, json] {
      Remote remote(globals().server);
      if (!id->empty()) {
        const v1::Run r = remote.get(*id);
        std::printf("%s", *json ? (jsonText(runJson(r)) + "\n").c_str() : runText(r).c_str());
        return;
      }
      const auto runs = remote.list();
      if (*json) {
        std::vector<JsonValue> v;
        for (const auto& r : runs) v.push_back(runJson(r, false));
        std::printf("%s\n", jsonText(jsonObject({{"runs", jsonList(std::move(v))}})).c_str());
        return;
      }
      std::printf("%-26s %-12s %8s  %-14s %-20s %s\n", "RUN_ID", "STATE", "PROGRESS", "SCENARIO",
                  "PELLET", "CREATED");
      for (const auto& r : runs)
        std::printf("%-26s %-12s %7.0f%%  %-14s %-20s %s%s\n", r.run_id().c_str(),
                    stateName(r.state()).c_str(), 100 * r.progress(),
                    (r.scenario_kind() + (r.chute_type().empty() ? "" : "/" + r.chute_type())).c_str(),
                    r.pellet_model().c_str(), r.created_at().c_str(),
                    r.state() == v1::RUN_STATE_DAMAGED ? ("  " + r.error()).c_str() : "");
    });
  }

  // watch
  {
    auto id = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("watch", "live progress of a run, then its summary");
    c->fallthrough();
    c->add_option("run_id", *id, "run id")->required();
    c->add_flag("--json", *json, "print the final run as JSON");
    c->callback([id, json] {
      Remote remote(globals().server);
      finishWatch(watchRun(remote, *id), *json);
    });
  }

  // cancel
  {
    auto id = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("cancel", "cancel a queued or running run (waits until it stops)");
    c->fallthrough();
    c->add_option("run_id", *id, "run id")->required();
    c->add_flag("--json", *json, "print {\"run_id\", \"state\"}");
    c->callback([id, json] {
      Remote remote(globals().server);
      v1::Run r = remote.cancel(*id);
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
      while (!terminal(r.state()) && std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        r = remote.get(*id);
      }
      if (*json)
        std::printf("%s\n", jsonText(jsonObject({{"run_id", jsonString(r.run_id())},
                                                 {"state", jsonString(stateName(r.state()))},
                                                 {"samples", jsonNumber(r.samples())}}),
                                     false)
                                .c_str());
      else
        std::printf("%s %s (%u samples kept)\n", r.run_id().c_str(), stateName(r.state()).c_str(),
                    r.samples());
      if (!terminal(r.state())) throw CommandError("run " + *id + " has not stopped after 30 s");
    });
  }

  // resume
  {
    auto id = std::make_shared<std::string>();
    auto json = std::make_shared<bool>(false);
    auto watch = std::make_shared<bool>(false);
    auto* c = app.add_subcommand(
        "resume", "queue an INTERRUPTED run again: from its last checkpoint, or from the beginning without one");
    c->fallthrough();
    c->add_option("run_id", *id, "run id")->required();
    c->add_flag("--watch", *watch, "watch it until it ends");
    c->add_flag("--json", *json, "print the run as JSON");
    c->callback([id, json, watch] {
      Remote remote(globals().server);
      const v1::Run r = remote.resume(*id);
      if (*watch) {
        finishWatch(watchRun(remote, *id), *json);
        return;
      }
      if (*json)
        std::printf("%s\n", jsonText(runJson(r, false), false).c_str());
      else
        std::printf("%s %s (resume %u)\n", r.run_id().c_str(), stateName(r.state()).c_str(), r.resumes());
    });
  }

  // table
  {
    auto ids = std::make_shared<std::vector<std::string>>();
    auto format = std::make_shared<std::string>("text");
    auto json = std::make_shared<bool>(false);
    auto* c = app.add_subcommand("table", "the comparison table (latest SUCCEEDED run per row, or the runs named)");
    c->fallthrough();
    c->add_option("run_ids", *ids, "runs to tabulate (none: the latest of each row)");
    c->add_option("--format", *format, "text, csv, md or json")->check(CLI::IsMember(formats()));
    c->add_flag("--json", *json, "same as --format json");
    c->callback([ids, format, json] {
      Remote remote(globals().server);
      std::printf("%s", tableText(remote.table(*ids), *json ? "json" : *format).c_str());
    });
  }

  // compare
  {
    auto o = std::make_shared<CompareOptions>();
    auto* c = app.add_subcommand("compare",
                                 "the paper's comparison: the tumbling can with the seven pellet "
                                 "models and the five transfer chutes, then the table (embedded "
                                 "server unless --server)");
    c->fallthrough();
    c->add_option("--fidelity", o->fidelity, "quick (scaled down, minutes) or paper (the paper's set-up)")
        ->check(CLI::IsMember({"quick", "paper"}))
        ->capture_default_str();
    c->add_option("--format", o->format, "text, csv, md or json")
        ->check(CLI::IsMember(formats()))
        ->capture_default_str();
    c->add_flag("--json", o->json, "same as --format json");
    c->add_option("--store", o->store, "store of the embedded server")->capture_default_str();
    c->add_option("--file", o->file,
                  "base tumbling-can scenario (JSON) for the seven runs; the preset fills only "
                  "what it leaves unset");
    c->add_option("--workers", o->workers, "runs at once on the embedded server (default: cores, at most 12)");
    c->add_flag("--no-chutes", o->noChutes, "only the seven tumbling-can runs");
    c->add_flag("--detach", o->detach,
                "submit the study as a sweep, print its id and return (follow it with: pelletdem sweep watch ID; "
                "needs --server)");
    c->callback([o] { runCompare(*o); });
  }
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
