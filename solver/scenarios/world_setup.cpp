#include "solver/scenarios/world_setup.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "solver/scenarios/angle_of_repose.hpp"

namespace pelletdem::solver::scenarios {

void addMaterials(Simulation& sim, const ScenarioSpec& spec) {
  if (spec.materials.empty()) throw SetupError("scenario.materials must not be empty");
  sim.materials().setNormalLaw(spec.normalLaw, spec.normalStiffness);
  for (std::size_t i = 0; i < spec.materials.size(); ++i) {
    validateMaterial(spec.materials[i], "scenario.materials[" + std::to_string(i) + "]");
    sim.materials().add(spec.materials[i]);
  }
  for (std::size_t i = 0; i < spec.interactions.size(); ++i) {
    const auto& in = spec.interactions[i];
    const std::string field = "scenario.interactions[" + std::to_string(i) + "]";
    validateInteraction(in.interaction, field);
    sim.materials().setInteraction(materialByName(sim, in.materialA, field + ".material_a"),
                                   materialByName(sim, in.materialB, field + ".material_b"),
                                   in.interaction);
  }
}

MaterialId materialByName(const Simulation& sim, const std::string& name, const std::string& field) {
  for (std::size_t i = 0; i < sim.materials().size(); ++i)
    if (sim.materials().material(static_cast<MaterialId>(i)).name == name)
      return static_cast<MaterialId>(i);
  throw SetupError(field + " names an unknown material '" + name + "'");
}

namespace {
// The snapshot's force network (ParticleSnapshot::contactEnds ...).
void addContacts(const Simulation& sim, ParticleSnapshot& snap) {
  const SphereStore& sp = sim.spheres();
  const SimulationConfig& cfg = sim.config();
  // a pair across a periodic side: b's image nearest a, so that the line is the contact's and
  // does not span the domain
  const Vec3 period = cfg.domainMax - cfg.domainMin;
  auto nearestImage = [&](const Vec3& a, Vec3 b) {
    for (int d = 0; d < 3; ++d)
      if (cfg.periodic[static_cast<std::size_t>(d)]) b[d] -= period[d] * std::round((b[d] - a[d]) / period[d]);
    return b;
  };
  auto pair = [&](SphereIndex i, SphereIndex j, double fn, const Vec3& ft) {
    if (sp.pellet[i] == sp.pellet[j]) return;
    snap.contactEnds.push_back(sp.position[i]);
    snap.contactEnds.push_back(nearestImage(sp.position[i], sp.position[j]));
    snap.contactSpheres.push_back({static_cast<std::int32_t>(i), static_cast<std::int32_t>(j)});
    snap.contactWall.push_back(-1);
    snap.contactNormalForce.push_back(fn);
    snap.contactTangentialForce.push_back(ft);
  };
  // the tangential vectors are kept in the steps that reach a sample (a snapshot's); elsewhere
  // only their magnitudes exist, and a vector is marked unknown rather than made up
  if (sim.contactVectorsCurrent())
    sim.forEachPairContactVector(pair);
  else
    sim.forEachPairContact([&](SphereIndex i, SphereIndex j, double fn, double) {
      pair(i, j, fn, Vec3::Constant(std::numeric_limits<double>::quiet_NaN()));
    });
  for (std::size_t i = 0; i < sp.size(); ++i)
    for (int k = 0; k < sim.wallContactCount(static_cast<SphereIndex>(i)); ++k) {
      const WallContact& c = sim.wallContact(static_cast<SphereIndex>(i), k);
      snap.contactEnds.push_back(sp.position[i]);
      snap.contactEnds.push_back(c.point);
      snap.contactSpheres.push_back({static_cast<std::int32_t>(i), -1});
      snap.contactWall.push_back(static_cast<std::int32_t>(c.wall));
      snap.contactNormalForce.push_back(c.normalForce);
      snap.contactTangentialForce.push_back(c.force - c.force.dot(c.normal) * c.normal);
    }
}
}  // namespace

ParticleSnapshot takeSnapshot(const Simulation& sim, double t0) {
  const SphereStore& sp = sim.spheres();
  const BodyStore& bd = sim.bodies();
  const std::vector<double> force = pelletCompressiveForces(sim);
  ParticleSnapshot snap;
  snap.time = sim.time() - t0;
  const std::size_t n = sp.size();
  snap.position = sp.position;
  snap.velocity = sp.velocity;
  snap.radius = sp.radius;
  snap.pellet = sp.pellet;
  snap.angularVelocity.resize(n);
  snap.orientation.resize(n);
  snap.compressiveForce.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const BodyIndex b = sp.body[i];
    snap.angularVelocity[i] = bd.angularVelocity[b];
    const Quat& q = bd.orientation[b];
    snap.orientation[i] = Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
    snap.compressiveForce[i] = sp.pellet[i] < force.size() ? force[sp.pellet[i]] : 0.0;
  }
  for (std::size_t w = 0; w < sim.walls().size(); ++w) {
    const Wall& wall = sim.walls()[w];
    snap.wallNames.push_back(wall.name);
    const auto base = static_cast<std::uint32_t>(snap.wallVertices.size());
    snap.wallVertices.insert(snap.wallVertices.end(), wall.worldVertices.begin(), wall.worldVertices.end());
    for (const auto& t : wall.mesh.triangles) {
      snap.wallTriangles.push_back({base + t[0], base + t[1], base + t[2]});
      snap.wallOfTriangle.push_back(static_cast<std::uint32_t>(w));
    }
  }
  addContacts(sim, snap);
  return snap;
}

