// The batched sphere-sphere contact kernel (solver/contact/pair_contact_batch.*) against the scalar
// Hertz-Mindlin kernel (HertzMindlin::evaluate + rollingTorqueCapped, verified against Hertz
// theory in the impact and Chung & Ooi tests): the same bits for every lane, on the AVX2 path
// and on the baseline path, in every branch (sticking, sliding, no history, capped and free
// rolling, no rolling friction, unequal radii, coincident centres, the set-up evaluation).
#include <gtest/gtest.h>

#include <bit>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "solver/contact/laws/hertz_tsuji/hertz_mindlin.hpp"
#include "solver/contact/pair_contact_batch.hpp"

using namespace pelletdem::solver;

namespace {

struct Lane {
  Vec3 d, vi, vj, wi, wj, spring;
  double ri, rj, effRadius, effMass, rollCapRate;
  ContactParams p;
};

struct Expected {
  Vec3 f, torqueI, torqueJ, spring, ft;
  double fn, ft2;
  bool attractive;
};

// One pair contact as the simulation assembled it before the batch kernel: arms from the
// centres to the midpoint of the overlap, the scalar kernel, the rolling torque on i, and j's
// torque with the lever ratio.
Expected scalarContact(const Lane& c, double hdt) {
  const double dist = std::sqrt(c.d.squaredNorm());
  const Vec3 nrm = dist > 0 ? Vec3(c.d * (1.0 / dist)) : Vec3::UnitZ();
  const double overlap = (c.ri + c.rj) - dist;
  const Vec3 armI = -nrm * (c.ri - 0.5 * overlap);
  const Vec3 armJ = nrm * (c.rj - 0.5 * overlap);
  ContactKinematics kin;
  kin.normal = nrm;
  kin.overlap = overlap;
  kin.relVelocity = (c.vi + c.wi.cross(armI)) - (c.vj + c.wj.cross(armJ));
  kin.relOmega = c.wi - c.wj;
  kin.effRadius = c.effRadius;
  kin.effMass = c.effMass;
  Expected e;
  e.spring = c.spring;
  const ContactForce cf = HertzMindlin::evaluate(kin, c.p, hdt, e.spring);
  e.f = cf.normalForce * nrm + cf.tangentialForce;
  const double li = c.ri - 0.5 * overlap, lj = c.rj - 0.5 * overlap;
  const Vec3 tau = HertzMindlin::rollingTorqueCapped(kin.relOmega, cf.normalMagnitude, li, c.p.rollingFriction,
                                                     c.rollCapRate);
  e.torqueI = armI.cross(e.f) + tau;
  e.torqueJ = armJ.cross(-e.f) - tau * (li > 0 ? (lj == li ? 1.0 : lj / li) : 1.0);
  e.fn = cf.normalMagnitude;
  e.ft2 = cf.tangentialSquared;
  e.ft = cf.tangentialForce;
  e.attractive = cf.normalForce < 0;
  return e;
}

void put(PairContactBatch& b, int l, const Lane& c) {
  b.dx[l] = c.d.x(), b.dy[l] = c.d.y(), b.dz[l] = c.d.z(), b.dist2[l] = c.d.squaredNorm();
  b.ri[l] = c.ri, b.rj[l] = c.rj;
  b.vix[l] = c.vi.x(), b.viy[l] = c.vi.y(), b.viz[l] = c.vi.z();
  b.vjx[l] = c.vj.x(), b.vjy[l] = c.vj.y(), b.vjz[l] = c.vj.z();
  b.wix[l] = c.wi.x(), b.wiy[l] = c.wi.y(), b.wiz[l] = c.wi.z();
  b.wjx[l] = c.wj.x(), b.wjy[l] = c.wj.y(), b.wjz[l] = c.wj.z();
  b.sx[l] = c.spring.x(), b.sy[l] = c.spring.y(), b.sz[l] = c.spring.z();
  b.effRadius[l] = c.effRadius, b.effMass[l] = c.effMass, b.rollCapRate[l] = c.rollCapRate;
  putContactParams(b, l, c.p);
}

std::uint64_t bits(double x) { return std::bit_cast<std::uint64_t>(x); }

// Lanes that visit every branch of the kernel, then random ones.
std::vector<Lane> lanes(std::size_t count) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  auto vec = [&](double s) { return Vec3(s * u(rng), s * u(rng), s * u(rng)); };
  std::vector<Lane> out;
  for (std::size_t q = 0; q < count; ++q) {
    Lane c;
    c.ri = 0.006;
    c.rj = (q % 3 == 0) ? 0.006 : 0.004 + 0.004 * u01(rng);  // equal radii: the ratio is 1
    const double rs = c.ri + c.rj;
    const double dist = rs * (1.0 - 0.02 * u01(rng));  // overlap up to 2 % of the radii
    c.d = vec(1.0).normalized() * dist;
    if (q == 5) c.d = Vec3::Zero();  // coincident centres: the normal is +z
    c.vi = vec(2.0);
    c.vj = vec(2.0);
    c.wi = vec(50.0);
    c.wj = vec(50.0);
    if (q % 7 == 1) c.wj = c.wi;                     // no relative rotation: no rolling torque
    c.spring = (q % 4 == 0) ? Vec3::Zero() : vec(1e-4);  // no history yet, or some
    if (q % 11 == 2) c.spring = c.d.normalized() * 1e-5;  // history along the normal: rotates to 0
    c.effRadius = c.ri * c.rj / rs;
    c.effMass = 1e-3 * (0.5 + u01(rng));
    // capped rolling (a small cap rate) and free rolling
    c.rollCapRate = (q % 5 == 3) ? 1e-9 : 1e-3 * (0.5 + u01(rng));
    c.p.normalStiffness = 2e7 * (0.5 + u01(rng));
    c.p.tangentialStiffness = 0.4 * c.p.normalStiffness;
    c.p.normalDamping = 0.5 * std::sqrt(2 * c.p.normalStiffness);
    c.p.tangentialDamping = 0.5 * std::sqrt(8 * c.p.tangentialStiffness);
    c.p.staticFriction = (q % 2 == 0) ? 0.05 : 0.8;  // mostly sliding, mostly sticking
    c.p.rollingFriction = (q % 6 == 4) ? 0.0 : 0.03;
    if (q % 13 == 6) c.vi = c.vj + c.d.normalized() * 50.0;  // separating fast: Fn < 0 or clamped to 0
    // both normal laws: clamped at 0 (HertzTsujiClamped) or not at all (HertzTsuji)
    c.p.normalFloor = (q % 3 == 1) ? 0.0 : -std::numeric_limits<double>::infinity();
    out.push_back(c);
  }
  return out;
}

