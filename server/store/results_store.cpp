#include "server/store/results_store.hpp"
#include "server/store/timestamp.hpp"

#include "solver/scenarios/chutes.hpp"
#include "solver/core/state_archive.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <signal.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <mutex>
#include <set>
#include <system_error>
#include <utility>

namespace pelletdem::server {

namespace fs = std::filesystem;

namespace {

// ---------------------------------------------------------------------------------------------
// HDF5 plumbing

/// Silences HDF5's own error stack printing: failures become StoreError. Debian's HDF5 is
/// built thread-safe, and then the automatic error printing is a setting of each thread's own
/// stack: every thread that calls the store silences its own (a worker's failed write printed
/// its whole stack on stderr, thousands of lines on a full disk).
void silenceHdf5() {
  static std::once_flag once;
  std::call_once(once, [] { H5open(); });
  thread_local bool silenced = false;
  if (!silenced) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    silenced = true;
  }
}

/// One write at a time per process: the temporary name of a run is fixed by the contract.
std::mutex& writeMutex() {
  static std::mutex m;
  return m;
}

/// Owns one HDF5 identifier and closes it with the matching H5?close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer close) : id_(id), close_(close) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, H5I_INVALID_HID)), close_(o.close_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, H5I_INVALID_HID);
      close_ = o.close_;
    }
    return *this;
  }
  ~Handle() { reset(); }
  /// Closes now and reports whether the close succeeded (a file close flushes).
  bool close() {
    if (id_ < 0) return true;
    const herr_t r = close_(id_);
    id_ = H5I_INVALID_HID;
    return r >= 0;
  }
  [[nodiscard]] hid_t get() const { return id_; }

 private:
  void reset() {
    if (id_ >= 0) close_(id_);
    id_ = H5I_INVALID_HID;
  }
  hid_t id_ = H5I_INVALID_HID;
  Closer close_ = nullptr;
};

/// The innermost message of the current HDF5 error stack in one short line ("" when empty):
/// the POSIX driver's "file write failed: time = ..., filename = ..., errno = 28, error message
/// = 'No space left on device', ..." becomes "file write failed (No space left on device)".
std::string hdf5Detail() {
  // the frames from the API call down to the driver; the driver's carries the errno
  std::vector<std::string> frames;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_DOWNWARD,
      [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
        if (e->desc) static_cast<std::vector<std::string>*>(data)->emplace_back(e->desc);
        return 0;
      },
      &frames);
  H5Eclear2(H5E_DEFAULT);
  if (frames.empty()) return "";
  std::string detail = frames.front();
  for (const auto& f : frames)
    if (f.find("error message = '") != std::string::npos) {
      detail = frames.front() + ": " + f;
      break;
    }
  const auto msg = detail.find("error message = '");
  if (msg != std::string::npos) {
    const auto from = msg + 17, to = detail.find('\'', msg + 17);
    const std::string why = detail.substr(from, to == std::string::npos ? std::string::npos : to - from);
    detail = frames.front().substr(0, std::min(frames.front().find(':'), frames.front().size())) + " (" + why + ")";
  }
  for (char& c : detail)
    if (c == '\n' || c == '\r') c = ' ';
  if (detail.size() > 300) detail = detail.substr(0, 300) + "...";
  return detail;
}

[[noreturn]] void fail(const std::string& what) {
  const std::string detail = hdf5Detail();
  throw StoreError(detail.empty() ? what : what + " (HDF5: " + detail + ")");
}

Handle check(hid_t id, Handle::Closer close, const std::string& what) {
  if (id < 0) fail(what);
  return Handle(id, close);
}

void check(herr_t r, const std::string& what) {
  if (r < 0) fail(what);
}

/// Variable-length UTF-8 string type: no size limit in the object header, read as `str` by h5py.
Handle stringType() {
  Handle t = check(H5Tcopy(H5T_C_S1), H5Tclose, "H5Tcopy");
  check(H5Tset_size(t.get(), H5T_VARIABLE), "H5Tset_size");
  check(H5Tset_cset(t.get(), H5T_CSET_UTF8), "H5Tset_cset");
  return t;
}

void writeStringAttr(hid_t obj, const std::string& name, const std::string& value) {
  const std::string what = "cannot write attribute '" + name + "'";
  Handle type = stringType();
  Handle space = check(H5Screate(H5S_SCALAR), H5Sclose, what);
  Handle attr = check(H5Acreate2(obj, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                      H5Aclose, what);
  const char* p = value.c_str();
  check(H5Awrite(attr.get(), type.get(), &p), what);
}

void writeDoubleAttr(hid_t obj, const std::string& name, double value) {
  const std::string what = "cannot write attribute '" + name + "'";
  Handle space = check(H5Screate(H5S_SCALAR), H5Sclose, what);
  Handle attr = check(
      H5Acreate2(obj, name.c_str(), H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
      H5Aclose, what);
  check(H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, &value), what);
}

void writeIntAttr(hid_t obj, const std::string& name, std::int64_t value) {
  const std::string what = "cannot write attribute '" + name + "'";
  Handle space = check(H5Screate(H5S_SCALAR), H5Sclose, what);
  Handle attr = check(
      H5Acreate2(obj, name.c_str(), H5T_STD_I64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
      H5Aclose, what);
  check(H5Awrite(attr.get(), H5T_NATIVE_INT64, &value), what);
}

bool hasAttr(hid_t obj, const std::string& name) {
  const htri_t r = H5Aexists(obj, name.c_str());
  if (r < 0) fail("cannot query attribute '" + name + "'");
  return r > 0;
}

/// Reads a scalar string attribute, variable- or fixed-length (files written by other tools).
std::string readStringAttr(hid_t obj, const std::string& name) {
  const std::string what = "cannot read attribute '" + name + "'";
  Handle attr = check(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, what);
  Handle type = check(H5Aget_type(attr.get()), H5Tclose, what);
  if (H5Tget_class(type.get()) != H5T_STRING)
    throw StoreError("attribute '" + name + "' is not a string");
  Handle space = check(H5Aget_space(attr.get()), H5Sclose, what);
  if (H5Sget_simple_extent_npoints(space.get()) != 1)
    throw StoreError("attribute '" + name + "' is not a scalar");
  const htri_t variable = H5Tis_variable_str(type.get());
  if (variable < 0) fail(what);
  if (variable > 0) {
    Handle mem = stringType();
    char* p = nullptr;
    check(H5Aread(attr.get(), mem.get(), &p), what);
    std::string s = p ? p : "";
    H5free_memory(p);
    return s;
  }
  const std::size_t size = H5Tget_size(type.get());
  Handle mem = check(H5Tcopy(H5T_C_S1), H5Tclose, what);
  check(H5Tset_size(mem.get(), size + 1), what);
  check(H5Tset_strpad(mem.get(), H5T_STR_NULLTERM), what);
  std::string buf(size + 1, '\0');
  check(H5Aread(attr.get(), mem.get(), buf.data()), what);
  buf.resize(std::strlen(buf.c_str()));
  return buf;
}

/// Reads a scalar numeric attribute converted to double.
double readDoubleAttr(hid_t obj, const std::string& name) {
  const std::string what = "cannot read attribute '" + name + "'";
  Handle attr = check(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose, what);
  Handle type = check(H5Aget_type(attr.get()), H5Tclose, what);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_FLOAT && cls != H5T_INTEGER)
    throw StoreError("attribute '" + name + "' is not a number");
  Handle space = check(H5Aget_space(attr.get()), H5Sclose, what);
  if (H5Sget_simple_extent_npoints(space.get()) != 1)
    throw StoreError("attribute '" + name + "' is not a scalar");
  double v = 0;
  check(H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &v), what);
  return v;
}

std::string optionalStringAttr(hid_t obj, const std::string& name) {
  return hasAttr(obj, name) ? readStringAttr(obj, name) : std::string();
}
double optionalDoubleAttr(hid_t obj, const std::string& name) {
  return hasAttr(obj, name) ? readDoubleAttr(obj, name) : 0.0;
}

/// Names of every attribute of an object, in creation/name order.
std::vector<std::string> attributeNames(hid_t obj) {
  std::vector<std::string> names;
  check(H5Aiterate2(
            obj, H5_INDEX_NAME, H5_ITER_INC, nullptr,
            [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
              static_cast<std::vector<std::string>*>(data)->emplace_back(name);
              return 0;
            },
            &names),
        "cannot list attributes");
  return names;
}

