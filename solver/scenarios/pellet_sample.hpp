#pragma once
/// Pellet samples: clump templates of a pellet model, a sample filled by mass with the model's
/// length distribution, random orientations and overlap-free placement.
#include <cstdint>
#include <functional>
#include <random>
#include <vector>

#include "solver/bonds/bonds.hpp"
#include "solver/pellet_models.hpp"
#include "solver/simulation.hpp"

namespace pelletdem::solver::scenarios {

/// A pellet model registered with a simulation, and the plan of a sample.
struct PelletSample {
  PelletModel model;
  MaterialId material = 0;
  BondParams bond;
  std::vector<TemplateId> templates;   ///< one per variant
  std::vector<double> variantMass;     ///< kg of one pellet of each variant
  std::vector<int> counts;             ///< pellets of each variant in the sample
  std::vector<int> order;              ///< variant of each pellet, in insertion order (shuffled)
  double totalMass = 0;                ///< kg
  double boundingRadius = 0;           ///< m, the largest variant's
};

/// Registers the model's templates and plans a sample of `sampleMass` kg: each variant gets
/// floor(fraction x sampleMass / its mass) pellets, so the mass ratio holds and the sample stays
/// at or below sampleMass (paper Table 1: 182, 179, 73 + 42 + 68). The order is shuffled with rng.
PelletSample planSample(Simulation& sim, const PelletModel& model, MaterialId material,
                        const BondParams& bond, double sampleMass, std::mt19937_64& rng);

/// Registers the templates only (for streams inserted by rate).
PelletSample registerModel(Simulation& sim, const PelletModel& model, MaterialId material,
                           const BondParams& bond);

/// Adds one pellet of variant `v`: a rigid clump, or bonded spheres for *_bonded models.
void addPellet(Simulation& sim, const PelletSample& sample, int v, const Vec3& position,
               const Quat& orientation, const Vec3& velocity = Vec3::Zero());

/// Uniformly random orientation (Shoemake's method).
Quat randomOrientation(std::mt19937_64& rng);

/// Lattice points with spacing `spacing` inside [lo, hi] (each at least `margin` from the box
/// faces), lowest z first, dropping points for which `blocked` is true.
std::vector<Vec3> latticeSlots(const Vec3& lo, const Vec3& hi, double spacing, double margin,
                               const std::function<bool(const Vec3&)>& blocked = {});

/// Distance from p to the closest triangle of a wall (in its current position), m.
double distanceToWall(const Wall& wall, const Vec3& p);

}  // namespace pelletdem::solver::scenarios
