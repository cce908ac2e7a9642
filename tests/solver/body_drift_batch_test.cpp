// The batched symmetric-top drift (solver/integrate/body_drift_batch.*) against the scalar path of
// Simulation::kickAndDriftBodies (the half kick, turnedSymmetricTop, the rotation matrix,
// symmetricTopOmega and the spheres' placement as setSpheresFromRotation writes it; the turn
// itself is verified against the closed-form top in tests/solver/clumps_test.cpp): the same bits
// for every lane, on the AVX2 path and on the baseline path, for each body axis, one to three
// spheres (and more, left to the caller), the three-term and five-term series, and lanes that
// turn too far for the series (sent back to the scalar path).
#include <gtest/gtest.h>

#include <cmath>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "solver/integrate/body_drift_batch.hpp"
#include "solver/contact/pair_contact_batch.hpp"
#include "solver/integrate/rigid_rotation.hpp"

using namespace pelletdem::solver;

namespace {

struct Body {
  double mass;
  Vec3 f, t, v, L, x;
  Quat q;
  double invPerp, invAxial;
  int k;
  int count;  // spheres; > kSpheres: the caller places them
  std::vector<Vec3> offsets, atRebuild;
};

struct Expected {
  Vec3 v, L, x, w;
  Quat q;
  Mat3 r;
  std::vector<Vec3> sx, sv;
  double max2;
  Vec3 lo, hi;
  bool beyond;  // a turn past the series: the scalar path's library cos and sin
};

Expected scalarDrift(const Body& b, double dt) {
  Expected e;
  const double halfDt = 0.5 * dt;
  e.v = b.v + halfDt / b.mass * b.f;
  e.L = b.L + halfDt * b.t;
  e.x = b.x + dt * e.v;
  const Vec3 axis0 = b.q.toRotationMatrix().col(b.k);
  const double h = 0.5 * dt * b.invPerp;
  const double half = 0.5 * dt * (b.invAxial - b.invPerp) * e.L.dot(axis0);
  e.beyond = !(h * h * e.L.squaredNorm() < 1e-2) || !(half * half < 1e-2);
  e.q = turnedSymmetricTop(b.q, e.L, axis0, b.invPerp, b.invAxial, b.k, dt);
  e.r = e.q.toRotationMatrix();
  e.w = symmetricTopOmega(e.L, e.r.col(b.k), b.invPerp, b.invAxial);
  e.max2 = 0;
  e.lo = Vec3::Constant(std::numeric_limits<double>::infinity());
  e.hi = -e.lo;
  for (int j = 0; j < std::min(b.count, SymmetricTopBatch::kSpheres); ++j) {
    const Vec3 arm = e.r * b.offsets[j];
    e.sx.push_back(e.x + arm);
    e.sv.push_back(e.v + e.w.cross(arm));
    const Vec3 d = e.sx.back() - b.atRebuild[j];
    e.max2 = std::max(e.max2, d.squaredNorm());
    e.lo = e.lo.cwiseMin(d);
    e.hi = e.hi.cwiseMax(d);
  }
  return e;
}

std::uint64_t bits(double x) { return std::bit_cast<std::uint64_t>(x); }

std::vector<Body> sampleBodies(double dt) {
  std::mt19937_64 rng(20261217);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto vec = [&](double scale) -> Vec3 { return Vec3(u(rng), u(rng), u(rng)) * scale; };
  std::vector<Body> out;
  for (int i = 0; i < 101; ++i) {
    Body b;
    b.mass = 4e-4 * (1 + 0.5 * u(rng));
    b.f = vec(0.05);
    b.t = vec(1e-5);
    b.v = vec(3.0);
    b.x = vec(0.5);
    b.q = Quat(u(rng), u(rng), u(rng), u(rng)).normalized();
    b.k = i % 3;
    b.invPerp = 1.0 / (1.2e-8 * (1 + 0.2 * u(rng)));
    b.invAxial = 1.0 / (0.4e-8 * (1 + 0.2 * u(rng)));
    // |L| for a turn h |L| per step of ~1e-4 rad (three-term series), ~3e-2 (five terms) or
    // ~0.3 (past the series: the lane goes back to the scalar path)
    const double turn = i % 7 == 3 ? 0.3 : (i % 5 == 1 ? 3e-2 : 1e-4);
    b.L = vec(1.0).normalized() * (turn / (0.5 * dt * b.invPerp));
    b.count = i % 11 == 5 ? 35 : 1 + i % 3;
    for (int j = 0; j < b.count; ++j) {
      // linear clumps (offsets along the axis, exact zeros elsewhere) and general ones
      Vec3 o = Vec3::Zero();
      if (i % 2 == 0)
        o[b.k] = 3e-3 * (j - 1);
      else
        o = vec(3e-3);
      b.offsets.push_back(o);
      b.atRebuild.push_back(b.x + b.q.toRotationMatrix() * o + vec(2e-4));
    }
    out.push_back(b);
  }
  return out;
}

void checkPath(void (*drift)(SymmetricTopBatch&, int, double, bool), bool track) {
  const double dt = 1.7e-5;
  const std::vector<Body> bodies = sampleBodies(dt);
  int compared = 0, beyond = 0, fiveTerm = 0;
  for (std::size_t start = 0; start < bodies.size(); start += SymmetricTopBatch::kLanes) {
    SymmetricTopBatch batch;
    const int n = static_cast<int>(std::min<std::size_t>(SymmetricTopBatch::kLanes, bodies.size() - start));
    for (int l = 0; l < n; ++l) {
      const Body& b = bodies[start + l];
      const Vec3 e = b.q.toRotationMatrix().col(b.k);
      batch.mass[l] = b.mass;
      batch.fx[l] = b.f.x(), batch.fy[l] = b.f.y(), batch.fz[l] = b.f.z();
      batch.tx[l] = b.t.x(), batch.ty[l] = b.t.y(), batch.tz[l] = b.t.z();
      batch.vx[l] = b.v.x(), batch.vy[l] = b.v.y(), batch.vz[l] = b.v.z();
      batch.Lx[l] = b.L.x(), batch.Ly[l] = b.L.y(), batch.Lz[l] = b.L.z();
      batch.px[l] = b.x.x(), batch.py[l] = b.x.y(), batch.pz[l] = b.x.z();
      batch.qw[l] = b.q.w(), batch.qx[l] = b.q.x(), batch.qy[l] = b.q.y(), batch.qz[l] = b.q.z();
      batch.ex[l] = e.x(), batch.ey[l] = e.y(), batch.ez[l] = e.z();
      batch.invPerp[l] = b.invPerp;
      batch.invAxial[l] = b.invAxial;
      batch.axis[l] = b.k;
      const bool inLane = b.count <= SymmetricTopBatch::kSpheres;
      batch.sphereCount[l] = inLane ? b.count : 0;
      for (int j = 0; j < SymmetricTopBatch::kSpheres; ++j) {
        const bool real = inLane && j < b.count;
        const Vec3 o = real ? b.offsets[j] : Vec3::Zero(), x0 = real ? b.atRebuild[j] : Vec3::Zero();
        batch.ox[j][l] = o.x(), batch.oy[j][l] = o.y(), batch.oz[j][l] = o.z();
        batch.x0x[j][l] = x0.x(), batch.x0y[j][l] = x0.y(), batch.x0z[j][l] = x0.z();
      }
    }
    drift(batch, n, dt, track);
    for (int l = 0; l < n; ++l) {
      const Body& b = bodies[start + l];
      const Expected e = scalarDrift(b, dt);
      EXPECT_EQ(batch.fallback[l] != 0, e.beyond) << "lane " << start + l;
      if (e.beyond) {
        ++beyond;
        continue;
      }
      const double turn2 = std::pow(0.5 * dt * b.invPerp, 2) * e.L.squaredNorm();
      if (turn2 >= 1e-6) ++fiveTerm;
      auto same = [&](double got, double want, const char* what) {
        EXPECT_EQ(bits(got), bits(want)) << what << " of lane " << start + l << ": " << got << " vs " << want;
        ++compared;
      };
      same(batch.vx[l], e.v.x(), "vx"), same(batch.vy[l], e.v.y(), "vy"), same(batch.vz[l], e.v.z(), "vz");
      same(batch.Lx[l], e.L.x(), "Lx"), same(batch.Ly[l], e.L.y(), "Ly"), same(batch.Lz[l], e.L.z(), "Lz");
      same(batch.px[l], e.x.x(), "x"), same(batch.py[l], e.x.y(), "y"), same(batch.pz[l], e.x.z(), "z");
      same(batch.qw[l], e.q.w(), "qw"), same(batch.qx[l], e.q.x(), "qx");
      same(batch.qy[l], e.q.y(), "qy"), same(batch.qz[l], e.q.z(), "qz");
      for (int c = 0; c < 9; ++c) same(batch.r[c][l], e.r.data()[c], "R");
      same(batch.wx[l], e.w.x(), "wx"), same(batch.wy[l], e.w.y(), "wy"), same(batch.wz[l], e.w.z(), "wz");
      if (b.count > SymmetricTopBatch::kSpheres) continue;
      for (int j = 0; j < b.count; ++j) {
        same(batch.sx[j][l], e.sx[j].x(), "sphere x"), same(batch.sy[j][l], e.sx[j].y(), "sphere y");
        same(batch.sz[j][l], e.sx[j].z(), "sphere z");
        same(batch.svx[j][l], e.sv[j].x(), "sphere vx"), same(batch.svy[j][l], e.sv[j].y(), "sphere vy");
        same(batch.svz[j][l], e.sv[j].z(), "sphere vz");
      }
      if (!track) continue;
      same(batch.dMax2[l], e.max2, "max |d|^2");
      same(batch.dLoX[l], e.lo.x(), "lo x"), same(batch.dLoY[l], e.lo.y(), "lo y"), same(batch.dLoZ[l], e.lo.z(), "lo z");
      same(batch.dHiX[l], e.hi.x(), "hi x"), same(batch.dHiY[l], e.hi.y(), "hi y"), same(batch.dHiZ[l], e.hi.z(), "hi z");
    }
  }
  EXPECT_GT(compared, 2500);
  EXPECT_GT(beyond, 5);    // lanes past the series were flagged
  EXPECT_GT(fiveTerm, 5);  // and the five-term series was used
}

}  // namespace

