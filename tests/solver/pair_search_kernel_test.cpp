// The pair search's distance test (solver/neighbour/pair_search_kernel.hpp): the SIMD forms keep exactly
// the scalar test's hits, in its order, on random stencils with hits at the cut's edge (to the
// last bit), NaN candidates and every tail length; the search then finds the same lists.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "solver/neighbour/pair_search_kernel.hpp"

using namespace pelletdem::solver;

namespace {

using Kernel = std::uint32_t (*)(const PackedSphere*, std::uint32_t, std::uint32_t, const PackedSphere&, double,
                                 std::uint32_t*);

// n candidates around a: a third well inside, a third outside, a third on the cut's sphere to
// within a few ulps (either side: 3 to 9 ulps of the distance), one NaN in every 11
std::vector<PackedSphere> stencil(std::mt19937_64& rng, const PackedSphere& a, double reach, std::uint32_t n) {
  std::uniform_real_distribution<double> u(-1, 1), rad(0.002, 0.006);
  std::vector<PackedSphere> c(n);
  for (std::uint32_t q = 0; q < n; ++q) {
    const double r = rad(rng);
    double dx = u(rng), dy = u(rng), dz = u(rng);
    const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
    const double cut = reach + r;
    double dist = 0;
    switch (q % 3) {
      case 0: dist = 0.5 * cut; break;
      case 1: dist = 1.5 * cut; break;
      default: dist = cut * (1 + 3 * (static_cast<int>(q % 7) - 3) * std::numeric_limits<double>::epsilon()); break;
    }
    c[q] = {a.x + dist * dx / len, a.y + dist * dy / len, a.z + dist * dz / len, r};
    if (q % 11 == 10) c[q].y = std::nan("");
  }
  return c;
}

void expectSameHits(Kernel kernel, const char* name) {
  std::mt19937_64 rng(7);
  const PackedSphere a{0.1, -0.2, 0.3, 0.004};
  const double reach = a.r + 0.002;
  int edgeHits = 0, edgeMisses = 0;
  for (std::uint32_t n = 0; n < 70; ++n)
    for (std::uint32_t from = 0; from <= std::min<std::uint32_t>(n, 9); ++from) {
      const std::vector<PackedSphere> c = stencil(rng, a, reach, n);
      std::vector<std::uint32_t> want(n + 1), got(n + 1);
      const std::uint32_t mWant = candidatesWithinReachScalar(c.data(), from, n, a, reach, want.data());
      const std::uint32_t mGot = kernel(c.data(), from, n, a, reach, got.data());
      ASSERT_EQ(mGot, mWant) << name << ": n " << n << " from " << from;
      for (std::uint32_t h = 0; h < mWant; ++h) ASSERT_EQ(got[h], want[h]) << name << ": hit " << h;
      for (std::uint32_t q = from; q < n; ++q)
        if (q % 3 == 2 && q % 11 != 10) {
          const bool hit = std::find(want.begin(), want.begin() + mWant, q) != want.begin() + mWant;
          (hit ? edgeHits : edgeMisses) += 1;
        }
    }
  // the edge cases fall on both sides (else the test would not see a rounding difference)
  EXPECT_GT(edgeHits, 100) << name;
  EXPECT_GT(edgeMisses, 100) << name;
}

}  // namespace

TEST(PairSearchKernel, ScalarFindsTheSpheresWithinReach) {
  const PackedSphere a{0, 0, 0, 0.005};
  const std::vector<PackedSphere> c = {{0.009, 0, 0, 0.005}, {0.011, 0, 0, 0.005}, {0, 0.0105, 0, 0.005},
                                       {0, 0, std::nan(""), 0.005}, {0, 0, -0.0099, 0.005}};
  std::vector<std::uint32_t> hits(c.size());
  // reach 0.0055: a candidate of radius 0.005 is within reach below 0.0105 m
  const std::uint32_t m = candidatesWithinReachScalar(c.data(), 0, 5, a, 0.0055, hits.data());
  ASSERT_EQ(m, 2u);
  EXPECT_EQ(hits[0], 0u);
  EXPECT_EQ(hits[1], 4u);
}

TEST(PairSearchKernel, Avx2KeepsTheScalarHits) {
  if (!candidateSearchHasAvx2()) GTEST_SKIP() << "no AVX2 here";
  expectSameHits(candidatesWithinReachAvx2, "AVX2");
}

TEST(PairSearchKernel, Avx512KeepsTheScalarHits) {
  if (!candidateSearchHasAvx512()) GTEST_SKIP() << "no AVX-512 here";
  expectSameHits(candidatesWithinReachAvx512, "AVX-512");
}

TEST(PairSearchKernel, TheDispatchKeepsTheScalarHits) { expectSameHits(candidatesWithinReach, "dispatch"); }
