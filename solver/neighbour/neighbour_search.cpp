// The broad phase: periodic wrap, the sparse cell grid, the half Verlet list with its contact
// history carried over, the reverse incidence, and the wall candidates with their slots.
// Reads: positions, radii, bodies, pellets, bonds (exclusions), walls. Writes: the grid, the pair
// lists (pairStart_, pairJ_, pairShift_, pairSpring_, pairActive_, pairConst_, pairOwner_,
// revStart_/revPair_), the wall candidates and slots, positionAtRebuild_.
// Pre: between steps (no parallel region). Post: every pair within r_i + r_j + skin and every
// triangle within r + wall skin of a sphere is listed; histories follow their pairs.
#include "solver/simulation.hpp"

#include "solver/neighbour/pair_search_kernel.hpp"

#include <algorithm>

#include <omp.h>

namespace pelletdem::solver {

namespace {
// One empty buffer per thread of a team (cleared all, also those of threads the runtime does
// not give; kept across rebuilds, so no allocation once they have grown).
template <class Buffers>
void clearThreadBuffers(Buffers& buffers, int team) {
  if (buffers.size() < static_cast<std::size_t>(team)) buffers.resize(team);
  for (auto& b : buffers) b.items.clear();
}
}  // namespace


void Simulation::wrapPeriodic() {
  // A pellet moves as a whole (its bonds and clump stay intact): the shift that brings its first
  // sphere's body into [min, max) along each periodic axis moves all of its bodies and spheres.
  const std::size_t ns = spheres_.size();
  std::size_t s = 0;
  while (s < ns) {
    std::size_t e = s + 1;
    while (e < ns && spheres_.pellet[e] == spheres_.pellet[s]) ++e;
    const Vec3 shift = periodicShift(bodies_.position[spheres_.body[s]]);
    if (!shift.isZero(0)) {
      BodyIndex last = kInvalidIndex;
      for (std::size_t k = s; k < e; ++k) {
        spheres_.position[k] += shift;
        if (spheres_.body[k] != last) bodies_.position[spheres_.body[k]] += shift;
        last = spheres_.body[k];
      }
    }
    s = e;
  }
}

Vec3 Simulation::periodicShift(const Vec3& x) const {
  Vec3 shift = Vec3::Zero();
  for (int d = 0; d < 3; ++d)
    if (config_.periodic[d]) shift[d] = -period_[d] * std::floor((x[d] - config_.domainMin[d]) / period_[d]);
  return shift;
}

std::uint64_t Simulation::cellKey(const Vec3& x) const {
  return grid_.key(periodic_ ? Vec3(x + periodicShift(x)) : x);
}

bool Simulation::pairExcluded(SphereIndex i, SphereIndex j) const {
  if (spheres_.body[i] == spheres_.body[j]) return true;
  if (spheres_.pellet[i] != spheres_.pellet[j] || sphereBondStart_.empty()) return false;
  for (std::uint32_t k = sphereBondStart_[i]; k < sphereBondStart_[i + 1]; ++k) {
    const std::uint32_t bi = sphereBonds_[k];
    if (!bonds_.broken[bi] && (bonds_.a[bi] == j || bonds_.b[bi] == j)) return true;
  }
  return false;
}

bool Simulation::needsRebuild() const {
  if (forceRebuild_) return true;
  if (positionAtRebuild_.size() != spheres_.size()) return true;
  Displacements moved;  // (before a run: one pass, serial)
  for (std::size_t i = 0; i < spheres_.size(); ++i) moved.add(spheres_.position[i] - positionAtRebuild_[i]);
  return rebuildDue(moved);
}

bool Simulation::rebuildDue(const Displacements& d, const WallWork* view) const {
  // a pair not in the lists was >= r_i + r_j + skin apart: it touches only after a relative
  // displacement |d_i - d_j| > skin, and |d_i - d_j| <= 2 max |d| and <= |hi - lo|
  const double maxDisp = std::sqrt(d.max2);
  // (std::min keeps the first on a NaN: a non-finite sphere is left to the escape check)
  const double relative = std::min(2 * maxDisp, (d.hi - d.lo).norm());
  return forceRebuild_ || relative > skin_ || wallsMovedTooFar(maxDisp, view);
}

void Simulation::rebuildNeighbors(const std::vector<std::uint32_t>* newToOld) {
  ++rebuilds_;
  rebalanceThreads();
  const std::size_t n = spheres_.size();
  skin_ = config_.skin > 0 ? config_.skin : config_.skinPerRadius * maxRadius_;
  const double cellSize = std::max(2 * maxRadius_ + skin_, 1e-6);
  if (cellSize != grid_.cellSize || gridOrigin_ != config_.domainMin) {
    grid_.origin = config_.domainMin;
    grid_.cellSize = cellSize;
    const Vec3 extent = config_.domainMax - config_.domainMin;
    for (int d = 0; d < 3; ++d) {
      // a periodic axis has whole cells only (the last one takes the remainder) so that they
      // tile the period; at least 3, or a cell's two neighbours would be one cell
      grid_.dims[d] = std::max(1LL, static_cast<long long>(config_.periodic[d] ? std::floor(extent[d] / cellSize)
                                                                                : std::ceil(extent[d] / cellSize)));
      if (config_.periodic[d] && grid_.dims[d] < 3)
        throw SetupError("periodic direction " + std::string(1, "xyz"[d]) + ": the domain's extent " +
                         std::to_string(extent[d]) + " m must be at least 3 cells = 3 x (largest diameter + skin) = " +
                         std::to_string(3 * cellSize) + " m");
    }
    if (static_cast<double>(grid_.dims[0]) * grid_.dims[1] * grid_.dims[2] > 4e18)
      throw SetupError("domain too large for the cell grid; shrink the domain");
    gridOrigin_ = config_.domainMin;
    staticBinsDirty_ = true;
  }

  if (periodic_) wrapPeriodic();
  // spheres into cells: sort by cell key (deterministic; cost independent of empty cells)
  sphereCell_.resize(n);
  {
    auto& entries = cellEntries_;
    entries.resize(n);
    // (a pellet is wrapped as a whole, so a sphere may stick out of a periodic side: its cell
    // is that of its image x + sphereWrap_, a multiple of the period on each axis)
    if (periodic_) sphereWrap_.resize(n);
#pragma omp parallel for schedule(static) num_threads(teamSize())
    for (std::size_t i = 0; i < n; ++i) {
      if (periodic_) {
        sphereWrap_[i] = periodicShift(spheres_.position[i]);
        sphereCell_[i] = grid_.key(Vec3(spheres_.position[i] + sphereWrap_[i]));
      } else {
        sphereCell_[i] = grid_.key(spheres_.position[i]);
      }
      entries[i] = {sphereCell_[i], static_cast<std::uint32_t>(i)};
    }
    // (the bins are walked in key order; only the pair search's wrapped cells look a key up)
    sphereBins_.buildFromAscendingValues(entries, cellEntriesScratch_, teamSize(), periodic_);
    // the members' images and radii in cell order: the pair search reads its candidates as a
    // contiguous stream instead of gathering positions by sphere index
    // (and each sphere's cell, as an index of the occupied cells: the wall candidates below)
    const auto& members = sphereBins_.values();
    cellSpheres_.resize(n);
    sphereBin_.resize(n);
    const auto ncells = static_cast<std::ptrdiff_t>(sphereBins_.cells());
#pragma omp parallel for schedule(static) num_threads(teamSize())
    for (std::ptrdiff_t u = 0; u < ncells; ++u) {
      for (std::uint32_t q = sphereBins_.begin(static_cast<std::uint32_t>(u)); q < sphereBins_.end(static_cast<std::uint32_t>(u)); ++q) {
        const std::uint32_t s = members[q];
        const Vec3 x = periodic_ ? Vec3(spheres_.position[s] + sphereWrap_[s]) : spheres_.position[s];
        cellSpheres_[q] = {x.x(), x.y(), x.z(), spheres_.radius[s]};
        sphereBin_[s] = static_cast<std::uint32_t>(u);
      }
    }
  }

  // bond incidence
  // (also when spheres were added since: a sphere or clump added to a world with bonds has no
  // incidence entry and no bond accumulator yet)
  const bool bondArraysShort = bonds_.size() > 0 && (sphereBondStart_.size() != n + 1 || bondSphereForce_.size() != n);
  if (bondIncidenceDirty_ || bondArraysShort) {
    sphereBondStart_.assign(n + 1, 0);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      ++sphereBondStart_[bonds_.a[b] + 1];
      ++sphereBondStart_[bonds_.b[b] + 1];
    }
    for (std::size_t i = 0; i < n; ++i) sphereBondStart_[i + 1] += sphereBondStart_[i];
    sphereBonds_.resize(sphereBondStart_[n]);
    std::vector<std::uint32_t> fill(sphereBondStart_.begin(), sphereBondStart_.end() - 1);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      sphereBonds_[fill[bonds_.a[b]]++] = static_cast<std::uint32_t>(b);
      sphereBonds_[fill[bonds_.b[b]]++] = static_cast<std::uint32_t>(b);
    }
    // bond groups: runs of consecutive bonds of one pellet. A pellet's bonds join only its own
    // spheres, so each group owns its spheres' bond accumulators and the groups can be summed in
    // parallel without atomics, always in the same order (results independent of threads).
    bondGroupStart_.clear();
    std::vector<std::uint8_t> seen(nextPellet_ + 1, 0);
    for (std::size_t b = 0; b < bonds_.size(); ++b) {
      const std::uint32_t p = spheres_.pellet[bonds_.a[b]];
      if (spheres_.pellet[bonds_.b[b]] != p)
        throw std::logic_error("bond joins spheres of two pellets");
      if (b == 0 || spheres_.pellet[bonds_.a[b - 1]] != p) {
        if (p < seen.size() && seen[p]) throw std::logic_error("bonds of a pellet are not contiguous");
        if (p < seen.size()) seen[p] = 1;
        bondGroupStart_.push_back(static_cast<std::uint32_t>(b));
      }
    }
    bondGroupStart_.push_back(static_cast<std::uint32_t>(bonds_.size()));
    // each group's spheres as one index range (a pellet's spheres are contiguous), to clear the
    // group's sums with one sweep instead of four stores per bond
    const std::size_t ng = bondGroupStart_.size() - 1;
    bondGroupSpheres_.assign(ng, {0, 0});
    for (std::size_t g = 0; g < ng; ++g) {
      SphereIndex lo = bonds_.a[bondGroupStart_[g]], hi = lo;
      for (std::uint32_t k = bondGroupStart_[g]; k < bondGroupStart_[g + 1]; ++k) {
        lo = std::min({lo, bonds_.a[k], bonds_.b[k]});
        hi = std::max({hi, bonds_.a[k], bonds_.b[k]});
      }
      const std::uint32_t p = spheres_.pellet[lo];
      for (SphereIndex i = lo; i <= hi; ++i)
        if (spheres_.pellet[i] != p) throw std::logic_error("spheres of a bonded pellet are not contiguous");
      bondGroupSpheres_[g] = {lo, hi + 1};
    }
    bondSphereForce_.assign(n, Vec3::Zero());
    bondSphereTorque_.assign(n, Vec3::Zero());
    bondIncidenceDirty_ = false;
  }

  // half Verlet list: j > i within r_i + r_j + skin, not excluded (searchCandidatePairs); each
  // thread collects its pairs, then they are sorted into each sphere's list by j, a unique
  // order whatever the discovery order, so any schedule gives the same lists.
  const int team = teamSize();
  // Each thread sorts the pairs it finds into team buckets by i (bucket b: i in [n b / team,
  // n (b + 1) / team)), so that thread b then counts and places bucket b's pairs alone: the
  // lists are filled in parallel (serial, this was an eighth of a dense chute's rebuild).
  clearThreadBuffers(foundPairs_, team * team);
  std::array<std::uint32_t, kMaxFillBuckets + 1> bucketEnd{};
  const int buckets = std::min(team, kMaxFillBuckets);
  for (int b = 0; b < buckets; ++b)
    bucketEnd[b] = static_cast<std::uint32_t>(n * static_cast<std::size_t>(b + 1) / static_cast<std::size_t>(buckets));
  // the new lists are built in the previous rebuild's arrays (kept as scratch: no allocation
  // once they have grown), then swapped in
  std::vector<std::uint32_t>& newStart = scratchStart_;
  newStart.assign(n + 1, 0);
  const auto sn = static_cast<std::ptrdiff_t>(n);
  searchCandidatePairs(team, bucketEnd.data());
  // bucket b's pairs from every thread, in thread order (any order gives the same lists)
  auto forBucket = [&](int b, auto&& f) {
    for (int t = 0; t < team; ++t)
      for (const FoundPair& p : foundPairs_[static_cast<std::size_t>(t) * team + b].items) f(p);
  };