TEST(SymmetricTopBatch, MatchesTheScalarDriftBitForBit) {
  checkPath(&driftSymmetricTops, true);
  checkPath(&driftSymmetricTops, false);
  if (!pairContactsUseAvx2()) GTEST_SKIP() << "no AVX2 here: the baseline path only";
}

TEST(SymmetricTopBatch, BaselinePathMatchesTheScalarDriftBitForBit) {
  checkPath(&driftSymmetricTopsBaseline, true);
  checkPath(&driftSymmetricTopsBaseline, false);
}

// The transposing gather and scatter of four consecutive symmetric tops (putFourSymmetricTops,
// takeFourSymmetricTops) and the four bodies' reduction (reduceFourBodies), against the record
// by record code they stand for in Simulation (putSymmetricTop, the drift's scatter,
// reduceBody and stateBits): the same bits, and nothing written outside the four records.
namespace {

std::vector<double> randomDoubles(std::size_t n, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> out(n);
  for (double& x : out) x = u(rng);
  return out;
}

// Simulation::stateBits: 2 for a non-finite position or velocity, else 1 outside the box
int stateBitsOf(const Vec3& x, const Vec3& v, const Vec3& lo, const Vec3& hi) {
  if (!(x.allFinite() && v.allFinite())) return 2;
  return (x.array() < lo.array()).any() || (x.array() > hi.array()).any() ? 1 : 0;
}

}  // namespace

