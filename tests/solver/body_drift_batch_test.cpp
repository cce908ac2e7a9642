// The batched symmetric-top drift (solver/body_drift_batch.*) against the scalar path of
// Simulation::kickAndDriftBodies (the half kick, turnedSymmetricTop, the rotation matrix,
// symmetricTopOmega and the spheres' placement as setSpheresFromRotation writes it; the turn
// itself is verified against the closed-form top in tests/solver/clumps_test.cpp): the same bits
// for every lane, on the AVX2 path and on the baseline path, for each body axis, one to three
// spheres (and more, left to the caller), the three-term and five-term series, and lanes that
// turn too far for the series (sent back to the scalar path).
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "solver/body_drift_batch.hpp"
#include "solver/pair_contact_batch.hpp"
#include "solver/rigid_rotation.hpp"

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