H5T_class_t attributeClass(hid_t obj, const std::string& name) {
  Handle attr = check(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose,
                      "cannot open attribute '" + name + "'");
  Handle type = check(H5Aget_type(attr.get()), H5Tclose, "cannot read attribute '" + name + "'");
  return H5Tget_class(type.get());
}

bool hasLink(hid_t loc, const std::string& name) {
  const htri_t r = H5Lexists(loc, name.c_str(), H5P_DEFAULT);
  if (r < 0) fail("cannot query '" + name + "'");
  return r > 0;
}

// ---------------------------------------------------------------------------------------------
// The layout (ARCHITECTURE.md "HDF5 store")

/// Root attributes written from named StoredRun fields; `attributes` may not reuse them.
const std::set<std::string>& reservedRootAttributes() {
  static const std::set<std::string> names = {
      "run_id",      "state",          "scenario_json", "created_at", "finished_at",
      "solver_version", "pellet_model", "scenario_kind", "chute_type", "error",
      "progress",    "wall_seconds"};
  return names;
}

/// Summary attributes written from named ForceSummary fields; `extras` may not reuse them.
const std::set<std::string>& reservedSummaryAttributes() {
  static const std::set<std::string> names = {
      "mean_normal_force",     "normal_ci95_low",      "normal_ci95_high",
      "mean_tangential_force", "tangential_ci95_low",  "tangential_ci95_high",
      "window_start",          "window_end",           "tangential_to_normal",
      "batches"};
  return names;
}

/// One column of /timeseries: a ForceSample field (or one element of a per-zone array) with its
/// HDF5 file type and units.
struct Column {
  const char* name;
  const char* units;
  enum class Kind { F64, U32, U64 } kind;
  double solver::ForceSample::*f64 = nullptr;
  std::uint32_t solver::ForceSample::*u32 = nullptr;
  std::uint64_t solver::ForceSample::*u64 = nullptr;
  // per-zone columns: element `zone` of these arrays; written only when some sample has a pellet
  // in a zone (chutes)
  std::array<double, solver::kMaxZones> solver::ForceSample::*f64Zone = nullptr;
  std::array<std::uint32_t, solver::kMaxZones> solver::ForceSample::*u32Zone = nullptr;
  int zone = -1;
  [[nodiscard]] double f64Of(const solver::ForceSample& s) const { return zone >= 0 ? (s.*f64Zone)[zone] : s.*f64; }
  [[nodiscard]] std::uint32_t u32Of(const solver::ForceSample& s) const { return zone >= 0 ? (s.*u32Zone)[zone] : s.*u32; }
  void setF64(solver::ForceSample& s, double v) const { (zone >= 0 ? (s.*f64Zone)[zone] : s.*f64) = v; }
  void setU32(solver::ForceSample& s, std::uint32_t v) const { (zone >= 0 ? (s.*u32Zone)[zone] : s.*u32) = v; }
};

Column f64Column(const char* name, const char* units, double solver::ForceSample::*m) {
  return {name, units, Column::Kind::F64, m, nullptr, nullptr};
}
Column u32Column(const char* name, const char* units, std::uint32_t solver::ForceSample::*m) {
  return {name, units, Column::Kind::U32, nullptr, m, nullptr};
}
Column u64Column(const char* name, const char* units, std::uint64_t solver::ForceSample::*m) {
  return {name, units, Column::Kind::U64, nullptr, nullptr, m};
}

const std::vector<Column>& columns() {
  using S = solver::ForceSample;
  static const std::vector<std::string> zoneNames = [] {
    std::vector<std::string> n;
    for (const auto& z : solver::scenarios::chuteZoneNames()) {
      n.push_back("zone_" + z + "_pellets");
      n.push_back("zone_" + z + "_mean_normal_force");
    }
    return n;
  }();
  static const std::vector<Column> c = [] {
    std::vector<Column> v = {
        f64Column("time", "s", &S::time),
        f64Column("mean_normal_force", "N", &S::meanNormalForce),
        f64Column("mean_tangential_force", "N", &S::meanTangentialForce),
        u32Column("particles", "1", &S::particles),
        u32Column("contacts", "1", &S::contacts),
        f64Column("mean_contact_normal_force", "N", &S::meanContactNormalForce),
        f64Column("contact_normal_p50", "N", &S::contactNormalP50),
        f64Column("contact_normal_p95", "N", &S::contactNormalP95),
        f64Column("contact_normal_p99", "N", &S::contactNormalP99),
        f64Column("contact_normal_max", "N", &S::contactNormalMax),
        f64Column("mean_angular_velocity", "rad/s", &S::meanAngularVelocity),
        u64Column("broken_bonds", "1", &S::brokenBonds),
        f64Column("kinetic_energy", "J", &S::kineticEnergy),
        u32Column("domain_particles", "1", &S::domainParticles),
        f64Column("domain_mean_normal_force", "N", &S::domainMeanNormalForce),
        f64Column("domain_mean_tangential_force", "N", &S::domainMeanTangentialForce),
        f64Column("tangential_vector_mean", "N", &S::tangentialVectorMean),
        f64Column("touching_mean_normal_force", "N", &S::touchingMeanNormalForce),
        f64Column("touching_mean_tangential_force", "N", &S::touchingMeanTangentialForce),
        f64Column("touching_fraction", "1", &S::touchingFraction),
        f64Column("mobilisation_mean", "1", &S::mobilisationMean),
        f64Column("coulomb_fraction", "1", &S::coulombFraction),
    };
    for (int z = 0; z < solver::kMaxZones; ++z) {
      Column pellets{zoneNames[2 * z].c_str(), "1", Column::Kind::U32};
      pellets.u32Zone = &S::zonePellets;
      pellets.zone = z;
      Column force{zoneNames[2 * z + 1].c_str(), "N", Column::Kind::F64};
      force.f64Zone = &S::zoneMeanNormalForce;
      force.zone = z;
      v.push_back(pellets);
      v.push_back(force);
    }
    return v;
  }();
  return c;
}

/// Whether a column goes into a file: every plain one; a zone's when some sample has a pellet in
/// a zone (chutes).
bool columnUsed(const Column& c, const std::vector<solver::ForceSample>& ts) {
  if (c.zone < 0) return true;
  for (const auto& s : ts)
    for (std::uint32_t n : s.zonePellets)
      if (n > 0) return true;
  return false;
}

void writeColumn(hid_t group, const Column& c, const std::vector<solver::ForceSample>& ts) {
  const std::string what = std::string("cannot write /timeseries/") + c.name;
  const hsize_t n = ts.size();
  Handle space = check(H5Screate_simple(1, &n, nullptr), H5Sclose, what);
  hid_t fileType = H5T_IEEE_F64LE, memType = H5T_NATIVE_DOUBLE;
  if (c.kind == Column::Kind::U32) fileType = H5T_STD_U32LE, memType = H5T_NATIVE_UINT32;
  if (c.kind == Column::Kind::U64) fileType = H5T_STD_U64LE, memType = H5T_NATIVE_UINT64;
  Handle ds = check(
      H5Dcreate2(group, c.name, fileType, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
      H5Dclose, what);
  if (n > 0) {
    herr_t r = -1;
    if (c.kind == Column::Kind::F64) {
      std::vector<double> v(n);
      for (std::size_t i = 0; i < n; ++i) v[i] = c.f64Of(ts[i]);
      r = H5Dwrite(ds.get(), memType, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    } else if (c.kind == Column::Kind::U32) {
      std::vector<std::uint32_t> v(n);
      for (std::size_t i = 0; i < n; ++i) v[i] = c.u32Of(ts[i]);
      r = H5Dwrite(ds.get(), memType, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    } else {
      std::vector<std::uint64_t> v(n);
      for (std::size_t i = 0; i < n; ++i) v[i] = ts[i].*c.u64;
      r = H5Dwrite(ds.get(), memType, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data());
    }
    check(r, what);
  }
  writeStringAttr(ds.get(), "units", c.units);
}

/// Reads a column into `ts` (sized from /timeseries/time). A column missing from an older file
/// leaves its field at zero; a column of another length is an error.
void readColumn(hid_t group, const Column& c, std::vector<solver::ForceSample>& ts) {
  const std::string what = std::string("cannot read /timeseries/") + c.name;
  Handle ds = check(H5Dopen2(group, c.name, H5P_DEFAULT), H5Dclose, what);
  Handle space = check(H5Dget_space(ds.get()), H5Sclose, what);
  if (H5Sget_simple_extent_ndims(space.get()) != 1)
    throw StoreError(std::string("/timeseries/") + c.name + " is not one-dimensional");
  hsize_t n = 0;
  check(H5Sget_simple_extent_dims(space.get(), &n, nullptr), what);
  if (std::string(c.name) == "time") {
    ts.resize(n);
  } else if (n != ts.size()) {
    throw StoreError(std::string("/timeseries/") + c.name + " has " + std::to_string(n) +
                     " entries, /timeseries/time has " + std::to_string(ts.size()));
  }
  if (n == 0) return;
  if (c.kind == Column::Kind::F64) {
    std::vector<double> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) c.setF64(ts[i], v[i]);
  } else if (c.kind == Column::Kind::U32) {
    std::vector<std::uint32_t> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) c.setU32(ts[i], v[i]);
  } else {
    std::vector<std::uint64_t> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_UINT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) ts[i].*c.u64 = v[i];
  }
}