TEST(FourSymmetricTops, PutMovesEachRecordIntoItsLane) {
  std::mt19937_64 rng(17);
  // six bodies' records: the four from the second on are put (the first and last are guards)
  const auto mass = randomDoubles(6, rng), f = randomDoubles(18, rng), t = randomDoubles(18, rng);
  const auto v = randomDoubles(18, rng), L = randomDoubles(18, rng), x = randomDoubles(18, rng);
  const auto invI = randomDoubles(18, rng), q = randomDoubles(24, rng), r = randomDoubles(54, rng);
  const auto offsets = randomDoubles(54, rng), atRebuild = randomDoubles(54, rng);
  for (int k = 0; k < 3; ++k) {
    for (int n : {0, 4, 12}) {
      for (bool track : {false, true}) {
        SymmetricTopBatch batch;
        std::fill(std::begin(batch.x0x[0]), std::end(batch.x0x[0]), -7.0);
        const FourTopsIn in{&mass[1],    &f[3],  &t[3], &v[3],          &L[3],           &x[3], &invI[3],
                            &q[4],       &r[9], &offsets[9], &atRebuild[9]};
        if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the lanes are put one by one";
        putFourSymmetricTops(batch, n, k, in, track);
        for (int i = 0; i < 4; ++i) {
          const int l = n + i, b = 1 + i;
          auto same = [&](double got, double want, const char* what) {
            EXPECT_EQ(bits(got), bits(want)) << what << " of lane " << l << " (axis " << k << ")";
          };
          same(batch.mass[l], mass[b], "mass");
          const double* const lanes3[5][3] = {{batch.fx, batch.fy, batch.fz}, {batch.tx, batch.ty, batch.tz},
                                              {batch.vx, batch.vy, batch.vz}, {batch.Lx, batch.Ly, batch.Lz},
                                              {batch.px, batch.py, batch.pz}};
          const std::vector<double>* const records3[5] = {&f, &t, &v, &L, &x};
          for (int a = 0; a < 5; ++a)
            for (int c = 0; c < 3; ++c) same(lanes3[a][c][l], (*records3[a])[3 * b + c], "a vector");
          // Eigen's quaternion coefficients are x, y, z, w
          same(batch.qx[l], q[4 * b], "qx"), same(batch.qy[l], q[4 * b + 1], "qy");
          same(batch.qz[l], q[4 * b + 2], "qz"), same(batch.qw[l], q[4 * b + 3], "qw");
          same(batch.ex[l], r[9 * b + 3 * k], "ex"), same(batch.ey[l], r[9 * b + 3 * k + 1], "ey");
          same(batch.ez[l], r[9 * b + 3 * k + 2], "ez");
          same(batch.invPerp[l], invI[3 * b + (k + 1) % 3], "1/I_perp");
          same(batch.invAxial[l], invI[3 * b + k], "1/I_axial");
          same(batch.axis[l], k, "axis");
          same(batch.sphereCount[l], SymmetricTopBatch::kSpheres, "spheres");
          for (int j = 0; j < 3; ++j) {
            same(batch.ox[j][l], offsets[9 * b + 3 * j], "offset x"), same(batch.oy[j][l], offsets[9 * b + 3 * j + 1], "offset y");
            same(batch.oz[j][l], offsets[9 * b + 3 * j + 2], "offset z");
            if (!track) continue;
            same(batch.x0x[j][l], atRebuild[9 * b + 3 * j], "x0"), same(batch.x0y[j][l], atRebuild[9 * b + 3 * j + 1], "y0");
            same(batch.x0z[j][l], atRebuild[9 * b + 3 * j + 2], "z0");
          }
        }
        if (!track) {
          EXPECT_EQ(batch.x0x[0][n], -7.0) << "untracked: the rest positions are not read";
        }
      }
    }
  }
}