void SeriesObserver::onSample(const Simulation& sim) {
  ForceSample s = measureForces(sim, region_, zones_);
  s.time -= t0_;
  result_.samples.push_back(s);
  // samples fall on whole steps, so their spacing jitters by up to a step: a little slack
  if (snapshotInterval_ > 0 && s.time >= nextSnapshot_ - std::min(0.25 * snapshotInterval_, 1e-3)) {
    // at most kMaxSnapshotRecords sphere and contact records in all (~140 and ~100 bytes): a
    // large chute with a short interval stops there, with a warning, rather than filling the
    // server's memory
    if (!snapshotsCapped_) {
      ParticleSnapshot snap = takeSnapshot(sim, t0_);
      const std::size_t records = snap.position.size() + snap.contactNormalForce.size();
      if (snapshotRecords_ + records <= kMaxSnapshotRecords) {
        result_.snapshots.push_back(std::move(snap));
        snapshotRecords_ += records;
      } else {
        snapshotsCapped_ = true;
        result_.warnings.push_back("snapshots stopped at t = " + std::to_string(s.time) + " s: " +
                                   std::to_string(kMaxSnapshotRecords) +
                                   " sphere and contact records in all (raise snapshot_interval)");
      }
    }
    nextSnapshot_ = s.time + snapshotInterval_;
  }
  if (out_) {
    const double f = std::clamp((sim.time() - t0_) / (tEnd_ - t0_), 0.0, 1.0);
    out_->onSample(s, p0_ + (p1_ - p0_) * f);
    if (checkpoint_ && out_->checkpointDue()) {
      StateWriter w;
      checkpoint_(sim, w);
      out_->onCheckpoint(w.take(), sim.time());
    }
  }
}

namespace {
template <class Archive, class Snapshots>
void archiveSnapshots(Archive& a, Snapshots& snapshots) {
  a.length(snapshots);
  for (auto& p : snapshots) {
    a.value(p.time);
    a.values(p.position);
    a.values(p.velocity);
    a.values(p.angularVelocity);
    a.values(p.orientation);
    a.values(p.radius);
    a.values(p.pellet);
    a.values(p.compressiveForce);
    a.values(p.wallVertices);
    a.values(p.wallTriangles);
    a.values(p.wallOfTriangle);
    a.texts(p.wallNames);
    a.values(p.contactEnds);
    a.values(p.contactSpheres);
    a.values(p.contactWall);
    a.values(p.contactNormalForce);
    a.values(p.contactTangentialForce);
  }
}
}  // namespace

