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
  const std::uint32_t s = static_cast<std::uint32_t>(spheres_.size());
  bodies_.grow(1);
  spheres_.grow(1);
  bodies_.position[b] = position;
  bodies_.velocity[b] = velocity;
  bodies_.orientation[b] = Quat::Identity();
  bodies_.rotation[b] = Mat3::Identity();
  bodies_.angularMomentum[b] = inertia * omega;
  bodies_.angularVelocity[b] = omega;
  bodies_.mass[b] = mass;
  bodies_.principalInertia[b] = Vec3::Constant(inertia);
  bodies_.inverseInertia[b] = Vec3::Constant(1.0 / inertia);
  bodies_.firstSphere[b] = s;
  bodies_.sphereCount[b] = 1;
  bodies_.force[b] = mass * config_.gravity;  // until its first force pass: its weight
  bodies_.torque[b] = Vec3::Zero();
  spheres_.position[s] = position;
  spheres_.velocity[s] = velocity;
  spheres_.radius[s] = radius;
  spheres_.body[s] = b;
  spheres_.pellet[s] = pellet;
  spheres_.material[s] = material;
  spheres_.localOffset[s] = Vec3::Zero();
  spheres_.force[s] = Vec3::Zero();
  spheres_.torque[s] = Vec3::Zero();
  bodies_.motion[b] = classifyMotion(b);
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
  const auto first = static_cast<std::uint32_t>(spheres_.size());
  bodies_.grow(1);
  bodies_.position[b] = position;
  bodies_.velocity[b] = velocity;
  bodies_.orientation[b] = q;
  bodies_.rotation[b] = q.toRotationMatrix();
  bodies_.angularMomentum[b] = r * iw.asDiagonal() * r.transpose() * omega;
  bodies_.angularVelocity[b] = omega;
  bodies_.mass[b] = tp.mass;
  bodies_.principalInertia[b] = iw;
  bodies_.inverseInertia[b] = iw.cwiseInverse();
  bodies_.firstSphere[b] = first;
  bodies_.sphereCount[b] = static_cast<std::uint32_t>(tp.spheres.size());
  bodies_.force[b] = tp.mass * config_.gravity;
  bodies_.torque[b] = Vec3::Zero();
  const std::uint32_t pellet = nextPellet_++;
  spheres_.grow(tp.spheres.size());
  for (std::size_t k = 0; k < tp.spheres.size(); ++k) {
    const auto& s = tp.spheres[k];
    const std::size_t i = first + k;
    const Vec3 x = position + r * s.centre;
    spheres_.position[i] = x;
    spheres_.velocity[i] = velocity + omega.cross(x - position);
    spheres_.radius[i] = s.radius;
    spheres_.body[i] = b;
    spheres_.pellet[i] = pellet;
    spheres_.material[i] = material;
    spheres_.localOffset[i] = s.centre;
    spheres_.force[i] = Vec3::Zero();
    spheres_.torque[i] = Vec3::Zero();
    maxRadius_ = std::max(maxRadius_, s.radius);
    notePairShape(s.radius, tp.mass, minInertia(b));
  }
  bodies_.motion[b] = classifyMotion(b);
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