TEST(FourSymmetricTops, TakeWritesTheLanesToTheirRecordsAndNothingElse) {
  std::mt19937_64 rng(18);
  SymmetricTopBatch batch;
  auto fill = [&](double* lanes) {
    for (int l = 0; l < SymmetricTopBatch::kLanes; ++l) lanes[l] = randomDoubles(1, rng)[0];
  };
  for (double* lanes : {batch.vx, batch.vy, batch.vz, batch.Lx, batch.Ly, batch.Lz, batch.px, batch.py, batch.pz,
                        batch.wx, batch.wy, batch.wz, batch.qw, batch.qx, batch.qy, batch.qz})
    fill(lanes);
  for (int e = 0; e < 9; ++e) fill(batch.r[e]);
  for (int j = 0; j < 3; ++j)
    for (double* lanes : {batch.sx[j], batch.sy[j], batch.sz[j], batch.svx[j], batch.svy[j], batch.svz[j]}) fill(lanes);
  for (int n : {0, 8, 12}) {
    // six bodies' records, NaN-filled: the four from the second on are written, the guards not
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::vector<double> v(18, nan), L(18, nan), x(18, nan), w(18, nan), q(24, nan), r(54, nan), sx(54, nan), sv(54, nan);
    const FourTopsOut out{&v[3], &L[3], &x[3], &w[3], &q[4], &r[9], &sx[9], &sv[9]};
    if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the lanes are taken one by one";
    takeFourSymmetricTops(batch, n, out);
    auto check = [&](const std::vector<double>& record, std::size_t size, auto&& want) {
      for (std::size_t e = 0; e < record.size(); ++e) {
        const std::size_t b = e / size, c = e % size;
        if (b == 0 || b == 5) {
          EXPECT_TRUE(std::isnan(record[e])) << "a guard record's value " << c << " was written";
        } else {
          EXPECT_EQ(bits(record[e]), bits(want(n + static_cast<int>(b) - 1, static_cast<int>(c)))) << "value " << c << " of body " << b;
        }
      }
    };
    auto vec3 = [](const double* lx, const double* ly, const double* lz) {
      return [=](int l, int c) { return (c == 0 ? lx : c == 1 ? ly : lz)[l]; };
    };
    check(v, 3, vec3(batch.vx, batch.vy, batch.vz));
    check(L, 3, vec3(batch.Lx, batch.Ly, batch.Lz));
    check(x, 3, vec3(batch.px, batch.py, batch.pz));
    check(w, 3, vec3(batch.wx, batch.wy, batch.wz));
    check(q, 4, [&](int l, int c) { return (c == 0 ? batch.qx : c == 1 ? batch.qy : c == 2 ? batch.qz : batch.qw)[l]; });
    check(r, 9, [&](int l, int c) { return batch.r[c][l]; });
    check(sx, 9, [&](int l, int c) { return (c % 3 == 0 ? batch.sx : c % 3 == 1 ? batch.sy : batch.sz)[c / 3][l]; });
    check(sv, 9, [&](int l, int c) { return (c % 3 == 0 ? batch.svx : c % 3 == 1 ? batch.svy : batch.svz)[c / 3][l]; });
  }
}