#pragma omp parallel for schedule(static, 1) num_threads(team)
  for (int b = 0; b < buckets; ++b) forBucket(b, [&](const FoundPair& f) { ++newStart[f.i + 1]; });
  for (std::size_t i = 0; i < n; ++i) newStart[i + 1] += newStart[i];
  const std::size_t np = newStart[n];
  // (every element of these is written below: the fill writes j and the shift, the history
  // pass the spring and the flag)
  std::vector<std::uint32_t>& newJ = scratchJ_;
  std::vector<Vec3>& newSpring = scratchSpring_;
  std::vector<std::uint8_t>& newActive = scratchActive_;
  std::vector<Vec3>& newShift = scratchShift_;
  std::vector<PairConstants>& newConst = scratchConst_;
  // (none while every pair's constants are the same; computed for every pair when they were not
  // kept before: a new shape joined)
  const bool constPerPair = !pairConstantsUniform();
  const bool constCarried = constPerPair && pairConst_.size() == pairJ_.size();
  newJ.resize(np);
  newConst.resize(constPerPair ? np : 0);
  newSpring.resize(np);
  newActive.resize(np);
  newShift.resize(periodic_ ? np : 0);
  {
    // each sphere's list sorted by j, with the shifts along (one image per j): insertion sort in
    // place, the lists are short; `fill` is each sphere's write position (a bucket's spheres
    // are its thread's alone)
    std::vector<std::uint32_t>& fill = scratchFill_;
    fill.assign(newStart.begin(), newStart.end() - 1);
#pragma omp parallel for schedule(static, 1) num_threads(team)
    for (int bk = 0; bk < buckets; ++bk)
      forBucket(bk, [&](const FoundPair& f) {
        const std::uint32_t b = newStart[f.i];
        std::uint32_t k = fill[f.i]++;
        for (; k > b && newJ[k - 1] > f.j; --k) {
          newJ[k] = newJ[k - 1];
          if (periodic_) newShift[k] = newShift[k - 1];
        }
        newJ[k] = f.j;
        if (periodic_) {
          // the images' cells are the code's shift apart; each sphere's own wrap on top (all
          // exact multiples of the period)
          newShift[k] = cellShiftVector(f.cellShift) + sphereWrap_[f.j] - sphereWrap_[f.i];
        }
      });
  }

  // carry the tangential history over (no hashing: short sorted lists, searched at rebuild only)
  {
    const std::size_t oldN = pairStart_.empty() ? 0 : pairStart_.size() - 1;
    // spheres added since the last rebuild (old index >= oldN) have no history yet
    auto oldIndex = [&](std::uint32_t i) -> std::uint32_t {
      const std::uint32_t o = newToOld ? (*newToOld)[i] : i;
      return o < oldN ? o : kInvalidIndex;
    };
    // (a pair's constants depend on its spheres alone, symmetrically to the bit: carried too)
    auto findOld = [&](std::uint32_t oi, std::uint32_t oj) -> std::uint32_t {
      if (oi == kInvalidIndex || oj == kInvalidIndex) return kInvalidIndex;
      const auto b = pairJ_.begin() + pairStart_[oi], e = pairJ_.begin() + pairStart_[oi + 1];
      const auto it = std::lower_bound(b, e, oj);
      return it == e || *it != oj ? kInvalidIndex : static_cast<std::uint32_t>(it - pairJ_.begin());
    };
    auto carry = [&](std::uint32_t i, std::uint32_t k, std::uint32_t old, bool reversed) {
      if (old == kInvalidIndex) {  // a new pair
        newSpring[k] = Vec3::Zero();
        newActive[k] = 0;
        if (constPerPair) newConst[k] = pairConstants(i, newJ[k]);
        return;
      }
      newSpring[k] = reversed ? Vec3(-pairSpring_[old]) : pairSpring_[old];
      newActive[k] = pairActive_[old];
      if (constCarried) newConst[k] = pairConst_[old];
      else if (constPerPair) newConst[k] = pairConstants(i, newJ[k]);
    };
    // a renumbering that keeps the order (escaped bodies removed, the rest in their order):
    // old j ascends with new j, and i < j holds in both, as without one
    const bool orderKept = newToOld && std::is_sorted(newToOld->begin(), newToOld->end());
#pragma omp parallel for schedule(dynamic, 256) num_threads(teamSize())
    for (std::ptrdiff_t si = 0; si < sn; ++si) {
      const auto i = static_cast<std::uint32_t>(si);
      if (!newToOld || orderKept) {
        // i's old and new lists, both sorted by j, side by side (j > i in both: no pair was
        // stored the other way round); a sphere added since has no old list, and no old pair
        const std::uint32_t oi = oldIndex(i);
        std::uint32_t old = oi != kInvalidIndex ? pairStart_[oi] : 0;
        const std::uint32_t oldEnd = oi != kInvalidIndex ? pairStart_[oi + 1] : 0;
        for (std::uint32_t k = newStart[i]; k < newStart[i + 1]; ++k) {
          const std::uint32_t oj = oldIndex(newJ[k]);
          while (old < oldEnd && pairJ_[old] < oj) ++old;
          carry(i, k, oj != kInvalidIndex && old < oldEnd && pairJ_[old] == oj ? old : kInvalidIndex, false);
        }
        continue;
      }
      const std::uint32_t oi = oldIndex(i);
      for (std::uint32_t k = newStart[i]; k < newStart[i + 1]; ++k) {
        const std::uint32_t oj = oldIndex(newJ[k]);
        const std::uint32_t old = findOld(oi, oj);
        if (old != kInvalidIndex) carry(i, k, old, false);
        else carry(i, k, findOld(oj, oi), true);  // stored the other way round before?
      }
    }
  }
  pairStart_.swap(newStart);
  pairJ_.swap(newJ);
  pairShift_.swap(newShift);
  pairSpring_.swap(newSpring);
  pairActive_.swap(newActive);
  pairConst_.swap(newConst);
  findPairMaterial();
  markShiftedPairs();
  fillOwners(pairStart_, pairJ_.size(), pairOwner_);
  // A pair's slots and forces are read only while it is active, and an active pair's are written
  // earlier in the same force pass (a cross pair's in phase 1): no need to clear them here.
  pairForce_.resize(np);
  pairTorqueI_.resize(np);
  pairTorqueJ_.resize(np);
  pairFn_.resize(np);
  pairFt2_.resize(np);
  pairFtVector_.resize(np);
  threadPairsTeam_ = 0;  // the threads' cross pairs are those of the old lists
  // reverse incidence: pairs in which each sphere is the j side, in ascending k (a counting
  // sort). Each thread counts and places the pairs of its own range of j, reading all the pairs
  // that can have one (those of i < its last j: j > i): the scattered increments and stores
  // are the cost, and they are split; the arrays are the same for any team.
  revStart_.assign(n + 1, 0);
  revPair_.resize(np);
  scratchFill_.resize(n);
