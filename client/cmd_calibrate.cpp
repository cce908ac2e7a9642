// `pelletdem calibrate` (ARCHITECTURE.md "CLI contract"): the paper's friction calibration
// (section 3.1) as a sweep the server keeps (SubmitSweep): for every (mu_s, mu_r) of the grid a
// ledge-test and a lifting-can run, ordinary stored runs naming the sweep; the server ranks
// their angles of repose (rankCalibration) against the experimental intervals. This client
// submits, shows each run as it ends and prints the server's ranking; --detach returns with the
// sweep's id, and `pelletdem sweep watch ID` (this file too) follows it from any client.
// Without --server an embedded pelletdemd is started, as for `compare`.
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addCalibrateCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <google/protobuf/util/json_util.h>
#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <thread>

#include "client/output.hpp"
#include "client/remote_common.hpp"
#include "server/api/scenario_api.hpp"
#include "solver/scenarios/calibration.hpp"
#include "solver/vec.hpp"

namespace pelletdem::client {

namespace {

namespace api = ::pelletdem::server::api;
namespace sc = ::pelletdem::solver::scenarios;
using namespace remote;

struct CalibrateOptions {
  std::string muS = "0.2:0.5:0.05", muR = "0:0.05:0.01", fidelity = "quick", format = "text",
              ledge = "39.9:42.3:41.1", liftingCan = "23.1:25.7:24.4", store = defaultStore(), file;
  int maxPoints = 200, workers = 0, replicates = 1, maxConcurrent = 0;
  bool json = false, noReuse = false, detach = false;
};

/// "a:b:c" as three finite numbers; a CommandError naming `option` otherwise.
std::vector<double> splitTriple(const std::string& option, const std::string& text,
                                const char* shape) {
  std::vector<double> v;
  std::size_t from = 0;
  for (;;) {
    const std::size_t to = text.find(':', from);
    const std::string part = text.substr(from, to == std::string::npos ? std::string::npos : to - from);
    std::size_t used = 0;
    double x = 0;
    try {
      x = std::stod(part, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (part.empty() || used != part.size() || !std::isfinite(x))
      throw CommandError(fmt::format("{}: expected {}, got '{}'", option, shape, text));
    v.push_back(x);
    if (to == std::string::npos) break;
    from = to + 1;
  }
  if (v.size() != 3) throw CommandError(fmt::format("{}: expected {}, got '{}'", option, shape, text));
  return v;
}

std::vector<double> parseGrid(const std::string& option, const std::string& text) {
  const auto t = splitTriple(option, text, "start:stop:step");
  try {
    return sc::gridValues(t[0], t[1], t[2]);
  } catch (const solver::SetupError& e) {
    throw CommandError(fmt::format("{} {}: {}", option, text, e.what()));
  }
}

sc::ExperimentInterval parseInterval(const std::string& option, const std::string& text) {
  const auto t = splitTriple(option, text, "LOW:HIGH:MEAN (degrees)");
  if (t[0] > t[1])
    throw CommandError(fmt::format("{} {}: LOW must be <= HIGH", option, text));
  return {t[0], t[1], t[2]};
}

/// The base scenario for one kind from --file: the file's common fields plus only this kind's
/// setup object (the file may hold both "ledgeTest" and "liftingCan").
v1::Scenario baseScenario(const std::string& file, const std::string& text, v1::Scenario::SetupCase kind) {
  v1::Scenario s;
  if (!text.empty()) {
    JsonValue v = jsonParse(text);
    if (!v.is_object()) throw CommandError(file + ": not a JSON object");
    auto& f = v;
    const bool ledge = kind == v1::Scenario::kLedgeTest;
    for (const char* k : ledge ? std::vector<const char*>{"liftingCan", "lifting_can"}
                               : std::vector<const char*>{"ledgeTest", "ledge_test"})
      f.erase(k);
    for (const char* k : {"tumblingCan", "tumbling_can", "bulkDensity", "bulk_density", "chute"})
      if (f.count(k))
        throw CommandError(file + ": calibrate takes ledgeTest / liftingCan settings, not " + k);
    try {
      s = api::parseScenarioJson(jsonText(v, false));
    } catch (const api::ValidationError& e) {
      throw CommandError(file + ": " + e.what());
    }
  }
  if (kind == v1::Scenario::kLedgeTest)
    s.mutable_ledge_test();
  else
    s.mutable_lifting_can();
  return s;
}

struct SubRun {
  double muS = 0, muR = 0;
  int replicate = 0;  // seed = the base's seed + replicate
  bool ledge = true;
  std::string id;
  v1::Run run;
  bool done = false;
  bool reused = false;  // a SUCCEEDED run of the same complete scenario already in the store
};

/// The angle of a finished sub-run (NaN if it did not succeed or has no fit).
double angleOf(const v1::Run& r) {
  if (r.state() != v1::RUN_STATE_SUCCEEDED || !r.has_summary()) return std::nan("");
  const auto& e = r.summary().extras();
  const auto it = e.find("angle_of_repose_deg");
  return it == e.end() ? std::nan("") : it->second;
}

JsonValue idList(const std::vector<std::string>& ids) {
  std::vector<JsonValue> v;
  for (const auto& id : ids) v.push_back(jsonString(id));
  return jsonList(std::move(v));
}

std::string angleText(double a) { return std::isfinite(a) ? fmt::format("{:.1f}", a) : "-"; }

void printCalibration(const v1::Sweep& s, const std::string& format);
void printSweep(Remote& remote, const v1::Sweep& s, const std::string& format);

void runCalibrate(const CalibrateOptions& o) {
  const std::string format = o.json ? "json" : o.format;
  const auto muS = parseGrid("--mu-s", o.muS);
  const auto muR = parseGrid("--mu-r", o.muR);
  const auto ledgeIv = parseInterval("--ledge", o.ledge);
  const auto liftIv = parseInterval("--lifting-can", o.liftingCan);
  if (o.maxPoints < 1) throw CommandError("--max-points must be >= 1");
  if (o.replicates < 1 || o.replicates > 10)
    throw CommandError(fmt::format("--replicates must be in [1, 10], got {}", o.replicates));
  const std::size_t nPoints = muS.size() * muR.size();
  if (nPoints > static_cast<std::size_t>(o.maxPoints))
    throw CommandError(fmt::format("--mu-s {} x --mu-r {} is {} x {} = {} points, more than --max-points {}",
                                   o.muS, o.muR, muS.size(), muR.size(), nPoints, o.maxPoints));
  const std::string fileText = o.file.empty() ? "" : readFile(o.file);
  const v1::Scenario ledgeBase = baseScenario(o.file, fileText, v1::Scenario::kLedgeTest);
  const v1::Scenario liftBase = baseScenario(o.file, fileText, v1::Scenario::kLiftingCan);

  ProgressLine line;
  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = globals().server;
  if (globals().serverOption->count() == 0) {
    if (o.detach)
      throw CommandError("--detach needs --server: an embedded server ends with this command");
    const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    const int workers =
        o.workers > 0 ? o.workers : std::min<int>(hw, static_cast<int>(2 * nPoints * static_cast<std::size_t>(o.replicates)));
    embedded = std::make_unique<EmbeddedServer>(findDaemon(), o.store, workers);
    address = embedded->address();
    line.message(fmt::format("calibrate: embedded pelletdemd on {} ({} workers), store {}", address,
                             workers, o.store));
  }
  Remote remote(address, embedded != nullptr);

  // the server plans, reuses, runs and ranks the sweep (SubmitSweep); this client shows it
  v1::SubmitSweepRequest req;
  req.set_kind(v1::SWEEP_KIND_CALIBRATION);
  req.set_name("calibrate");
  *req.mutable_ledge_base() = ledgeBase;
  *req.mutable_lifting_can_base() = liftBase;
  auto grid = [](const std::vector<double>& t, v1::ParameterGrid* g) {
    g->set_start(t[0]);
    g->set_stop(t[1]);
    g->set_step(t[2]);
  };
  grid(splitTriple("--mu-s", o.muS, "start:stop:step"), req.mutable_mu_s());
  grid(splitTriple("--mu-r", o.muR, "start:stop:step"), req.mutable_mu_r());
  req.set_fidelity(o.fidelity);
  req.mutable_ledge()->set_low(ledgeIv.low);
  req.mutable_ledge()->set_high(ledgeIv.high);
  req.mutable_ledge()->set_mean(ledgeIv.mean);
  req.mutable_lifting_can()->set_low(liftIv.low);
  req.mutable_lifting_can()->set_high(liftIv.high);
  req.mutable_lifting_can()->set_mean(liftIv.mean);
  req.set_replicates(static_cast<std::uint32_t>(o.replicates));
  req.set_no_reuse(o.noReuse);
  req.set_max_concurrent(static_cast<std::uint32_t>(std::max(0, o.maxConcurrent)));
  const v1::Sweep sweep = remote.submitSweep(req);
  if (o.detach) {
    if (format == "json")
      std::printf("%s\n", jsonText(jsonObject({{"sweep_id", jsonString(sweep.sweep_id())},
                                               {"runs", jsonNumber(sweep.runs())},
                                               {"runs_reused", jsonNumber(sweep.runs_reused())}}))
                              .c_str());
    else
      std::printf("%s\n", sweep.sweep_id().c_str());
    std::fflush(stdout);
    line.message(fmt::format("calibrate: sweep {} of {} runs ({} reused) on {}; follow it with: pelletdem --server "
                             "{} sweep watch {}",
                             sweep.sweep_id(), sweep.runs(), sweep.runs_reused(), address, address, sweep.sweep_id()));
    return;
  }

  // the sub-runs in the order of old: point, replicate, ledge test then lifting can
  std::set<std::string> reusedIds(sweep.reused_run_ids().begin(), sweep.reused_run_ids().end());
  std::vector<SubRun> subs;
  for (const auto& p : sweep.points())
    for (int rep = 0; rep < o.replicates; ++rep)
      for (const bool ledge : {true, false}) {
        const auto& ids = ledge ? p.ledge_run_ids() : p.lifting_can_run_ids();
        if (rep >= ids.size()) continue;
        SubRun sub;
        sub.muS = p.mu_s();
        sub.muR = p.mu_r();
        sub.replicate = rep;
        sub.ledge = ledge;
        sub.id = ids.Get(rep);
        sub.reused = reusedIds.count(sub.id) > 0;
        subs.push_back(std::move(sub));
      }
  const std::size_t reused = static_cast<std::size_t>(std::count_if(subs.begin(), subs.end(),
                                                                     [](const SubRun& x) { return x.reused; }));
  if (reused > 0)
    line.message(fmt::format("calibrate: {} of {} sub-runs reused from the store (SUCCEEDED, same complete scenario "
                             "and solver version; --no-reuse runs them again)",
                             reused, subs.size()));
  for (const bool ledge : {true, false}) {
    v1::Scenario s = ledge ? ledgeBase : liftBase;
    s.set_fidelity(o.fidelity);
    const std::string note = api::fidelityNote(s);
    if (!note.empty()) line.message(std::string("calibrate: ") + (ledge ? "ledge test " : "lifting can ") + note);
  }
  line.message(fmt::format("calibrate: sweep {}, {} point{} ({} mu_s x {} mu_r){}, {} runs ({} submitted{})",
                           sweep.sweep_id(), nPoints, nPoints == 1 ? "" : "s", muS.size(), muR.size(),
                           o.replicates > 1 ? fmt::format(" x {} seeds", o.replicates) : std::string(), subs.size(),
                           subs.size() - reused,
                           sweep.slurm_array_job_id().empty() ? ""
                                                              : ", Slurm job array " + sweep.slurm_array_job_id()));

  // watch until every sub-run has ended
  const auto t0 = std::chrono::steady_clock::now();
  std::size_t done = 0;
  std::vector<std::string> failures;
  while (done < subs.size()) {
    double progress = 0;
    for (auto& sub : subs) {
      if (!sub.done) {
        sub.run = remote.get(sub.id);
        if (terminal(sub.run.state())) {
          sub.done = true;
          ++done;
          const double a = angleOf(sub.run);
          std::string what;
          if (sub.run.state() != v1::RUN_STATE_SUCCEEDED) {
            what = stateName(sub.run.state()) + (sub.run.error().empty() ? "" : ": " + oneLine(sub.run.error()));
            failures.push_back(fmt::format("{} mu_s={:.2f} mu_r={:.2f} {} (run {})",
                                           sub.ledge ? "ledge" : "lifting-can", sub.muS, sub.muR, what, sub.id));
          } else {
            what = std::isfinite(a) ? fmt::format("{:.1f} deg", a) : "no angle fit";
            if (sub.reused) what += ", reused";
          }
          line.message(fmt::format("[{}/{}] {} mu_s={:.2f} mu_r={:.2f}{} -> {} (run {})", done, subs.size(),
                                   sub.ledge ? "ledge" : "lifting-can", sub.muS, sub.muR,
                                   o.replicates > 1 ? fmt::format(" seed+{}", sub.replicate) : std::string(), what,
                                   sub.id));
        }
      }
      progress += sub.done ? 1.0 : sub.run.progress();
    }
    if (done == subs.size()) break;
    progress /= static_cast<double>(subs.size());
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double eta = progress > 0.01 ? elapsed * (1 - progress) / progress : -1;
    line.update(progress, fmt::format("calibrate {} {:3.0f}%  {}/{} runs done  ETA {}", progressBar(progress),
                                      100 * progress, done, subs.size(), clockText(eta)));
    std::this_thread::sleep_for(std::chrono::milliseconds(subs.size() > 40 ? 1000 : 300));
  }
  line.clear();

  // the ranking is the server's, from the stored runs
  printCalibration(remote.getSweep(sweep.sweep_id()), format);
  if (!failures.empty()) {
    std::fprintf(stderr, "calibrate: %zu of %zu sub-runs did not succeed (their points are invalid):\n",
                 failures.size(), subs.size());
    for (const auto& f : failures) std::fprintf(stderr, "  %s\n", f.c_str());
  }
}

/// `pelletdem sweep watch ID`: the sweep's progress from WatchSweep, then its result (a
/// calibration's ranked table, a grid's runs).
void watchSweep(const std::string& id, const std::string& format) {
  Remote remote(globals().server);
  ProgressLine line;
  v1::Sweep last;
  bool finished = false;
  remote.watchSweep(id, [&](const v1::WatchSweepResponse& ev) {
    last = ev.sweep();
    line.update(last.progress(), fmt::format("sweep {} {} {:3.0f}%  {}/{} runs done ({} succeeded)", id,
                                             progressBar(last.progress()), 100 * last.progress(), last.runs_done(),
                                             last.runs(), last.runs_succeeded()));
    finished = finished || ev.finished();
  });
  line.clear();
  if (!finished) throw CommandError("sweep " + id + ": the stream ended before the sweep did");
  printSweep(remote, last, format);
}

void printSweep(Remote& remote, const v1::Sweep& s, const std::string& format) {
  if (s.kind() == v1::SWEEP_KIND_CALIBRATION) {
    printCalibration(s, format);
  } else if (s.kind() == v1::SWEEP_KIND_LIST) {
    // (compare's sweep) the comparison table of its runs that succeeded
    std::vector<std::string> ok;
    for (const auto& id : s.run_ids())
      if (std::find(ok.begin(), ok.end(), id) == ok.end() && remote.get(id).state() == v1::RUN_STATE_SUCCEEDED)
        ok.push_back(id);
    v1::GetComparisonTableResponse table;
    if (!ok.empty()) table = remote.table(ok);
    std::printf("%s", tableText(table, format).c_str());
  } else if (format == "json") {
    std::string text;
    google::protobuf::util::JsonPrintOptions opts;
    opts.preserve_proto_field_names = true;
    (void)google::protobuf::util::MessageToJsonString(s, &text, opts);
    std::printf("%s\n", text.c_str());
  } else {
    std::printf("sweep %s  %s  %u runs, %u succeeded, %u reused\n", s.sweep_id().c_str(),
                v1::SweepState_Name(s.state()).c_str(), s.runs(), s.runs_succeeded(), s.runs_reused());
    for (const auto& p : s.points())
      std::printf("  mu_s %-6.4g mu_r %-6.4g  %s\n", p.mu_s(), p.mu_r(),
                  p.run_ids_size() ? p.run_ids(0).c_str() : "-");
  }
  for (const auto& f : s.failures()) std::fprintf(stderr, "sweep %s: %s\n", s.sweep_id().c_str(), f.c_str());
  std::fflush(stdout);
}

void printCalibration(const v1::Sweep& s, const std::string& format) {
  const int replicates = static_cast<int>(std::max(1u, s.replicates()));
  auto nan = [] { return std::nan(""); };
  auto ids = [](const google::protobuf::RepeatedPtrField<std::string>& v) {
    std::vector<std::string> out(v.begin(), v.end());
    return out;
  };
  auto pointJson = [&](const v1::SweepPoint& p) {
    return jsonObject(
        {{"mu_s", jsonNumber(p.mu_s())},
         {"mu_r", jsonNumber(p.mu_r())},
         {"ledge_angle_deg", jsonNumber(p.has_ledge_angle_deg() ? p.ledge_angle_deg() : nan())},
         {"lifting_can_angle_deg", jsonNumber(p.has_lifting_can_angle_deg() ? p.lifting_can_angle_deg() : nan())},
         {"within_both", jsonBool(p.within_both())},
         {"rank_sum", p.has_rank_sum() ? jsonNumber(p.rank_sum()) : jsonNull()},
         {"run_ids", jsonObject({{"ledge", jsonString(p.ledge_run_ids_size() ? p.ledge_run_ids(0) : "")},
                                 {"lifting_can",
                                  jsonString(p.lifting_can_run_ids_size() ? p.lifting_can_run_ids(0) : "")}})},
         {"replicates", jsonNumber(replicates)},
         {"ledge_angle_sd_deg", replicates > 1 ? jsonNumber(p.has_ledge_angle_sd_deg() ? p.ledge_angle_sd_deg() : nan())
                                               : jsonNull()},
         {"lifting_can_angle_sd_deg",
          replicates > 1 ? jsonNumber(p.has_lifting_can_angle_sd_deg() ? p.lifting_can_angle_sd_deg() : nan())
                         : jsonNull()},
         {"replicate_run_ids", jsonObject({{"ledge", idList(ids(p.ledge_run_ids()))},
                                           {"lifting_can", idList(ids(p.lifting_can_run_ids()))}})}});
  };
  const auto& L = s.ledge();
  const auto& C = s.lifting_can();
  const std::string intervals =
      fmt::format("ledge {:.1f}-{:.1f} deg (mean {:.1f}), lifting can {:.1f}-{:.1f} deg (mean {:.1f})", L.low(),
                  L.high(), L.mean(), C.low(), C.high(), C.mean());
  const bool best = s.has_best();
  if (format == "json") {
    std::vector<JsonValue> list;
    for (const auto& p : s.points()) list.push_back(pointJson(p));
    std::printf("%s\n", jsonText(jsonObject({{"points", jsonList(std::move(list))},
                                             {"best", best ? pointJson(s.best()) : jsonNull()}}))
                            .c_str());
  } else {
    auto optI = [](bool has, int v) { return has ? std::to_string(v) : std::string("-"); };
    std::vector<std::string> head = {"rank", "mu_s",    "mu_r",     "ledge_deg", "ledge_rank",
                                     "lifting_can_deg", "lifting_can_rank", "rank_sum", "within_both"};
    if (replicates > 1) {  // the replicates' spread beside each mean
      head.insert(head.begin() + 4, "ledge_sd");
      head.insert(head.begin() + 7, "lifting_can_sd");
    }
    std::vector<std::vector<std::string>> rows;
    for (int k = 0; k < s.points_size(); ++k) {
      const auto& p = s.points(k);
      rows.push_back({p.within_both() ? std::to_string(k + 1) : "-", fmt::format("{:.3g}", p.mu_s()),
                      fmt::format("{:.3g}", p.mu_r()), angleText(p.has_ledge_angle_deg() ? p.ledge_angle_deg() : nan()),
                      optI(p.has_ledge_rank(), p.ledge_rank()),
                      angleText(p.has_lifting_can_angle_deg() ? p.lifting_can_angle_deg() : nan()),
                      optI(p.has_lifting_can_rank(), p.lifting_can_rank()), optI(p.has_rank_sum(), p.rank_sum()),
                      p.within_both() ? "yes" : "no"});
      if (replicates > 1) {
        auto& r = rows.back();
        r.insert(r.begin() + 4, angleText(p.has_ledge_angle_sd_deg() ? p.ledge_angle_sd_deg() : nan()));
        r.insert(r.begin() + 7, angleText(p.has_lifting_can_angle_sd_deg() ? p.lifting_can_angle_sd_deg() : nan()));
      }
    }
    if (format == "csv") {
      auto csvRow = [](const std::vector<std::string>& r) {
        std::string out;
        for (std::size_t c = 0; c < r.size(); ++c) out += (c ? "," : "") + (r[c] == "-" ? std::string() : r[c]);
        return out + "\n";
      };
      std::printf("%s", csvRow(head).c_str());
      for (const auto& r : rows) std::printf("%s", csvRow(r).c_str());
    } else {
      std::vector<std::size_t> w(head.size());
      for (std::size_t c = 0; c < head.size(); ++c) {
        w[c] = head[c].size();
        for (const auto& r : rows) w[c] = std::max(w[c], r[c].size());
      }
      const bool md = format == "md";
      auto row = [&](const std::vector<std::string>& r) {
        std::string out = md ? "|" : "";
        for (std::size_t c = 0; c < r.size(); ++c)
          out += md ? fmt::format(" {:<{}} |", r[c], w[c]) : fmt::format("{}{:>{}}", c ? "  " : "", r[c], w[c]);
        return out + "\n";
      };
      std::printf("Calibration (paper 3.1): %s%s\n\n", intervals.c_str(),
                  replicates > 1 ? fmt::format("; angles: mean (sd) of {} seeds per point", replicates).c_str() : "");
      std::printf("%s", row(head).c_str());
      if (md) {
        std::string sep = "|";
        for (std::size_t c = 0; c < head.size(); ++c) sep += std::string(w[c] + 2, '-') + "|";
        std::printf("%s\n", sep.c_str());
      }
      for (const auto& r : rows) std::printf("%s", row(r).c_str());
      std::printf("\n");
      if (best) {
        const auto& p = s.best();
        const std::string ref = p.ledge_run_ids_size() ? p.ledge_run_ids(0) : "";
        std::printf("best: mu_s = %.3g, mu_r = %.3g (rank sum %d; ledge %.1f deg, lifting can %.1f deg)\n", p.mu_s(),
                    p.mu_r(), p.rank_sum(), p.ledge_angle_deg(), p.lifting_can_angle_deg());
        std::printf("use it: pelletdem submit ... --friction-from %s (or \"frictionFrom\": \"%s\" in a scenario)\n",
                    ref.c_str(), ref.c_str());
      } else {
        std::printf("best: none - no point lies inside both intervals (%s)\n", intervals.c_str());
      }
    }
  }
  std::fflush(stdout);
  if (!best && format != "text" && format != "md")
    std::fprintf(stderr, "calibrate: no point lies inside both intervals (%s)\n", intervals.c_str());
}

}  // namespace

void addCalibrateCommand(CLI::App& app) {
  auto o = std::make_shared<CalibrateOptions>();
  auto* c = app.add_subcommand("calibrate",
                               "friction calibration: a ledge test and a lifting can per (mu_s, mu_r) of "
                               "the grid, ranked against the experiments (embedded server unless --server)");
  c->fallthrough();
  c->add_option("--mu-s", o->muS, "static-friction grid start:stop:step, both ends included")
      ->capture_default_str();
  c->add_option("--mu-r", o->muR, "rolling-friction grid start:stop:step, both ends included")
      ->capture_default_str();
  c->add_option("--fidelity", o->fidelity, "quick or paper (the sub-runs' preset)")
      ->check(CLI::IsMember({"quick", "paper"}))
      ->capture_default_str();
  c->add_option("--ledge", o->ledge, "ledge-test experiment LOW:HIGH:MEAN in degrees")->capture_default_str();
  c->add_option("--lifting-can", o->liftingCan, "lifting-can experiment LOW:HIGH:MEAN in degrees")
      ->capture_default_str();
  c->add_option("--max-points", o->maxPoints, "refuse grids with more points")->capture_default_str();
  c->add_option("--replicates", o->replicates,
                "runs per test and point with seeds seed, seed+1, ...; the point's angle is their mean (1-10)")
      ->capture_default_str();
  c->add_option("--format", o->format, "text, csv, md or json")
      ->check(CLI::IsMember({"text", "csv", "md", "json"}))
      ->capture_default_str();
  c->add_flag("--json", o->json, "same as --format json");
  c->add_option("--file", o->file,
                "base scenario (JSON) of the sub-runs: common fields plus optional ledgeTest and "
                "liftingCan objects; the preset fills only what it leaves unset");
  c->add_option("--store", o->store, "store of the embedded server")->capture_default_str();
  c->add_flag("--no-reuse", o->noReuse,
              "run every sub-run even if a SUCCEEDED run of the same complete scenario is in the store");
  c->add_option("--workers", o->workers, "runs at once on the embedded server (default: cores, at most 2 per point)");
  c->add_flag("--detach", o->detach,
              "submit the sweep, print its id and return (follow it with: pelletdem sweep watch ID; needs --server)");
  c->add_option("--max-concurrent", o->maxConcurrent,
                "runs of the sweep at once on a Slurm executor (its job array's limit; 0: none)")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  c->callback([o] { runCalibrate(*o); });

  // sweeps kept by the server (SubmitSweep): watch, show, list, cancel
  auto* sw = app.add_subcommand("sweep", "a sweep of the server: watch ID, get ID, list, cancel ID");
  sw->require_subcommand(1);
  struct SweepOptions {
    std::string id, format = "text";
    bool json = false;
  };
  auto so = std::make_shared<SweepOptions>();
  auto fmtOf = [so] { return so->json ? std::string("json") : so->format; };
  auto* watch = sw->add_subcommand("watch", "progress of a sweep until its runs have ended, then its result");
  watch->add_option("SWEEP_ID", so->id, "the sweep")->required();
  watch->add_option("--format", so->format, "text, csv, md or json")
      ->check(CLI::IsMember({"text", "csv", "md", "json"}));
  watch->add_flag("--json", so->json, "same as --format json");
  watch->callback([so, fmtOf] { watchSweep(so->id, fmtOf()); });
  auto* show = sw->add_subcommand("get", "a sweep now: its state and, once ended, its result");
  show->add_option("SWEEP_ID", so->id, "the sweep")->required();
  show->add_option("--format", so->format, "text, csv, md or json")
      ->check(CLI::IsMember({"text", "csv", "md", "json"}));
  show->add_flag("--json", so->json, "same as --format json");
  show->callback([so, fmtOf] {
    Remote remote(globals().server);
    const v1::Sweep sweep = remote.getSweep(so->id);
    if (sweep.state() == v1::SWEEP_STATE_RUNNING && fmtOf() != "json")
      std::printf("sweep %s  RUNNING  %u/%u runs done (%.0f%%)\n", so->id.c_str(), sweep.runs_done(), sweep.runs(),
                  100 * sweep.progress());
    else
      printSweep(remote, sweep, fmtOf());
  });
  auto* ls = sw->add_subcommand("list", "the server's sweeps, newest first");
  ls->add_flag("--json", so->json, "as JSON");
  ls->callback([so] {
    Remote remote(globals().server);
    const auto sweeps = remote.listSweeps();
    if (so->json) {
      std::vector<JsonValue> list;
      for (const auto& x : sweeps)
        list.push_back(jsonObject({{"sweep_id", jsonString(x.sweep_id())},
                                   {"state", jsonString(v1::SweepState_Name(x.state()))},
                                   {"kind", jsonString(v1::SweepKind_Name(x.kind()))},
                                   {"runs", jsonNumber(x.runs())},
                                   {"runs_done", jsonNumber(x.runs_done())},
                                   {"created_at", jsonString(x.created_at())}}));
      std::printf("%s\n", jsonText(jsonObject({{"sweeps", jsonList(std::move(list))}})).c_str());
    } else {
      for (const auto& x : sweeps)
        std::printf("%s  %-22s %-22s %u/%u runs done  %s\n", x.sweep_id().c_str(), v1::SweepState_Name(x.state()).c_str(),
                    v1::SweepKind_Name(x.kind()).c_str(), x.runs_done(), x.runs(), x.created_at().c_str());
    }
  });
  auto* cancel = sw->add_subcommand("cancel", "cancel the sweep's runs that have not ended");
  cancel->add_option("SWEEP_ID", so->id, "the sweep")->required();
  cancel->callback([so] {
    Remote remote(globals().server);
    const v1::Sweep sweep = remote.cancelSweep(so->id);
    std::printf("sweep %s: cancel requested (%u/%u runs had ended)\n", so->id.c_str(), sweep.runs_done(),
                sweep.runs());
  });
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
