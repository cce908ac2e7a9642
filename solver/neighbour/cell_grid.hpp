#pragma once
/// Broad-phase cell grid. Cells are cubes of `cellSize` over the domain; only occupied cells
/// cost anything: entries are sorted by cell key and found through an open-addressing hash
/// table, so a few particles in a large chute domain are as cheap as in a small can.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#ifdef _OPENMP  // (a header that also compiles without OpenMP: the fuzz targets use clang without it)
#include <omp.h>
#endif

#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Integer cell coordinates and the packed key of the cubic grid over a domain.
struct GridGeometry {
  Vec3 origin = Vec3::Zero();
  double cellSize = 1;
  std::array<long long, 3> dims{1, 1, 1};

  [[nodiscard]] std::array<long long, 3> coords(const Vec3& x) const {
    std::array<long long, 3> c{};
    for (int d = 0; d < 3; ++d)
      c[d] = std::clamp(static_cast<long long>(std::floor((x[d] - origin[d]) / cellSize)), 0LL, dims[d] - 1);
    return c;
  }
  [[nodiscard]] std::uint64_t key(long long x, long long y, long long z) const {
    return static_cast<std::uint64_t>((z * dims[1] + y) * dims[0] + x);
  }
  [[nodiscard]] std::uint64_t key(const Vec3& x) const {
    const auto c = coords(x);
    return key(c[0], c[1], c[2]);
  }
  /// The integer coordinates of a cell from its key (the inverse of key(x, y, z)).
  [[nodiscard]] std::array<long long, 3> coordsOfKey(std::uint64_t k) const {
    const auto d0 = static_cast<std::uint64_t>(dims[0]), d1 = static_cast<std::uint64_t>(dims[1]);
    return {static_cast<long long>(k % d0), static_cast<long long>((k / d0) % d1), static_cast<long long>(k / (d0 * d1))};
  }
  [[nodiscard]] bool inside(long long x, long long y, long long z) const {
    return x >= 0 && y >= 0 && z >= 0 && x < dims[0] && y < dims[1] && z < dims[2];
  }
};