/// Reads entries [from, from + n) of a column into ts[0, n) (ts sized by the caller).
void readColumnRange(hid_t group, const Column& c, std::vector<solver::ForceSample>& ts, hsize_t from, hsize_t n,
                     hsize_t total) {
  const std::string what = std::string("cannot read /timeseries/") + c.name;
  Handle ds = check(H5Dopen2(group, c.name, H5P_DEFAULT), H5Dclose, what);
  Handle space = check(H5Dget_space(ds.get()), H5Sclose, what);
  if (H5Sget_simple_extent_ndims(space.get()) != 1)
    throw StoreError(std::string("/timeseries/") + c.name + " is not one-dimensional");
  hsize_t len = 0;
  check(H5Sget_simple_extent_dims(space.get(), &len, nullptr), what);
  if (len != total)
    throw StoreError(std::string("/timeseries/") + c.name + " has " + std::to_string(len) +
                     " entries, /timeseries/time has " + std::to_string(total));
  if (n == 0) return;
  check(H5Sselect_hyperslab(space.get(), H5S_SELECT_SET, &from, nullptr, &n, nullptr), what);
  Handle mem = check(H5Screate_simple(1, &n, nullptr), H5Sclose, what);
  if (c.kind == Column::Kind::F64) {
    std::vector<double> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_DOUBLE, mem.get(), space.get(), H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) c.setF64(ts[i], v[i]);  // (a zone column: its element)
  } else if (c.kind == Column::Kind::U32) {
    std::vector<std::uint32_t> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_UINT32, mem.get(), space.get(), H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) c.setU32(ts[i], v[i]);
  } else {
    std::vector<std::uint64_t> v(n);
    check(H5Dread(ds.get(), H5T_NATIVE_UINT64, mem.get(), space.get(), H5P_DEFAULT, v.data()), what);
    for (std::size_t i = 0; i < n; ++i) ts[i].*c.u64 = v[i];
  }
}

/// Entries of /timeseries/time (0 without a series).
hsize_t seriesLength(hid_t root) {
  if (!hasLink(root, "timeseries")) return 0;
  Handle ts = check(H5Gopen2(root, "timeseries", H5P_DEFAULT), H5Gclose, "cannot open /timeseries");
  if (!hasLink(ts.get(), "time")) return 0;
  Handle ds = check(H5Dopen2(ts.get(), "time", H5P_DEFAULT), H5Dclose, "cannot read /timeseries/time");
  Handle space = check(H5Dget_space(ds.get()), H5Sclose, "cannot read /timeseries/time");
  hsize_t n = 0;
  if (H5Sget_simple_extent_ndims(space.get()) != 1) throw StoreError("/timeseries/time is not one-dimensional");
  check(H5Sget_simple_extent_dims(space.get(), &n, nullptr), "cannot read /timeseries/time");
  return n;
}

/// Samples [from, from + count) of the file's series (fewer at its end); `*total` its length.
std::vector<solver::ForceSample> readSeriesRange(hid_t root, std::size_t from, std::size_t count, std::size_t* total) {
  const hsize_t n = seriesLength(root);
  if (total) *total = static_cast<std::size_t>(n);
  if (from >= n || count == 0) return {};
  const hsize_t take = std::min<hsize_t>(count, n - from);
  std::vector<solver::ForceSample> out(take);
  Handle ts = check(H5Gopen2(root, "timeseries", H5P_DEFAULT), H5Gclose, "cannot open /timeseries");
  for (const auto& c : columns())
    if (hasLink(ts.get(), c.name)) readColumnRange(ts.get(), c, out, from, take, n);
  return out;
}

