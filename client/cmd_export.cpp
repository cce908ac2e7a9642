// pelletdem export RUN --vtk DIR [--store DIR]: a run's particle snapshots as legacy VTK files
// for tools that do not read XDMF (ParaView reads the run's .xdmf sidecar directly).
// RUN is a run id of --store or the path of a run file (.h5). Per snapshot k:
//   DIR/particles_k.vtk  POLYDATA, one vertex per sphere: radius, compressive_force (of the
//                        sphere's pellet), pellet_id, velocity, angular_velocity, orientation
//   DIR/walls_k.vtk      POLYDATA, the wall triangles as moved, cell data wall
// and DIR/particles.pvd / walls.pvd (ParaView collections with the times).
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addExportCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "client/remote_common.hpp"
#include "server/store/results_store.hpp"

namespace pelletdem::client {

namespace {

namespace fs = std::filesystem;
namespace sc = solver::scenarios;

struct ExportOptions {
  std::string run, vtk, store = remote::defaultStore();
};

void writeParticles(const fs::path& path, const sc::ParticleSnapshot& s) {
  std::ofstream o(path);
  const std::size_t n = s.position.size();
  o.precision(10);
  o << "# vtk DataFile Version 3.0\npelletdem particles t=" << s.time << " s\nASCII\nDATASET POLYDATA\n";
  o << "POINTS " << n << " double\n";
  for (const auto& p : s.position) o << p.x() << " " << p.y() << " " << p.z() << "\n";
  o << "VERTICES " << n << " " << 2 * n << "\n";
  for (std::size_t i = 0; i < n; ++i) o << "1 " << i << "\n";
  o << "POINT_DATA " << n << "\n";
  auto scalar = [&](const char* name, const char* type, auto&& value) {
    o << "SCALARS " << name << " " << type << " 1\nLOOKUP_TABLE default\n";
    for (std::size_t i = 0; i < n; ++i) o << value(i) << "\n";
  };
  scalar("radius", "double", [&](std::size_t i) { return s.radius[i]; });
  scalar("compressive_force", "double", [&](std::size_t i) { return s.compressiveForce[i]; });
  scalar("pellet_id", "unsigned_int", [&](std::size_t i) { return s.pellet[i]; });
  auto vector = [&](const char* name, const std::vector<solver::Vec3>& v) {
    o << "VECTORS " << name << " double\n";
    for (const auto& x : v) o << x.x() << " " << x.y() << " " << x.z() << "\n";
  };
  vector("velocity", s.velocity);
  vector("angular_velocity", s.angularVelocity);
  o << "FIELD extra 1\norientation 4 " << n << " double\n";
  for (const auto& q : s.orientation) o << q[0] << " " << q[1] << " " << q[2] << " " << q[3] << "\n";
  if (!o) throw CommandError("cannot write " + path.string());
}

void writeWalls(const fs::path& path, const sc::ParticleSnapshot& s) {
  std::ofstream o(path);
  o.precision(10);
  const std::size_t nv = s.wallVertices.size(), nt = s.wallTriangles.size();
  o << "# vtk DataFile Version 3.0\npelletdem walls t=" << s.time << " s\nASCII\nDATASET POLYDATA\n";
  o << "POINTS " << nv << " double\n";
  for (const auto& p : s.wallVertices) o << p.x() << " " << p.y() << " " << p.z() << "\n";
  o << "POLYGONS " << nt << " " << 4 * nt << "\n";
  for (const auto& t : s.wallTriangles) o << "3 " << t[0] << " " << t[1] << " " << t[2] << "\n";
  o << "CELL_DATA " << nt << "\nSCALARS wall unsigned_int 1\nLOOKUP_TABLE default\n";
  for (auto w : s.wallOfTriangle) o << w << "\n";
  if (!o) throw CommandError("cannot write " + path.string());
}

void writePvd(const fs::path& path, const char* prefix, const std::vector<sc::ParticleSnapshot>& snaps) {
  std::ofstream o(path);
  o << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n";
  for (std::size_t k = 0; k < snaps.size(); ++k)
    o << "    <DataSet timestep=\"" << snaps[k].time << "\" file=\"" << prefix << "_" << server::snapshotName(k) << ".vtk\"/>\n";
  o << "  </Collection>\n</VTKFile>\n";
}

void runExport(const ExportOptions& o) {
  std::vector<sc::ParticleSnapshot> snaps;
  try {
    if (o.run.size() > 3 && o.run.substr(o.run.size() - 3) == ".h5") {
      if (!fs::is_regular_file(o.run)) throw CommandError("no run file " + o.run);
      snaps = server::readSnapshotsFile(o.run);
    } else {
      if (!server::ResultsStore::validRunId(o.run))
        throw CommandError("RUN must be a run id ([A-Za-z0-9_-], 1-64 characters) or a .h5 file, got '" + o.run + "'");
      // the file itself, read-only: a ResultsStore object would clean the folder's temporary
      // files, which a live server may be writing
      const fs::path file = fs::path(o.store) / "runs" / (o.run + ".h5");
      if (!fs::is_regular_file(file)) throw server::RunNotFound(o.run);
      snaps = server::readSnapshotsFile(file);
    }
  } catch (const server::RunNotFound&) {
    throw CommandError("run " + o.run + " is not in the store " + o.store);
  } catch (const server::StoreError& e) {
    throw CommandError(e.what());
  }
  if (snaps.empty())
    throw CommandError("run " + o.run + " has no snapshots (submit it with --snapshot-interval S or scenario "
                       "snapshotInterval)");
  fs::create_directories(o.vtk);
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    writeParticles(fs::path(o.vtk) / ("particles_" + server::snapshotName(k) + ".vtk"), snaps[k]);
    writeWalls(fs::path(o.vtk) / ("walls_" + server::snapshotName(k) + ".vtk"), snaps[k]);
  }
  writePvd(fs::path(o.vtk) / "particles.pvd", "particles", snaps);
  writePvd(fs::path(o.vtk) / "walls.pvd", "walls", snaps);
  std::printf("%zu snapshots (t %.4g - %.4g s, %zu spheres in the first) written to %s\n", snaps.size(),
              snaps.front().time, snaps.back().time, snaps.front().position.size(), o.vtk.c_str());
}

}  // namespace

void addExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  auto* c = app.add_subcommand("export", "a run's particle snapshots as VTK files (particles and walls per snapshot, "
                                         ".pvd collections); ParaView also opens the run's .xdmf directly");
  c->add_option("run", o->run, "run id in --store, or a run file (.h5)")->required();
  c->add_option("--vtk", o->vtk, "output folder")->required();
  c->add_option("--store", o->store, "the store holding RUN")->capture_default_str();
  c->callback([o] { runExport(*o); });
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
