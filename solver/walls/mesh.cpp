#include "solver/walls/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>
#include <unordered_map>

namespace pelletdem::solver {

void TriangleMesh::addTriangle(const Vec3& a, const Vec3& b, const Vec3& c) {
  const auto base = static_cast<std::uint32_t>(vertices.size());
  vertices.push_back(a);
  vertices.push_back(b);
  vertices.push_back(c);
  triangles.push_back({base, base + 1, base + 2});
}

void TriangleMesh::addQuad(const Vec3& a, const Vec3& b, const Vec3& c, const Vec3& d) {
  addTriangle(a, b, c);
  addTriangle(a, c, d);
}

void TriangleMesh::append(const TriangleMesh& other) {
  const auto base = static_cast<std::uint32_t>(vertices.size());
  vertices.insert(vertices.end(), other.vertices.begin(), other.vertices.end());
  for (auto t : other.triangles) triangles.push_back({t[0] + base, t[1] + base, t[2] + base});
}

void TriangleMesh::weld(double tolerance) {
  // Quantise to a grid of `tolerance`; look in neighbouring keys too so near-boundary pairs merge.
  const double q = tolerance > 0 ? tolerance : 1e-12;
  std::map<std::array<long long, 3>, std::uint32_t> index;
  std::vector<Vec3> out;
  std::vector<std::uint32_t> remap(vertices.size());
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    const Vec3& v = vertices[i];
    std::array<long long, 3> key{std::llround(v.x() / q), std::llround(v.y() / q),
                                 std::llround(v.z() / q)};
    std::uint32_t found = kInvalidIndex;
    for (int dx = -1; dx <= 1 && found == kInvalidIndex; ++dx)
      for (int dy = -1; dy <= 1 && found == kInvalidIndex; ++dy)
        for (int dz = -1; dz <= 1 && found == kInvalidIndex; ++dz) {
          auto it = index.find({key[0] + dx, key[1] + dy, key[2] + dz});
          if (it != index.end() && (out[it->second] - v).norm() <= tolerance) found = it->second;
        }
    if (found == kInvalidIndex) {
      found = static_cast<std::uint32_t>(out.size());
      out.push_back(v);
      index.emplace(key, found);
    }
    remap[i] = found;
  }
  std::vector<std::array<std::uint32_t, 3>> tris;
  for (auto t : triangles) {
    std::array<std::uint32_t, 3> n{remap[t[0]], remap[t[1]], remap[t[2]]};
    if (n[0] == n[1] || n[1] == n[2] || n[0] == n[2]) continue;
    tris.push_back(n);
  }
  vertices = std::move(out);
  triangles = std::move(tris);
}

Vec3 TriangleMesh::normal(std::size_t t) const {
  const auto& tr = triangles[t];
  const Vec3 n = (vertices[tr[1]] - vertices[tr[0]]).cross(vertices[tr[2]] - vertices[tr[0]]);
  const double l = n.norm();
  return l > 0 ? Vec3(n / l) : Vec3::UnitZ();
}

double TriangleMesh::area() const {
  double a = 0;
  for (const auto& t : triangles)
    a += 0.5 * (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]).norm();
  return a;
}

bool TriangleMesh::isClosed() const {
  // Each directed edge must appear once and its reverse once.
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> directed;
  for (const auto& t : triangles)
    for (int k = 0; k < 3; ++k) ++directed[{t[k], t[(k + 1) % 3]}];
  for (const auto& [e, n] : directed) {
    if (n != 1) return false;
    auto it = directed.find({e.second, e.first});
    if (it == directed.end() || it->second != 1) return false;
  }
  return !triangles.empty();
}

double TriangleMesh::signedVolume() const {
  double v = 0;
  for (const auto& t : triangles)
    v += vertices[t[0]].dot(vertices[t[1]].cross(vertices[t[2]])) / 6.0;
  return v;
}

