#include "solver/force_statistics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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
/// (pellet-pellet and pellet-wall; contacts inside one pellet are no load on it). `onPair` sees
/// each counted pair contact (its spheres, pellets, |Fn|, |Ft|), `onWall` each wall contact.
template <class OnPair, class OnWall>
void pelletForceSums(const Simulation& sim, std::vector<double>& fn, std::vector<double>& ft, OnPair&& onPair,
                     OnWall&& onWall) {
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
    onPair(i, j, pi, pj, n, t);
  });
  for (std::size_t i = 0; i < sp.size(); ++i)
    for (int k = 0; k < sim.wallContactCount(static_cast<SphereIndex>(i)); ++k) {
      const WallContact& c = sim.wallContact(static_cast<SphereIndex>(i), k);
      const std::uint32_t p = sp.pellet[i];
      fn[p] += c.normalForce;
      ft[p] += c.tangentialForce;
      onWall(static_cast<SphereIndex>(i), p, c);
    }
}

// |Ft| / (mu_s |Fn|) of one contact, into the sums of the mobilisation and of the contacts at
// the Coulomb limit (a sliding contact's |Ft| is mu_s |Fn| to the rounding)
struct Mobilisation {
  double sum = 0;
  std::size_t contacts = 0, atLimit = 0;
  void add(double mu, double n, double t) {
    if (!(mu > 0 && n > 0)) return;
    const double m = t / (mu * n);
    sum += m;
    ++contacts;
    if (m >= 1.0 - 1e-9) ++atLimit;
  }
};

// The zone of every pellet (ZoneRules): -1 for ids not in the simulation.
std::vector<int> assignZones(const ZoneRules& rules, const std::vector<std::uint8_t>& present,
                             const std::vector<Vec3>& centre, const std::vector<std::uint32_t>& wallBits,
                             const std::vector<std::pair<std::uint32_t, std::uint32_t>>& touching) {
  const std::size_t np = present.size();
  // the contact network as adjacency lists (CSR, in the contacts' order: deterministic)
  std::vector<std::uint32_t> start(np + 1, 0), adj(2 * touching.size());
  for (const auto& [a, b] : touching) {
    ++start[a + 1];
    ++start[b + 1];
  }
  for (std::size_t p = 0; p < np; ++p) start[p + 1] += start[p];
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (const auto& [a, b] : touching) {
    adj[fill[a]++] = b;
    adj[fill[b]++] = a;
  }
  std::vector<int> zone(np, -1);
  std::vector<std::uint32_t> frontier, next, seen(np, 0);
  for (std::uint32_t p = 0; p < np; ++p)
    if (present[p] && wallBits[p]) {
      zone[p] = rules.resolve(wallBits[p], centre[p]);
      frontier.push_back(p);
    }
  // rounds outwards through the contact network: a pellet takes the zones of the pellets of the
  // round before that it touches
  while (!frontier.empty()) {
    next.clear();
    for (std::uint32_t p : frontier)
      for (std::uint32_t k = start[p]; k < start[p + 1]; ++k) {
        const std::uint32_t q = adj[k];
        if (zone[q] >= 0) continue;
        if (!seen[q]) next.push_back(q);
        seen[q] |= ZoneRules::zoneBit(zone[p]);
      }
    for (std::uint32_t q : next) zone[q] = rules.resolve(seen[q], centre[q]);
    frontier.swap(next);
  }
  for (std::uint32_t p = 0; p < np; ++p)
    if (present[p] && zone[p] < 0) zone[p] = rules.resolve(0, centre[p]);
  return zone;
}
}  // namespace

std::vector<double> pelletCompressiveForces(const Simulation& sim) {
  std::vector<double> fn, ft;
  pelletForceSums(sim, fn, ft, [](SphereIndex, SphereIndex, std::uint32_t, std::uint32_t, double, double) {},
                  [](SphereIndex, std::uint32_t, const WallContact&) {});
  return fn;
}