#pragma omp parallel num_threads(team)
  {
    const auto t = static_cast<std::size_t>(omp_get_thread_num()), nt = static_cast<std::size_t>(omp_get_num_threads());
    const auto jlo = static_cast<std::uint32_t>(n * t / nt), jhi = static_cast<std::uint32_t>(n * (t + 1) / nt);
    const std::uint32_t kEnd = pairStart_[jhi];
    for (std::uint32_t k = 0; k < kEnd; ++k) {
      const std::uint32_t j = pairJ_[k];
      if (j >= jlo && j < jhi) ++revStart_[j + 1];
    }
#pragma omp barrier
#pragma omp single
    for (std::size_t i = 0; i < n; ++i) revStart_[i + 1] += revStart_[i];
    std::copy(revStart_.begin() + jlo, revStart_.begin() + jhi, scratchFill_.begin() + jlo);
    for (std::uint32_t k = 0; k < kEnd; ++k) {
      const std::uint32_t j = pairJ_[k];
      if (j >= jlo && j < jhi) revPair_[scratchFill_[j]++] = k;
    }
  }

  // walls: bin triangles into the cells they can reach (static walls once, moving walls at every
  // rebuild), then each sphere collects the candidates of its own cell
  // (before any sphere exists the cell size is a placeholder of 1e-6 m: binning the walls
  // into such cells would take the memory and time of billions of cells; they are binned at the
  // first rebuild with spheres)
  if (staticBinsDirty_ && maxRadius_ > 0) {
    // fixed walls in world coordinates; moving walls once each in their rest frame (a sphere is
    // looked up at its position relative to the wall), so rigid motion never needs rebinning
    std::vector<WallId> fixed;
    movingWalls_.clear();
    for (WallId w = 0; w < walls_.size(); ++w)
      (walls_[w].motion.kind == WallMotion::Kind::Fixed ? fixed : movingWalls_).push_back(w);
    binTriangles(fixed, false, staticTriBins_);
    movingWallBins_.resize(movingWalls_.size());
    for (std::size_t k = 0; k < movingWalls_.size(); ++k) binTriangles({movingWalls_[k]}, true, movingWallBins_[k]);
    staticBinsDirty_ = false;
  }
  // each occupied cell's bin of fixed-wall triangles, found once per cell by walking the two
  // ascending key lists side by side (a hash lookup per sphere into bins that cover every cell a
  // wall can reach missed the cache: most of the wall candidates' time in a chute)
  {
    const auto ncells = static_cast<std::ptrdiff_t>(sphereBins_.cells());
    const auto staticCells = static_cast<std::uint32_t>(staticTriBins_.cells());
    cellStaticBin_.resize(static_cast<std::size_t>(ncells));
#pragma omp parallel num_threads(team)
    {
      std::uint32_t cursor = 0;
      bool started = false;
      // (static: each thread's cells are one ascending run, so its cursor only moves forward)
#pragma omp for schedule(static)
      for (std::ptrdiff_t u = 0; u < ncells; ++u) {
        const std::uint64_t key = sphereBins_.key(static_cast<std::uint32_t>(u));
        cursor = started ? staticTriBins_.lowerBoundFrom(cursor, key) : staticTriBins_.lowerBound(key);
        started = true;
        cellStaticBin_[u] = cursor < staticCells && staticTriBins_.key(cursor) == key ? cursor : staticTriBins_.kEmpty;
      }
    }
  }
  wallCandStart_.assign(n + 1, 0);
  auto wallVisit = [&](std::size_t i, auto&& emit) {
    const double cut = spheres_.radius[i] + wallSkin();
    auto test = [&](const TriangleRef& ref) {
      const Wall::WorldTriangle& tri = walls_[ref.wall].worldTriangles[ref.triangle];
      if (beyondPlane(tri, spheres_.position[i], cut)) return;
      const ClosestPoint cp = closestPointOnTriangle(spheres_.position[i], tri.a, tri.b, tri.c, 0, 1, 2);
      if ((cp.point - spheres_.position[i]).squaredNorm() < cut * cut) emit(ref.wall, ref.triangle);
    };
    staticTriBins_.forEachIn(cellStaticBin_[sphereBin_[i]], test);
    for (std::size_t k = 0; k < movingWalls_.size(); ++k) {
      const Wall& wall = walls_[movingWalls_[k]];
      const Vec3 rest = wall.rotation.transpose() * (spheres_.position[i] - wall.motion.origin - wall.translation) +
                        wall.motion.origin;
      movingWallBins_[k].forEach(cellKey(rest), test);
    }
  };
  // one pass: each thread collects the candidates of its (static, so contiguous and in thread
  // order) range of spheres; the ranges' lists, concatenated in thread order, are in sphere order
  clearThreadBuffers(foundWalls_, team);