TEST(FourBodies, ReductionIsReduceBodysToTheBitWithItsStateBits) {
  std::mt19937_64 rng(19);
  const Vec3 gravity(0, 0, -9.81), escapeMin(-1, -1, -1), escapeMax(1, 1, 1);
  for (int trial = 0; trial < 40; ++trial) {
    std::vector<double> mass = randomDoubles(4, rng), x = randomDoubles(12, rng), sf = randomDoubles(36, rng);
    const std::vector<double> st = randomDoubles(36, rng), sp = randomDoubles(36, rng);
    std::vector<double> v = randomDoubles(12, rng), L = randomDoubles(12, rng);
    for (double& m : mass) m = 1e-4 * (2 + m);
    for (double& s : sf) s *= 0.01;
    // a body outside the escape box, a non-finite velocity, a -0 force (the sums' signs of zero)
    if (trial % 5 == 1) x[3 * (trial % 4)] = 1.5;
    if (trial % 7 == 2) v[3 * (trial % 4) + 1] = std::numeric_limits<double>::infinity();
    if (trial % 3 == 0) sf[trial % 36] = -0.0;
    const double halfDt = trial % 4 == 3 ? 0.0 : 0.5e-5;
    // reduceBody and stateBits, body by body
    std::vector<double> wantF(12), wantT(12), wantV = v, wantL = L;
    int wantBits = 0;
    for (int b = 0; b < 4; ++b) {
      const Vec3 xb(&x[3 * b]);
      Vec3 f = mass[b] * gravity, t = Vec3::Zero();
      for (int s = 3 * b; s < 3 * b + 3; ++s) {
        const Vec3 F(&sf[3 * s]), T(&st[3 * s]), P(&sp[3 * s]);
        f += F;
        t += T + (P - xb).cross(F);
      }
      Vec3 vb(&v[3 * b]), Lb(&L[3 * b]);
      if (halfDt > 0) {
        vb += halfDt / mass[b] * f;
        Lb += halfDt * t;
      }
      for (int c = 0; c < 3; ++c)
        wantF[3 * b + c] = f[c], wantT[3 * b + c] = t[c], wantV[3 * b + c] = vb[c], wantL[3 * b + c] = Lb[c];
      wantBits |= stateBitsOf(xb, vb, escapeMin, escapeMax);
    }
    std::vector<double> gotF(12), gotT(12);
    const FourBodiesReduce four{mass.data(), x.data(), sf.data(), st.data(), sp.data(), gotF.data(), gotT.data(), v.data(), L.data()};
    if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the bodies are reduced one by one";
    const int got = reduceFourBodies(four, gravity.data(), halfDt, escapeMin.data(), escapeMax.data());
    EXPECT_EQ(got, wantBits) << "trial " << trial;
    for (int e = 0; e < 12; ++e) {
      EXPECT_EQ(bits(gotF[e]), bits(wantF[e])) << "force " << e << " of trial " << trial;
      EXPECT_EQ(bits(gotT[e]), bits(wantT[e])) << "torque " << e << " of trial " << trial;
      EXPECT_EQ(bits(v[e]), bits(wantV[e])) << "velocity " << e << " of trial " << trial;
      EXPECT_EQ(bits(L[e]), bits(wantL[e])) << "angular momentum " << e << " of trial " << trial;
    }
  }
}

