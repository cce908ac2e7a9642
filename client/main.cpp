// pelletdem: the command-line client of pelletdem (see ARCHITECTURE.md, "CLI contract").
#include <cstdio>
#include <exception>

#include "client/commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"pelletdem - DEM of wood pellets: durability tests vs transfer chutes"};
  app.require_subcommand(1);
  app.set_version_flag("--version", PELLETDEM_VERSION);
  pelletdem::client::addLocalCommands(app);
  pelletdem::client::addBenchCommand(app);
  pelletdem::client::addChuteCommands(app);
  pelletdem::client::addRunLocalCommand(app);
  pelletdem::client::addRemoteCommands(app);
  pelletdem::client::addCalibrateCommand(app);
  pelletdem::client::addPlotCommand(app);
  pelletdem::client::addExportCommand(app);
  pelletdem::client::addReportCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pelletdem: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