void expectSameBits(const PairContactBatch& b, int l, const Expected& e, int lane) {
  const double got[] = {b.fx[l], b.fy[l], b.fz[l], b.tix[l], b.tiy[l], b.tiz[l], b.tjx[l], b.tjy[l],
                        b.tjz[l], b.sx[l], b.sy[l], b.sz[l], b.fn[l], b.ft2[l], b.ftx[l], b.fty[l], b.ftz[l]};
  const double want[] = {e.f.x(), e.f.y(), e.f.z(), e.torqueI.x(), e.torqueI.y(), e.torqueI.z(),
                         e.torqueJ.x(), e.torqueJ.y(), e.torqueJ.z(), e.spring.x(), e.spring.y(),
                         e.spring.z(), e.fn, e.ft2, e.ft.x(), e.ft.y(), e.ft.z()};
  const char* names[] = {"fx", "fy", "fz", "tix", "tiy", "tiz", "tjx", "tjy", "tjz", "sx", "sy", "sz", "fn", "ft2", "ftx", "fty", "ftz"};
  for (int q = 0; q < 17; ++q) EXPECT_EQ(bits(got[q]), bits(want[q])) << "lane " << lane << " " << names[q] << ": " << got[q] << " vs " << want[q];
}

void checkPath(void (*kernel)(PairContactBatch&, int, double), double hdt) {
  const std::vector<Lane> all = lanes(3 * PairContactBatch::kLanes + 5);
  // batches of every fill: full ones, and a last one with a remainder
  PairContactBatch b;
  std::size_t q = 0;
  int sliding = 0, capped = 0, clamped = 0, attractive = 0;
  while (q < all.size()) {
    const int n = static_cast<int>(std::min<std::size_t>(PairContactBatch::kLanes, all.size() - q));
    for (int l = 0; l < n; ++l) put(b, l, all[q + l]);
    kernel(b, n, hdt);
    for (int l = 0; l < n; ++l) {
      const Lane& c = all[q + l];
      const Expected e = scalarContact(c, hdt);
      expectSameBits(b, l, e, static_cast<int>(q + l));
      if (e.fn > 0 && e.ft2 == (c.p.staticFriction * e.fn) * (c.p.staticFriction * e.fn)) ++sliding;
      if (e.fn == 0) ++clamped;
      if (e.attractive) ++attractive;
      if (c.rollCapRate < 1e-6 && c.p.rollingFriction > 0 && e.fn > 0) ++capped;
    }
    q += static_cast<std::size_t>(n);
  }
  // the branches were visited
  EXPECT_GT(sliding, 5);
  EXPECT_GT(clamped, 0);
  EXPECT_GT(attractive, 0);
  EXPECT_GT(capped, 3);
}

}  // namespace