TEST(FourPointSpheres, DriftIsTheScalarBranchsToTheBit) {
  std::mt19937_64 rng(20);
  const double dt = 1.7e-5, halfDt = 0.5 * dt;
  for (bool track : {false, true}) {
    std::vector<double> mass = randomDoubles(4, rng);
    for (double& m : mass) m = 1e-4 * (2 + m);
    const auto f = randomDoubles(12, rng), t = randomDoubles(12, rng), invI = randomDoubles(12, rng);
    const auto x0 = randomDoubles(12, rng);
    const std::vector<double> v0 = randomDoubles(12, rng), xStart = randomDoubles(12, rng), L0 = randomDoubles(12, rng);
    std::vector<double> v = v0, x = xStart, L = L0, w(12), sx(12), sv(12);
    const FourPointSpheres four{mass.data(), f.data(), t.data(), invI.data(), v.data(), x.data(), L.data(), w.data(),
                                sx.data(),   sv.data(), x0.data()};
    // the lanes hold an earlier drift's displacements: a larger one in lane 0, a smaller one in
    // lane 1, none in lanes 2 and 3
    FourDisplacements moved;
    moved.max2[0] = 1e9;
    moved.lo[0][0] = -1e9;
    moved.hi[2][0] = 1e9;
    moved.max2[1] = 1e-30;
    moved.lo[1][1] = moved.hi[1][1] = 1e-15;
    const FourDisplacements before = moved;
    if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the spheres drift one by one";
    driftFourPointSpheres(four, dt, track ? &moved : nullptr);
    for (int b = 0; b < 4; ++b) {
      // kickAndDriftBodies' point-sphere branch
      const Vec3 wantV = Vec3(&v0[3 * b]) + halfDt / mass[b] * Vec3(&f[3 * b]);
      const Vec3 wantX = Vec3(&xStart[3 * b]) + dt * wantV;
      const Vec3 wantL = Vec3(&L0[3 * b]) + halfDt * Vec3(&t[3 * b]);
      const Vec3 wantW = wantL * invI[3 * b];
      const Vec3 wantD = wantX - Vec3(&x0[3 * b]);
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(bits(v[3 * b + c]), bits(wantV[c])) << "v of body " << b;
        EXPECT_EQ(bits(x[3 * b + c]), bits(wantX[c])) << "x of body " << b;
        EXPECT_EQ(bits(L[3 * b + c]), bits(wantL[c])) << "L of body " << b;
        EXPECT_EQ(bits(w[3 * b + c]), bits(wantW[c])) << "w of body " << b;
        EXPECT_EQ(bits(sx[3 * b + c]), bits(wantX[c])) << "its sphere's x, body " << b;
        EXPECT_EQ(bits(sv[3 * b + c]), bits(wantV[c])) << "its sphere's v, body " << b;
        // Displacements::add's min and max (lane b: the earlier value, then this drift's)
        const double lo = track ? std::min(before.lo[c][b], wantD[c]) : before.lo[c][b];
        const double hi = track ? std::max(before.hi[c][b], wantD[c]) : before.hi[c][b];
        EXPECT_EQ(bits(moved.lo[c][b]), bits(lo)) << "displacements' box, body " << b;
        EXPECT_EQ(bits(moved.hi[c][b]), bits(hi)) << "displacements' box, body " << b;
      }
      const double max2 = track ? std::max(before.max2[b], wantD.squaredNorm()) : before.max2[b];
      EXPECT_EQ(bits(moved.max2[b]), bits(max2)) << "largest squared displacement, body " << b;
      if (track && b >= 2) {
        EXPECT_EQ(bits(moved.max2[b]), bits(wantD.squaredNorm())) << "the squared norm, body " << b;
      }
    }
  }
}

