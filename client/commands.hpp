#pragma once
/// Sub-command registration of the `pelletdem` CLI (contract: ARCHITECTURE.md "CLI contract").
/// Each group lives in its own file. A command reports failure by throwing CommandError (or any
/// std::exception); main prints it as one line `pelletdem: error: <message>` and exits 1.
#include <CLI/CLI.hpp>
#include <stdexcept>

namespace pelletdem::client {

class CommandError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// probe impact|roll, pellets, bench (cmd_local.cpp): link the solver directly.
void addLocalCommands(CLI::App& app);
/// chute export (cmd_chute.cpp): the generated chute meshes as STL.
void addChuteCommands(CLI::App& app);
/// run --local (cmd_run_local.cpp).
void addRunLocalCommand(CLI::App& app);
/// submit, status, watch, cancel, table, calibrate, compare (cmd_remote.cpp): talk gRPC.
void addRemoteCommands(CLI::App& app);
/// calibrate (cmd_calibrate.cpp): the friction sweep over ledge-test / lifting-can runs.
void addCalibrateCommand(CLI::App& app);
/// plot: the paper's Figures 7 and 8 from the stored runs, via gnuplot (cmd_plot.cpp).
void addPlotCommand(CLI::App& app);
/// bench CASE [--threads N] [--steps N] [--json] (cmd_bench.cpp): solver throughput.
void addBenchCommand(CLI::App& app);
/// export RUN --vtk DIR (cmd_export.cpp): particle snapshots as VTK files.
void addExportCommand(CLI::App& app);
/// report --out DIR (cmd_report.cpp): the comparison as one self-contained HTML page.
void addReportCommand(CLI::App& app);

}  // namespace pelletdem::client