#pragma omp parallel num_threads(team)
  {
    auto& found = foundWalls_[omp_get_thread_num()].items;
#pragma omp for schedule(static)
    for (std::ptrdiff_t i = 0; i < sn; ++i) {
      const std::size_t before = found.size();
      wallVisit(static_cast<std::size_t>(i), [&](WallId wid, std::uint32_t t) { found.emplace_back(wid, t); });
      wallCandStart_[i + 1] = static_cast<std::uint32_t>(found.size() - before);
    }
  }
  for (std::size_t i = 0; i < n; ++i) wallCandStart_[i + 1] += wallCandStart_[i];
  wallCand_.clear();
  for (int t = 0; t < team; ++t)
    wallCand_.insert(wallCand_.end(), foundWalls_[t].items.begin(), foundWalls_[t].items.end());
  fillOwners(wallCandStart_, wallCand_.size(), wallCandOwner_);
  // wall slots follow the spheres, in the new layout (the contacts of this step are in
  // wallSlots_; the previous step's are not needed: the force pass swaps before it writes)
  {
    // (built in the previous layout's scratch arrays, then swapped in; the copies in parallel)
    std::vector<std::uint32_t>& start = scratchWallSlotStart_;
    start.resize(n + 1);
    start[0] = 0;
    for (std::size_t i = 0; i < n; ++i)
      start[i + 1] = start[i] + std::min<std::uint32_t>(kMaxWallContacts, wallCandStart_[i + 1] - wallCandStart_[i]);
    std::vector<WallContact>& slots = scratchWallSlots_;
    std::vector<std::uint8_t>& count = scratchWallCount_;
    slots.resize(start[n]);
    count.resize(n);
    wallSlotsPrev_.resize(start[n]);
    wallCountPrev_.resize(n);
#pragma omp parallel for schedule(static) num_threads(team)
    for (std::ptrdiff_t si = 0; si < sn; ++si) {
      const auto i = static_cast<std::size_t>(si);
      const std::uint32_t o = newToOld ? (*newToOld)[i] : static_cast<std::uint32_t>(i);
      std::uint32_t keep = 0;
      if (o != kInvalidIndex && o < wallCount_.size() && o + 1 < wallSlotStart_.size()) {
        keep = std::min<std::uint32_t>(wallCount_[o], start[i + 1] - start[i]);
        std::copy_n(wallSlots_.begin() + wallSlotStart_[o], keep, slots.begin() + start[i]);
      }
      count[i] = static_cast<std::uint8_t>(keep);
      std::fill(slots.begin() + start[i] + keep, slots.begin() + start[i + 1], WallContact{});
      std::fill(wallSlotsPrev_.begin() + start[i], wallSlotsPrev_.begin() + start[i + 1], WallContact{});
      wallCountPrev_[i] = 0;
    }
    wallSlotStart_.swap(start);
    wallSlots_.swap(slots);
    wallCount_.swap(count);
    wallTorques_.resize(wallSlots_.size());
  }

  positionAtRebuild_.resize(n);
