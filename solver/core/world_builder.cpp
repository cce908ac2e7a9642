// The world's builder: the stores grow by a body at a time (SphereStore/BodyStore::grow, their
// one column list), the pair constants' shape is noted as spheres come.
// Reads: the templates, the materials, the config's gravity and time step.
// Writes: spheres_, bodies_, bonds_ (a bonded pellet's), nextPellet_, maxRadius_, pairShapes_;
// sets forceRebuild_ (the lists know no new sphere until the next rebuild).
// Pre: set-up time or between steps. Post: every store has one entry per sphere / body.
#include "solver/simulation.hpp"

#include <algorithm>
#include <numbers>

namespace pelletdem::solver {


TemplateId Simulation::addClumpTemplate(ClumpTemplate t) {
  templates_.push_back(std::move(t));
  return static_cast<TemplateId>(templates_.size() - 1);
}

BodyIndex Simulation::addSphereWithMass(const Vec3& position, double radius, double mass,
                                        MaterialId material, const Vec3& velocity,
                                        const Vec3& omega, std::uint32_t pellet) {
  if (!(radius > 0)) throw SetupError("sphere radius must be > 0 m");
  if (!(mass > 0)) throw SetupError("sphere mass must be > 0 kg");
  if (material >= materials_.size()) throw SetupError("sphere material is unknown");
  const auto b = static_cast<BodyIndex>(bodies_.size());
  const double inertia = 0.4 * mass * radius * radius;
  bodies_.position.push_back(position);
  bodies_.velocity.push_back(velocity);
  bodies_.orientation.push_back(Quat::Identity());
  bodies_.rotation.push_back(Mat3::Identity());
  bodies_.angularMomentum.push_back(inertia * omega);
  bodies_.angularVelocity.push_back(omega);
  bodies_.mass.push_back(mass);
  bodies_.principalInertia.push_back(Vec3::Constant(inertia));
  bodies_.inverseInertia.push_back(Vec3::Constant(1.0 / inertia));
  bodies_.firstSphere.push_back(static_cast<std::uint32_t>(spheres_.size()));
  bodies_.sphereCount.push_back(1);
  bodies_.force.push_back(mass * config_.gravity);  // until its first force pass: its weight
  bodies_.torque.push_back(Vec3::Zero());
  spheres_.position.push_back(position);
  spheres_.velocity.push_back(velocity);
  spheres_.radius.push_back(radius);
  spheres_.body.push_back(b);
  spheres_.pellet.push_back(pellet);
  spheres_.material.push_back(material);
  spheres_.localOffset.push_back(Vec3::Zero());
  spheres_.force.push_back(Vec3::Zero());
  spheres_.torque.push_back(Vec3::Zero());
  bodies_.motion.push_back(classifyMotion(b));
  notePairShape(radius, mass, minInertia(b));
  nextPellet_ = std::max(nextPellet_, pellet + 1);
  maxRadius_ = std::max(maxRadius_, radius);
  forceRebuild_ = true;
  return b;
}

BodyIndex Simulation::addSphere(const Vec3& position, double radius, MaterialId material,
                                const Vec3& velocity, const Vec3& omega, long pellet) {
  if (material >= materials_.size()) throw SetupError("sphere material is unknown");
  const double mass = materials_.material(material).density * 4.0 / 3.0 * std::numbers::pi *
                      radius * radius * radius;
  const std::uint32_t p = pellet < 0 ? nextPellet_ : static_cast<std::uint32_t>(pellet);
  return addSphereWithMass(position, radius, mass, material, velocity, omega, p);
}

BodyIndex Simulation::addClump(TemplateId t, const Vec3& position, const Quat& orientation,
                               MaterialId material, const Vec3& velocity, const Vec3& omega) {
  const ClumpTemplate& tp = templates_.at(t);
  if (material >= materials_.size()) throw SetupError("clump material is unknown");
  const auto b = static_cast<BodyIndex>(bodies_.size());
  const Quat q = (orientation * tp.principalToInput).normalized();
  const Mat3 r = q.toRotationMatrix();
  const Vec3 iw = tp.principalInertia;
  bodies_.position.push_back(position);
  bodies_.velocity.push_back(velocity);
  bodies_.orientation.push_back(q);
  bodies_.rotation.push_back(q.toRotationMatrix());
  bodies_.angularMomentum.push_back(r * iw.asDiagonal() * r.transpose() * omega);
  bodies_.angularVelocity.push_back(omega);
  bodies_.mass.push_back(tp.mass);
  bodies_.principalInertia.push_back(iw);
  bodies_.inverseInertia.push_back(iw.cwiseInverse());
  bodies_.firstSphere.push_back(static_cast<std::uint32_t>(spheres_.size()));
  bodies_.sphereCount.push_back(static_cast<std::uint32_t>(tp.spheres.size()));
  bodies_.force.push_back(tp.mass * config_.gravity);
  bodies_.torque.push_back(Vec3::Zero());
  const std::uint32_t pellet = nextPellet_++;
  for (const auto& s : tp.spheres) {
    const Vec3 x = position + r * s.centre;
    spheres_.position.push_back(x);
    spheres_.velocity.push_back(velocity + omega.cross(x - position));
    spheres_.radius.push_back(s.radius);
    spheres_.body.push_back(b);
    spheres_.pellet.push_back(pellet);
    spheres_.material.push_back(material);
    spheres_.localOffset.push_back(s.centre);
    spheres_.force.push_back(Vec3::Zero());
    spheres_.torque.push_back(Vec3::Zero());
    maxRadius_ = std::max(maxRadius_, s.radius);
    notePairShape(s.radius, tp.mass, minInertia(b));
  }
  bodies_.motion.push_back(classifyMotion(b));
  forceRebuild_ = true;
  return b;
}

std::uint32_t Simulation::addBondedPellet(TemplateId t, const Vec3& position,
                                          const Quat& orientation, MaterialId material,
                                          const BondParams& bond, const Vec3& velocity,
                                          const Vec3& omega) {
  const ClumpTemplate& tp = templates_.at(t);
  const Mat3 r = (orientation * tp.principalToInput).normalized().toRotationMatrix();
  double sumVolume = 0;
  for (const auto& s : tp.spheres) sumVolume += s.radius * s.radius * s.radius;
  const std::uint32_t pellet = nextPellet_;
  const auto first = static_cast<SphereIndex>(spheres_.size());
  for (const auto& s : tp.spheres) {
    const Vec3 x = position + r * s.centre;
    // share the union mass in proportion to the sphere volumes: the pellet weighs the same
    // bonded or rigid
    const double m = tp.mass * s.radius * s.radius * s.radius / sumVolume;
    addSphereWithMass(x, s.radius, m, material, velocity + omega.cross(x - position), omega,
                      pellet);
  }
  for (std::size_t i = 0; i < tp.spheres.size(); ++i)
    for (std::size_t j = i + 1; j < tp.spheres.size(); ++j) {
      const auto& si = tp.spheres[i];
      const auto& sj = tp.spheres[j];
      if ((si.centre - sj.centre).norm() <= (si.radius + sj.radius) * (1 + 1e-9)) {
        const double rb = std::min({bond.radius, si.radius, sj.radius});
        bonds_.add(first + static_cast<SphereIndex>(i), first + static_cast<SphereIndex>(j), rb,
                   (si.centre - sj.centre).norm(), bond);
      }
    }
  bondIncidenceDirty_ = true;
  nextPellet_ = pellet + 1;
  return pellet;
}

void Simulation::setBodyVelocity(BodyIndex b, const Vec3& v, const Vec3& omega) {
  bodies_.velocity[b] = v;
  const Mat3 r = bodies_.orientation[b].toRotationMatrix();
  bodies_.angularMomentum[b] = r * bodies_.principalInertia[b].asDiagonal() * r.transpose() * omega;
  bodies_.angularVelocity[b] = omega;
  updateSpheresFromBodies();
}

void Simulation::setBodyPose(BodyIndex b, const Vec3& position, const Quat& orientation) {
  const Vec3 omega = bodies_.angularVelocity[b];
  bodies_.position[b] = position;
  bodies_.orientation[b] = orientation.normalized();
  const Mat3 r = bodies_.orientation[b].toRotationMatrix();
  bodies_.rotation[b] = r;
  bodies_.angularMomentum[b] = r * bodies_.principalInertia[b].asDiagonal() * r.transpose() * omega;
  updateSpheresFromBodies();
  forceRebuild_ = true;
}

double Simulation::minInertia(BodyIndex b) const { return bodies_.principalInertia[b].minCoeff(); }

Simulation::PairConstants Simulation::pairConstantsOf(double ri, double rj, double mi, double mj, double ii,
                                                      double ij, double dt) {
  return {ri * rj / (ri + rj), mi * mj / (mi + mj), ii * ij / (ii + ij) / dt};
}

Simulation::PairConstants Simulation::pairConstants(std::uint32_t i, std::uint32_t j) const {
  const BodyIndex bi = spheres_.body[i], bj = spheres_.body[j];
  return pairConstantsOf(spheres_.radius[i], spheres_.radius[j], bodies_.mass[bi], bodies_.mass[bj], minInertia(bi),
                         minInertia(bj), config_.timeStep);
}

void Simulation::notePairShape(double radius, double mass, double minInertia) {
  if (pairShapes_ == PairShapes::None) {
    pairShapes_ = PairShapes::One;
    shapeRadius_ = radius;
    shapeMass_ = mass;
    shapeMinInertia_ = minInertia;
  } else if (radius != shapeRadius_ || mass != shapeMass_ || minInertia != shapeMinInertia_) {
    pairShapes_ = PairShapes::Several;
  }
}

}  // namespace pelletdem::solver