void writeSummary(hid_t file, const solver::ForceSummary& s) {
  Handle g = check(H5Gcreate2(file, "summary", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                   "cannot create /summary");
  writeDoubleAttr(g.get(), "mean_normal_force", s.normal.mean);
  writeDoubleAttr(g.get(), "normal_ci95_low", s.normal.low);
  writeDoubleAttr(g.get(), "normal_ci95_high", s.normal.high);
  writeDoubleAttr(g.get(), "mean_tangential_force", s.tangential.mean);
  writeDoubleAttr(g.get(), "tangential_ci95_low", s.tangential.low);
  writeDoubleAttr(g.get(), "tangential_ci95_high", s.tangential.high);
  writeDoubleAttr(g.get(), "window_start", s.windowStart);
  writeDoubleAttr(g.get(), "window_end", s.windowEnd);
  writeDoubleAttr(g.get(), "tangential_to_normal", s.tangentialToNormal);
  writeIntAttr(g.get(), "batches", s.normal.batches);
  for (const auto& [name, value] : s.extras) writeDoubleAttr(g.get(), name, value);
}

solver::ForceSummary readSummary(hid_t file) {
  Handle g = check(H5Gopen2(file, "summary", H5P_DEFAULT), H5Gclose, "cannot open /summary");
  solver::ForceSummary s;
  s.normal.mean = readDoubleAttr(g.get(), "mean_normal_force");
  s.normal.low = readDoubleAttr(g.get(), "normal_ci95_low");
  s.normal.high = readDoubleAttr(g.get(), "normal_ci95_high");
  s.tangential.mean = readDoubleAttr(g.get(), "mean_tangential_force");
  s.tangential.low = readDoubleAttr(g.get(), "tangential_ci95_low");
  s.tangential.high = readDoubleAttr(g.get(), "tangential_ci95_high");
  s.windowStart = readDoubleAttr(g.get(), "window_start");
  s.windowEnd = readDoubleAttr(g.get(), "window_end");
  s.tangentialToNormal = optionalDoubleAttr(g.get(), "tangential_to_normal");
  s.normal.batches = s.tangential.batches =
      static_cast<int>(optionalDoubleAttr(g.get(), "batches"));
  for (const auto& name : attributeNames(g.get())) {
    if (reservedSummaryAttributes().count(name)) continue;
    const H5T_class_t cls = attributeClass(g.get(), name);
    if (cls == H5T_FLOAT || cls == H5T_INTEGER) s.extras[name] = readDoubleAttr(g.get(), name);
  }
  return s;
}

/// Checks everything that would make a write fail half-way, before any file is created.
void validateForWrite(const StoredRun& run) {
  for (const auto& [name, value] : run.attributes) {
    if (name.empty()) throw StoreError("run '" + run.runId + "': empty attribute name");
    if (reservedRootAttributes().count(name))
      throw StoreError("run '" + run.runId + "': attribute '" + name +
                       "' is reserved for a named field");
    if (value.find('\0') != std::string::npos || name.find('\0') != std::string::npos)
      throw StoreError("run '" + run.runId + "': attribute '" + name + "' contains a NUL byte");
  }
  if (run.summary)
    for (const auto& [name, value] : run.summary->extras) {
      (void)value;
      if (name.empty()) throw StoreError("run '" + run.runId + "': empty summary extra name");
      if (reservedSummaryAttributes().count(name))
        throw StoreError("run '" + run.runId + "': summary extra '" + name +
                         "' is reserved for a named summary field");
    }
}

// ---- snapshots ----

template <class T>
hid_t nativeType();
template <>
hid_t nativeType<double>() { return H5T_NATIVE_DOUBLE; }
template <>
hid_t nativeType<std::uint32_t>() { return H5T_NATIVE_UINT32; }
template <>
hid_t nativeType<std::int32_t>() { return H5T_NATIVE_INT32; }
template <class T>
hid_t fileType();
template <>
hid_t fileType<double>() { return H5T_IEEE_F64LE; }
template <>
hid_t fileType<std::uint32_t>() { return H5T_STD_U32LE; }
template <>
hid_t fileType<std::int32_t>() { return H5T_STD_I32LE; }

// Snapshot datasets are chunked and compressed (deflate): the snapshots are most of a run's
// file. Chunks of up to 1 MiB keep a large chute's datasets readable in pieces. No byte shuffle:
// a rigid pellet's spheres repeat their body's values (orientation, angular velocity, the
// pellet's force) and a pair contact's ends repeat sphere centres, runs that deflate finds
// whole and the shuffle cuts up (the quick can: 53.6 kB a snapshot plain, 54.3 kB shuffled).
// Level 4: levels 1 to 9 stored 54.1 to 53.5 kB in about the same time.
constexpr std::size_t kSnapshotChunkBytes = std::size_t{1} << 20;
constexpr unsigned kSnapshotDeflateLevel = 4;

/// A rows x cols dataset (cols 1: 1-D) of `data` (row-major), with a `units` attribute; chunked
/// and compressed (an empty one is stored plain: a chunk cannot have no rows).
template <class T>
void writeMatrix(hid_t group, const std::string& name, const T* data, std::size_t rows, std::size_t cols,
                 const char* units) {
  const std::string what = "cannot write dataset '" + name + "'";
  const hsize_t dims[2] = {rows, cols};
  const int rank = cols == 1 ? 1 : 2;
  Handle space = check(H5Screate_simple(rank, dims, nullptr), H5Sclose, what);
  Handle dcpl = check(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, what);
  if (rows > 0) {
    const hsize_t chunk[2] = {std::clamp<hsize_t>(kSnapshotChunkBytes / (cols * sizeof(T)), 1, rows), cols};
    check(H5Pset_chunk(dcpl.get(), rank, chunk), what);
    check(H5Pset_deflate(dcpl.get(), kSnapshotDeflateLevel), what);
  }
  Handle ds = check(H5Dcreate2(group, name.c_str(), fileType<T>(), space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                    H5Dclose, what);
  if (rows > 0) check(H5Dwrite(ds.get(), nativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
  writeStringAttr(ds.get(), "units", units);
}

template <class T>
std::vector<T> readMatrix(hid_t group, const std::string& name, std::size_t cols) {
  const std::string what = "cannot read dataset '" + name + "'";
  Handle ds = check(H5Dopen2(group, name.c_str(), H5P_DEFAULT), H5Dclose, what);
  Handle space = check(H5Dget_space(ds.get()), H5Sclose, what);
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  if (n < 0 || static_cast<std::size_t>(n) % cols != 0) fail(what + ": wrong shape");
  std::vector<T> v(static_cast<std::size_t>(n));
  if (n > 0) check(H5Dread(ds.get(), nativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), what);
  return v;
}

void writeSnapshots(hid_t root, const std::vector<solver::scenarios::ParticleSnapshot>& snaps) {
  Handle g = check(H5Gcreate2(root, "snapshots", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                   "cannot create /snapshots");
  writeIntAttr(g.get(), "count", static_cast<std::int64_t>(snaps.size()));
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const auto& s = snaps[k];
    Handle sg = check(H5Gcreate2(g.get(), snapshotName(k).c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                      "cannot create a snapshot group");
    writeDoubleAttr(sg.get(), "time", s.time);
    const std::size_t n = s.position.size();
    writeMatrix(sg.get(), "position", n ? s.position[0].data() : nullptr, n, 3, "m");
    writeMatrix(sg.get(), "velocity", n ? s.velocity[0].data() : nullptr, n, 3, "m/s");
    writeMatrix(sg.get(), "angular_velocity", n ? s.angularVelocity[0].data() : nullptr, n, 3, "rad/s");
    writeMatrix(sg.get(), "orientation", n ? s.orientation[0].data() : nullptr, n, 4, "1 (w, x, y, z)");
    writeMatrix(sg.get(), "radius", s.radius.data(), n, 1, "m");
    writeMatrix(sg.get(), "compressive_force", s.compressiveForce.data(), n, 1, "N");
    writeMatrix(sg.get(), "pellet_id", s.pellet.data(), n, 1, "1");
    std::vector<std::uint32_t> vertex(n);
    for (std::size_t i = 0; i < n; ++i) vertex[i] = static_cast<std::uint32_t>(i);
    writeMatrix(sg.get(), "vertex_index", vertex.data(), n, 1, "1 (XDMF Polyvertex topology)");
    const std::size_t nv = s.wallVertices.size(), nt = s.wallTriangles.size();
    writeMatrix(sg.get(), "wall_vertices", nv ? s.wallVertices[0].data() : nullptr, nv, 3, "m");
    writeMatrix(sg.get(), "wall_triangles", nt ? s.wallTriangles[0].data() : nullptr, nt, 3, "1");
    writeMatrix(sg.get(), "wall_of_triangle", s.wallOfTriangle.data(), nt, 1, "1");
    std::string names;  // one a line, by wall index (as the warnings attribute)
    for (const auto& name : s.wallNames) names += (names.empty() ? "" : "\n") + name;
    writeStringAttr(sg.get(), "wall_names", names);
    const std::size_t nc = s.contactNormalForce.size();
    writeMatrix(sg.get(), "contact_ends", nc ? s.contactEnds[0].data() : nullptr, 2 * nc, 3,
                "m (rows 2k, 2k + 1: the ends of contact k)");
    std::vector<std::uint32_t> line(2 * nc);
    for (std::size_t i = 0; i < line.size(); ++i) line[i] = static_cast<std::uint32_t>(i);
    writeMatrix(sg.get(), "contact_lines", line.data(), nc, 2, "1 (XDMF Polyline topology)");
    writeMatrix(sg.get(), "contact_spheres", nc ? s.contactSpheres[0].data() : nullptr, nc, 2, "1 (-1: a wall)");
    writeMatrix(sg.get(), "contact_wall", s.contactWall.data(), nc, 1, "1 (-1: two spheres)");
    writeMatrix(sg.get(), "contact_normal_force", s.contactNormalForce.data(), nc, 1, "N");
    writeMatrix(sg.get(), "contact_tangential_force", nc ? s.contactTangentialForce[0].data() : nullptr, nc, 3,
                "N (on the first sphere)");
  }
}

void writeFile(const fs::path& path, const StoredRun& run) {
  const std::string file = path.string();
  Handle fapl = check(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "H5Pcreate");
  // close for real when we close the file (no object may keep it open behind our back)
  check(H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_SEMI), "H5Pset_fclose_degree");
  check(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110), "H5Pset_libver_bounds");
  Handle f = check(H5Fcreate(file.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Fclose,
                   "cannot create '" + file + "'");
  const hid_t root = f.get();
  writeStringAttr(root, "run_id", run.runId);
  writeStringAttr(root, "state", run.state);
  writeStringAttr(root, "scenario_json", run.scenarioJson);
  writeStringAttr(root, "created_at", run.createdAt);
  writeStringAttr(root, "finished_at", run.finishedAt);
  writeStringAttr(root, "solver_version", run.solverVersion);
  writeStringAttr(root, "pellet_model", run.pelletModel);
  writeStringAttr(root, "scenario_kind", run.scenarioKind);
  writeStringAttr(root, "chute_type", run.chuteType);
  writeStringAttr(root, "error", run.error);
  writeDoubleAttr(root, "progress", run.progress);
  writeDoubleAttr(root, "wall_seconds", run.wallSeconds);
  for (const auto& [name, value] : run.attributes) writeStringAttr(root, name, value);
  {
    Handle ts = check(H5Gcreate2(root, "timeseries", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                      H5Gclose, "cannot create /timeseries");
    for (const auto& c : columns())
      if (columnUsed(c, run.timeseries)) writeColumn(ts.get(), c, run.timeseries);
  }
  if (run.summary) writeSummary(root, *run.summary);
  if (!run.snapshots.empty()) writeSnapshots(root, run.snapshots);
  check(H5Fflush(root, H5F_SCOPE_GLOBAL), "cannot flush '" + file + "'");
  if (!f.close()) fail("cannot close '" + file + "'");
}

StoredRun readFile(const fs::path& path, bool withSeries = true) {
  const std::string file = path.string();
  Handle f = check(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
                   "cannot open '" + file + "' (not an HDF5 file or unreadable)");
  const hid_t root = f.get();
  StoredRun run;
  run.runId = readStringAttr(root, "run_id");
  run.state = readStringAttr(root, "state");
  run.scenarioJson = readStringAttr(root, "scenario_json");
  run.createdAt = readStringAttr(root, "created_at");
  run.finishedAt = optionalStringAttr(root, "finished_at");
  run.solverVersion = optionalStringAttr(root, "solver_version");
  run.pelletModel = optionalStringAttr(root, "pellet_model");
  run.scenarioKind = optionalStringAttr(root, "scenario_kind");
  run.chuteType = optionalStringAttr(root, "chute_type");
  run.error = optionalStringAttr(root, "error");
  run.progress = optionalDoubleAttr(root, "progress");
  run.wallSeconds = optionalDoubleAttr(root, "wall_seconds");
  for (const auto& name : attributeNames(root)) {
    if (reservedRootAttributes().count(name)) continue;
    if (attributeClass(root, name) == H5T_STRING) run.attributes[name] = readStringAttr(root, name);
  }
  if (!withSeries) {
    // the count and the latest sample only (a server that starts on a large store)
    std::size_t n = 0;
    run.timeseries = readSeriesRange(root, 0, 0, &n);
    if (n > 0) run.timeseries = readSeriesRange(root, n - 1, 1, &n);
    run.sampleCount = n;
  } else if (hasLink(root, "timeseries")) {
    Handle ts = check(H5Gopen2(root, "timeseries", H5P_DEFAULT), H5Gclose,
                      "cannot open /timeseries");
    if (hasLink(ts.get(), "time"))
      for (const auto& c : columns())
        if (hasLink(ts.get(), c.name)) readColumn(ts.get(), c, run.timeseries);
    run.sampleCount = run.timeseries.size();
  }
  if (hasLink(root, "summary")) run.summary = readSummary(root);
  return run;
}

// ---------------------------------------------------------------------------------------------
// POSIX durability

std::string errnoText(int e) { return std::error_code(e, std::generic_category()).message(); }

void fsyncPath(const fs::path& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDWR) | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    throw StoreError("cannot open '" + path.string() + "' to sync it: " + errnoText(e));
  }
  if (::fsync(fd) != 0) {
    const int e = errno;
    ::close(fd);
    throw StoreError("cannot sync '" + path.string() + "': " + errnoText(e));
  }
  ::close(fd);
}

bool isTemporaryName(const std::string& name) {
  for (const std::string suffix : {".h5.tmp", ".xdmf.tmp", ".ckpt.tmp"})
    if (name.size() > suffix.size() + 1 && name.front() == '.' &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0)
      return true;
  return false;
}

fs::path runsDir(const fs::path& root) { return root / "runs"; }
fs::path checkpointsDir(const fs::path& root) { return root / "checkpoints"; }

void requireValid(const std::string& runId) {
  if (!ResultsStore::validRunId(runId)) throw InvalidRunId(runId);
}

}  // namespace

// ---------------------------------------------------------------------------------------------

namespace {
/// Client text for a message: control characters and bytes >= 0x7f as \xNN, at most 80.
std::string escaped(const std::string& text) {
  std::string out;
  for (std::size_t k = 0; k < text.size() && k < 80; ++k) {
    const auto c = static_cast<unsigned char>(text[k]);
    if (c < 0x20 || c >= 0x7f || c == '\\') {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\x%02x", c);
      out += buf;
    } else {
      out += static_cast<char>(c);
    }
  }
  return text.size() > 80 ? out + "..." : out;
}
}  // namespace

InvalidRunId::InvalidRunId(const std::string& runId)
    : StoreError("invalid run id '" + escaped(runId) + "': want 1-64 characters of [A-Za-z0-9_-]") {}

std::string storeErrorSummary(const std::string& what) {
  // the errno texts a store meets (their strerror spelling, as errnoText and HDF5 give them)
  for (const int e : {ENOSPC, EDQUOT, EROFS, EACCES, EPERM, EIO, ENOTDIR, EISDIR, ENOENT, EMFILE, ENFILE, EFBIG})
    if (what.find(errnoText(e)) != std::string::npos) return errnoText(e);
  if (what.find("not a directory") != std::string::npos) return errnoText(ENOTDIR);
  return "I/O error";
}

RunNotFound::RunNotFound(const std::string& runId) : StoreError("run '" + runId + "' not found") {}

namespace {
void reserveJournal(int fd);
}  // namespace

ResultsStore::ResultsStore(std::filesystem::path root, bool exclusive, bool removeTemporaries)
    : root_(std::move(root)) {
  silenceHdf5();
  if (exclusive) {
    // one server per store: the lock first, before anything in the store is touched (a second
    // server used to mark the first one's running runs INTERRUPTED and remove its temporaries)
    std::error_code mk;
    fs::create_directories(root_, mk);
    const fs::path lock = root_ / "pelletdemd.lock";
    lockFd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (lockFd_ < 0) {
      const int e = errno;
      throw StoreError("cannot open the store's lock '" + lock.string() + "': " + errnoText(e));
    }
    std::string text;
    {
      char buf[4096];
      ssize_t n;
      while ((n = ::pread(lockFd_, buf, sizeof buf, static_cast<off_t>(text.size()))) > 0 && text.size() < (1 << 20))
        text.append(buf, static_cast<std::size_t>(n));
    }
    if (::flock(lockFd_, LOCK_EX | LOCK_NB) != 0) {
      const int e = errno;
      ::close(lockFd_);
      lockFd_ = -1;
      if (e != EWOULDBLOCK) throw StoreError("cannot lock the store '" + root_.string() + "': " + errnoText(e));
      const std::string holder = text.substr(0, text.find('\n'));
      throw StoreLockedError("store " + root_.string() + " is in use by " +
                             (holder.empty() ? std::string("another process") : escaped(holder)) +
                             " (its lock: " + lock.string() + "); one server per store");
    }
    previousLockText_ = std::move(text);
    setLockText("pelletdemd pid " + std::to_string(::getpid()));
  }
  try {
    open(exclusive, removeTemporaries);
  } catch (...) {
    if (lockFd_ >= 0) ::close(lockFd_);
    throw;
  }
}

void ResultsStore::open(bool exclusive, bool removeTemporaries) {
  const fs::path runs = runsDir(root_);
  std::error_code ec;
  fs::create_directories(runs, ec);
  if (ec) throw StoreError("cannot create store folder '" + runs.string() + "': " + ec.message());
  if (!fs::is_directory(runs, ec))
    throw StoreError("store folder '" + runs.string() + "' is not a directory");
  if (::access(runs.c_str(), W_OK | X_OK) != 0) {
    const int e = errno;
    throw StoreError("store folder '" + runs.string() + "' is not writable: " + errnoText(e));
  }
  const fs::path checkpoints = checkpointsDir(root_);
  fs::create_directories(checkpoints, ec);
  if (ec) throw StoreError("cannot create store folder '" + checkpoints.string() + "': " + ec.message());
  // Temporaries are left only by a write that died (crash, kill): none of them is a result.
  // The lock's holder removes them all; a store opened without the lock leaves those of a
  // living writer (their names carry the writer's pid).
  std::lock_guard lock(writeMutex());
  for (const fs::path& dir : {runs, checkpoints}) {
    if (!removeTemporaries) break;
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
      const std::string name = it->path().filename().string();
      if (!isTemporaryName(name)) continue;
      if (!exclusive) {
        const auto dot = name.rfind('.', name.rfind('.', name.rfind('.') - 1) - 1);
        const std::string pid = dot == std::string::npos ? "" : name.substr(dot + 1, name.find('.', dot + 1) - dot - 1);
        if (!pid.empty() && std::all_of(pid.begin(), pid.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
            pid.size() < 10 && std::stol(pid) != ::getpid() && ::kill(static_cast<pid_t>(std::stol(pid)), 0) == 0)
          continue;
      }
      std::error_code rm;
      fs::remove(it->path(), rm);
      if (rm)
        throw StoreError("cannot remove stale temporary '" + it->path().string() + "': " +
                         rm.message());
    }
    if (ec) throw StoreError("cannot list store folder '" + dir.string() + "': " + ec.message());
  }
  if (exclusive) {
    // the journal's room, taken while there is room
    const fs::path journal = root_ / "journal";
    const int fd = ::open(journal.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
    if (fd >= 0) {
      reserveJournal(fd);
      ::close(fd);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Checkpoints: a small header (solver::StateWriter layout) then the solver's state bytes.

namespace {
// 2: the snapshot stream in the solver state carries contacts and wall names
constexpr std::uint32_t kCheckpointFormat = 2;
constexpr std::uint64_t kCheckpointHeaderMax = 1 << 16;
}  // namespace

std::uint64_t fnv1a64(const std::string& text) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

std::filesystem::path ResultsStore::checkpointPathOf(const std::string& runId) const {
  requireValid(runId);
  return checkpointsDir(root_) / (runId + ".ckpt");
}

void ResultsStore::writeCheckpoint(const std::string& runId, const StoredCheckpoint& c) const {
  const fs::path finalPath = checkpointPathOf(runId);
  const fs::path tmp = checkpointsDir(root_) / ("." + runId + ".ckpt.tmp");
  solver::StateWriter header;
  header.section("pelletdem checkpoint");
  header.value(kCheckpointFormat);
  header.text(c.solverVersion);
  header.value(c.scenarioHash);
  header.value(c.simulatedTime);
  header.value(static_cast<std::uint64_t>(c.state.size()));
  header.value(fnv1a64(c.state));  // the state's checksum
  const std::uint64_t headerSize = header.bytes().size();
  try {
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      if (!out) throw StoreError("cannot create '" + tmp.string() + "': " + errnoText(errno));
      out.write(reinterpret_cast<const char*>(&headerSize), sizeof headerSize);
      out.write(header.bytes().data(), static_cast<std::streamsize>(headerSize));
      out.write(c.state.data(), static_cast<std::streamsize>(c.state.size()));
      out.flush();
      if (!out) throw StoreError("cannot write '" + tmp.string() + "' (disk full?)");
    }
    fsyncPath(tmp, false);
    if (::rename(tmp.c_str(), finalPath.c_str()) != 0)
      throw StoreError("cannot rename '" + tmp.string() + "': " + errnoText(errno));
    fsyncPath(checkpointsDir(root_), true);
  } catch (...) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw;
  }
}

std::optional<StoredCheckpoint> ResultsStore::readCheckpoint(const std::string& runId) const {
  const fs::path path = checkpointPathOf(runId);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return std::nullopt;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw StoreError("cannot open checkpoint '" + path.string() + "'");
  std::uint64_t headerSize = 0;
  if (!in.read(reinterpret_cast<char*>(&headerSize), sizeof headerSize))
    throw StoreError("checkpoint '" + path.string() + "' is truncated");
  std::string headerBytes(headerSize <= kCheckpointHeaderMax ? headerSize : 0, '\0');
  if (headerSize > kCheckpointHeaderMax || !in.read(headerBytes.data(), static_cast<std::streamsize>(headerSize)))
    throw StoreError("checkpoint '" + path.string() + "' has a damaged header");
  StoredCheckpoint c;
  std::uint64_t size = 0, sum = 0;
  try {
    solver::StateReader header(headerBytes);
    header.section("pelletdem checkpoint");
    header.expect(kCheckpointFormat, "checkpoint format");
    c.solverVersion = header.text();
    header.value(c.scenarioHash);
    header.value(c.simulatedTime);
    header.value(size);
    header.value(sum);
  } catch (const solver::CheckpointError& e) {
    throw StoreError("checkpoint '" + path.string() + "' has a damaged header: " + e.what());
  }
  // the state straight into its string (it can be tens of MB: no second copy)
  const std::uintmax_t fileSize = fs::file_size(path, ec);
  if (ec || fileSize != sizeof headerSize + headerSize + size)
    throw StoreError("checkpoint '" + path.string() + "' is truncated (" +
                     std::to_string(fileSize - sizeof headerSize - headerSize) + " of " + std::to_string(size) +
                     " bytes)");
  c.state.resize(size);
  if (!in.read(c.state.data(), static_cast<std::streamsize>(size)))
    throw StoreError("checkpoint '" + path.string() + "' is truncated");
  if (fnv1a64(c.state) != sum) throw StoreError("checkpoint '" + path.string() + "' fails its checksum");
  return c;
}

void ResultsStore::removeCheckpoint(const std::string& runId) const {
  std::error_code ec;
  fs::remove(checkpointPathOf(runId), ec);
}

bool ResultsStore::validRunId(const std::string& runId) {
  if (runId.empty() || runId.size() > 64) return false;
  return std::all_of(runId.begin(), runId.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '-';
  });
}

std::filesystem::path ResultsStore::pathOf(const std::string& runId) const {
  requireValid(runId);
  return runsDir(root_) / (runId + ".h5");
}

std::filesystem::path ResultsStore::temporaryPathOf(const std::string& runId) const {
  requireValid(runId);
  return runsDir(root_) / ("." + runId + "." + std::to_string(::getpid()) + ".h5.tmp");
}

ResultsStore::~ResultsStore() {
  if (lockFd_ >= 0) ::close(lockFd_);  // (the lock goes with the descriptor)
}

void ResultsStore::setLockText(const std::string& text) const {
  if (lockFd_ < 0) return;
  // in place: the lock is on this descriptor, a rename would leave it on the old file
  if (::pwrite(lockFd_, text.data(), text.size(), 0) == static_cast<ssize_t>(text.size()))
    (void)::ftruncate(lockFd_, static_cast<off_t>(text.size()));
}

std::vector<solver::ForceSample> ResultsStore::readSeries(const std::string& runId, std::size_t from,
                                                          std::size_t count, std::size_t* total) const {
  silenceHdf5();
  const fs::path path = pathOf(runId);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw RunNotFound(runId);
  try {
    Handle f = check(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
                     "cannot open '" + path.string() + "' (not an HDF5 file or unreadable)");
    return readSeriesRange(f.get(), from, count, total);
  } catch (const StoreError& e) {
    throw StoreError("run '" + runId + "': " + e.what());
  }
}

void ResultsStore::probeWritable() const {
  const fs::path probe = runsDir(root_) / (".probe." + std::to_string(::getpid()) + ".h5.tmp");
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    throw StoreError("cannot create '" + probe.string() + "': " + errnoText(e));
  }
  const std::string block(4096, 'p');
  const bool ok = ::write(fd, block.data(), block.size()) == static_cast<ssize_t>(block.size()) && ::fsync(fd) == 0;
  const int e = errno;
  ::close(fd);
  ::unlink(probe.c_str());
  if (!ok) throw StoreError("cannot write '" + probe.string() + "': " + errnoText(e));
}

// ---------------------------------------------------------------------------------------------
// The journal: one JSON object of strings a line, appended and synced.

namespace {
constexpr off_t kJournalReserve = 1 << 20;

std::string jsonString(const std::string& v) {
  std::string o = "\"";
  for (const unsigned char c : v) {
    if (c == '"' || c == '\\') {
      o += '\\';
      o += static_cast<char>(c);
    } else if (c < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      o += buf;
    } else {
      o += static_cast<char>(c);
    }
  }
  return o + "\"";
}

std::string journalLine(const JournalRecord& r) {
  std::string line = "{\"run_id\":";
  line += jsonString(r.runId);
  for (const auto& [k, v] : r.fields) {
    line += ',';
    line += jsonString(k);
    line += ':';
    line += jsonString(v);
  }
  line += "}\n";
  return line;
}

/// A flat object of strings, as journalLine writes it; nullopt for anything else.
std::optional<JournalRecord> parseJournalLine(const std::string& line) {
  std::size_t i = 0;
  auto ws = [&] {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
  };
  auto str = [&](std::string& out) {
    ws();
    if (i >= line.size() || line[i] != '"') return false;
    ++i;
    out.clear();
    while (i < line.size() && line[i] != '"') {
      if (line[i] == '\\') {
        if (++i >= line.size()) return false;
        const char e = line[i];
        if (e == 'u') {
          if (i + 4 >= line.size()) return false;
          const unsigned v = static_cast<unsigned>(std::stoul(line.substr(i + 1, 4), nullptr, 16));
          if (v < 0x80) out += static_cast<char>(v);
          i += 4;
        } else {
          out += e == 'n' ? '\n' : e == 't' ? '\t' : e == 'r' ? '\r' : e;
        }
        ++i;
      } else {
        out += line[i++];
      }
    }
    if (i >= line.size()) return false;
    ++i;
    return true;
  };
  try {
    JournalRecord r;
    ws();
    if (i >= line.size() || line[i++] != '{') return std::nullopt;
    for (;;) {
      std::string k, v;
      if (!str(k)) return std::nullopt;
      ws();
      if (i >= line.size() || line[i++] != ':') return std::nullopt;
      if (!str(v)) return std::nullopt;
      if (k == "run_id")
        r.runId = v;
      else
        r.fields[k] = v;
      ws();
      if (i < line.size() && line[i] == ',') {
        ++i;
        continue;
      }
      if (i < line.size() && line[i] == '}') break;
      return std::nullopt;
    }
    if (!ResultsStore::validRunId(r.runId)) return std::nullopt;
    return r;
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

/// Keeps kJournalReserve bytes allocated past the journal's end (best effort): appends then
/// write into blocks the file owns already, and a full disk still takes them.
void reserveJournal(int fd) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) return;
  (void)::fallocate(fd, FALLOC_FL_KEEP_SIZE, 0, st.st_size + kJournalReserve);
}
}  // namespace

void ResultsStore::appendJournal(const JournalRecord& record) const {
  const fs::path path = root_ / "journal";
  const std::string line = journalLine(record);
  const int fd = ::open(path.c_str(), O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    throw StoreError("cannot open the journal '" + path.string() + "': " + errnoText(e));
  }
  const ssize_t n = ::write(fd, line.data(), line.size());
  int e = errno;
  bool ok = n == static_cast<ssize_t>(line.size());
  if (ok && ::fdatasync(fd) != 0) {
    ok = false;
    e = errno;
  }
  if (ok) {
    struct stat st {};
    // past half of the reserve: reserve again
    if (::fstat(fd, &st) == 0 && st.st_blocks * 512 < st.st_size + kJournalReserve / 2) reserveJournal(fd);
  }
  ::close(fd);
  if (!ok) throw StoreError("cannot write the journal '" + path.string() + "': " + errnoText(n < 0 ? e : ENOSPC));
}

std::vector<JournalRecord> ResultsStore::readJournal() const {
  std::vector<JournalRecord> out;
  std::ifstream in(root_ / "journal", std::ios::binary);
  for (std::string line; std::getline(in, line);)
    if (auto r = parseJournalLine(line)) out.push_back(std::move(*r));
  return out;
}

void ResultsStore::rewriteJournal(const std::vector<JournalRecord>& keep) const {
  const fs::path path = root_ / "journal", tmp = root_ / ".journal.tmp";
  std::string text;
  for (const auto& r : keep) text += journalLine(r);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    throw StoreError("cannot create '" + tmp.string() + "': " + errnoText(e));
  }
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) && ::fsync(fd) == 0;
  const int e = errno;
  if (ok) reserveJournal(fd);
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e2 = ok ? errno : e;
    ::unlink(tmp.c_str());
    throw StoreError("cannot rewrite the journal '" + path.string() + "': " + errnoText(e2));
  }
  fsyncPath(root_, true);
}