ForceSample measureForces(const Simulation& sim, const Region& region, const ZoneRules* zones) {
  const SphereStore& sp = sim.spheres();
  const BodyStore& bd = sim.bodies();
  const MaterialTable& materials = sim.materials();
  const std::uint32_t np = sim.pelletCount();
  std::vector<Vec3> com(np, Vec3::Zero());
  std::vector<double> mass(np, 0.0);
  for (std::size_t b = 0; b < bd.size(); ++b) {
    const std::uint32_t p = sp.pellet[bd.firstSphere[b]];
    com[p] += bd.mass[b] * bd.position[b];
    mass[p] += bd.mass[b];
  }
  std::vector<std::uint8_t> present(np, 0), inRegion(np, 0);
  ForceSample s;
  s.time = sim.time();
  for (std::uint32_t p = 0; p < np; ++p)
    if (mass[p] > 0) {
      present[p] = 1;
      com[p] /= mass[p];
      ++s.domainParticles;
      if (region.contains(com[p])) {
        inRegion[p] = 1;
        ++s.particles;
      }
    }
  std::vector<double> fn, ft;
  std::vector<std::uint32_t> contactsOf(np, 0), wallBits(zones ? np : 0, 0);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> touching;  // pellet pairs in contact (zones)
  std::vector<double> contactFn;
  contactFn.reserve(sp.size() * 2);
  Mobilisation mob;
  pelletForceSums(
      sim, fn, ft,
      [&](SphereIndex i, SphereIndex j, std::uint32_t pi, std::uint32_t pj, double n, double t) {
        ++contactsOf[pi];
        ++contactsOf[pj];
        if (inRegion[pi] || inRegion[pj]) contactFn.push_back(n);
        mob.add(materials.params(sp.material[i], sp.material[j]).staticFriction, n, t);
        if (zones) touching.emplace_back(pi, pj);
      },
      [&](SphereIndex i, std::uint32_t p, const WallContact& c) {
        ++contactsOf[p];
        if (inRegion[p]) contactFn.push_back(c.normalForce);
        mob.add(materials.params(sp.material[i], sim.walls()[c.wall].material).staticFriction, c.normalForce,
                c.tangentialForce);
        if (zones && c.wall < zones->wallRoles.size()) wallBits[p] |= zones->wallRoles[c.wall];
      });

  // the vector sums of the tangential forces (the step's vectors, when it kept them)
  if (sim.contactVectorsCurrent()) {
    std::vector<Vec3> ftVec(np, Vec3::Zero());
    sim.forEachPairContactVector([&](SphereIndex i, SphereIndex j, double, const Vec3& f) {
      const std::uint32_t pi = sp.pellet[i], pj = sp.pellet[j];
      if (pi == pj) return;
      ftVec[pi] += f;
      ftVec[pj] -= f;
    });
    for (std::size_t i = 0; i < sp.size(); ++i)
      for (int k = 0; k < sim.wallContactCount(static_cast<SphereIndex>(i)); ++k) {
        const WallContact& c = sim.wallContact(static_cast<SphereIndex>(i), k);
        ftVec[sp.pellet[i]] += c.force - c.force.dot(c.normal) * c.normal;
      }
    double sumVec = 0;
    for (std::uint32_t p = 0; p < np; ++p)
      if (present[p]) sumVec += ftVec[p].norm();
    s.tangentialVectorMean = s.domainParticles ? sumVec / s.domainParticles : 0.0;
  } else {
    s.tangentialVectorMean = std::numeric_limits<double>::quiet_NaN();
  }

  double sumFn = 0, sumFt = 0, domFn = 0, domFt = 0, touchFn = 0, touchFt = 0;
  std::uint32_t touchingPellets = 0;
  for (std::uint32_t p = 0; p < np; ++p) {
    if (!present[p]) continue;
    domFn += fn[p];
    domFt += ft[p];
    if (contactsOf[p] > 0) {
      ++touchingPellets;
      touchFn += fn[p];
      touchFt += ft[p];
    }
    if (inRegion[p]) {
      sumFn += fn[p];
      sumFt += ft[p];
    }
  }
  if (s.particles > 0) {
    s.meanNormalForce = sumFn / s.particles;
    s.meanTangentialForce = sumFt / s.particles;
  }
  if (s.domainParticles > 0) {
    s.domainMeanNormalForce = domFn / s.domainParticles;
    s.domainMeanTangentialForce = domFt / s.domainParticles;
    s.touchingFraction = static_cast<double>(touchingPellets) / s.domainParticles;
  }
  if (touchingPellets > 0) {
    s.touchingMeanNormalForce = touchFn / touchingPellets;
    s.touchingMeanTangentialForce = touchFt / touchingPellets;
  }
  if (mob.contacts > 0) {
    s.mobilisationMean = mob.sum / static_cast<double>(mob.contacts);
    s.coulombFraction = static_cast<double>(mob.atLimit) / static_cast<double>(mob.contacts);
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
  if (zones) {
    const std::vector<int> zone = assignZones(*zones, present, com, wallBits, touching);
    std::array<double, kMaxZones> sum{};
    for (std::uint32_t p = 0; p < np; ++p)
      if (zone[p] >= 0 && zone[p] < kMaxZones) {
        ++s.zonePellets[zone[p]];
        sum[zone[p]] += fn[p];
      }
    for (int z = 0; z < kMaxZones; ++z)
      s.zoneMeanNormalForce[z] = s.zonePellets[z] ? sum[z] / s.zonePellets[z] : 0.0;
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

ForceSummary summarizeSamples(const std::vector<ForceSample>& samples, double windowStart, const ZoneRules* zones) {
  ForceSummary r;
  std::vector<const ForceSample*> window;
  for (const auto& s : samples)
    if (s.time >= windowStart - 1e-12) {
      if (window.empty()) r.windowStart = s.time;
      r.windowEnd = s.time;
      window.push_back(&s);
    }
  auto series = [&](double ForceSample::*field) {
    std::vector<double> v;
    v.reserve(window.size());
    for (const ForceSample* s : window) v.push_back(s->*field);
    return batchMeans(v);
  };
  r.normal = series(&ForceSample::meanNormalForce);
  r.tangential = series(&ForceSample::meanTangentialForce);
  r.tangentialToNormal = r.normal.mean > 0 ? r.tangential.mean / r.normal.mean : 0.0;
  auto& x = r.extras;
  auto withCi = [&](const std::string& mean, const std::string& ci, double ForceSample::*field) {
    const MeanWithCi m = series(field);
    x[mean] = m.mean;
    x[ci + "_ci95_low"] = m.low;
    x[ci + "_ci95_high"] = m.high;
    return m;
  };
  const MeanWithCi dn = withCi("domain_mean_normal_force", "domain_normal", &ForceSample::domainMeanNormalForce);
  const MeanWithCi dt = withCi("domain_mean_tangential_force", "domain_tangential", &ForceSample::domainMeanTangentialForce);
  withCi("touching_mean_normal_force", "touching_normal", &ForceSample::touchingMeanNormalForce);
  withCi("touching_mean_tangential_force", "touching_tangential", &ForceSample::touchingMeanTangentialForce);
  withCi("touching_fraction", "touching_fraction", &ForceSample::touchingFraction);
  const MeanWithCi tv = withCi("tangential_vector_mean", "tangential_vector", &ForceSample::tangentialVectorMean);
  x["tangential_to_normal_vector"] = dn.mean > 0 ? tv.mean / dn.mean : 0.0;
  x["tangential_to_normal_domain"] = dn.mean > 0 ? dt.mean / dn.mean : 0.0;
  x["mobilisation_mean"] = series(&ForceSample::mobilisationMean).mean;
  x["coulomb_fraction"] = series(&ForceSample::coulombFraction).mean;
  double pellets = 0;
  for (const ForceSample* s : window) pellets += s->domainParticles;
  x["domain_particles"] = window.empty() ? 0.0 : pellets / static_cast<double>(window.size());
  x["contact_normal_p50"] = series(&ForceSample::contactNormalP50).mean;
  x["contact_normal_p95"] = series(&ForceSample::contactNormalP95).mean;
  x["contact_normal_p99"] = series(&ForceSample::contactNormalP99).mean;
  x["contact_normal_max"] = series(&ForceSample::contactNormalMax).mean;
  if (zones)
    for (std::size_t z = 0; z < zones->names.size() && z < static_cast<std::size_t>(kMaxZones); ++z) {
      // pellet-weighted over the window: the zone's summed force over its summed count
      double force = 0, count = 0;
      for (const ForceSample* s : window) {
        force += s->zoneMeanNormalForce[z] * s->zonePellets[z];
        count += s->zonePellets[z];
      }
      const std::string n = "zone_" + zones->names[z];
      x[n + "_pellets"] = window.empty() ? 0.0 : count / static_cast<double>(window.size());
      x[n + "_mean_normal_force"] = count > 0 ? force / count : 0.0;
    }
  return r;
}

}  // namespace pelletdem::solver
