// The pair stage: per thread, its cross pairs (phase 1, into per-pair slots) and its own pairs
// (phase 2, summed in the pairs' order), evaluated a batch at a time across SIMD lanes by the
// law chosen for the pass (contact/pair_contact_batch.hpp).
// Reads: positions, velocities, radii, bodies' angular velocities, the pair lists, the material
// table. Writes: the pairs' history and reported forces, the cross pairs' slots, the spheres'
// force and torque sums of the range. Pre: lists current (no rebuild due). Post: each sphere of
// the range holds its pair terms in one fixed order whatever the thread count.
#include "solver/simulation.hpp"

#include "solver/contact/pair_contact_batch.hpp"

namespace pelletdem::solver {


bool Simulation::threadPairsStale(int team) {
  if (threadPairs_.size() < static_cast<std::size_t>(team)) threadPairs_.resize(team);
  if (wallWork_.size() < static_cast<std::size_t>(team)) wallWork_.resize(team);  // (kept: no allocation a step)
  return threadPairsTeam_ != team;
}

void Simulation::buildThreadPairs(ThreadPairs& tp, const ThreadRange& r) const {
  tp.outI.clear();
  tp.outK.clear();
  tp.inS.clear();
  tp.inK.clear();
  for (std::size_t i = r.slo; i < r.shi; ++i) {
    // i's list is sorted by j: the cross pairs are its tail
    for (std::uint32_t k = pairStart_[i + 1]; k-- > pairStart_[i] && pairJ_[k] >= r.shi;) {
      tp.outI.push_back(static_cast<std::uint32_t>(i));
      tp.outK.push_back(k);
    }
    // revPair_ is in pair order: the pairs from spheres before the range are its head
    const std::uint32_t firstOwn = pairStart_[r.slo];
    for (std::uint32_t q = revStart_[i]; q < revStart_[i + 1] && revPair_[q] < firstOwn; ++q) {
      tp.inS.push_back(static_cast<std::uint32_t>(i));
      tp.inK.push_back(revPair_[q]);
    }
  }
}

Simulation::CandidateArrays Simulation::candidateArrays() const {
  return {pairJ_.data(), spheres_.position.data(), spheres_.radius.data(), pairActive_.data(),
          periodic_ ? pairShifted_.data() : nullptr, periodic_ ? pairShift_.data() : nullptr};
}

__attribute__((always_inline)) inline Vec3 Simulation::pairSeparation(const CandidateArrays& a, const Vec3& xi,
                                                                    std::uint32_t j, std::uint32_t k) {
  Vec3 d = xi - a.position[j];
  if (a.shifted && a.shifted[k]) d -= a.shift[k];  // j's image nearest i
  return d;
}

__attribute__((always_inline)) inline bool Simulation::findTouching(const CandidateArrays& a, std::uint32_t i,
                                                                 const Vec3& xi, double ri, std::uint32_t k,
                                                                 TouchingPair& out) {
  const std::uint32_t j = a.pairJ[k];
  const Vec3 d = pairSeparation(a, xi, j, k);
  const double dist2 = d.squaredNorm();
  const double rs = ri + a.radius[j];
  const bool touches = !(dist2 >= rs * rs);  // (a NaN distance touches: the state check catches it)
  out = {i, k};
  if (a.active[k] > static_cast<std::uint8_t>(touches)) endPairContact(k);  // parted
  return touches;
}

inline void Simulation::endPairContact(std::uint32_t k) {
  // (its slots and forces need no clearing: they are read only while the pair is active)
  pairActive_[k] = 0;
  pairSpring_[k].setZero();  // contact ended: its history ends with it
}

void Simulation::crossPairForces(int me, int nt) {
  // the me-th share of every thread's cross pairs: a pair writes only its own slots and history,
  // so any thread may evaluate it, and the phase stays balanced (the last thread has none)
  const CandidateArrays cand = candidateArrays();
  PairContactBatch batch;
  const PairLanes perContact = pairLanesPerContact(batch);
  std::uint32_t pairOf[PairContactBatch::kLanes];
  int n = 0;
  auto evaluate = [&] {
    pairKernel_(batch, n, historyDt_);
    for (int l = 0; l < n; ++l) {
      const std::uint32_t k = pairOf[l];
      keepPairContact(batch, l, k);
      pairForce_[k] = Vec3(batch.fx[l], batch.fy[l], batch.fz[l]);
      pairTorqueI_[k] = Vec3(batch.tix[l], batch.tiy[l], batch.tiz[l]);
      pairTorqueJ_[k] = Vec3(batch.tjx[l], batch.tjy[l], batch.tjz[l]);
    }
    n = 0;
  };
  for (int t = 0; t < nt; ++t) {
    const ThreadPairs& tp = threadPairs_[t];
    const std::size_t np = tp.outK.size();
    for (std::size_t q = np * me / nt, qEnd = np * (me + 1) / nt; q < qEnd; ++q) {
      const std::uint32_t i = tp.outI[q];
      TouchingPair c;
      if (!findTouching(cand, i, cand.position[i], cand.radius[i], tp.outK[q], c)) continue;
      gatherPairContact(batch, n, c, perContact);
      pairOf[n++] = c.k;
      if (n == PairContactBatch::kLanes) evaluate();
    }
  }
  evaluate();
}

void Simulation::ownPairForces(const ThreadRange& r, const ThreadPairs& tp) {
  // Sphere s's sum receives, in this order, the pairs in which it is j (from spheres before it,
  // in pair order: first those of earlier threads, from their slots) and then its own pairs
  // (a cross pair's from its slot, in its place): the same order for any thread count.
  const std::size_t slo = r.slo, shi = r.shi;
  std::fill(spheres_.force.begin() + slo, spheres_.force.begin() + shi, Vec3::Zero());
  std::fill(spheres_.torque.begin() + slo, spheres_.torque.begin() + shi, Vec3::Zero());
  for (std::size_t q = 0; q < tp.inK.size(); ++q) {
    const std::uint32_t s = tp.inS[q], k = tp.inK[q];
    if (!pairActive_[k]) continue;
    spheres_.force[s] -= pairForce_[k];
    spheres_.torque[s] += pairTorqueJ_[k];
  }
  // Two passes over a chunk of candidates: the first finds the touching pairs (and ends the
  // contacts that parted), the second evaluates them together, one batch across SIMD lanes
  // (pairKernel_: the law's kernel), and adds their forces in the pairs' order: the sums are the same.
  // Most candidates do not touch (a can: 1 in 8, a dense drum: 1 in 3): a "touching?" branch
  // around each contact would keep it out of the batch and be mispredicted.
  // A full chunk is evaluated one chunk later, in order: when it fills, what its gather and sums
  // will read of j and of the pair (not near i in memory: in a large world, cache misses that
  // were most of the evaluation's time) is prefetched, and the chunk before it evaluated.
  constexpr int kChunk = PairContactBatch::kLanes;
  TouchingPair chunk[2][kChunk];
  int filled[2] = {0, 0};
  int cur = 0;  // the chunk being filled; cur ^ 1 the one before it, waiting
  PairContactBatch batch;
  const PairLanes perContact = pairLanesPerContact(batch);
  auto evaluate = [&](const TouchingPair* touching, int& nTouching) {
    int n = 0;
    for (int q = 0; q < nTouching; ++q)
      if (pairJ_[touching[q].k] < shi) gatherPairContact(batch, n++, touching[q], perContact);
    pairKernel_(batch, n, historyDt_);
    int l = 0;
    for (int q = 0; q < nTouching; ++q) {
      const TouchingPair& c = touching[q];
      if (pairJ_[c.k] >= shi) {  // a cross pair, evaluated in phase 1
        spheres_.force[c.i] += pairForce_[c.k];
        spheres_.torque[c.i] += pairTorqueI_[c.k];
        continue;
      }
      // (only cross pairs keep their slots up to date: no one else reads them)
      keepPairContact(batch, l, c.k);
      const std::uint32_t j = pairJ_[c.k];
      const Vec3 f(batch.fx[l], batch.fy[l], batch.fz[l]);
      spheres_.force[c.i] += f;
      spheres_.torque[c.i] += Vec3(batch.tix[l], batch.tiy[l], batch.tiz[l]);
      spheres_.force[j] -= f;
      spheres_.torque[j] += Vec3(batch.tjx[l], batch.tjy[l], batch.tjz[l]);
      ++l;
    }
    nTouching = 0;
  };
  // (a prefetch only asks for a line: the results cannot depend on it)
  auto prefetchChunk = [&](const TouchingPair* touching, int nTouching) {
    for (int q = 0; q < nTouching; ++q) {
      const std::uint32_t k = touching[q].k, j = pairJ_[k];
      if (j >= shi) continue;
      __builtin_prefetch(spheres_.velocity.data() + j);
      __builtin_prefetch(spheres_.body.data() + j);
      __builtin_prefetch(spheres_.force.data() + j, 1);
      __builtin_prefetch(spheres_.torque.data() + j, 1);
      __builtin_prefetch(pairSpring_.data() + k, 1);
      if (perContact.constants) __builtin_prefetch(pairConst_.data() + k);
    }
  };
  // The candidate test has no branch on its outcome (1 in 3 touch in a dense drum: a branch was
  // mispredicted often): every candidate is written to the next free entry, which a hit keeps.
  // The candidates of the range in one flat loop, in the lists' order (i, then its list): each
  // one's i from pairOwner_. j's position is asked for kPositionAhead candidates before its test
  // (the lists' j are near i in space, not always in memory: the test waited on it).
  constexpr std::uint32_t kPositionAhead = 24;
  const CandidateArrays cand = candidateArrays();
  const std::uint32_t* const owner = pairOwner_.data();
  const std::uint32_t kEnd = pairStart_[shi];
  for (std::uint32_t k = pairStart_[slo]; k < kEnd; ++k) {
    if (k + kPositionAhead < kEnd) __builtin_prefetch(cand.position + cand.pairJ[k + kPositionAhead]);
    const std::uint32_t i = owner[k];
    TouchingPair* const touching = chunk[cur];
    int& nTouching = filled[cur];
    if (cand.pairJ[k] >= shi) {  // a cross pair (the tail of i's list)
      if (cand.active[k]) touching[nTouching++] = {i, k};
    } else {
      nTouching += findTouching(cand, i, cand.position[i], cand.radius[i], k, touching[nTouching]);
    }
    if (nTouching == kChunk) {
      prefetchChunk(touching, nTouching);
      evaluate(chunk[cur ^ 1], filled[cur ^ 1]);  // (empty before the first)
      cur ^= 1;
    }
  }
  evaluate(chunk[cur ^ 1], filled[cur ^ 1]);
  evaluate(chunk[cur], filled[cur]);
}

void Simulation::findPairMaterial() {
  const std::size_t n = spheres_.material.size();
  pairMaterial_ = n > 0 ? spheres_.material[0] : kMixedMaterials;
  for (std::size_t i = 1; i < n && pairMaterial_ != kMixedMaterials; ++i)
    if (spheres_.material[i] != pairMaterial_) pairMaterial_ = kMixedMaterials;
}

Simulation::PairLanes Simulation::pairLanesPerContact(PairContactBatch& b) const {
  const PairLanes perContact{pairMaterial_ == kMixedMaterials, !pairConstantsUniform()};
  if (!perContact.params) {
    const ContactParams& p = materials_.params(pairMaterial_, pairMaterial_);
    for (int l = 0; l < PairContactBatch::kLanes; ++l) putContactParams(b, l, p);
  }
  if (!perContact.constants) {
    const PairConstants pc = pairConstantsOf(shapeRadius_, shapeRadius_, shapeMass_, shapeMass_, shapeMinInertia_,
                                             shapeMinInertia_, config_.timeStep);
    for (int l = 0; l < PairContactBatch::kLanes; ++l) {
      b.effRadius[l] = pc.effRadius;
      b.effMass[l] = pc.effMass;
      b.rollCapRate[l] = pc.rollCapRate;
    }
  }
  return perContact;
}

inline void Simulation::gatherPairContact(PairContactBatch& b, int l, const TouchingPair& c, PairLanes perContact) const {
  const std::uint32_t i = c.i, k = c.k, j = pairJ_[k];
  const Vec3 d = pairSeparation(candidateArrays(), spheres_.position[i], j, k);  // (as findTouching found it)
  b.dx[l] = d.x();
  b.dy[l] = d.y();
  b.dz[l] = d.z();
  b.dist2[l] = d.squaredNorm();
  b.ri[l] = spheres_.radius[i];
  b.rj[l] = spheres_.radius[j];
  const Vec3& vi = spheres_.velocity[i];
  const Vec3& vj = spheres_.velocity[j];
  b.vix[l] = vi.x();
  b.viy[l] = vi.y();
  b.viz[l] = vi.z();
  b.vjx[l] = vj.x();
  b.vjy[l] = vj.y();
  b.vjz[l] = vj.z();
  const Vec3& wi = bodies_.angularVelocity[spheres_.body[i]];
  const Vec3& wj = bodies_.angularVelocity[spheres_.body[j]];
  b.wix[l] = wi.x();
  b.wiy[l] = wi.y();
  b.wiz[l] = wi.z();
  b.wjx[l] = wj.x();
  b.wjy[l] = wj.y();
  b.wjz[l] = wj.z();
  const Vec3& s = pairSpring_[k];
  b.sx[l] = s.x();
  b.sy[l] = s.y();
  b.sz[l] = s.z();
  if (perContact.constants) {
    const PairConstants& pc = pairConst_[k];
    b.effRadius[l] = pc.effRadius;
    b.effMass[l] = pc.effMass;
    b.rollCapRate[l] = pc.rollCapRate;
  }
  if (!perContact.params) return;
  putContactParams(b, l, materials_.params(spheres_.material[i], spheres_.material[j]));
}

inline void Simulation::keepPairContact(const PairContactBatch& b, int l, std::uint32_t k) {
  // (stored only when it changes: the flags of a thread's cross pairs are read by the thread of
  // their j every step, and a store to their line, even of the same value, takes the line back
  // from that core; drum-6000 on two threads 1.5-2.5 % faster)
  if (pairActive_[k] == 0) pairActive_[k] = 1;
  pairSpring_[k] = Vec3(b.sx[l], b.sy[l], b.sz[l]);
  pairFn_[k] = b.fn[l];
  pairFt2_[k] = b.ft2[l];
  if (recordVectors_) pairFtVector_[k] = Vec3(b.ftx[l], b.fty[l], b.ftz[l]);
}

}  // namespace pelletdem::solver