TEST(PairContactBatch, MatchesTheScalarKernelBitForBit) {
  checkPath(&evaluatePairContacts, 1e-5);
  checkPath(&evaluatePairContacts, 0.0);  // the set-up evaluation: history does not advance
}

TEST(PairContactBatch, BaselinePathMatchesTheScalarKernelBitForBit) {
  checkPath(&evaluatePairContactsBaseline, 1e-5);
  checkPath(&evaluatePairContactsBaseline, 0.0);
  std::printf("evaluatePairContacts takes the %s path on this CPU\n", pairContactsUseAvx2() ? "AVX2" : "baseline");
}

// The sphere-wall batch (WallContactBatch) against the scalar code Simulation::wallForces and
// gatherSphereContacts ran per contact before it: HertzMindlin::evaluate, the force fn n + Ft,
// its moment about the centre, and HertzMindlin::rollingTorque with the lever |point - centre|.
namespace {

struct WallLane {
  Vec3 normal, relVelocity, relOmega, lever, spring;
  double overlap, radius, mass, inertia;
  ContactParams p;
};

std::vector<WallLane> wallLanes(std::size_t count) {
  std::vector<WallLane> out;
  for (const Lane& c : lanes(count)) {
    WallLane w;
    const double dist = std::sqrt(c.d.squaredNorm());
    w.normal = dist > 0 ? Vec3(c.d / dist) : Vec3::UnitZ();
    w.radius = c.ri;
    w.overlap = (c.ri + c.rj) - dist;  // up to 2 % of the radii
    const Vec3 arm = -w.normal * (w.radius - 0.5 * w.overlap);
    const Vec3 centre = c.vj * 0.1;  // anywhere: the point is rounded as the simulation rounds it
    w.lever = (centre + arm) - centre;
    w.relVelocity = c.vi + c.wi.cross(arm) - c.vj;
    w.relOmega = c.wi - c.wj;
    w.spring = c.spring;
    w.mass = c.effMass;
    w.inertia = c.rollCapRate * 1.73e-5;  // capped and free rolling, as the pair lanes
    w.p = c.p;
    out.push_back(w);
  }
  return out;
}

void checkWallPath(void (*kernel)(WallContactBatch&, int, double, double), double hdt) {
  const double timeStep = 1.73e-5;
  const std::vector<WallLane> all = wallLanes(3 * WallContactBatch::kLanes + 7);
  WallContactBatch b;
  std::size_t q = 0;
  int sliding = 0, capped = 0, clamped = 0, attractive = 0;
  while (q < all.size()) {
    const int n = static_cast<int>(std::min<std::size_t>(WallContactBatch::kLanes, all.size() - q));
    for (int l = 0; l < n; ++l) {
      const WallLane& c = all[q + l];
      b.nx[l] = c.normal.x(), b.ny[l] = c.normal.y(), b.nz[l] = c.normal.z();
      b.overlap[l] = c.overlap;
      b.rvx[l] = c.relVelocity.x(), b.rvy[l] = c.relVelocity.y(), b.rvz[l] = c.relVelocity.z();
      b.rox[l] = c.relOmega.x(), b.roy[l] = c.relOmega.y(), b.roz[l] = c.relOmega.z();
      b.lx[l] = c.lever.x(), b.ly[l] = c.lever.y(), b.lz[l] = c.lever.z();
      b.sx[l] = c.spring.x(), b.sy[l] = c.spring.y(), b.sz[l] = c.spring.z();
      b.effRadius[l] = c.radius, b.effMass[l] = c.mass, b.rollInertia[l] = c.inertia;
      putContactParams(b, l, c.p);
    }
    kernel(b, n, hdt, timeStep);
    for (int l = 0; l < n; ++l) {
      const WallLane& c = all[q + l];
      ContactKinematics kin;
      kin.normal = c.normal;
      kin.overlap = c.overlap;
      kin.relVelocity = c.relVelocity;
      kin.relOmega = c.relOmega;
      kin.effRadius = c.radius;
      kin.effMass = c.mass;
      Vec3 spring = c.spring;
      const ContactForce cf = HertzMindlin::evaluate(kin, c.p, hdt, spring);
      const Vec3 f = cf.normalForce * c.normal + cf.tangentialForce;
      const Vec3 moment = c.lever.cross(f);
      const Vec3 rolling = HertzMindlin::rollingTorque(c.relOmega, cf.normalMagnitude, c.lever.norm(),
                                                       c.p.rollingFriction, c.inertia, timeStep);
      const double got[] = {b.fx[l], b.fy[l], b.fz[l], b.tx[l], b.ty[l], b.tz[l], b.rx[l], b.ry[l],
                            b.rz[l], b.sx[l], b.sy[l], b.sz[l], b.fn[l], b.ft[l]};
      const double want[] = {f.x(), f.y(), f.z(), moment.x(), moment.y(), moment.z(), rolling.x(), rolling.y(),
                             rolling.z(), spring.x(), spring.y(), spring.z(), cf.normalMagnitude, cf.tangentialMagnitude};
      const char* names[] = {"fx", "fy", "fz", "tx", "ty", "tz", "rx", "ry", "rz", "sx", "sy", "sz", "fn", "ft"};
      for (int k = 0; k < 14; ++k)
        EXPECT_EQ(bits(got[k]), bits(want[k])) << "lane " << q + l << " " << names[k] << ": " << got[k] << " vs " << want[k];
      if (cf.sliding && cf.normalMagnitude > 0) ++sliding;
      if (cf.normalForce == 0) ++clamped;
      if (cf.normalForce < 0) ++attractive;
      if (rolling.squaredNorm() > 0 && rolling == (-c.inertia / timeStep) * c.relOmega) ++capped;
    }
    q += static_cast<std::size_t>(n);
  }
  EXPECT_GT(sliding, 5);
  EXPECT_GT(clamped, 0);
  EXPECT_GT(attractive, 0);
  EXPECT_GT(capped, 3);
}

}  // namespace

TEST(WallContactBatch, MatchesTheScalarKernelBitForBit) {
  checkWallPath(&evaluateWallContacts, 1e-5);
  checkWallPath(&evaluateWallContacts, 0.0);
}

TEST(WallContactBatch, BaselinePathMatchesTheScalarKernelBitForBit) {
  checkWallPath(&evaluateWallContactsBaseline, 1e-5);
  checkWallPath(&evaluateWallContactsBaseline, 0.0);
}
