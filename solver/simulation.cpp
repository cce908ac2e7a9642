// Simulation, the facade: set-up checks, the order of the stages in a step (integrate ->
// walls -> neighbours when due -> pairs, walls, bonds -> reduce + kick), the run loop with its
// samples and hooks, and the world's diagnostics. The stages live in their folders
// (core/, neighbour/, contact/, walls/, bonds/, integrate/, parallel/).
#include "solver/simulation.hpp"

#include "solver/contact/laws/linear_spring_dashpot/linear_spring_dashpot.hpp"
#include "solver/contact/pair_contact_batch.hpp"
#include "solver/normal_impact.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

namespace pelletdem::solver {
double rayleighTime(double radius, double density, double youngs, double poisson) {
  const double g = youngs / (2 * (1 + poisson));
  return std::numbers::pi * radius * std::sqrt(density / g) / (0.1631 * poisson + 0.8766);
}

Simulation::Simulation(SimulationConfig config) : config_(std::move(config)) {
  if (!(config_.timeStep > 0 && std::isfinite(config_.timeStep)))
    throw SetupError("time_step must be > 0 s");
  if (!(config_.domainMax.array() > config_.domainMin.array()).all())
    throw SetupError("domain max must be above domain min in every direction");
  if (config_.threads < 1) throw SetupError("threads must be >= 1");
  if (config_.skin < 0) throw SetupError("skin must be >= 0 m");
  if (!(config_.skinPerRadius > 0 && config_.skinPerRadius <= 4))
    throw SetupError("skin per radius must be in (0, 4] largest sphere radii");
  escapeMin_ = config_.domainMin;
  escapeMax_ = config_.domainMax;
  for (int d = 0; d < 3; ++d)
    if (config_.periodic[d]) {
      periodic_ = true;
      period_[d] = config_.domainMax[d] - config_.domainMin[d];
      escapeMin_[d] = -std::numeric_limits<double>::infinity();
      escapeMax_[d] = std::numeric_limits<double>::infinity();
    }
}

void Simulation::prepare() {
  if (prepared_) return;
  finalizeTables();
  prepared_ = true;
  updateWalls(time_);
  updateSpheresFromBodies();
  // The set-up evaluation only supplies the forces of the first half kick: no time passes, so the
  // incremental history (tangential springs, bond loads) must not grow by v * dt here (it did,
  // which doubled a bond's load after the first step and pre-loaded every initial contact).
  historyDt_ = 0;
  computeForces();
  historyDt_ = config_.timeStep;
}

void Simulation::finalizeTables() {
  materials_.finalize();
  pairKernel_ = pairContactKernel(materials_.normalLaw());
  wallKernel_ = wallContactKernel(materials_.normalLaw());
  // every pair of materials that can touch needs an interaction: no silent default
  std::vector<std::uint8_t> used(materials_.size(), 0);
  for (MaterialId m : spheres_.material) used[m] = 1;
  for (MaterialId a = 0; a < materials_.size(); ++a) {
    if (!used[a]) continue;
    for (MaterialId b = 0; b < materials_.size(); ++b)
      if (used[b] && !materials_.hasInteraction(a, b))
        throw SetupError("no interaction defined between materials '" + materials_.material(a).name +
                         "' and '" + materials_.material(b).name + "'");
    for (const auto& w : walls_)
      if (!materials_.hasInteraction(a, w.material))
        throw SetupError("no interaction defined between materials '" + materials_.material(a).name +
                         "' and wall '" + w.name + "' material '" +
                         materials_.material(w.material).name + "'");
  }
}

void Simulation::computeForces() {
  if (needsRebuild()) rebuildNeighbors(nullptr);
  forcePass(0.0);
}

void Simulation::takeThreadBudget() {
  if (config_.threadBudget) {
    const int t = config_.threadBudget->load(std::memory_order_relaxed);
    if (t >= 1 && t != config_.threads) config_.threads = t;
  }
}

void Simulation::rebuildOrReorder() {
  // escaped bodies go first (Remove): the removal renumbers and rebuilds (a due reorder waits
  // for the next rebuild)
  if (config_.escape == SimulationConfig::EscapePolicy::Remove && removeEscapedBodies()) return;
  // every reorderEveryRebuilds-th rebuild renumbers the pellets in space (the grid exists after
  // the first rebuild); the rebuild counter is checkpointed, so a resumed run reorders at the
  // same steps
  const std::uint32_t every = config_.reorderEveryRebuilds;
  if (!(every > 0 && rebuilds_ > 0 && (rebuilds_ + 1) % every == 0 && reorderBySpace())) rebuildNeighbors(nullptr);
}

void Simulation::step() {
  takeThreadBudget();
  prepare();
  if (recordVectorsAlways_) recordVectors_ = true;
  const double dt = config_.timeStep;
  // every kBalanceEvery-th step is timed for the load balance, as in the batch
  const bool timed = teamSize() > 1 && stepCount_ % kBalanceEvery == 0;
  const Displacements moved = firstHalfStep(dt, timed);
  time_ += dt;
  ++stepCount_;
  updateWalls(time_);
  // (a rebuild may move the shares: this step's force pass is then not timed)
  const std::uint64_t rebuildsBefore = rebuilds_;
  if (rebuildDue(moved)) rebuildOrReorder();
  forcePass(0.5 * dt, timed && rebuilds_ == rebuildsBefore);
  if (escapeFlag_.exchange(false, std::memory_order_relaxed)) handleEscapes();
  if (recordVectors_) vectorsStep_ = stepCount_;
  recordVectors_ = false;
  if (stepHook_) stepHook_(*this);
  runTimedHook();
}

void Simulation::runTimedHook() {
  if (timedHook_ && time_ >= hookDue_ - 0.5 * config_.timeStep) hookDue_ = timedHook_(*this);
}

void Simulation::advance(std::uint64_t n) {
  prepare();
  std::uint64_t done = 0;
  while (done < n) {
    takeThreadBudget();
    if (canBatch()) {
      done += advanceBatchTrialled(n - done, 1e300, 1e300, nullptr);
      runTimedHook();
    } else {
      step();
      ++done;
    }
  }
}

RunResult Simulation::run(double endTime, double sampleInterval, StepObserver* observer,
                          const std::atomic<bool>* cancel, double sampleOrigin) {
  prepare();
  RunResult r;
  if (observer) observer->onStart(*this);
  const double dt = config_.timeStep;
  // samples every sampleInterval counted from the origin (k-th sample at origin + k * interval,
  // computed from k so that rounding does not accumulate); a resumed run goes on with the k
  // after the sample it was saved at
  const double tStart = std::isnan(sampleOrigin) ? time_ : sampleOrigin;
  std::uint64_t k = 1;
  if (sampleInterval > 0 && time_ > tStart)
    k = static_cast<std::uint64_t>(std::llround((time_ - tStart) / sampleInterval)) + 1;
  double nextSample = sampleInterval > 0 ? tStart + static_cast<double>(k) * sampleInterval : 1e300;
  while (time_ < endTime - 0.5 * dt) {
    if (cancel && cancel->load(std::memory_order_relaxed)) {
      r.cancelled = true;
      break;
    }
    takeThreadBudget();
    // The step that reaches a sample keeps the contacts' tangential force vectors for the
    // observer: it runs on its own (step(), the batch's arithmetic to the bit), the batch stops
    // one step before it. (The same expression as the batch's stop: no rounding between them.)
    const double beforeSample = nextSample - dt;
    const bool samplesNext = observer && time_ >= beforeSample - 0.5 * dt;
    if (canBatch() && !samplesNext) {
      // up to the step before the one that reaches the next sample (or the end, or a cancel)
      r.steps += advanceBatchTrialled(~std::uint64_t{0}, endTime, observer ? beforeSample : 1e300, cancel);
      runTimedHook();
    } else {
      recordVectors_ = samplesNext;
      step();
      ++r.steps;
    }
    if (observer && time_ >= nextSample - 0.5 * dt) {
      observer->onSample(*this);
      nextSample = tStart + static_cast<double>(++k) * sampleInterval;
    }
  }
  if (observer) observer->onFinish(*this);
  return r;
}

double Simulation::kineticEnergy() const {
  double e = 0;
  for (std::size_t b = 0; b < bodies_.size(); ++b)
    e += 0.5 * bodies_.mass[b] * bodies_.velocity[b].squaredNorm() +
         0.5 * bodies_.angularVelocity[b].dot(bodies_.angularMomentum[b]);
  return e;
}

double Simulation::potentialEnergy() const {
  double e = 0;
  for (std::size_t b = 0; b < bodies_.size(); ++b) e -= bodies_.mass[b] * config_.gravity.dot(bodies_.position[b]);
  return e;
}

double Simulation::elasticEnergy() const {
  // Hertz normal: U = 8/15 E* sqrt(R*) d^(5/2); linear: k_n d^2 / 2
  const bool linear = materials_.normalLaw() == NormalLaw::LinearSpringDashpot;
  auto stored = [linear](const ContactParams& p, double rstar, double d) {
    return linear ? LinearSpringDashpot::elasticEnergy(p, d) : 8.0 / 15.0 * p.normalStiffness * std::sqrt(rstar) * std::pow(d, 2.5);
  };
  double e = 0;
  for (std::size_t i = 0; i + 1 < pairStart_.size(); ++i)
    for (std::uint32_t k = pairStart_[i]; k < pairStart_[i + 1]; ++k) {
      const std::uint32_t j = pairJ_[k];
      const double rs = spheres_.radius[i] + spheres_.radius[j];
      const Vec3 shift = pairShift_.empty() ? Vec3::Zero() : pairShift_[k];
      const double d = rs - (spheres_.position[i] - spheres_.position[j] - shift).norm();
      if (d <= 0) continue;
      const auto& p = materials_.params(spheres_.material[i], spheres_.material[j]);
      const double rstar = spheres_.radius[i] * spheres_.radius[j] / rs;
      e += stored(p, rstar, d);
    }
  for (std::size_t i = 0; i < wallCount_.size(); ++i)
    for (int a = 0; a < wallCount_[i]; ++a) {
      const WallContact& s = wallSlots_[wallSlotStart_[i] + a];
      // the contact point sits at r - d/2 from the centre
      const double d = 2 * (spheres_.radius[i] - (spheres_.position[i] - s.point).norm());
      if (d <= 0) continue;
      const auto& p = materials_.params(spheres_.material[i], walls_[s.wall].material);
      e += stored(p, spheres_.radius[i], d);
    }
  return e;
}

double Simulation::maxSphereSpeed() const {
  double v = 0;
  for (const auto& x : spheres_.velocity) v = std::max(v, x.norm());
  return v;
}

TimeStepReport Simulation::checkTimeStep(double impactSpeed) const {
  TimeStepReport r;
  if (spheres_.size() == 0) return r;
  // A body of one sphere (a bonded pellet's sphere, which carries its share of the union's mass)
  // has the density of its own mass over its sphere's volume: the material's for a free sphere,
  // a third of it for the advanced bonded pellet's overlapping spheres
  auto densityOf = [&](std::size_t i) {
    const BodyIndex b = spheres_.body[i];
    if (bodies_.sphereCount[b] != 1) return materials_.material(spheres_.material[i]).density;
    const double rad = spheres_.radius[i];
    return bodies_.mass[b] / (4.0 / 3.0 * std::numbers::pi * rad * rad * rad);
  };
  double tr = 1e300;
  std::size_t smallest = 0;
  for (std::size_t i = 0; i < spheres_.size(); ++i) {
    const Material& m = materials_.material(spheres_.material[i]);
    const double t = rayleighTime(spheres_.radius[i], densityOf(i), m.youngsModulus, m.poissonRatio);
    if (t < tr) {
      tr = t;
      smallest = i;
    }
  }
  const double dt = config_.timeStep;
  r.rayleighTime = tr;
  r.fractionOfRayleigh = dt / tr;
  double stable = kMaxFractionOfRayleigh * tr;
  if (r.fractionOfRayleigh > kMaxFractionOfRayleigh) {
    std::ostringstream s;
    s << "time step " << dt << " s is " << 100 * r.fractionOfRayleigh << " % of the Rayleigh time " << tr
      << " s (recommended <= 40 %, 20 % for dense packings)";
    r.warnings.push_back(s.str());
  }
  // The contact of the smallest sphere at impactSpeed, against its own kind and against each
  // wall material in use, whichever is shortest: the elastic Hertz time times the damped
  // contact's duration ratio (the scale-free impact of the pair's damping); and its damping at
  // the impact's deepest (elastic) overlap, c_n = beta' sqrt(S_n m*) as the contact kernel has it
  const MaterialId mat = spheres_.material[smallest];
  const double rad = spheres_.radius[smallest];
  const double mass = bodies_.mass[spheres_.body[smallest]];
  r.hertzContactTime = 1e300;
  MaterialTable table = materials_;  // (the world may not be prepared yet: its pair table then is not)
  table.finalize();
  auto consider = [&](MaterialId other, double rstar, double mstar) {
    if (!table.hasInteraction(mat, other)) return;
    const ContactParams& p = table.params(mat, other);
    if (!(p.normalStiffness > 0)) return;
    if (materials_.normalLaw() == NormalLaw::LinearSpringDashpot) {
      // closed form at any speed; the damping c_n = D sqrt(k_n m*) does not depend on the overlap
      r.hertzContactTime = std::min(r.hertzContactTime, LinearSpringDashpot::contactTime(p, mstar));
      r.dampingPerStep = std::max(r.dampingPerStep, p.normalDamping * std::sqrt(mstar) * dt / mstar);
      return;
    }
    const double elastic = 2.868 * std::pow(mstar * mstar / (rstar * p.normalStiffness * p.normalStiffness * impactSpeed), 0.2);
    r.hertzContactTime = std::min(r.hertzContactTime, elastic * scaleFreeImpact(p.dampingFactor, materials_.normalLaw()).durationRatio);
    const double deepest =
        std::pow(15.0 * mstar * impactSpeed * impactSpeed / (16.0 * p.normalStiffness * std::sqrt(rstar)), 0.4);
    const double cn = p.normalDamping * std::sqrt(std::sqrt(rstar * deepest) * mstar);
    r.dampingPerStep = std::max(r.dampingPerStep, cn * dt / mstar);
  };
  consider(mat, rad / 2, mass / 2);
  for (const Wall& w : walls_) consider(w.material, rad, mass);
  if (r.hertzContactTime < 1e300) {
    r.stepsPerContact = r.hertzContactTime / dt;
    stable = std::min(stable, r.hertzContactTime / kMinStepsPerContact);
    if (r.stepsPerContact < kMinStepsPerContact) {
      std::ostringstream s;
      s << "a contact at " << impactSpeed << " m/s lasts " << r.hertzContactTime << " s (damped Hertz) and spans only "
        << r.stepsPerContact << " steps (want >= 20)";
      r.warnings.push_back(s.str());
    }
  }
  if (r.dampingPerStep > 0) {
    stable = std::min(stable, dt * kMaxDampingPerStep / r.dampingPerStep);
    if (r.dampingPerStep > kMaxDampingPerStep) {
      std::ostringstream s;
      s << "the damping of a contact at " << impactSpeed << " m/s takes " << r.dampingPerStep
        << " of a " << mass << " kg body's approach speed per step (c_n dt / m*; want <= 0.5: pressed between "
        << "two contacts the explicit step overshoots and adds energy)";
      r.warnings.push_back(s.str());
    }
  }
  r.stableTimeStep = stable;
  return r;
}

}  // namespace pelletdem::solver