bool ResultsStore::exists(const std::string& runId) const {
  if (!validRunId(runId)) return false;
  std::error_code ec;
  return fs::is_regular_file(pathOf(runId), ec);
}

void ResultsStore::write(const StoredRun& run) const {
  silenceHdf5();
  requireValid(run.runId);
  validateForWrite(run);
  const fs::path finalPath = pathOf(run.runId);
  const fs::path tmp = temporaryPathOf(run.runId);
  std::lock_guard lock(writeMutex());
  try {
    writeFile(tmp, run);
    fsyncPath(tmp, false);
    if (::rename(tmp.c_str(), finalPath.c_str()) != 0) {
      const int e = errno;
      throw StoreError("cannot rename '" + tmp.string() + "' to '" + finalPath.string() +
                       "': " + errnoText(e));
    }
  } catch (const StoreError& e) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw StoreError("run '" + run.runId + "': " + e.what());
  }
  if (!run.snapshots.empty()) {
    // the XDMF sidecar for ParaView, atomically too (it only describes the file's datasets)
    const fs::path xdmf = xdmfPathOf(run.runId);
    const fs::path xtmp = runsDir(root_) / ("." + run.runId + ".xdmf.tmp");
    {
      std::ofstream out(xtmp, std::ios::binary | std::ios::trunc);
      out << xdmfText(finalPath.filename().string(), run.snapshots, run.pelletModel);
      out.flush();
      if (!out) {
        std::error_code ignored;
        fs::remove(xtmp, ignored);
        throw StoreError("run '" + run.runId + "': cannot write '" + xtmp.string() + "'");
      }
    }
    try {
      fsyncPath(xtmp, false);
      if (::rename(xtmp.c_str(), xdmf.c_str()) != 0) {
        const int e = errno;
        throw StoreError("cannot rename '" + xtmp.string() + "': " + errnoText(e));
      }
    } catch (const StoreError& e) {
      std::error_code ignored;
      fs::remove(xtmp, ignored);
      fsyncPath(runsDir(root_), true);  // the .h5 is in place: make its rename durable anyway
      throw StoreError("run '" + run.runId + "': " + e.what());
    }
  }
  // the rename is durable once the folder's entry is on disk
  fsyncPath(runsDir(root_), true);
}