#pragma omp parallel for schedule(static) num_threads(team)
  for (std::ptrdiff_t i = 0; i < sn; ++i) positionAtRebuild_[i] = spheres_.position[i];
  for (auto& w : walls_) w.verticesAtRebuild = w.worldVertices;
  forceRebuild_ = false;
}

Vec3 Simulation::cellShiftVector(std::uint8_t code) const {
  Vec3 shift = Vec3::Zero();
  for (int d = 0; d < 3; ++d) {
    const unsigned bits = (code >> (2 * d)) & 3u;
    if (bits == 1) shift[d] = period_[d];
    else if (bits == 2) shift[d] = -period_[d];
  }
  return shift;
}

void Simulation::searchCandidatePairs(int team, const std::uint32_t* bucketEnd) {
  // One pass over the occupied cells with a half stencil: a cell meets its own later members
  // and its 13 forward neighbours (offsets after (0,0,0) in z, y, x order), so each pair of
  // spheres is tested once (two full 27-cell passes, a count and a fill, were most of a
  // rebuild). The 13 lie in five rows along x: x + 1 in the cell's own row, x - 1 .. x + 1 in
  // the rows (y + 1, z) and (y - 1 .. y + 1, z + 1). Bins are in key order, x fastest, so a
  // row's occupied cells are consecutive bins and their members one run of the packed array:
  // each row is found by a cursor that only moves forward as the cell does (not by three hash
  // lookups), and the runs are copied into one candidate list per cell, which each member scans
  // in one loop (one loop exit per member, not one per neighbour cell: those of runs of 2-3
  // candidates were mispredicted; with the 13 lookups a cell they were most of a chute's search).
  // A neighbour cell reached across a periodic boundary holds images one period away: its
  // shift (added to x_j - x_i when the sphere of cell u is i) is that of the wrap, the same for
  // all its spheres. (Positions were wrapped into the domain before and a periodic axis has >= 3
  // cells, so this is the nearest image.) A wrapped cell is found by its key's hash.
  if (stencil_.size() < static_cast<std::size_t>(team)) stencil_.resize(team);
  const auto ncells = static_cast<std::uint32_t>(sphereBins_.cells());
#pragma omp parallel num_threads(team)
  {
    const int me = omp_get_thread_num();
    ThreadBuffer<FoundPair>* found = &foundPairs_[static_cast<std::size_t>(me) * team];
    StencilCandidates& w = stencil_[me];
    const std::uint32_t* const members = sphereBins_.values().data();
    const PackedSphere* const packed = cellSpheres_.data();
    const long long nx = grid_.dims[0], ny = grid_.dims[1], nz = grid_.dims[2];
    const bool px = config_.periodic[0], py = config_.periodic[1], pz = config_.periodic[2];
    // a: in cell u, b: in the cell whose shift (from u's side) is cellCode; both within reach
    auto keep = [&](std::uint32_t a, std::uint32_t b, std::uint8_t cellCode) {
      const std::uint32_t i = std::min(a, b), j = std::max(a, b);
      if (pairExcluded(static_cast<SphereIndex>(i), j)) return;
      // (seen from i: the cell shift's sign turns when i is b; + and - swap bits on each axis)
      if (a > b) cellCode = static_cast<std::uint8_t>(((cellCode & 0x15u) << 1) | ((cellCode >> 1) & 0x15u));
      int bucket = 0;
      while (i >= bucketEnd[bucket]) ++bucket;
      found[bucket].items.push_back({i, j, cellCode});
    };
    auto append = [&](std::uint32_t lo, std::uint32_t hi, std::uint8_t code) {
      if (lo >= hi) return;
      const std::uint32_t len = hi - lo;
      w.reserve(w.n + len);
      PackedSphere* const to = w.packed.data() + w.n;
      std::uint32_t* const sphereTo = w.sphere.data() + w.n;
      std::uint8_t* const codeTo = w.code.data() + w.n;
      for (std::uint32_t q = 0; q < len; ++q) {
        to[q] = packed[lo + q];
        sphereTo[q] = members[lo + q];
        codeTo[q] = code;
      }
      if (periodic_) {
        const Vec3 shift = cellShiftVector(code);
        Vec3* const shiftTo = w.shift.data() + w.n;
        for (std::uint32_t q = 0; q < len; ++q) shiftTo[q] = shift;
      }
      w.n += len;
    };
    auto appendWrapped = [&](long long x, long long y, long long z, std::uint8_t code) {
      const std::uint32_t v = sphereBins_.find(grid_.key(x, y, z));
      if (v != sphereBins_.kEmpty) append(sphereBins_.begin(v), sphereBins_.end(v), code);
    };
    // the rows (dy, dz) of x - 1 .. x + 1, and their cursors (set at a thread's first cell; its
    // cells ascend: a monotonic schedule)
    constexpr long long kRowDy[4] = {1, -1, 0, 1}, kRowDz[4] = {0, 1, 1, 1};
    std::uint32_t cursor[4] = {0, 0, 0, 0};
    bool cursorSet[4] = {false, false, false, false};
#pragma omp for schedule(monotonic : dynamic, 64)
    for (std::ptrdiff_t cu = 0; cu < static_cast<std::ptrdiff_t>(ncells); ++cu) {
      const auto u = static_cast<std::uint32_t>(cu);
      const std::uint64_t ku = sphereBins_.key(u);
      const auto c = grid_.coordsOfKey(ku);
      const std::uint32_t b0 = sphereBins_.begin(u), e0 = sphereBins_.end(u);
      w.n = 0;
      append(b0, e0, 0);
      if (c[0] + 1 < nx) {
        if (u + 1 < ncells && sphereBins_.key(u + 1) == ku + 1) append(e0, sphereBins_.end(u + 1), 0);
      } else if (px) {
        appendWrapped(0, c[1], c[2], 1u);
      }
      for (int row = 0; row < 4; ++row) {
        long long y = c[1] + kRowDy[row], z = c[2] + kRowDz[row];
        unsigned code = 0;
        if (y >= ny) {
          if (!py) continue;
          y -= ny, code |= 1u << 2;
        } else if (y < 0) {
          if (!py) continue;
          y += ny, code |= 2u << 2;
        }
        if (z >= nz) {
          if (!pz) continue;
          z -= nz, code |= 1u << 4;
        }
        long long xlo = c[0] - 1, xhi = c[0] + 1;
        if (xlo < 0) {
          if (px) appendWrapped(nx - 1, y, z, static_cast<std::uint8_t>(code | 2u));
          xlo = 0;
        }
        if (xhi >= nx) {
          if (px) appendWrapped(0, y, z, static_cast<std::uint8_t>(code | 1u));
          xhi = nx - 1;
        }
        const std::uint64_t k0 = grid_.key(xlo, y, z), k1 = grid_.key(xhi, y, z);
        std::uint32_t first;
        if (code != 0) {  // (a wrapped row's keys do not follow u's)
          first = sphereBins_.lowerBound(k0);
        } else {
          if (!cursorSet[row]) cursor[row] = sphereBins_.lowerBound(k0), cursorSet[row] = true;
          while (cursor[row] < ncells && sphereBins_.key(cursor[row]) < k0) ++cursor[row];
          first = cursor[row];
        }
        std::uint32_t last = first;
        while (last < ncells && sphereBins_.key(last) <= k1) ++last;
        if (last > first) append(sphereBins_.begin(first), sphereBins_.end(last - 1), static_cast<std::uint8_t>(code));
      }
      // each member against the candidates after it: the distance test without a branch (a
      // hit's slot is kept by advancing the count), then the few hits. (Mispredicted "within
      // reach?" branches were most of the search: 1 candidate in 4 or 5 is a hit.) The test is
      // on the images' coordinates, x_b - (x_a - shift); a pair at the cut's edge may fall
      // either side of it by a rounding, which no force can see: it is a skin away from contact.
      const std::uint32_t own = e0 - b0, n = w.n;
      std::uint32_t* const hits = w.hits.data();
      const PackedSphere* const cand = w.packed.data();
      const Vec3* const shift = w.shift.data();
      for (std::uint32_t t = 0; t < own; ++t) {
        const PackedSphere a = cand[t];
        const double reach = a.r + skin_;
        std::uint32_t m = 0;
        if (periodic_) {
          for (std::uint32_t q = t + 1; q < n; ++q) {
            const double dx = cand[q].x - (a.x - shift[q].x()), dy = cand[q].y - (a.y - shift[q].y()),
                         dz = cand[q].z - (a.z - shift[q].z()), cut = reach + cand[q].r;
            hits[m] = q;
            m += (dx * dx + dy * dy + dz * dz < cut * cut) ? 1 : 0;
          }
        } else {  // (x - 0 = x: the same test without the shifts, 4 or 8 candidates at a time)
          m = candidatesWithinReach(cand, t + 1, n, a, reach, hits);
        }
        for (std::uint32_t h = 0; h < m; ++h) keep(w.sphere[t], w.sphere[hits[h]], w.code[hits[h]]);
      }
    }
  }
}

