#include "solver/neighbour/pair_search_kernel.hpp"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace pelletdem::solver {

std::uint32_t candidatesWithinReachScalar(const PackedSphere* c, std::uint32_t from, std::uint32_t n,
                                          const PackedSphere& a, double reach, std::uint32_t* hits) {
  // no branch on the outcome (1 candidate in 4 or 5 is a hit: a branch was mispredicted often):
  // every candidate is written to the next free entry, which a hit keeps
  std::uint32_t m = 0;
  for (std::uint32_t q = from; q < n; ++q) {
    const double dx = c[q].x - a.x, dy = c[q].y - a.y, dz = c[q].z - a.z, cut = reach + c[q].r;
    hits[m] = q;
    m += (dx * dx + dy * dy + dz * dz < cut * cut) ? 1 : 0;
  }
  return m;
}

#if defined(__x86_64__)
// (this file is built with -ffp-contract=off: no FMA in the SIMD forms, the scalar roundings)

// Four records {x, y, z, r} transposed into x, y, z, r vectors (two unpacks, two lane swaps each).
__attribute__((target("avx2"))) std::uint32_t candidatesWithinReachAvx2(const PackedSphere* c, std::uint32_t from,
                                                                         std::uint32_t n, const PackedSphere& a,
                                                                         double reach, std::uint32_t* hits) {
  // the hit lanes' offsets for each 4-bit mask, packed to the front
  alignas(16) static constexpr std::uint32_t kCompress[16][4] = {
      {0, 0, 0, 0}, {0, 0, 0, 0}, {1, 0, 0, 0}, {0, 1, 0, 0}, {2, 0, 0, 0}, {0, 2, 0, 0}, {1, 2, 0, 0}, {0, 1, 2, 0},
      {3, 0, 0, 0}, {0, 3, 0, 0}, {1, 3, 0, 0}, {0, 1, 3, 0}, {2, 3, 0, 0}, {0, 2, 3, 0}, {1, 2, 3, 0}, {0, 1, 2, 3}};
  const __m256d ax = _mm256_set1_pd(a.x), ay = _mm256_set1_pd(a.y), az = _mm256_set1_pd(a.z);
  const __m256d rc = _mm256_set1_pd(reach);
  std::uint32_t m = 0, q = from;
  for (; q + 4 <= n; q += 4) {
    const double* p = &c[q].x;
    const __m256d r0 = _mm256_loadu_pd(p), r1 = _mm256_loadu_pd(p + 4), r2 = _mm256_loadu_pd(p + 8),
                  r3 = _mm256_loadu_pd(p + 12);
    const __m256d t0 = _mm256_unpacklo_pd(r0, r1), t1 = _mm256_unpackhi_pd(r0, r1);  // x0 x1 z0 z1, y0 y1 r0 r1
    const __m256d t2 = _mm256_unpacklo_pd(r2, r3), t3 = _mm256_unpackhi_pd(r2, r3);
    const __m256d x = _mm256_permute2f128_pd(t0, t2, 0x20), z = _mm256_permute2f128_pd(t0, t2, 0x31);
    const __m256d y = _mm256_permute2f128_pd(t1, t3, 0x20), r = _mm256_permute2f128_pd(t1, t3, 0x31);
    const __m256d dx = _mm256_sub_pd(x, ax), dy = _mm256_sub_pd(y, ay), dz = _mm256_sub_pd(z, az);
    const __m256d d2 = _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)), _mm256_mul_pd(dz, dz));
    const __m256d cut = _mm256_add_pd(rc, r);
    const int mask = _mm256_movemask_pd(_mm256_cmp_pd(d2, _mm256_mul_pd(cut, cut), _CMP_LT_OQ));
    // four entries written, popcount kept (m + 3 <= q - from + 3 < n - from: inside hits)
    const __m128i at = _mm_add_epi32(_mm_set1_epi32(static_cast<int>(q)),
                                     _mm_load_si128(reinterpret_cast<const __m128i*>(kCompress[mask])));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(hits + m), at);
    m += static_cast<std::uint32_t>(__builtin_popcount(static_cast<unsigned>(mask)));
  }
  return m + candidatesWithinReachScalar(c, q, n, a, reach, hits + m);
}

