// pelletdem export RUN --vtk DIR [--store DIR]: a run's particle snapshots as VTK XML PolyData
// (.vtp, which ParaView's .pvd reader takes; it reads no legacy .vtk files there) with .pvd time
// collections. RUN is a run id of --store or the path of a run file (.h5). Per snapshot k:
//   DIR/particles_k.vtp  one vertex per sphere: radius, compressive_force (of the sphere's
//                        pellet), pellet_id, velocity, angular_velocity, orientation
//   DIR/walls_k.vtp      the wall triangles as moved, cell data wall
//   DIR/contacts_k.vtp   the force network: a line per contact between its two ends, cell data
//                        normal_force, tangential_force, spheres, wall
// and DIR/particles.pvd, walls.pvd, contacts.pvd (the collections with the snapshots' times).
#include "client/commands.hpp"

#ifndef PELLETDEM_WITH_SERVER
namespace pelletdem::client {
void addExportCommand(CLI::App& /*app*/) {}
}  // namespace pelletdem::client
#else

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstdio>
#include <cstring>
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

// VTK XML's inline binary: base64 of a UInt64 byte count followed by the raw values (little
// endian, as this machine's), one stream: exact doubles in a third of the ASCII's size
template <class T>
std::string base64Of(const T* data, std::size_t count) {
  static_assert(std::endian::native == std::endian::little, "the files say byte_order=LittleEndian");
  const std::uint64_t bytes = count * sizeof(T);
  std::string raw(sizeof bytes + bytes, '\0');
  std::memcpy(raw.data(), &bytes, sizeof bytes);
  if (bytes) std::memcpy(raw.data() + sizeof bytes, data, bytes);
  static constexpr char k[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((raw.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < raw.size(); i += 3) {
    const std::size_t n = std::min<std::size_t>(3, raw.size() - i);
    unsigned v = 0;
    for (std::size_t j = 0; j < 3; ++j) v = (v << 8) | (j < n ? static_cast<unsigned char>(raw[i + j]) : 0u);
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += n > 1 ? k[(v >> 6) & 63] : '=';
    out += n > 2 ? k[v & 63] : '=';
  }
  return out;
}

template <class T>
const char* vtkType();
template <>
const char* vtkType<double>() { return "Float64"; }
template <>
const char* vtkType<std::uint32_t>() { return "UInt32"; }
template <>
const char* vtkType<std::int32_t>() { return "Int32"; }
template <>
const char* vtkType<std::int64_t>() { return "Int64"; }

// a string array of a .vtp file's field data
struct Strings {
  const char* name = nullptr;
  const std::vector<std::string>* values = nullptr;
};

// One .vtp file: a PolyData piece written section by section in the order VTK's reader expects
// (field, point and cell data, points, then one cell kind).
class VtpFile {
 public:
  VtpFile(const fs::path& path, double time) : path_(path), o_(path), time_(time) {
    o_ << "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" "
          "header_type=\"UInt64\">\n  <PolyData>\n";
  }
  // the dataset's field data (its time, `strings`) and its piece's sizes; `cells` of the kind
  // named by cells() later (Verts, Lines or Polys)
  void piece(std::size_t points, const char* kind, std::size_t cells, Strings strings = {}) {
    // the field data belongs to the dataset, before its piece (VTK's reader ignores it inside)
    o_ << "    <FieldData>\n";
    array("TimeValue", &time_, 1, 1);  // (ParaView shows it; the .pvd carries the time too)
    if (strings.values) {
      // ASCII: VTK spells each string as its character codes, each ended by a 0
      o_ << "      <DataArray type=\"String\" Name=\"" << strings.name << "\" NumberOfTuples=\""
         << strings.values->size() << "\" format=\"ascii\">";
      for (const auto& text : *strings.values) {
        for (const char c : text) o_ << static_cast<int>(static_cast<unsigned char>(c)) << " ";
        o_ << "0 ";
      }
      o_ << "</DataArray>\n";
    }
    o_ << "    </FieldData>\n    <Piece NumberOfPoints=\"" << points << "\"";
    for (const char* k : {"Verts", "Lines", "Strips", "Polys"})
      o_ << " NumberOf" << k << "=\"" << (std::string(k) == kind ? cells : 0) << "\"";
    o_ << ">\n";
  }
  void open(const char* section) { o_ << "      <" << section << ">\n"; }
  void close(const char* section) { o_ << "      </" << section << ">\n"; }
  template <class T>
  void array(const char* name, const T* data, std::size_t tuples, int components) {
    o_ << "        <DataArray type=\"" << vtkType<T>() << "\"";
    if (name) o_ << " Name=\"" << name << "\"";
    o_ << " NumberOfComponents=\"" << components << "\" NumberOfTuples=\"" << tuples << "\" format=\"binary\">"
       << base64Of(data, tuples * static_cast<std::size_t>(components)) << "</DataArray>\n";
  }
  void array(const char* name, const std::vector<solver::Vec3>& v) { array(name, v.empty() ? nullptr : v[0].data(), v.size(), 3); }
  void points(const std::vector<solver::Vec3>& p) {
    open("Points");
    array(nullptr, p);
    close("Points");
  }
  // cells of `perCell` points each, their point indices in order (null: the points in their
  // own order, perCell at a time)
  template <class T>
  void cells(const char* kind, const T* connectivity, std::size_t count, std::size_t perCell) {
    std::vector<std::int64_t> conn(count * perCell), offsets(count);
    for (std::size_t i = 0; i < conn.size(); ++i)
      conn[i] = connectivity ? static_cast<std::int64_t>(connectivity[i]) : static_cast<std::int64_t>(i);
    for (std::size_t c = 0; c < count; ++c) offsets[c] = static_cast<std::int64_t>((c + 1) * perCell);
    open(kind);
    array("connectivity", conn.data(), conn.size(), 1);
    array("offsets", offsets.data(), offsets.size(), 1);
    close(kind);
  }
  void finish() {
    o_ << "    </Piece>\n  </PolyData>\n</VTKFile>\n";
    o_.flush();
    if (!o_) throw CommandError("cannot write " + path_.string());
  }

 private:
  fs::path path_;
  std::ofstream o_;
  double time_ = 0;
};

void writeParticles(const fs::path& path, const sc::ParticleSnapshot& s) {
  const std::size_t n = s.position.size();
  VtpFile f(path, s.time);
  f.piece(n, "Verts", n);
  f.open("PointData Scalars=\"compressive_force\" Vectors=\"velocity\"");
  f.array("radius", s.radius.data(), n, 1);
  f.array("compressive_force", s.compressiveForce.data(), n, 1);
  f.array("pellet_id", s.pellet.data(), n, 1);
  f.array("velocity", s.velocity);
  f.array("angular_velocity", s.angularVelocity);
  f.array("orientation", n ? s.orientation[0].data() : nullptr, n, 4);
  f.close("PointData");
  f.points(s.position);
  f.cells("Verts", static_cast<const std::int64_t*>(nullptr), n, 1);
  f.finish();
}

void writeWalls(const fs::path& path, const sc::ParticleSnapshot& s) {
  const std::size_t nt = s.wallTriangles.size();
  VtpFile f(path, s.time);
  f.piece(s.wallVertices.size(), "Polys", nt, {"wall_names", &s.wallNames});
  f.open("CellData Scalars=\"wall\"");
  f.array("wall", s.wallOfTriangle.data(), nt, 1);
  f.close("CellData");
  f.points(s.wallVertices);
  f.cells("Polys", nt ? s.wallTriangles[0].data() : nullptr, nt, 3);
  f.finish();
}

void writeContacts(const fs::path& path, const sc::ParticleSnapshot& s) {
  const std::size_t nc = s.contactNormalForce.size();
  VtpFile f(path, s.time);
  f.piece(s.contactEnds.size(), "Lines", nc);
  f.open("CellData Scalars=\"normal_force\" Vectors=\"tangential_force\"");
  f.array("normal_force", s.contactNormalForce.data(), nc, 1);
  f.array("tangential_force", s.contactTangentialForce);
  f.array("spheres", nc ? s.contactSpheres[0].data() : nullptr, nc, 2);
  f.array("wall", s.contactWall.data(), nc, 1);
  f.close("CellData");
  f.points(s.contactEnds);
  f.cells("Lines", static_cast<const std::int64_t*>(nullptr), nc, 2);  // contact k: ends 2k, 2k + 1
  f.finish();
}

void writePvd(const fs::path& path, const char* prefix, const std::vector<sc::ParticleSnapshot>& snaps) {
  std::ofstream o(path);
  o.precision(17);  // the times exactly as stored
  o << "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n  <Collection>\n";
  for (std::size_t k = 0; k < snaps.size(); ++k)
    o << "    <DataSet timestep=\"" << snaps[k].time << "\" part=\"0\" file=\"" << prefix << "_"
      << server::snapshotName(k) << ".vtp\"/>\n";
  o << "  </Collection>\n</VTKFile>\n";
  if (!o) throw CommandError("cannot write " + path.string());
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
    writeParticles(fs::path(o.vtk) / ("particles_" + server::snapshotName(k) + ".vtp"), snaps[k]);
    writeWalls(fs::path(o.vtk) / ("walls_" + server::snapshotName(k) + ".vtp"), snaps[k]);
    writeContacts(fs::path(o.vtk) / ("contacts_" + server::snapshotName(k) + ".vtp"), snaps[k]);
  }
  writePvd(fs::path(o.vtk) / "particles.pvd", "particles", snaps);
  writePvd(fs::path(o.vtk) / "walls.pvd", "walls", snaps);
  writePvd(fs::path(o.vtk) / "contacts.pvd", "contacts", snaps);
  std::printf("%zu snapshots (t %.4g - %.4g s, %zu spheres in the first) written to %s\n", snaps.size(),
              snaps.front().time, snaps.back().time, snaps.front().position.size(), o.vtk.c_str());
}

}  // namespace

void addExportCommand(CLI::App& app) {
  auto o = std::make_shared<ExportOptions>();
  auto* c = app.add_subcommand("export", "a run's particle snapshots as VTK XML PolyData (particles, walls and the "
                                         "contact network per snapshot, .pvd collections for ParaView); ParaView also "
                                         "opens the run's .xdmf directly");
  c->add_option("run", o->run, "run id in --store, or a run file (.h5)")->required();
  c->add_option("--vtk", o->vtk, "output folder")->required();
  c->add_option("--store", o->store, "the store holding RUN")->capture_default_str();
  c->callback([o] { runExport(*o); });
}

}  // namespace pelletdem::client

#endif  // PELLETDEM_WITH_SERVER