void Simulation::binTriangles(const std::vector<WallId>& walls, bool restFrame, KeyedBins<TriangleRef>& bins) const {
  std::vector<std::pair<std::uint64_t, TriangleRef>> binned;
  const double margin = maxRadius_ + wallSkin();
  // (+ a cell along a periodic axis: its last cell may be up to twice as long)
  const double reach = margin + 0.5 * std::sqrt(3.0) * grid_.cellSize;
  // along a periodic axis the last cell takes the remainder of the period (1 to 2 cells long):
  // its true centre and half-diagonal
  auto cellBounds = [&](long long x, long long y, long long z, Vec3& centre, double& cellReach) {
    centre = grid_.origin + Vec3(x + 0.5, y + 0.5, z + 0.5) * grid_.cellSize;
    cellReach = reach;
    if (!periodic_) return;
    Vec3 half = Vec3::Constant(0.5 * grid_.cellSize);
    const long long c[3] = {x, y, z};
    for (int d = 0; d < 3; ++d)
      if (config_.periodic[d] && c[d] == grid_.dims[d] - 1) {
        const double lo = grid_.origin[d] + c[d] * grid_.cellSize, hi = config_.domainMax[d];
        centre[d] = 0.5 * (lo + hi);
        half[d] = 0.5 * (hi - lo);
      }
    cellReach = margin + half.norm();
  };
  for (WallId w : walls) {
    const Wall& wall = walls_[w];
    const std::vector<Vec3>& verts = restFrame ? wall.mesh.vertices : wall.worldVertices;
    for (std::uint32_t t = 0; t < wall.mesh.triangles.size(); ++t) {
      const auto& tri = wall.mesh.triangles[t];
      const Vec3 &a = verts[tri[0]], &b = verts[tri[1]], &c = verts[tri[2]];
      const Vec3 lo = a.cwiseMin(b).cwiseMin(c) - Vec3::Constant(margin);
      const Vec3 hi = a.cwiseMax(b).cwiseMax(c) + Vec3::Constant(margin);
      long long l[3], h[3];
      bool outside = false;
      for (int d = 0; d < 3; ++d) {
        l[d] = static_cast<long long>(std::floor((lo[d] - grid_.origin[d]) / grid_.cellSize));
        h[d] = static_cast<long long>(std::floor((hi[d] - grid_.origin[d]) / grid_.cellSize));
        if (h[d] < 0 || l[d] >= grid_.dims[d]) outside = true;
        l[d] = std::clamp(l[d], 0LL, grid_.dims[d] - 1);
        h[d] = std::clamp(h[d], 0LL, grid_.dims[d] - 1);
      }
      if (outside) continue;
      for (long long z = l[2]; z <= h[2]; ++z)
        for (long long y = l[1]; y <= h[1]; ++y)
          for (long long x = l[0]; x <= h[0]; ++x) {
            Vec3 centre;
            double cellReach;
            cellBounds(x, y, z, centre, cellReach);
            const ClosestPoint cp = closestPointOnTriangle(centre, a, b, c, 0, 1, 2);
            if ((cp.point - centre).squaredNorm() > cellReach * cellReach) continue;
            binned.push_back({grid_.key(x, y, z), TriangleRef{w, t}});
          }
    }
  }
  bins.build(binned);
}