namespace {
TriangleMesh parseAscii(const std::string& data, const std::string& what) {
  std::istringstream in(data);
  std::string tok;
  TriangleMesh m;
  std::vector<Vec3> loop;
  std::size_t facets = 0;
  while (in >> tok) {
    if (tok == "vertex") {
      Vec3 v;
      if (!(in >> v.x() >> v.y() >> v.z()))
        throw SetupError(what + ": not an STL file (bad vertex after facet " +
                         std::to_string(facets) + ")");
      if (!v.allFinite()) throw SetupError(what + ": STL vertex is not finite");
      loop.push_back(v);
    } else if (tok == "endloop") {
      if (loop.size() != 3)
        throw SetupError(what + ": STL facet " + std::to_string(facets) + " has " +
                         std::to_string(loop.size()) + " vertices, expected 3");
      m.addTriangle(loop[0], loop[1], loop[2]);
      loop.clear();
      ++facets;
    }
  }
  if (facets == 0) throw SetupError(what + ": not an STL file (no facets)");
  return m;
}
}  // namespace

TriangleMesh readStlFromString(const std::string& data, const std::string& what) {
  TriangleMesh m;
  const bool looksAscii = data.size() >= 5 && data.compare(0, 5, "solid") == 0 &&
                          data.find("facet") != std::string::npos;
  if (looksAscii) {
    m = parseAscii(data, what);
  } else {
    if (data.size() < 84) throw SetupError(what + ": not an STL file (too short)");
    std::uint32_t n = 0;
    std::memcpy(&n, data.data() + 80, 4);
    if (n == 0 || data.size() != 84 + static_cast<std::size_t>(n) * 50)
      throw SetupError(what + ": not an STL file (binary size does not match its " +
                       std::to_string(n) + " triangles)");
    for (std::uint32_t i = 0; i < n; ++i) {
      float f[12];
      std::memcpy(f, data.data() + 84 + static_cast<std::size_t>(i) * 50, sizeof f);
      Vec3 v[3];
      for (int k = 0; k < 3; ++k) v[k] = Vec3(f[3 + 3 * k], f[4 + 3 * k], f[5 + 3 * k]);
      for (auto& x : v)
        if (!x.allFinite()) throw SetupError(what + ": STL vertex is not finite");
      m.addTriangle(v[0], v[1], v[2]);
    }
  }
  double scale = 0;
  for (const auto& v : m.vertices) scale = std::max(scale, v.cwiseAbs().maxCoeff());
  m.weld(std::max(1e-12, scale * 1e-7));
  if (m.triangles.empty()) throw SetupError(what + ": STL has only degenerate triangles");
  return m;
}

TriangleMesh readStl(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw SetupError("cannot open STL file '" + path + "'");
  std::ostringstream s;
  s << f.rdbuf();
  return readStlFromString(s.str(), path);
}

void writeStl(const TriangleMesh& mesh, std::ostream& out, const std::string& name) {
  out << "solid " << name << "\n" << std::setprecision(9);
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    const Vec3 n = mesh.normal(t);
    out << "  facet normal " << n.x() << ' ' << n.y() << ' ' << n.z() << "\n    outer loop\n";
    for (auto vi : mesh.triangles[t]) {
      const Vec3& v = mesh.vertices[vi];
      out << "      vertex " << v.x() << ' ' << v.y() << ' ' << v.z() << "\n";
    }
    out << "    endloop\n  endfacet\n";
  }
  out << "endsolid " << name << "\n";
}

void writeStl(const TriangleMesh& mesh, const std::string& path, const std::string& name) {
  std::ofstream f(path);
  if (!f) throw SetupError("cannot write STL file '" + path + "'");
  writeStl(mesh, f, name);
}

double WallMotion::angleAt(double t) const {
  if (kind != Kind::Rotation && kind != Kind::Hinge) return 0;
  const double te = std::clamp(t, startTime, stopTime) - startTime;
  double a = angularVelocity * te;
  if (kind == Kind::Hinge) a = std::clamp(a, -std::abs(maxAngle), std::abs(maxAngle));
  return a;
}

Vec3 WallMotion::displacementAt(double t) const {
  if (kind != Kind::Translation) return Vec3::Zero();
  return velocity * (std::clamp(t, startTime, stopTime) - startTime);
}

double WallMotion::currentAngularSpeed(double t) const {
  if (kind != Kind::Rotation && kind != Kind::Hinge) return 0;
  if (t < startTime || t >= stopTime) return 0;
  if (kind == Kind::Hinge && std::abs(angularVelocity * (t - startTime)) >= std::abs(maxAngle))
    return 0;
  return angularVelocity;
}

Vec3 WallMotion::currentVelocity(double t) const {
  if (kind != Kind::Translation || t < startTime || t >= stopTime) return Vec3::Zero();
  return velocity;
}


}  // namespace pelletdem::solver
