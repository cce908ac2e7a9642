#pragma once
/// The pair search's distance test (Simulation::searchCandidatePairs): a sphere against the
/// candidates of its cell's stencil, packed as {x, y, z, r}. Small kernel, stated contract
/// (mesa_pd style): the hits are exactly those of the scalar test, in ascending order, whatever
/// the SIMD width.
#include <cstdint>

namespace pelletdem::solver {

struct PackedSphere {
  double x, y, z, r;  ///< a sphere's image position (m) and radius (m)
};

/// Of candidates [from, n) those q with |c[q] - a|^2 < (reach + c[q].r)^2, computed as
/// ((dx dx + dy dy) + dz dz) with dx = c[q].x - a.x (a NaN is no hit), written to hits[0..m) in
/// ascending q; returns m. hits holds at least n - from entries (entries past m may be
/// overwritten). AVX-512 (8 candidates a step) or AVX2 (4) where the CPU has them, else scalar.
std::uint32_t candidatesWithinReach(const PackedSphere* c, std::uint32_t from, std::uint32_t n, const PackedSphere& a,
                                    double reach, std::uint32_t* hits);

/// The same on one lane (the reference of the tests), and the SIMD forms themselves (false /
/// 0 where this CPU or build lacks them: the tests skip).
std::uint32_t candidatesWithinReachScalar(const PackedSphere* c, std::uint32_t from, std::uint32_t n,
                                          const PackedSphere& a, double reach, std::uint32_t* hits);
bool candidateSearchHasAvx2();
bool candidateSearchHasAvx512();
std::uint32_t candidatesWithinReachAvx2(const PackedSphere* c, std::uint32_t from, std::uint32_t n,
                                        const PackedSphere& a, double reach, std::uint32_t* hits);
std::uint32_t candidatesWithinReachAvx512(const PackedSphere* c, std::uint32_t from, std::uint32_t n,
                                          const PackedSphere& a, double reach, std::uint32_t* hits);

}  // namespace pelletdem::solver