void Simulation::markShiftedPairs() {
  // (x - 0 = x to the bit: skipping a zero shift changes no result)
  pairShifted_.resize(pairShift_.size());
  const auto np = static_cast<std::ptrdiff_t>(pairShift_.size());
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t k = 0; k < np; ++k) pairShifted_[k] = pairShift_[k].isZero(0) ? 0 : 1;
}

void Simulation::fillOwners(const std::vector<std::uint32_t>& start, std::size_t entries,
                            std::vector<std::uint32_t>& owner) const {
  owner.resize(entries);
  const auto n = static_cast<std::ptrdiff_t>(start.empty() ? 0 : start.size() - 1);
#pragma omp parallel for schedule(static) num_threads(teamSize())
  for (std::ptrdiff_t i = 0; i < n; ++i)
    std::fill(owner.begin() + start[i], owner.begin() + start[i + 1], static_cast<std::uint32_t>(i));
}

bool Simulation::wallsMovedTooFar(double maxSphereDisp, const WallWork* view) const {
  // (no wall lists to outgrow; but a periodic world keeps the bound anyway: its pellets are
  // wrapped back into the box at rebuilds, so they stay within a wall skin of it)
  if (walls_.empty() && !periodic_) return false;
  double wallDisp = 0;
  for (std::size_t k = 0; k < walls_.size(); ++k) {
    const Wall& w = walls_[k];  // (its vertices at the rebuild: read only between rebuilds)
    if (w.motion.kind == WallMotion::Kind::Fixed) continue;
    const std::vector<Vec3>& now = view ? view->view[k]->worldVertices : w.worldVertices;
    for (std::size_t v = 0; v < now.size(); ++v)
      wallDisp = std::max(wallDisp, (now[v] - w.verticesAtRebuild[v]).norm());
  }
  return maxSphereDisp + wallDisp > wallSkin();
}

}  // namespace pelletdem::solver