std::string snapshotName(std::size_t k) {
  std::string s = std::to_string(k);
  return s.size() < 5 ? std::string(5 - s.size(), '0') + s : s;
}

std::filesystem::path ResultsStore::xdmfPathOf(const std::string& runId) const {
  requireValid(runId);
  return runsDir(root_) / (runId + ".xdmf");
}

std::vector<solver::scenarios::ParticleSnapshot> ResultsStore::readSnapshots(const std::string& runId) const {
  const fs::path path = pathOf(runId);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw RunNotFound(runId);
  try {
    return readSnapshotsFile(path);
  } catch (const StoreError& e) {
    throw StoreError("run '" + runId + "': " + e.what());
  }
}

std::vector<solver::scenarios::ParticleSnapshot> readSnapshotsFile(const std::filesystem::path& path) {
  silenceHdf5();
  const std::string file = path.string();
  std::lock_guard lock(writeMutex());
  Handle f = check(H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose,
                   "cannot open '" + file + "' (not an HDF5 file or unreadable)");
  std::vector<solver::scenarios::ParticleSnapshot> out;
  if (!hasLink(f.get(), "snapshots")) return out;
  Handle g = check(H5Gopen2(f.get(), "snapshots", H5P_DEFAULT), H5Gclose, "cannot open /snapshots");
  for (std::size_t k = 0; hasLink(g.get(), snapshotName(k)); ++k) {
    Handle sg = check(H5Gopen2(g.get(), snapshotName(k).c_str(), H5P_DEFAULT), H5Gclose, "cannot open a snapshot");
    solver::scenarios::ParticleSnapshot s;
    s.time = readDoubleAttr(sg.get(), "time");
    auto vec3 = [&](const char* name) {
      const auto flat = readMatrix<double>(sg.get(), name, 3);
      std::vector<solver::Vec3> v(flat.size() / 3);
      for (std::size_t i = 0; i < v.size(); ++i) v[i] = solver::Vec3(flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]);
      return v;
    };
    s.position = vec3("position");
    s.velocity = vec3("velocity");
    s.angularVelocity = vec3("angular_velocity");
    const auto q = readMatrix<double>(sg.get(), "orientation", 4);
    for (std::size_t i = 0; i + 3 < q.size(); i += 4) s.orientation.emplace_back(q[i], q[i + 1], q[i + 2], q[i + 3]);
    s.radius = readMatrix<double>(sg.get(), "radius", 1);
    s.compressiveForce = readMatrix<double>(sg.get(), "compressive_force", 1);
    s.pellet = readMatrix<std::uint32_t>(sg.get(), "pellet_id", 1);
    s.wallVertices = vec3("wall_vertices");
    const auto t = readMatrix<std::uint32_t>(sg.get(), "wall_triangles", 3);
    for (std::size_t i = 0; i + 2 < t.size(); i += 3) s.wallTriangles.push_back({t[i], t[i + 1], t[i + 2]});
    s.wallOfTriangle = readMatrix<std::uint32_t>(sg.get(), "wall_of_triangle", 1);
    std::istringstream names(optionalStringAttr(sg.get(), "wall_names"));  // (none in older files)
    for (std::string line; std::getline(names, line);) s.wallNames.push_back(line);
    if (hasLink(sg.get(), "contact_ends")) {  // (files written before the force network have none)
      s.contactEnds = vec3("contact_ends");
      const auto sph = readMatrix<std::int32_t>(sg.get(), "contact_spheres", 2);
      for (std::size_t i = 0; i + 1 < sph.size(); i += 2) s.contactSpheres.push_back({sph[i], sph[i + 1]});
      s.contactWall = readMatrix<std::int32_t>(sg.get(), "contact_wall", 1);
      s.contactNormalForce = readMatrix<double>(sg.get(), "contact_normal_force", 1);
      s.contactTangentialForce = vec3("contact_tangential_force");
      const std::size_t nc = s.contactNormalForce.size();
      if (s.contactEnds.size() != 2 * nc || s.contactSpheres.size() != nc || s.contactWall.size() != nc ||
          s.contactTangentialForce.size() != nc)
        fail("snapshot " + snapshotName(k) + " has contact datasets of different lengths");
    }
    const std::size_t n = s.position.size();
    if (s.velocity.size() != n || s.angularVelocity.size() != n || s.radius.size() != n || s.pellet.size() != n ||
        s.compressiveForce.size() != n || s.orientation.size() != n || s.wallOfTriangle.size() != s.wallTriangles.size())
      fail("snapshot " + snapshotName(k) + " has datasets of different lengths");
    for (const auto& t : s.wallTriangles)
      if (t[0] >= s.wallVertices.size() || t[1] >= s.wallVertices.size() || t[2] >= s.wallVertices.size())
        fail("snapshot " + snapshotName(k) + " has a wall triangle beyond its vertices");
    out.push_back(std::move(s));
  }
  return out;
}

