// `pelletdem report --out DIR`: the comparison as one static, self-contained HTML page
// (DIR/index.html; client/report_html.hpp): the table with every statistic, Figures 7 and 8,
// each run's force series, the calibration ranking where the store holds ledge-test and
// lifting-can runs, and every run's parameters and solver version. Reads the server (or an
// embedded one on --store); needs nothing to view.
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addReportCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <array>
#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

#include "client/remote_common.hpp"
#include "client/report_html.hpp"

namespace pelletdem::client {

namespace {

namespace fs = std::filesystem;
namespace sc = solver::scenarios;
using namespace remote;

struct ReportOptions {
  std::vector<std::string> runIds;
  std::string out;
  std::string store = defaultStore();
  std::string title;
};

// mu_s and mu_r from a row's parameter text ("mu_s=0.4 mu_r=0.04 ..."); NaN when absent
std::pair<double, double> frictionOf(const std::string& parameters) {
  double muS = std::nan(""), muR = std::nan("");
  std::istringstream in(parameters);
  std::string token;
  while (in >> token) {
    if (token.rfind("mu_s=", 0) == 0) muS = std::strtod(token.c_str() + 5, nullptr);
    if (token.rfind("mu_r=", 0) == 0) muR = std::strtod(token.c_str() + 5, nullptr);
  }
  return {muS, muR};
}

// The calibration tests' rows as ranked points: per (mu_s, mu_r) the mean angle of each test.
std::optional<report::Calibration> calibrationOf(const std::vector<report::ReportRun>& runs) {
  std::map<std::pair<double, double>, std::array<std::vector<double>, 2>> angles;
  for (const auto& r : runs) {
    const bool ledge = r.row.scenario() == "ledge_test", lift = r.row.scenario() == "lifting_can";
    if (!(ledge || lift) || r.row.state() != v1::RUN_STATE_SUCCEEDED) continue;
    const auto [muS, muR] = frictionOf(r.row.parameters());
    const auto it = r.row.summary().find("angle_of_repose_deg");
    if (!std::isfinite(muS) || !std::isfinite(muR) || it == r.row.summary().end()) continue;
    angles[{muS, muR}][ledge ? 0 : 1].push_back(it->second);
  }
  if (angles.empty()) return std::nullopt;
  report::Calibration c;
  c.ledge = sc::kLedgeExperiment;
  c.liftingCan = sc::kLiftingCanExperiment;
  for (const auto& [key, a] : angles) {
    sc::CalibrationPoint p;
    p.muS = key.first;
    p.muR = key.second;
    auto mean = [](const std::vector<double>& v) {
      double m = 0;
      for (double x : v) m += x;
      return v.empty() ? std::nan("") : m / static_cast<double>(v.size());
    };
    p.ledgeAngleDeg = mean(a[0]);
    p.liftingCanAngleDeg = mean(a[1]);
    p.ledgeValid = std::isfinite(p.ledgeAngleDeg);
    p.liftingCanValid = std::isfinite(p.liftingCanAngleDeg);
    c.points.push_back(p);
  }
  sc::rankCalibration(c.points, c.ledge, c.liftingCan);
  return c;
}

std::string utcNow() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

void runReport(const ReportOptions& o) {
  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = globals().server;
  report::ReportData d;
  if (globals().serverOption->count() == 0) {
    embedded = std::make_unique<EmbeddedServer>(findDaemon(), o.store, 1);
    address = embedded->address();
    d.source = "store " + fs::absolute(o.store).string();
  } else {
    d.source = "server " + address;
  }
  Remote remote(address, embedded != nullptr);
  const v1::GetComparisonTableResponse table = remote.table(o.runIds);
  if (table.rows().empty())
    throw CommandError("no runs to report (run `pelletdem compare` first, or name runs)");
  d.referenceRunId = table.reference_run_id();
  d.generatedAt = utcNow();
  d.clientVersion = PELLETDEM_VERSION;
  if (!o.title.empty()) d.title = o.title;
  for (const auto& row : table.rows()) {
    report::ReportRun r;
    r.row = row;
    r.run = remote.get(row.run_id());
    if (row.state() == v1::RUN_STATE_SUCCEEDED && (row.scenario() == "tumbling_can" || row.scenario() == "chute"))
      r.series = remote.series(row.run_id());
    d.runs.push_back(std::move(r));
  }
  d.calibration = calibrationOf(d.runs);

  const fs::path dir(o.out);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw CommandError("--out " + o.out + ": " + ec.message());
  // written under a temporary name and renamed: a reader never sees half a page
  const fs::path page = dir / "index.html", tmp = dir / ".index.html.tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    f << report::renderReport(d);
    if (!f.flush()) throw CommandError("cannot write " + tmp.string());
  }
  fs::rename(tmp, page, ec);
  if (ec) throw CommandError("cannot write " + page.string() + ": " + ec.message());
  std::printf("%s (%zu run%s)\n", page.string().c_str(), d.runs.size(), d.runs.size() == 1 ? "" : "s");
}

}  // namespace

void addReportCommand(CLI::App& app) {
  auto o = std::make_shared<ReportOptions>();
  auto* c = app.add_subcommand("report",
                               "the comparison as one self-contained HTML page (DIR/index.html): the table, "
                               "Figures 7 and 8, each run's force series, the calibration ranking, the "
                               "parameters (embedded server on --store unless --server)");
  c->fallthrough();
  c->add_option("run_ids", o->runIds, "runs to report (none: the latest SUCCEEDED run of each table row)");
  c->add_option("--out", o->out, "folder for index.html")->required();
  c->add_option("--store", o->store, "store of the embedded server")->capture_default_str();
  c->add_option("--title", o->title, "the page's title");
  c->callback([o] { runReport(*o); });
}

}  // namespace pelletdem::client

#endif