/// Values grouped by cell key: build from (key, value) pairs; look up a key's values.
/// Deterministic: values of one key are in ascending order.
template <class Value>
class KeyedBins {
 public:
  void build(std::vector<std::pair<std::uint64_t, Value>>& entries) {
    std::sort(entries.begin(), entries.end());
    index(entries);
  }
  /// The same bins from entries whose values ascend (entry k's value < entry k + 1's, as when
  /// entry k is sphere k's): a stable radix sort on the key then gives the order std::sort
  /// gives, in linear time (11-bit digits, as many as the largest key needs; a comparison sort
  /// of a chute's spheres was a seventh of its rebuild), on `threads` threads (the same bins for
  /// any count: each counts its own run of entries, a digit's slots go to the runs in order).
  /// Without `hashed`, find() searches the sorted keys (bins walked in order need no table).
  void buildFromAscendingValues(std::vector<std::pair<std::uint64_t, Value>>& entries,
                                std::vector<std::pair<std::uint64_t, Value>>& scratch, int threads = 1,
                                bool hashed = true) {
    constexpr int kBits = 11;
    constexpr std::size_t kRadix = std::size_t{1} << kBits;
    const std::size_t n = entries.size();
    // (a few thousand entries a thread at least: below that the team's start costs more)
    const int nt = static_cast<int>(std::clamp<std::size_t>(n / 4096, 1, static_cast<std::size_t>(std::max(threads, 1))));
    std::uint64_t maxKey = 0;
    for (const auto& e : entries) maxKey = std::max(maxKey, e.first);
    scratch.resize(n);
    digitCounts_.resize(static_cast<std::size_t>(nt) * kRadix);
    Entries* from = &entries;
    Entries* to = &scratch;
    for (int shift = 0; shift < 64 && (maxKey >> shift) != 0; shift += kBits) {
      // each thread counts the digits of its own run of entries; a digit's slots go to the
      // threads in order, so the scatter is stable and the same for any team
#pragma omp parallel num_threads(nt)
      {
        // (the team the runtime gave: fewer than nt inside another parallel region)
#ifdef _OPENMP
        const int t = omp_get_thread_num(), team = omp_get_num_threads();
#else
        const int t = 0, team = 1;
#endif
        const std::size_t lo = n * static_cast<std::size_t>(t) / static_cast<std::size_t>(team);
        const std::size_t hi = n * static_cast<std::size_t>(t + 1) / static_cast<std::size_t>(team);
        std::uint32_t* const count = digitCounts_.data() + static_cast<std::size_t>(t) * kRadix;
        std::fill(count, count + kRadix, 0u);
        for (std::size_t k = lo; k < hi; ++k) ++count[((*from)[k].first >> shift) & (kRadix - 1)];
#pragma omp barrier
#pragma omp single
        {
          std::uint32_t sum = 0;
          for (std::size_t d = 0; d < kRadix; ++d)
            for (int u = 0; u < team; ++u) {
              std::uint32_t& c = digitCounts_[static_cast<std::size_t>(u) * kRadix + d];
              const std::uint32_t here = c;
              c = sum;
              sum += here;
            }
        }
        for (std::size_t k = lo; k < hi; ++k) (*to)[count[((*from)[k].first >> shift) & (kRadix - 1)]++] = (*from)[k];
      }
      std::swap(from, to);
    }
    if (from != &entries) entries.swap(*from);
    index(entries, hashed);
  }
  /// (the bins of entries sorted by (key, value); without `hashed`, find() searches the sorted
  /// keys instead of a hash table: for bins that are walked in order, not looked up)
  void index(const std::vector<std::pair<std::uint64_t, Value>>& entries, bool hashed = true) {
    values_.resize(entries.size());
    keys_.clear();
    starts_.clear();
    for (std::size_t k = 0; k < entries.size(); ++k) {
      if (k == 0 || entries[k].first != entries[k - 1].first) {
        keys_.push_back(entries[k].first);
        starts_.push_back(static_cast<std::uint32_t>(k));
      }
      values_[k] = entries[k].second;
    }
    starts_.push_back(static_cast<std::uint32_t>(entries.size()));
    if (!hashed) {
      table_.clear();
      return;
    }
    std::size_t cap = 16;
    while (cap < 2 * keys_.size()) cap <<= 1;
    mask_ = cap - 1;
    table_.assign(cap, kEmpty);
    for (std::uint32_t u = 0; u < keys_.size(); ++u) {
      std::size_t h = hash(keys_[u]);
      while (table_[h] != kEmpty) h = (h + 1) & mask_;
      table_[h] = u;
    }
  }
  /// Calls f(value) for each value stored under `key`.
  template <class F>
  void forEach(std::uint64_t key, F&& f) const {
    const std::uint32_t u = find(key);
    if (u == kEmpty) return;
    for (std::uint32_t k = starts_[u]; k < starts_[u + 1]; ++k) f(values_[k]);
  }
  /// The occupied cell with this key (an index in [0, cells())), or kEmpty.
  [[nodiscard]] std::uint32_t find(std::uint64_t key) const {
    if (keys_.empty()) return kEmpty;
    if (table_.empty()) {  // (not hashed)
      const std::uint32_t u = lowerBound(key);
      return u < keys_.size() && keys_[u] == key ? u : kEmpty;
    }
    std::size_t h = hash(key);
    while (true) {
      const std::uint32_t u = table_[h];
      if (u == kEmpty || keys_[u] == key) return u;
      h = (h + 1) & mask_;
    }
  }
  // occupied cells in ascending key order: cell u holds values()[begin(u), end(u))
  [[nodiscard]] std::size_t cells() const { return keys_.size(); }
  [[nodiscard]] std::uint64_t key(std::uint32_t u) const { return keys_[u]; }
  /// The first occupied cell whose key is not below `key` (cells() if none).
  [[nodiscard]] std::uint32_t lowerBound(std::uint64_t key) const {
    return static_cast<std::uint32_t>(std::lower_bound(keys_.begin(), keys_.end(), key) - keys_.begin());
  }
  /// lowerBound(key) for a key not below the one whose lower bound is `from` (every cell before
  /// `from` is below `key`): a search that gallops forward from there, so that a walk over
  /// ascending keys reads the cells in order instead of hashing each key.
  [[nodiscard]] std::uint32_t lowerBoundFrom(std::uint32_t from, std::uint64_t key) const {
    const std::size_t n = keys_.size();
    std::size_t lo = from, hi = from, step = 1;
    while (hi < n && keys_[hi] < key) {
      lo = hi + 1;
      hi = from + step;
      step <<= 1;
    }
    hi = std::min(hi, n);
    return static_cast<std::uint32_t>(std::lower_bound(keys_.begin() + lo, keys_.begin() + hi, key) - keys_.begin());
  }
  /// Calls f(value) for each value of occupied cell u (none for kEmpty).
  template <class F>
  void forEachIn(std::uint32_t u, F&& f) const {
    if (u == kEmpty) return;
    for (std::uint32_t k = starts_[u]; k < starts_[u + 1]; ++k) f(values_[k]);
  }
  [[nodiscard]] std::uint32_t begin(std::uint32_t u) const { return starts_[u]; }
  [[nodiscard]] std::uint32_t end(std::uint32_t u) const { return starts_[u + 1]; }
  [[nodiscard]] const std::vector<Value>& values() const { return values_; }
  [[nodiscard]] std::size_t size() const { return values_.size(); }
  static constexpr std::uint32_t kEmpty = 0xffffffffu;

 private:
  using Entries = std::vector<std::pair<std::uint64_t, Value>>;
  [[nodiscard]] std::size_t hash(std::uint64_t k) const {
    return static_cast<std::size_t>((k * 0x9E3779B97F4A7C15ull) >> 17) & mask_;
  }
  std::vector<std::uint64_t> keys_;
  std::vector<std::uint32_t> starts_;
  std::vector<Value> values_;
  std::vector<std::uint32_t> table_;
  std::vector<std::uint32_t> digitCounts_;  // (buildFromAscendingValues' scratch: a radix's counts a thread)
  std::size_t mask_ = 0;
};

/// A wall triangle reference.
struct TriangleRef {
  WallId wall;
  std::uint32_t triangle;
  friend bool operator<(const TriangleRef& a, const TriangleRef& b) {
    return a.wall != b.wall ? a.wall < b.wall : a.triangle < b.triangle;
  }
};

}  // namespace pelletdem::solver