namespace {
std::string xmlEscaped(const std::string& text) {
  std::string out;
  for (const char c : text) {
    if (c == '&') out += "&amp;";
    else if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '"') out += "&quot;";
    else out += c;
  }
  return out;
}
}  // namespace

std::string xdmfText(const std::string& h5Name, const std::vector<solver::scenarios::ParticleSnapshot>& snaps,
                     const std::string& pelletModel) {
  std::ostringstream x;
  x.precision(17);  // the times exactly as stored
  enum Number { F64, U32, I32 };
  auto item = [&](const std::string& k, const char* ds, std::size_t rows, std::size_t cols, Number type) {
    x << "        <DataItem Dimensions=\"" << rows;
    if (cols > 1) x << " " << cols;
    x << "\" NumberType=\"" << (type == F64 ? "Float" : type == U32 ? "UInt" : "Int") << "\" Precision=\""
      << (type == F64 ? 8 : 4) << "\" Format=\"HDF\">" << h5Name << ":/snapshots/" << k << "/" << ds << "</DataItem>\n";
  };
  auto attribute = [&](const std::string& k, const char* name, const char* type, const char* center, std::size_t rows,
                       std::size_t cols, Number number) {
    x << "      <Attribute Name=\"" << name << "\" AttributeType=\"" << type << "\" Center=\"" << center << "\">\n";
    item(k, name, rows, cols, number);
    x << "      </Attribute>\n";
  };
  x << "<?xml version=\"1.0\" ?>\n<!-- pelletdem particle snapshots (pellet model " << pelletModel
    << "); open in ParaView (Xdmf3 reader) -->\n<Xdmf Version=\"3.0\">\n  <Domain>\n";
  // the walls first, the particles last (readers that take one collection take the last)
  x << "    <Grid Name=\"walls\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const auto& s = snaps[k];
    const std::string name = snapshotName(k);
    x << "    <Grid Name=\"walls_" << name << "\" GridType=\"Uniform\">\n      <Time Value=\"" << s.time << "\"/>\n"
      << "      <Topology TopologyType=\"Triangle\" NumberOfElements=\"" << s.wallTriangles.size() << "\">\n";
    item(name, "wall_triangles", s.wallTriangles.size(), 3, U32);
    x << "      </Topology>\n      <Geometry GeometryType=\"XYZ\">\n";
    item(name, "wall_vertices", s.wallVertices.size(), 3, F64);
    x << "      </Geometry>\n";
    attribute(name, "wall_of_triangle", "Scalar", "Cell", s.wallTriangles.size(), 1, U32);
    for (std::size_t w = 0; w < s.wallNames.size(); ++w)
      x << "      <Information Name=\"wall_" << w << "\" Value=\"" << xmlEscaped(s.wallNames[w]) << "\"/>\n";
    x << "    </Grid>\n";
  }
  x << "    </Grid>\n";
  // the force network: a line per contact (a snapshot without contacts has no grid: a
  // topology of no elements reads as an error)
  x << "    <Grid Name=\"contacts\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const auto& s = snaps[k];
    const std::size_t nc = s.contactNormalForce.size();
    if (nc == 0) continue;
    const std::string name = snapshotName(k);
    x << "    <Grid Name=\"contacts_" << name << "\" GridType=\"Uniform\">\n      <Time Value=\"" << s.time << "\"/>\n"
      << "      <Topology TopologyType=\"Polyline\" NumberOfElements=\"" << nc << "\" NodesPerElement=\"2\">\n";
    item(name, "contact_lines", nc, 2, U32);
    x << "      </Topology>\n      <Geometry GeometryType=\"XYZ\">\n";
    item(name, "contact_ends", 2 * nc, 3, F64);
    x << "      </Geometry>\n";
    attribute(name, "contact_normal_force", "Scalar", "Cell", nc, 1, F64);
    attribute(name, "contact_tangential_force", "Vector", "Cell", nc, 3, F64);
    attribute(name, "contact_wall", "Scalar", "Cell", nc, 1, I32);
    attribute(name, "contact_spheres", "Matrix", "Cell", nc, 2, I32);
    x << "    </Grid>\n";
  }
  x << "    </Grid>\n";
  x << "    <Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const auto& s = snaps[k];
    const std::string name = snapshotName(k);
    const std::size_t n = s.position.size();
    x << "    <Grid Name=\"particles_" << name << "\" GridType=\"Uniform\">\n      <Time Value=\"" << s.time
      << "\"/>\n      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n
      << "\" NodesPerElement=\"1\">\n";
    item(name, "vertex_index", n, 1, U32);
    x << "      </Topology>\n      <Geometry GeometryType=\"XYZ\">\n";
    item(name, "position", n, 3, F64);
    x << "      </Geometry>\n";
    attribute(name, "radius", "Scalar", "Node", n, 1, F64);
    attribute(name, "compressive_force", "Scalar", "Node", n, 1, F64);
    attribute(name, "pellet_id", "Scalar", "Node", n, 1, U32);
    attribute(name, "velocity", "Vector", "Node", n, 3, F64);
    attribute(name, "angular_velocity", "Vector", "Node", n, 3, F64);
    attribute(name, "orientation", "Matrix", "Node", n, 4, F64);
    x << "    </Grid>\n";
  }
  x << "    </Grid>\n  </Domain>\n</Xdmf>\n";
  return x.str();
}

