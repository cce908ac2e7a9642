// solver/vec.hpp: the inline quaternion product against Eigen's, bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "solver/vec.hpp"

using namespace pelletdem::solver;

// Random unit and non-unit quaternions (and signed zeros, tiny and huge components): every
// component of quatProduct(a, b) equals Eigen's a * b to the bit (x86-64: Eigen's SSE2 kernel),
// so the drift's results do not change with the inline product.
TEST(Vec, QuatProductIsEigensToTheBit) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  std::uniform_int_distribution<int> e(-30, 30);
  int compared = 0, differing = 0;
  for (int n = 0; n < 20000; ++n) {
    Quat a(u(rng), u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng), u(rng));
    if (n % 3 == 0) {
      a.normalize();
      b.normalize();
    }
    if (n % 5 == 0) a.coeffs() *= std::ldexp(1.0, e(rng));
    if (n % 7 == 0) b.x() = -0.0;
    const Quat mine = quatProduct(a, b), eigens = a * b;
    for (int c = 0; c < 4; ++c) {
      ++compared;
      if (std::memcmp(&mine.coeffs()[c], &eigens.coeffs()[c], sizeof(double)) != 0) ++differing;
    }
  }
  EXPECT_EQ(compared, 80000);
#if defined(__SSE2__)
  EXPECT_EQ(differing, 0);  // the kernel Eigen uses here
#else
  (void)differing;
  // (no SSE2: Eigen's generic product groups the sums otherwise; quatProduct is then its equal to
  // rounding, checked component by component below)
  for (int n = 0; n < 1000; ++n) {
    Quat a(u(rng), u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng), u(rng));
    EXPECT_LT((quatProduct(a, b).coeffs() - (a * b).coeffs()).norm(), 1e-14);
  }
#endif
  // and it is the Hamilton product: i j = k, j i = -k
  const Quat i(0, 1, 0, 0), j(0, 0, 1, 0);
  EXPECT_EQ(quatProduct(i, j).coeffs(), Quat(0, 0, 0, 1).coeffs());
  EXPECT_EQ(quatProduct(j, i).coeffs(), Quat(0, 0, 0, -1).coeffs());
}
