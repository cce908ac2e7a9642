// pelletdem chute export|figure: the generated chute geometries as STL, and each layout against
// its stream as an SVG side view (solver/scenarios/chutes, chute_layout).
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>

#include "client/commands.hpp"
#include "client/output.hpp"
#include "solver/walls/mesh.hpp"
#include "solver/scenarios/chutes.hpp"

namespace pelletdem::client {

void addChuteCommands(CLI::App& app) {
  auto* chute = app.add_subcommand("chute", "transfer-chute geometry");
  chute->require_subcommand(1);
  auto* exp = chute->add_subcommand("export", "write a chute's generated mesh as STL");
  struct Opts {
    std::string type = "rockbox", out;
    double drop = -1, width = 1.2;
    bool all = false;
  };
  auto opts = std::make_shared<Opts>();
  exp->add_option("--type", opts->type, "rockbox|sloped|hood|hood_spoon|tralix");
  exp->add_option("--out", opts->out, "STL file (default: stdout)");
  exp->add_option("--drop-height", opts->drop, "m between the belts (default 4.7; 11.2 for tralix)");
  exp->add_option("--belt-width", opts->width, "m (default 1.2)");
  exp->add_flag("--with-belts", opts->all, "include belts, head pulley and side walls");
  auto* fig = chute->add_subcommand("figure", "draw a chute's layout against its stream (SVG side view)");
  struct FigOpts {
    std::string type = "rockbox", out;
    double drop = -1, width = 1.2, rate = 1044, speed = 4;
    bool json = false;
  };
  auto f = std::make_shared<FigOpts>();
  fig->add_option("--type", f->type, "rockbox|sloped|hood|hood_spoon|tralix");
  fig->add_option("--out", f->out, "SVG file (default: stdout)");
  fig->add_option("--drop-height", f->drop, "m between the belts (default 4.7; 11.2 for tralix)");
  fig->add_option("--belt-width", f->width, "m (default 1.2)");
  fig->add_option("--mass-flow-rate", f->rate, "t/h over the belt width (default 1044)");
  fig->add_option("--belt-speed", f->speed, "m/s (default 4)");
  fig->add_flag("--json", f->json, "print the layout's dimensions as JSON instead of the figure");
  fig->callback([f] {
    solver::scenarios::ChuteSpec spec;
    spec.type = solver::scenarios::chuteTypeFromName(f->type);
    if (spec.type == solver::scenarios::ChuteType::Custom) throw CommandError("--type custom has no generated layout");
    spec.dropHeight = f->drop > 0 ? f->drop : (spec.type == solver::scenarios::ChuteType::Tralix ? 11.2 : 4.7);
    if (!(f->width >= 0.05 && f->width <= 3)) throw CommandError("--belt-width must be in [0.05, 3] m");
    if (!(f->rate > 0 && f->rate <= 20000)) throw CommandError("--mass-flow-rate must be in (0, 20000] t/h");
    if (!(f->speed > 0 && f->speed <= 20)) throw CommandError("--belt-speed must be in (0, 20] m/s");
    spec.beltWidth = f->width;
    spec.massFlowRate = f->rate;
    spec.beltSpeed = f->speed;
    const auto layout = solver::scenarios::chuteLayout(spec);
    spec.receivingLength = std::max(spec.receivingLength, layout.minReceivingLength);
    if (f->json) {
      std::vector<JsonValue> dims;
      for (const auto& d : layout.dimensions)
        dims.push_back(jsonObject({{"name", jsonString(d.name)}, {"value", jsonNumber(d.value)},
                                   {"units", jsonString(d.units)}, {"reason", jsonString(d.reason)}}));
      std::cout << jsonText(jsonObject({{"type", jsonString(f->type)},
                                        {"arrival_x", jsonNumber(layout.arrivalX)},
                                        {"landing_end", jsonNumber(layout.landingEnd)},
                                        {"min_receiving_length", jsonNumber(layout.minReceivingLength)},
                                        {"dimensions", jsonList(std::move(dims))}}))
                << "\n";
      return;
    }
    const std::string svg = solver::scenarios::chuteFigureSvg(spec, layout);
    if (f->out.empty()) {
      std::cout << svg;
    } else {
      std::ofstream o(f->out);
      o << svg;
      if (!o) throw CommandError("cannot write " + f->out);
      std::printf("wrote %s\n", f->out.c_str());
    }
  });
  exp->callback([opts] {
    solver::scenarios::ChuteSpec spec;
    spec.type = solver::scenarios::chuteTypeFromName(opts->type);
    if (spec.type == solver::scenarios::ChuteType::Custom)
      throw CommandError("--type custom has no generated geometry");
    if (opts->drop > 0) spec.dropHeight = opts->drop;
    else if (spec.type == solver::scenarios::ChuteType::Tralix) spec.dropHeight = 11.2;
    if (!(opts->width >= 0.05 && opts->width <= 3)) throw CommandError("--belt-width must be in [0.05, 3] m");
    solver::TriangleMesh mesh;
    if (opts->all) {
      for (const auto& p : solver::scenarios::transferParts(spec)) mesh.append(p.mesh);
    } else {
      mesh = solver::scenarios::chuteMesh(spec);
    }
    if (opts->out.empty()) {
      solver::writeStl(mesh, std::cout, opts->type);
    } else {
      solver::writeStl(mesh, opts->out, opts->type);
      std::printf("wrote %s: %zu triangles\n", opts->out.c_str(), mesh.triangles.size());
    }
  });
}

}  // namespace pelletdem::client