StoredRun ResultsStore::read(const std::string& runId) const {
  return readRun(runId, true);
}

StoredRun ResultsStore::readRun(const std::string& runId, bool withSeries) const {
  silenceHdf5();
  const fs::path path = pathOf(runId);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw RunNotFound(runId);
  StoredRun run;
  try {
    run = readFile(path, withSeries);
  } catch (const StoreError& e) {
    throw StoreError("run '" + runId + "': " + e.what());
  }
  if (run.runId != runId)
    throw StoreError("run '" + runId + "': file '" + path.string() + "' holds run_id '" +
                     run.runId + "'");
  return run;
}

std::vector<StoredRun> ResultsStore::readAll(std::vector<std::string>* skipped, std::vector<DamagedRun>* damaged,
                                             bool withSeries) const {
  silenceHdf5();
  const fs::path runs = runsDir(root_);
  std::vector<std::string> ids;
  std::error_code ec;
  for (fs::directory_iterator it(runs, ec), end; !ec && it != end; it.increment(ec)) {
    const fs::path& p = it->path();
    const std::string name = p.filename().string();
    if (isTemporaryName(name) || p.extension() != ".h5") continue;
    const std::string id = p.stem().string();
    if (!validRunId(id)) {
      if (skipped) skipped->push_back(p.string() + ": file name is not a valid run id");
      continue;
    }
    ids.push_back(id);
  }
  if (ec) throw StoreError("cannot list store folder '" + runs.string() + "': " + ec.message());
  std::sort(ids.begin(), ids.end());
  std::vector<StoredRun> out;
  out.reserve(ids.size());
  for (const auto& id : ids) {
    try {
      out.push_back(readRun(id, withSeries));
    } catch (const StoreError& e) {
      if (skipped) skipped->push_back(e.what());
      if (damaged) {
        // the reason without the server's paths: a quoted path becomes "the file"
        std::string reason = e.what();
        for (std::size_t q = reason.find('\''); q != std::string::npos; q = reason.find('\'', q)) {
          const std::size_t r = reason.find('\'', q + 1);
          if (r == std::string::npos) break;
          if (reason.substr(q, r - q).find('/') != std::string::npos) {
            reason.replace(q, r - q + 1, "the file");
            q += 8;
          } else {
            q = r + 1;
          }
        }
        const std::string prefix = "run '" + id + "': ";
        if (reason.rfind(prefix, 0) == 0) reason = reason.substr(prefix.size());
        DamagedRun d{id, reason, ""};
        std::error_code tec;
        const auto mtime = fs::last_write_time(pathOf(id), tec);
        if (!tec) {
          const auto sys = std::chrono::time_point_cast<std::chrono::seconds>(
              mtime - fs::file_time_type::clock::now() + std::chrono::system_clock::now());
          d.modifiedAt = isoTimestamp(sys);  // (whole seconds: .000)
        }
        damaged->push_back(std::move(d));
      }
    }
  }
  return out;
}

}  // namespace pelletdem::server