// Eight records as four 512-bit loads (two records each), transposed by permutes; the hits'
// indices compressed into place.
__attribute__((target("avx512f,avx512dq,avx512vl"))) std::uint32_t candidatesWithinReachAvx512(
    const PackedSphere* c, std::uint32_t from, std::uint32_t n, const PackedSphere& a, double reach,
    std::uint32_t* hits) {
  const __m512d ax = _mm512_set1_pd(a.x), ay = _mm512_set1_pd(a.y), az = _mm512_set1_pd(a.z);
  const __m512d rc = _mm512_set1_pd(reach);
  const __m512i xy = _mm512_setr_epi64(0, 4, 8, 12, 1, 5, 9, 13), zr = _mm512_setr_epi64(2, 6, 10, 14, 3, 7, 11, 15);
  const __m512i lowHalves = _mm512_setr_epi64(0, 1, 2, 3, 8, 9, 10, 11),
                highHalves = _mm512_setr_epi64(4, 5, 6, 7, 12, 13, 14, 15);
  __m256i index = _mm256_add_epi32(_mm256_set1_epi32(static_cast<int>(from)), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256i eight = _mm256_set1_epi32(8);
  std::uint32_t m = 0, q = from;
  for (; q + 8 <= n; q += 8) {
    const double* p = &c[q].x;
    const __m512d l0 = _mm512_loadu_pd(p), l1 = _mm512_loadu_pd(p + 8), l2 = _mm512_loadu_pd(p + 16),
                  l3 = _mm512_loadu_pd(p + 24);
    const __m512d t0 = _mm512_permutex2var_pd(l0, xy, l1), t1 = _mm512_permutex2var_pd(l0, zr, l1);  // x0-3 y0-3, z0-3 r0-3
    const __m512d t2 = _mm512_permutex2var_pd(l2, xy, l3), t3 = _mm512_permutex2var_pd(l2, zr, l3);  // x4-7 y4-7, z4-7 r4-7
    const __m512d x = _mm512_permutex2var_pd(t0, lowHalves, t2), y = _mm512_permutex2var_pd(t0, highHalves, t2);
    const __m512d z = _mm512_permutex2var_pd(t1, lowHalves, t3), r = _mm512_permutex2var_pd(t1, highHalves, t3);
    const __m512d dx = _mm512_sub_pd(x, ax), dy = _mm512_sub_pd(y, ay), dz = _mm512_sub_pd(z, az);
    const __m512d d2 = _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy)), _mm512_mul_pd(dz, dz));
    const __m512d cut = _mm512_add_pd(rc, r);
    const __mmask8 hit = _mm512_cmp_pd_mask(d2, _mm512_mul_pd(cut, cut), _CMP_LT_OQ);
    _mm256_mask_compressstoreu_epi32(hits + m, hit, index);
    m += static_cast<std::uint32_t>(__builtin_popcount(static_cast<unsigned>(hit)));
    index = _mm256_add_epi32(index, eight);
  }
  return m + candidatesWithinReachScalar(c, q, n, a, reach, hits + m);
}

bool candidateSearchHasAvx2() {
  static const bool avx2 = __builtin_cpu_supports("avx2");
  return avx2;
}
bool candidateSearchHasAvx512() {
  static const bool avx512 =
      __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("avx512vl");
  return avx512;
}
#else
bool candidateSearchHasAvx2() { return false; }
bool candidateSearchHasAvx512() { return false; }
std::uint32_t candidatesWithinReachAvx2(const PackedSphere*, std::uint32_t, std::uint32_t, const PackedSphere&, double,
                                        std::uint32_t*) {
  return 0;
}
std::uint32_t candidatesWithinReachAvx512(const PackedSphere*, std::uint32_t, std::uint32_t, const PackedSphere&,
                                          double, std::uint32_t*) {
  return 0;
}
#endif

std::uint32_t candidatesWithinReach(const PackedSphere* c, std::uint32_t from, std::uint32_t n, const PackedSphere& a,
                                    double reach, std::uint32_t* hits) {
  if (candidateSearchHasAvx512()) return candidatesWithinReachAvx512(c, from, n, a, reach, hits);
  if (candidateSearchHasAvx2()) return candidatesWithinReachAvx2(c, from, n, a, reach, hits);
  return candidatesWithinReachScalar(c, from, n, a, reach, hits);
}

}  // namespace pelletdem::solver
