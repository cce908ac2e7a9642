// `pelletdem plot`: the paper's Figure 7 (mean compressive force with its 95 % CI per pellet
// model in the tumbling can) and Figure 8 (mean compressive force against time per transfer
// chute) from the stored runs, drawn by gnuplot (Debian's gnuplot-nox) as PNG and SVG. The rows
// are those of the comparison table (latest SUCCEEDED run of each row, or the runs named); the
// data files and the gnuplot script are kept beside the figures so a user can restyle them.
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addPlotCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <spdlog/fmt/fmt.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>

#include "client/remote_common.hpp"

namespace pelletdem::client {

namespace {

namespace fs = std::filesystem;
using namespace remote;

struct PlotOptions {
  std::vector<std::string> runIds;
  std::string out = ".";
  std::string store = defaultStore();
  std::string gnuplot = "gnuplot";
};

// rows in the paper's order (kCompareModels, kCompareChutes); others (e.g. custom chutes) last

std::size_t rank(const std::vector<std::string>& order, const std::string& s) {
  return static_cast<std::size_t>(std::find(order.begin(), order.end(), s) - order.begin());
}

// Runs `gnuplot script` in `dir` (posix_spawnp: no shell, safe in this threaded process); its
// stderr goes to this process's stdout (its messages are the user's to read). Throws
// CommandError with one line when the executable cannot be run or fails.
void runGnuplot(const std::string& gnuplot, const fs::path& dir, const std::string& script) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addchdir_np(&actions, dir.c_str());
  const char* argv[] = {gnuplot.c_str(), script.c_str(), nullptr};
  pid_t pid = 0;
  const int err = ::posix_spawnp(&pid, argv[0], &actions, nullptr, const_cast<char* const*>(argv), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (err == ENOENT || err == EACCES)
    throw CommandError("--gnuplot " + gnuplot + " not found: install gnuplot-nox (deploy/install-deps.sh)");
  if (err != 0) throw CommandError("cannot start --gnuplot " + gnuplot + ": " + std::strerror(err));
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 127)  // (an exec failure reported by the child)
    throw CommandError("--gnuplot " + gnuplot + " not found: install gnuplot-nox (deploy/install-deps.sh)");
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw CommandError("gnuplot failed on " + (dir / script).string());
}

std::string gnuplotString(std::string s) {  // a double-quoted gnuplot string
  std::string out;
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return "\"" + out + "\"";
}

void runPlot(const PlotOptions& o) {
  std::unique_ptr<EmbeddedServer> embedded;
  std::string address = globals().server;
  if (globals().serverOption->count() == 0) {
    embedded = std::make_unique<EmbeddedServer>(findDaemon(), o.store, 1);
    address = embedded->address();
  }
  Remote remote(address, embedded != nullptr);
  const v1::GetComparisonTableResponse table = remote.table(o.runIds);
  std::vector<v1::ComparisonRow> cans, chutes;
  const v1::ComparisonRow* reference = nullptr;
  for (const auto& r : table.rows()) {
    if (r.run_id() == table.reference_run_id()) reference = &r;
    if (r.state() != v1::RUN_STATE_SUCCEEDED) continue;
    if (r.scenario() == "tumbling_can") cans.push_back(r);
    if (r.scenario() == "chute") chutes.push_back(r);
  }
  if (cans.empty() && chutes.empty())
    throw CommandError("no SUCCEEDED tumbling-can or chute runs to plot (run `pelletdem compare` first)");
  std::stable_sort(cans.begin(), cans.end(), [](const auto& a, const auto& b) {
    return rank(kCompareModels, a.pellet_model()) < rank(kCompareModels, b.pellet_model());
  });
  std::stable_sort(chutes.begin(), chutes.end(), [](const auto& a, const auto& b) {
    return rank(kCompareChutes, a.chute_type()) < rank(kCompareChutes, b.chute_type());
  });

  const fs::path dir(o.out);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw CommandError("--out " + o.out + ": " + ec.message());
  std::vector<std::string> written;
  std::string script = "# written by pelletdem plot; from this folder: gnuplot plots.gp\nset encoding utf8\n";
  // two terminals, the same plots
  const std::vector<std::pair<std::string, std::string>> terms = {
      {"png", "set terminal pngcairo size 1000,640 enhanced font 'Sans,11'"},
      {"svg", "set terminal svg size 1000,640 enhanced font 'Sans,11'"}};

  if (!cans.empty()) {
    std::ofstream dat(dir / "figure7.dat");
    dat << "# index label domain_mean_normal_force_N ci95_low_N ci95_high_N region_mean_normal_force_N run_id\n";
    for (std::size_t i = 0; i < cans.size(); ++i) {
      const auto& r = cans[i];
      const bool duplicate = std::count_if(cans.begin(), cans.end(), [&](const auto& c) {
                               return c.pellet_model() == r.pellet_model();
                             }) > 1;
      std::string label = r.pellet_model();
      if (duplicate) label += " (" + r.parameters() + ")";
      std::replace(label.begin(), label.end(), '_', ' ');
      dat << fmt::format("{} {} {:.9g} {:.9g} {:.9g} {:.9g} {}\n", i, gnuplotString(label), r.domain_mean_normal_force(),
                         r.domain_normal_ci95_low(), r.domain_normal_ci95_high(), r.mean_normal_force(), r.run_id());
    }
    for (const auto& [ext, term] : terms) {
      script += term + "\nset output " + gnuplotString("figure7." + ext) + "\n";
      script +=
          "set title 'Tumbling can: mean compressive force per pellet, every pellet (95 % CI)'\n"
          "set ylabel 'mean compressive force [N]'\nset yrange [0:*]\nset xrange [-0.6:" +
          std::to_string(cans.size()) + "-0.4]\n"
          "set style fill solid 0.5 border -1\nset boxwidth 0.6\nset grid ytics\nunset key\n"
          "set xtics rotate by -25\n"
          "plot " + gnuplotString("figure7.dat") +
          " using 1:3:xtic(2) with boxes lc rgb '#4477aa', '' using 1:3:4:5 with yerrorbars lc rgb 'black' pt 0 lw 1.5\n"
          "unset xtics\nset xtics\nunset output\nreset\n";
      written.push_back((dir / ("figure7." + ext)).string());
    }
  }
  if (!chutes.empty()) {
    std::string plot;
    for (std::size_t i = 0; i < chutes.size(); ++i) {
      const auto& r = chutes[i];
      const std::string file = "figure8_" + r.chute_type() + "_" + std::to_string(i) + ".dat";
      std::ofstream dat(dir / file);
      dat << "# time_s domain_mean_normal_force_N domain_mean_tangential_force_N domain_particles "
             "region_mean_normal_force_N  run " << r.run_id() << "\n";
      for (const auto& s : remote.series(r.run_id()))
        dat << fmt::format("{:.6g} {:.9g} {:.9g} {} {:.9g}\n", s.time(), s.domain_mean_normal_force(),
                           s.domain_mean_tangential_force(), s.domain_particles(), s.mean_normal_force());
      std::string title = r.chute_type();
      std::replace(title.begin(), title.end(), '_', ' ');
      plot += (plot.empty() ? "" : ", ") + gnuplotString(file) + " using 1:2 with lines lw 1.5 title " +
              gnuplotString(title);
    }
    if (reference)
      plot += fmt::format(", {:.9g} with lines dt 2 lc rgb 'black' title {}", reference->domain_mean_normal_force(),
                          gnuplotString("tumbling can (" + reference->pellet_model() + ")"));
    for (const auto& [ext, term] : terms) {
      script += term + "\nset output " + gnuplotString("figure8." + ext) + "\n";
      script +=
          "set title 'Transfer chutes: mean compressive force per pellet, every pellet in the simulation'\n"
          "set xlabel 'time [s]'\nset ylabel 'mean compressive force [N]'\nset yrange [0:*]\n"
          "set grid\nset key top left\nplot " + plot + "\nunset output\nreset\n";
      written.push_back((dir / ("figure8." + ext)).string());
    }
  }
  const fs::path scriptPath = dir / "plots.gp";
  std::ofstream(scriptPath) << script;
  // gnuplot runs in the figures' folder, without a shell: the script names its files relative
  // to it (so `gnuplot plots.gp` there redraws them), and any path works, spaces included
  runGnuplot(o.gnuplot, dir, "plots.gp");
  for (const auto& w : written)
    if (!fs::exists(w)) throw CommandError("gnuplot did not write " + w);
  if (cans.empty()) std::printf("no tumbling-can runs: figure 7 not drawn\n");
  if (chutes.empty()) std::printf("no chute runs: figure 8 not drawn\n");
  for (const auto& w : written) std::printf("%s\n", w.c_str());
}

}  // namespace

void addPlotCommand(CLI::App& app) {
  auto o = std::make_shared<PlotOptions>();
  auto* c = app.add_subcommand("plot",
                               "the paper's Figure 7 (can: mean compressive force with 95 % CI per pellet "
                               "model) and Figure 8 (chutes: mean compressive force vs time) as PNG and "
                               "SVG, via gnuplot (embedded server on --store unless --server)");
  c->fallthrough();
  c->add_option("run_ids", o->runIds, "runs to plot (none: the latest SUCCEEDED run of each table row)");
  c->add_option("--out", o->out, "folder for figure7/figure8 .png/.svg, their data and plots.gp")->capture_default_str();
  c->add_option("--store", o->store, "store of the embedded server")->capture_default_str();
  c->add_option("--gnuplot", o->gnuplot, "gnuplot executable")->capture_default_str();
  c->callback([o] { runPlot(*o); });
}

}  // namespace pelletdem::client

#endif
