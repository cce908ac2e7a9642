// Renumbering the world: escaped bodies removed, the spatial (slab-Morton) reorder. Every store
// is gathered through its column list (SphereStore/BodyStore::forEachColumn), the bonds follow
// their pellets, then the neighbour lists are rebuilt with their history carried by the map.
// Reads and writes: every store and list. Pre: between steps. Post: the lists match the new
// numbering (rebuildNeighbors ran); pellet ids are unchanged.
#include "solver/simulation.hpp"

#include <algorithm>
#include <sstream>

namespace pelletdem::solver {

namespace {
std::string vecStr(const Vec3& v) {
  std::ostringstream s;
  s << "(" << v.x() << ", " << v.y() << ", " << v.z() << ")";
  return s.str();
}
}  // namespace


void Simulation::handleEscapes(std::size_t lo, std::size_t hi) {
  // (called when a step's escape bits stop the run: a non-finite state, or an escape under Fail;
  // under Remove, escaped bodies are taken out at the next rebuild: removeEscapedBodies)
  const auto n = std::min(hi, bodies_.size());
  for (std::size_t b = lo; b < n; ++b) {
    const Vec3& x = bodies_.position[b];
    if (!x.allFinite() || !bodies_.velocity[b].allFinite())
      throw SimulationError("non-finite state of body " + std::to_string(b) + " at t = " +
                            std::to_string(time_) + " s (time step unstable?)");
    if (outsideDomain(x) && config_.escape == SimulationConfig::EscapePolicy::Fail)
      throw SimulationError("particle escaped: body " + std::to_string(b) + " at " + vecStr(x) +
                            " m left the domain at t = " + std::to_string(time_) + " s");
  }
}

bool Simulation::removeEscapedBodies() {
  std::vector<BodyIndex> escaped;
  for (std::size_t b = 0; b < bodies_.size(); ++b)
    if (outsideDomain(bodies_.position[b])) escaped.push_back(static_cast<BodyIndex>(b));
  if (escaped.empty()) return false;
  removeBodies(std::move(escaped));
  return true;
}

void Simulation::removeBodies(std::vector<BodyIndex> gone) {
  if (gone.empty()) return;
  std::sort(gone.begin(), gone.end());
  gone.erase(std::unique(gone.begin(), gone.end()), gone.end());
  const std::size_t nb = bodies_.size();
  std::vector<std::uint8_t> dropBody(nb, 0);
  for (auto b : gone) dropBody.at(b) = 1;
  std::vector<BodyIndex> keep;
  keep.reserve(nb - gone.size());
  for (std::size_t b = 0; b < nb; ++b)
    if (!dropBody[b]) keep.push_back(static_cast<BodyIndex>(b));
  removedBodies_ += gone.size();
  applyBodyOrder(keep);
}

namespace {
/// The bits of v (up to 21) spread `stride` apart: bit b goes to bit stride * b.
std::uint64_t spreadBits(std::uint64_t v, int stride) {
  std::uint64_t out = 0;
  for (int b = 0; b < 21; ++b) out |= ((v >> b) & 1u) << (stride * b);
  return out;
}

/// A body's place in the space-filling order: its cell's slab along `axis` (one cell thick),
/// then the Z-order (Morton) code of the two other coordinates in the slab. Cells close in
/// space get close codes, as with a 3D Morton code, and a contiguous range of the order, a
/// thread's share, is bounded by slab planes across `axis` (with a step inside one slab), where
/// 3D Morton ranges are unions of blocks with about twice their surface: drum-6000's candidate
/// pairs across a thread boundary, a horizontal plane there, ~570 against 871-1095 for 3D Morton.
std::uint64_t slabMortonCode(const std::array<long long, 3>& c, int axis) {
  const int a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
  return static_cast<std::uint64_t>(c[axis]) << 42 | spreadBits(static_cast<std::uint64_t>(c[a1]), 2) |
         spreadBits(static_cast<std::uint64_t>(c[a2]), 2) << 1;
}
}  // namespace

int Simulation::slabAxis() const {
  // Gravity's axis: the slabs are horizontal layers, and the threads' ranges are cut across
  // the height, through the beds on the belts and the falling stream alike. (Measured on two
  // threads: drum-6000 -10 %, the quick sloped chute -1 % against 3D Morton ranges;
  // choosing, at each reorder, the axis whose planes the fewest pairs cross was better for the
  // drum, -16 %, and 8 % worse in the chute, as slabs across the belts' width were.) From the
  // config alone: the same order for any thread count.
  const Vec3 g = config_.gravity.cwiseAbs();
  int axis = 2;
  for (int d : {0, 1})
    if (g[d] > g[axis]) axis = d;
  return axis;
}

bool Simulation::reorderBySpace() {
  // Units are runs of consecutive bodies of one pellet (a bonded pellet's spheres stay
  // contiguous, as the bond groups need); each moves as a whole, ordered by the slab-Morton code
  // of its first body's cell, ties by its old place (deterministic).
  const std::size_t nb = bodies_.size();
  const int axis = slabAxis();
  std::vector<std::array<std::uint64_t, 3>> units;  // (code, first body, end body)
  for (std::size_t b = 0; b < nb;) {
    const std::uint32_t p = spheres_.pellet[bodies_.firstSphere[b]];
    std::size_t e = b + 1;
    while (e < nb && spheres_.pellet[bodies_.firstSphere[e]] == p) ++e;
    units.push_back({slabMortonCode(grid_.coordsOfKey(cellKey(bodies_.position[b])), axis), b, e});
    b = e;
  }
  if (std::is_sorted(units.begin(), units.end())) return false;
  std::sort(units.begin(), units.end());
  std::vector<BodyIndex> order;
  order.reserve(nb);
  for (const auto& u : units)
    for (std::uint64_t b = u[1]; b < u[2]; ++b) order.push_back(static_cast<BodyIndex>(b));
  applyBodyOrder(order);
  return true;
}

namespace {
/// v[i] = old v[newToOld[i]], through one temporary of v's size (field by field, so that a
/// reorder of a million-sphere world never holds a second copy of all of its stores), on
/// `threads` threads
template <class T>
void gatherInto(std::vector<T>& v, const std::vector<std::uint32_t>& newToOld, int threads) {
  std::vector<T> out(newToOld.size());
  const auto n = static_cast<std::ptrdiff_t>(out.size());
#pragma omp parallel for schedule(static) num_threads(threads)
  for (std::ptrdiff_t i = 0; i < n; ++i) out[i] = v[newToOld[i]];
  v.swap(out);
}
}  // namespace

void Simulation::applyBodyOrder(const std::vector<BodyIndex>& order) {
  const std::size_t nb = bodies_.size(), ns = spheres_.size();
  std::vector<std::uint32_t> bodyOldToNew(nb, kInvalidIndex), sphereNewToOld, newFirst;
  sphereNewToOld.reserve(ns);
  newFirst.reserve(order.size());
  // each pellet's rank in the new order: bonds follow their pellets, in their old order within one
  std::vector<std::uint32_t> pelletRank(nextPellet_, kInvalidIndex);
  std::uint32_t ranks = 0;
  for (std::size_t k = 0; k < order.size(); ++k) {
    const BodyIndex b = order[k];
    bodyOldToNew[b] = static_cast<std::uint32_t>(k);
    newFirst.push_back(static_cast<std::uint32_t>(sphereNewToOld.size()));
    for (std::uint32_t s = bodies_.firstSphere[b]; s < bodies_.firstSphere[b] + bodies_.sphereCount[b]; ++s) {
      sphereNewToOld.push_back(s);
      if (pelletRank[spheres_.pellet[s]] == kInvalidIndex) pelletRank[spheres_.pellet[s]] = ranks++;
    }
  }
  std::vector<std::uint32_t> sphereOldToNew(ns, kInvalidIndex);
  for (std::size_t i = 0; i < sphereNewToOld.size(); ++i) sphereOldToNew[sphereNewToOld[i]] = static_cast<std::uint32_t>(i);
  const std::vector<std::uint32_t> bodyNewToOld(order.begin(), order.end());
  const int team = teamSize();
  BodyStore::forEachColumn(bodies_, [&](const char*, auto& column, BodyStore::Column kind) {
    if (kind != BodyStore::Column::Index) gatherInto(column, bodyNewToOld, team);
  });
  bodies_.firstSphere = std::move(newFirst);
  SphereStore::forEachColumn(spheres_, [&](const char*, auto& column) { gatherInto(column, sphereNewToOld, team); });
  for (auto& b : spheres_.body) b = bodyOldToNew[b];
  // bonds whose spheres both survive, grouped in the new pellet order
  std::vector<std::uint32_t> bondOrder;
  for (std::size_t k = 0; k < bonds_.size(); ++k)
    if (sphereOldToNew[bonds_.a[k]] != kInvalidIndex && sphereOldToNew[bonds_.b[k]] != kInvalidIndex)
      bondOrder.push_back(static_cast<std::uint32_t>(k));
  std::stable_sort(bondOrder.begin(), bondOrder.end(), [&](std::uint32_t x, std::uint32_t y) {
    auto rank = [&](std::uint32_t k) { return pelletRank[spheres_.pellet[sphereOldToNew[bonds_.a[k]]]]; };
    return rank(x) < rank(y);
  });
  BondStore nbonds;
  std::size_t broken = 0;
  for (const std::uint32_t k : bondOrder) {
    const BondType& t = bonds_.typeOf(k);
    nbonds.add(sphereOldToNew[bonds_.a[k]], sphereOldToNew[bonds_.b[k]], t.radius, bonds_.restLength[k], t.params);
    const std::size_t q = nbonds.size() - 1;
    nbonds.normalForce[q] = bonds_.normalForce[k];
    nbonds.shearForce[q] = bonds_.shearForce[k];
    nbonds.twistMoment[q] = bonds_.twistMoment[k];
    nbonds.bendMoment[q] = bonds_.bendMoment[k];
    nbonds.broken[q] = bonds_.broken[k];
    broken += bonds_.broken[k];
  }
  bonds_ = std::move(nbonds);
  brokenBonds_ = broken;
  bondIncidenceDirty_ = true;
  rebuildNeighbors(&sphereNewToOld);  // (which also takes the positions at rebuild anew)
}

}  // namespace pelletdem::solver
