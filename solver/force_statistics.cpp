#include "solver/force_statistics.hpp"

#include <algorithm>
#include <cmath>

#include "solver/simulation.hpp"

namespace pelletdem::solver {

double studentT975(int dof) {
  // two-sided 95 % quantiles of Student's t
  static const double table[] = {0,      12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306,
                                 2.262,  2.228,  2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110,
                                 2.101,  2.093,  2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
                                 2.052,  2.048,  2.045, 2.042};
  if (dof < 1) return 0;
  if (dof <= 30) return table[dof];
  return 1.96 + 2.4 / dof;  // asymptotic, within 0.1 % beyond 30
}

MeanWithCi batchMeans(const std::vector<double>& series, int maxBatches) {
  MeanWithCi r;
  const std::size_t n = series.size();
  if (n == 0) return r;
  double sum = 0;
  for (double v : series) sum += v;
  r.mean = sum / static_cast<double>(n);
  // 10-20 batches of at least 5 samples each when the series allows; never fewer than 2.
  int b = std::min<int>(maxBatches, static_cast<int>(n / 5));
  if (b < 10) b = std::min<int>(10, static_cast<int>(n / 2));
  if (b < 2) {
    r.low = r.high = r.mean;
    r.batches = b;
    return r;
  }
  const std::size_t per = n / static_cast<std::size_t>(b);
  std::vector<double> means(b, 0.0);
  // the remainder samples at the start are left out so that each batch spans equal time
  const std::size_t offset = n - per * static_cast<std::size_t>(b);
  for (int k = 0; k < b; ++k) {
    double s = 0;
    for (std::size_t q = 0; q < per; ++q) s += series[offset + k * per + q];
    means[k] = s / static_cast<double>(per);
  }
  double m = 0;
  for (double v : means) m += v;
  m /= b;
  double var = 0;
  for (double v : means) var += (v - m) * (v - m);
  var /= (b - 1);
  const double half = studentT975(b - 1) * std::sqrt(var / b);
  r.mean = m;
  r.low = m - half;
  r.high = m + half;
  r.batches = b;
  return r;
}

namespace {
/// Per pellet id, the sums of the normal and the tangential force magnitudes of its contacts
/// (pellet-pellet and pellet-wall; contacts inside one pellet are no load on it). `onContact`
/// sees each counted contact's normal force and the pellets it touches (pj: the wall's, -1).
template <class OnContact>
void pelletForceSums(const Simulation& sim, std::vector<double>& fn, std::vector<double>& ft, OnContact&& onContact) {
  const SphereStore& sp = sim.spheres();
  fn.assign(sim.pelletCount(), 0.0);
  ft.assign(sim.pelletCount(), 0.0);
  sim.forEachPairContact([&](SphereIndex i, SphereIndex j, double n, double t) {
    const std::uint32_t pi = sp.pellet[i], pj = sp.pellet[j];
    if (pi == pj) return;  // inside one pellet (after a bond broke): not a load on the pellet
    fn[pi] += n;
    ft[pi] += t;
    fn[pj] += n;
    ft[pj] += t;
    onContact(n, pi, static_cast<std::int64_t>(pj));
  });
  for (std::size_t i = 0; i < sp.size(); ++i)
    for (int k = 0; k < sim.wallContactCount(static_cast<SphereIndex>(i)); ++k) {
      const WallContact& c = sim.wallContact(static_cast<SphereIndex>(i), k);
      const std::uint32_t p = sp.pellet[i];
      fn[p] += c.normalForce;
      ft[p] += c.tangentialForce;
      onContact(c.normalForce, p, std::int64_t{-1});
    }
}
}  // namespace

std::vector<double> pelletCompressiveForces(const Simulation& sim) {
  std::vector<double> fn, ft;
  pelletForceSums(sim, fn, ft, [](double, std::uint32_t, std::int64_t) {});
  return fn;
}

ForceSample measureForces(const Simulation& sim, const Region& region) {
  const SphereStore& sp = sim.spheres();
  const BodyStore& bd = sim.bodies();
  const std::uint32_t np = sim.pelletCount();
  std::vector<Vec3> com(np, Vec3::Zero());
  std::vector<double> mass(np, 0.0);
  for (std::size_t b = 0; b < bd.size(); ++b) {
    const std::uint32_t p = sp.pellet[bd.firstSphere[b]];
    com[p] += bd.mass[b] * bd.position[b];
    mass[p] += bd.mass[b];
  }
  std::vector<std::uint8_t> inRegion(np, 0);
  ForceSample s;
  s.time = sim.time();
  for (std::uint32_t p = 0; p < np; ++p)
    if (mass[p] > 0 && region.contains(com[p] / mass[p])) {
      inRegion[p] = 1;
      ++s.particles;
    }
  std::vector<double> fn, ft;
  std::vector<double> contactFn;
  contactFn.reserve(sp.size() * 2);
  pelletForceSums(sim, fn, ft, [&](double n, std::uint32_t pi, std::int64_t pj) {
    if (inRegion[pi] || (pj >= 0 && inRegion[static_cast<std::size_t>(pj)])) contactFn.push_back(n);
  });
  double sumFn = 0, sumFt = 0;
  for (std::uint32_t p = 0; p < np; ++p)
    if (inRegion[p]) {
      sumFn += fn[p];
      sumFt += ft[p];
    }
  if (s.particles > 0) {
    s.meanNormalForce = sumFn / s.particles;
    s.meanTangentialForce = sumFt / s.particles;
  }
  s.contacts = static_cast<std::uint32_t>(contactFn.size());
  if (!contactFn.empty()) {
    double sum = 0;
    for (double v : contactFn) sum += v;
    s.meanContactNormalForce = sum / static_cast<double>(contactFn.size());
    auto pct = [&](double q) {
      const auto k = static_cast<std::size_t>(std::floor(q * (contactFn.size() - 1) + 0.5));
      std::nth_element(contactFn.begin(), contactFn.begin() + static_cast<std::ptrdiff_t>(k), contactFn.end());
      return contactFn[k];
    };
    s.contactNormalP50 = pct(0.50);
    s.contactNormalP95 = pct(0.95);
    s.contactNormalP99 = pct(0.99);
    s.contactNormalMax = *std::max_element(contactFn.begin(), contactFn.end());
  }
  double sumW = 0;
  std::size_t nw = 0;
  for (std::size_t b = 0; b < bd.size(); ++b)
    if (inRegion[sp.pellet[bd.firstSphere[b]]]) {
      sumW += bd.angularVelocity[b].norm();
      ++nw;
    }
  s.meanAngularVelocity = nw ? sumW / static_cast<double>(nw) : 0.0;
  s.brokenBonds = sim.brokenBonds();
  s.kineticEnergy = sim.kineticEnergy();
  return s;
}

ForceSummary ForceStatistics::summarize(double windowStart) const {
  return summarizeSamples(samples_, windowStart);
}

ForceSummary summarizeSamples(const std::vector<ForceSample>& samples, double windowStart) {
  ForceSummary r;
  std::vector<double> n, t;
  for (const auto& s : samples)
    if (s.time >= windowStart - 1e-12) {
      n.push_back(s.meanNormalForce);
      t.push_back(s.meanTangentialForce);
      if (n.size() == 1) r.windowStart = s.time;
      r.windowEnd = s.time;
    }
  r.normal = batchMeans(n);
  r.tangential = batchMeans(t);
  r.tangentialToNormal = r.normal.mean > 0 ? r.tangential.mean / r.normal.mean : 0.0;
  return r;
}

}  // namespace pelletdem::solver