// The tracked squared displacement is Vec3::squaredNorm's to the bit (the order of its sums
// decides a rebuild at the skin's edge), over many displacements of every size.
TEST(FourPointSpheres, TrackedSquaredDisplacementIsTheSquaredNorm) {
  std::mt19937_64 rng(22);
  std::uniform_real_distribution<double> exponent(-12, 0);
  int checked = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const std::vector<double> mass(4, 1.0), zero(12, 0.0), invI(12, 1.0);
    std::vector<double> x = randomDoubles(12, rng), x0 = randomDoubles(12, rng);
    for (int k = 0; k < 12; ++k) x0[k] = x[k] - x0[k] * std::pow(10.0, exponent(rng));
    std::vector<double> v(12, 0.0), L(12, 0.0), w(12), sx(12), sv(12);
    const FourPointSpheres four{mass.data(), zero.data(), zero.data(), invI.data(), v.data(), x.data(), L.data(),
                                w.data(),    sx.data(),   sv.data(),   x0.data()};
    if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the spheres drift one by one";
    FourDisplacements moved;
    driftFourPointSpheres(four, 0.0, &moved);  // (dt = 0: x stays, to the bit)
    for (int b = 0; b < 4; ++b, ++checked) {
      const Vec3 d = Vec3(&x[3 * b]) - Vec3(&x0[3 * b]);
      ASSERT_EQ(bits(moved.max2[b]), bits(d.squaredNorm())) << "trial " << trial << ", body " << b;
    }
  }
  EXPECT_EQ(checked, 2000);
}