void saveSnapshots(StateWriter& out, const std::vector<ParticleSnapshot>& snapshots) { archiveSnapshots(out, snapshots); }
void loadSnapshots(StateReader& in, std::vector<ParticleSnapshot>& snapshots) { archiveSnapshots(in, snapshots); }

template <class Archive, class Self>
void SeriesObserver::archiveSeries(Archive& a, Self& self) {
  a.section("series");
  a.values(self.result_.samples);
  a.texts(self.result_.warnings);
  a.value(self.nextSnapshot_);
  a.value(self.snapshotRecords_);
  a.value(self.snapshotsCapped_);
  archiveSnapshots(a, self.result_.snapshots);
}

void SeriesObserver::saveSeries(StateWriter& out) const { archiveSeries(out, *this); }

void SeriesObserver::loadSeries(StateReader& in, const std::vector<ForceSample>& reportedBefore) {
  archiveSeries(in, *this);
  if (out_) {
    std::vector<ForceSample> reported = reportedBefore;
    reported.insert(reported.end(), result_.samples.begin(), result_.samples.end());
    out_->onResume(reported);
  }
}

bool settle(Simulation& sim, double minTime, double maxTime, double kePerPellet, RunObserver* out,
            double p0, double p1, const std::atomic<bool>* cancel) {
  const double chunk = 0.05;
  const double t0 = sim.time();
  // Simulation::run stops within half a step of its end time, so the loop must too (a tighter
  // test could loop forever when maxTime is not a whole number of steps)
  const double halfStep = 0.5 * sim.config().timeStep;
  while (sim.time() < t0 + maxTime - halfStep) {
    const RunResult r = sim.run(std::min(sim.time() + chunk, t0 + maxTime), 0, nullptr, cancel);
    if (r.cancelled) return false;
    if (out) out->onProgress(p0 + (p1 - p0) * (sim.time() - t0) / maxTime, sim.time());
    const double ke = sim.kineticEnergy() / std::max<std::uint32_t>(1, sim.pelletCount());
    if (sim.time() >= t0 + minTime && ke < kePerPellet) break;
  }
  return true;
}

void pelletCentres(const Simulation& sim, std::vector<Vec3>& com, std::vector<double>& mass) {
  const auto& bd = sim.bodies();
  const auto& sp = sim.spheres();
  com.assign(sim.pelletCount(), Vec3::Zero());
  mass.assign(sim.pelletCount(), 0.0);
  for (std::size_t b = 0; b < bd.size(); ++b) {
    const std::uint32_t p = sp.pellet[bd.firstSphere[b]];
    com[p] += bd.mass[b] * bd.position[b];
    mass[p] += bd.mass[b];
  }
  for (std::size_t p = 0; p < com.size(); ++p)
    if (mass[p] > 0) com[p] /= mass[p];
}

std::size_t removePelletsWhere(Simulation& sim, const std::function<bool(const Vec3&)>& pred) {
  std::vector<Vec3> com;
  std::vector<double> mass;
  pelletCentres(sim, com, mass);
  std::vector<std::uint8_t> drop(com.size(), 0);
  std::size_t n = 0;
  for (std::size_t p = 0; p < com.size(); ++p)
    if (mass[p] > 0 && pred(com[p])) {
      drop[p] = 1;
      ++n;
    }
  std::vector<BodyIndex> bodies;
  const auto& bd = sim.bodies();
  for (std::size_t b = 0; b < bd.size(); ++b)
    if (drop[sim.spheres().pellet[bd.firstSphere[b]]]) bodies.push_back(static_cast<BodyIndex>(b));
  sim.removeBodies(std::move(bodies));
  return n;
}

std::vector<SurfaceSphere> surfaceSpheres(const Simulation& sim) {
  std::vector<SurfaceSphere> out;
  const auto& sp = sim.spheres();
  out.reserve(sp.size());
  for (std::size_t i = 0; i < sp.size(); ++i) out.push_back({sp.position[i], sp.radius[i]});
  return out;
}

}  // namespace pelletdem::solver::scenarios
