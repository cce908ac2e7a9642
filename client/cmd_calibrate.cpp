// `pelletdem calibrate` (ARCHITECTURE.md "CLI contract"): the paper's friction calibration
// (section 3.1) as a client-side sweep over ordinary stored runs. For every (mu_s, mu_r) of the
// grid one ledge-test and one lifting-can run are submitted (the server queues them and runs as
// many at once as it has workers); their angles of repose are ranked by the solver's
// rankCalibration against the experimental intervals. Without --server an embedded pelletdemd
// is started, as for `compare`.
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addCalibrateCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <spdlog/fmt/fmt.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <memory>
#include <optional>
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
  int maxPoints = 200, workers = 0, replicates = 1;
  bool json = false, noReuse = false;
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
  std::size_t point = 0;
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

std::string optInt(const std::optional<int>& v) { return v ? std::to_string(*v) : "-"; }
std::string angleText(double a) { return std::isfinite(a) ? fmt::format("{:.1f}", a) : "-"; }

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

  std::vector<sc::CalibrationPoint> points;
  for (double s : muS)
    for (double r : muR) {
      sc::CalibrationPoint p;
      p.muS = s;
      p.muR = r;
      points.push_back(p);
    }

  ProgressLine line;
  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = globals().server;
  if (globals().serverOption->count() == 0) {
    const int hw = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    const int workers =
        o.workers > 0 ? o.workers : std::min<int>(hw, static_cast<int>(2 * nPoints * static_cast<std::size_t>(o.replicates)));
    embedded = std::make_unique<EmbeddedServer>(findDaemon(), o.store, workers);
    address = embedded->address();
    line.message(fmt::format("calibrate: embedded pelletdemd on {} ({} workers), store {}", address,
                             workers, o.store));
  }
  Remote remote(address, embedded != nullptr);

  // a ledge test and a lifting can per point; submitted as the server's queue takes them (the
  // default grid's 84 runs exceed its default 64 queued runs)
  std::vector<SubRun> subs;
  std::vector<v1::Scenario> scenarios;
  std::string ledgeNote, liftNote;
  for (std::size_t i = 0; i < points.size(); ++i)
    for (int rep = 0; rep < o.replicates; ++rep)
      for (const bool ledge : {true, false}) {
        v1::Scenario s = ledge ? ledgeBase : liftBase;
        s.set_name(fmt::format("calibrate-{}-mus{:.4g}-mur{:.4g}-{}{}", ledge ? "ledge" : "lifting-can",
                               points[i].muS, points[i].muR, o.fidelity,
                               o.replicates > 1 ? fmt::format("-seed{}", rep) : std::string()));
        s.set_fidelity(o.fidelity);
        // replicate k: the base's seed + k (replicate 0 is the single run of --replicates 1)
        if (rep > 0)
          s.set_seed((s.has_seed() ? s.seed() : sc::defaultScenario(sc::ScenarioKind::LedgeTest).seed) +
                     static_cast<std::uint64_t>(rep));
        (ledge ? ledgeNote : liftNote) = api::fidelityNote(s);
        api::applyInteractionOverrides(s, points[i].muS, points[i].muR, std::nullopt);
        SubRun sub;
        sub.point = i;
        sub.replicate = rep;
        sub.ledge = ledge;
        subs.push_back(std::move(sub));
        scenarios.push_back(std::move(s));
      }
  // Reuse: a sub-run whose complete scenario (every default filled in, hence the same fidelity,
  // seed, frictions and base file) already SUCCEEDED on this server with this solver version is
  // not run again - the solver is deterministic, so it would give the same angle. An interrupted
  // sweep thus goes on where it stopped when started again on the same store.
  std::size_t reused = 0;
  if (!o.noReuse) {
    std::map<std::string, std::vector<std::string>> byName;  // scenario name -> SUCCEEDED runs
    for (const auto& r : remote.list())
      if (r.state() == v1::RUN_STATE_SUCCEEDED && r.solver_version() == PELLETDEM_VERSION &&
          r.scenario().name().rfind("calibrate-", 0) == 0)
        byName[r.scenario().name()].push_back(r.run_id());
    for (std::size_t k = 0; k < subs.size(); ++k) {
      const auto it = byName.find(scenarios[k].name());
      if (it == byName.end()) continue;
      std::string want;
      try {
        want = api::prepareScenario(scenarios[k]).json;
      } catch (const api::ValidationError&) {
        continue;  // the submit will say what is wrong
      }
      for (const auto& id : it->second) {
        const v1::Run full = remote.get(id);
        if (api::scenarioToJson(full.scenario()) != want) continue;
        subs[k].id = id;
        subs[k].run = full;
        subs[k].reused = true;
        ++reused;
        break;
      }
    }
  }
  std::size_t submitted = 0;
  auto submitMore = [&] {
    try {
      for (; submitted < subs.size(); ++submitted) {
        if (subs[submitted].reused) continue;
        auto run = remote.trySubmit(scenarios[submitted]);
        if (!run) break;  // queue full: the rest later
        subs[submitted].id = run->run_id();
        subs[submitted].run = *run;
      }
    } catch (const CommandError&) {
      for (std::size_t k = 0; k < submitted; ++k) try {
          remote.cancel(subs[k].id);
        } catch (const CommandError&) {
        }
      throw;
    }
  };
  submitMore();
  if (submitted == 0 && reused < subs.size())
    throw CommandError("the server's queue is full: no calibration run could be submitted");
  if (reused > 0)
    line.message(fmt::format("calibrate: {} of {} sub-runs reused from the store (SUCCEEDED, same complete scenario "
                             "and solver version; --no-reuse runs them again)",
                             reused, subs.size()));
  if (!ledgeNote.empty()) line.message("calibrate: ledge test " + ledgeNote);
  if (!liftNote.empty()) line.message("calibrate: lifting can " + liftNote);
  line.message(fmt::format("calibrate: {} point{} ({} mu_s x {} mu_r){}, {} runs ({} submitted, the rest as the "
                           "queue frees)",
                           nPoints, nPoints == 1 ? "" : "s", muS.size(), muR.size(),
                           o.replicates > 1 ? fmt::format(" x {} seeds", o.replicates) : std::string(), subs.size(),
                           std::count_if(subs.begin(), subs.end(), [](const SubRun& x) { return !x.reused && !x.id.empty(); })));

  // watch until every sub-run has ended
  const auto t0 = std::chrono::steady_clock::now();
  std::size_t done = 0;
  std::vector<std::string> failures;
  while (done < subs.size()) {
    double progress = 0;
    if (submitted < subs.size()) submitMore();
    for (auto& sub : subs) {
      if (sub.id.empty()) continue;  // not yet submitted
      if (!sub.done) {
        sub.run = remote.get(sub.id);
        if (terminal(sub.run.state())) {
          sub.done = true;
          ++done;
          const auto& p = points[sub.point];
          const double a = angleOf(sub.run);
          std::string what;
          if (sub.run.state() != v1::RUN_STATE_SUCCEEDED) {
            what = stateName(sub.run.state()) + (sub.run.error().empty() ? "" : ": " + oneLine(sub.run.error()));
            failures.push_back(fmt::format("{} mu_s={:.2f} mu_r={:.2f} {} (run {})",
                                           sub.ledge ? "ledge" : "lifting-can", p.muS, p.muR, what, sub.id));
          } else {
            what = std::isfinite(a) ? fmt::format("{:.1f} deg", a) : "no angle fit";
            if (sub.reused) what += ", reused";
          }
          line.message(fmt::format("[{}/{}] {} mu_s={:.2f} mu_r={:.2f}{} -> {} (run {})", done, subs.size(),
                                   sub.ledge ? "ledge" : "lifting-can", p.muS, p.muR,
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

  // rank
  // a point's angle per test: the mean over its replicates (all must have an angle), with the
  // sample standard deviation when there are several
  // every replicate's run id per point and test, replicate 0 first (subs are in that order)
  std::vector<std::array<std::vector<std::string>, 2>> allIds(points.size());
  std::vector<std::array<std::vector<double>, 2>> angles(points.size());
  for (const auto& sub : subs) {
    const int t = sub.ledge ? 0 : 1;
    angles[sub.point][t].push_back(angleOf(sub.run));
    allIds[sub.point][t].push_back(sub.id);
  }
  std::vector<std::array<double, 2>> spread(points.size(), {std::nan(""), std::nan("")});
  for (std::size_t i = 0; i < points.size(); ++i)
    for (int t = 0; t < 2; ++t) {
      const auto& v = angles[i][t];
      double m = 0;
      bool ok = !v.empty();
      for (double a : v) {
        ok = ok && std::isfinite(a);
        m += a;
      }
      m /= static_cast<double>(std::max<std::size_t>(1, v.size()));
      if (ok && v.size() > 1) {
        double s2 = 0;
        for (double a : v) s2 += (a - m) * (a - m);
        spread[i][t] = std::sqrt(s2 / static_cast<double>(v.size() - 1));
      }
      (t == 0 ? points[i].ledgeAngleDeg : points[i].liftingCanAngleDeg) = ok ? m : std::nan("");
      (t == 0 ? points[i].ledgeValid : points[i].liftingCanValid) = ok;
    }
  const auto best = sc::rankCalibration(points, ledgeIv, liftIv);
  std::vector<std::size_t> order(points.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    const auto& pa = points[a];
    const auto& pb = points[b];
    if (pa.withinBoth != pb.withinBoth) return pa.withinBoth;
    return pa.withinBoth && *pa.rankSum < *pb.rankSum;
  });

  auto pointJson = [&](std::size_t i) {
    const auto& p = points[i];
    return jsonObject({{"mu_s", jsonNumber(p.muS)},
                       {"mu_r", jsonNumber(p.muR)},
                       {"ledge_angle_deg", jsonNumber(p.ledgeValid ? p.ledgeAngleDeg : std::nan(""))},
                       {"lifting_can_angle_deg",
                        jsonNumber(p.liftingCanValid ? p.liftingCanAngleDeg : std::nan(""))},
                       {"within_both", jsonBool(p.withinBoth)},
                       {"rank_sum", p.rankSum ? jsonNumber(*p.rankSum) : jsonNull()},
                       {"run_ids", jsonObject({{"ledge", jsonString(allIds[i][0].front())},
                                               {"lifting_can", jsonString(allIds[i][1].front())}})},
                       {"replicates", jsonNumber(o.replicates)},
                       {"ledge_angle_sd_deg", o.replicates > 1 ? jsonNumber(spread[i][0]) : jsonNull()},
                       {"lifting_can_angle_sd_deg", o.replicates > 1 ? jsonNumber(spread[i][1]) : jsonNull()},
                       {"replicate_run_ids", jsonObject({{"ledge", idList(allIds[i][0])},
                                                         {"lifting_can", idList(allIds[i][1])}})}});
  };
  const std::string intervals =
      fmt::format("ledge {:.1f}-{:.1f} deg (mean {:.1f}), lifting can {:.1f}-{:.1f} deg (mean {:.1f})",
                  ledgeIv.low, ledgeIv.high, ledgeIv.mean, liftIv.low, liftIv.high, liftIv.mean);
  if (format == "json") {
    std::vector<JsonValue> list;
    for (std::size_t i : order) list.push_back(pointJson(i));
    std::printf("%s\n", jsonText(jsonObject({{"points", jsonList(std::move(list))},
                                             {"best", best ? pointJson(*best) : jsonNull()}}))
                            .c_str());
  } else {
    std::vector<std::string> head = {"rank", "mu_s",    "mu_r",     "ledge_deg", "ledge_rank",
                                     "lifting_can_deg", "lifting_can_rank", "rank_sum", "within_both"};
    if (o.replicates > 1) {  // the replicates' spread beside each mean
      head.insert(head.begin() + 4, "ledge_sd");
      head.insert(head.begin() + 7, "lifting_can_sd");
    }
    std::vector<std::vector<std::string>> rows;
    for (std::size_t k = 0; k < order.size(); ++k) {
      const auto& p = points[order[k]];
      rows.push_back({p.withinBoth ? std::to_string(k + 1) : "-", fmt::format("{:.3g}", p.muS),
                      fmt::format("{:.3g}", p.muR), angleText(p.ledgeValid ? p.ledgeAngleDeg : std::nan("")),
                      optInt(p.ledgeRank),
                      angleText(p.liftingCanValid ? p.liftingCanAngleDeg : std::nan("")),
                      optInt(p.liftingCanRank), optInt(p.rankSum), p.withinBoth ? "yes" : "no"});
      if (o.replicates > 1) {
        auto& r = rows.back();
        r.insert(r.begin() + 4, angleText(spread[order[k]][0]));
        r.insert(r.begin() + 7, angleText(spread[order[k]][1]));
      }
    }
    if (format == "csv") {
      auto csvRow = [](const std::vector<std::string>& r) {
        std::string s;
        for (std::size_t c = 0; c < r.size(); ++c) s += (c ? "," : "") + (r[c] == "-" ? std::string() : r[c]);
        return s + "\n";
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
        std::string s = md ? "|" : "";
        for (std::size_t c = 0; c < r.size(); ++c)
          s += md ? fmt::format(" {:<{}} |", r[c], w[c]) : fmt::format("{}{:>{}}", c ? "  " : "", r[c], w[c]);
        return s + "\n";
      };
      std::printf("Calibration (paper 3.1): %s%s\n\n", intervals.c_str(),
                  o.replicates > 1 ? fmt::format("; angles: mean (sd) of {} seeds per point", o.replicates).c_str() : "");
      std::printf("%s", row(head).c_str());
      if (md) {
        std::string s = "|";
        for (std::size_t c = 0; c < head.size(); ++c) s += std::string(w[c] + 2, '-') + "|";
        std::printf("%s\n", s.c_str());
      }
      for (const auto& r : rows) std::printf("%s", row(r).c_str());
      std::printf("\n");
      if (best) {
        const auto& p = points[*best];
        std::printf("best: mu_s = %.3g, mu_r = %.3g (rank sum %d; ledge %.1f deg, lifting can %.1f deg)\n",
                    p.muS, p.muR, *p.rankSum, p.ledgeAngleDeg, p.liftingCanAngleDeg);
        std::printf("use it: pelletdem submit ... --friction-from %s (or \"frictionFrom\": \"%s\" in a scenario)\n",
                    allIds[*best][0].front().c_str(), allIds[*best][0].front().c_str());
      } else {
        std::printf("best: none - no point lies inside both intervals (%s)\n", intervals.c_str());
      }
    }
  }
  std::fflush(stdout);
  if (!best && format != "text" && format != "md")
    std::fprintf(stderr, "calibrate: no point lies inside both intervals (%s)\n", intervals.c_str());
  if (!failures.empty()) {
    std::fprintf(stderr, "calibrate: %zu of %zu sub-runs did not succeed (their points are invalid):\n",
                 failures.size(), subs.size());
    for (const auto& f : failures) std::fprintf(stderr, "  %s\n", f.c_str());
  }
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
  c->callback([o] { runCalibrate(*o); });
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