TEST(FourPointSpheres, ReductionIsTheScalarBranchsToTheBitWithItsStateBits) {
  std::mt19937_64 rng(21);
  const Vec3 gravity(0, 0, -9.81), escapeMin(-1, -1, -1), escapeMax(1, 1, 1);
  for (int trial = 0; trial < 24; ++trial) {
    std::vector<double> mass = randomDoubles(4, rng), x = randomDoubles(12, rng), F = randomDoubles(12, rng);
    const std::vector<double> T = randomDoubles(12, rng), invI = randomDoubles(12, rng);
    const std::vector<double> v0 = randomDoubles(12, rng), L0 = randomDoubles(12, rng);
    for (double& m : mass) m = 1e-4 * (2 + m);
    if (trial % 5 == 1) x[3 * (trial % 4) + 2] = -1.5;
    if (trial % 7 == 2) F[3 * (trial % 4)] = std::numeric_limits<double>::quiet_NaN();
    const double halfDt = trial % 4 == 3 ? 0.0 : 0.5e-5;
    const bool refresh = trial % 2 == 0;
    const double nan = std::numeric_limits<double>::quiet_NaN();
    std::vector<double> f(12), t(12), v = v0, L = L0, w(12, nan), sv(12, nan);
    const FourPointSpheresReduce four{mass.data(), x.data(), F.data(), T.data(), invI.data(), f.data(),
                                      t.data(),    v.data(), L.data(), w.data(), sv.data()};
    if (!fourBodyTransposes()) GTEST_SKIP() << "no AVX2 here: the spheres are reduced one by one";
    const int got = reduceFourPointSpheres(four, gravity.data(), halfDt, refresh, escapeMin.data(), escapeMax.data());
    int wantBits = 0;
    for (int b = 0; b < 4; ++b) {
      // forcePhase2's point-sphere branch
      const Vec3 wantF = mass[b] * gravity + Vec3(&F[3 * b]);
      Vec3 wantV(&v0[3 * b]);
      Vec3 wantL(&L0[3 * b]);
      if (halfDt > 0) {
        wantV += halfDt / mass[b] * wantF;
        wantL = wantL + halfDt * Vec3(&T[3 * b]);
      }
      for (int c = 0; c < 3; ++c) {
        EXPECT_EQ(bits(f[3 * b + c]), bits(wantF[c])) << "f of body " << b << ", trial " << trial;
        EXPECT_EQ(bits(t[3 * b + c]), bits(T[3 * b + c])) << "t of body " << b << ", trial " << trial;
        EXPECT_EQ(bits(v[3 * b + c]), bits(wantV[c])) << "v of body " << b << ", trial " << trial;
        EXPECT_EQ(bits(L[3 * b + c]), bits(wantL[c])) << "L of body " << b << ", trial " << trial;
        if (halfDt > 0 && refresh) {
          EXPECT_EQ(bits(w[3 * b + c]), bits(wantL[c] * invI[3 * b])) << "w of body " << b << ", trial " << trial;
          EXPECT_EQ(bits(sv[3 * b + c]), bits(wantV[c])) << "its sphere's v, body " << b << ", trial " << trial;
        } else {
          EXPECT_TRUE(std::isnan(w[3 * b + c]) && std::isnan(sv[3 * b + c])) << "not refreshed: w and the sphere untouched";
        }
      }
      const Vec3 xb(&x[3 * b]);
      wantBits |= stateBitsOf(xb, wantV, escapeMin, escapeMax);
    }
    EXPECT_EQ(got, wantBits) << "trial " << trial;
  }
}
