#pragma once
// The world of the reorder and batch tests: a closed 0.1 m box of pellet material rotating
// about y, and the 3-sphere rod clump that fills it (with single spheres and bonded rods).
#include "solver/clump_template.hpp"
#include "solver/simulation.hpp"

namespace pelletdem::solver::test_worlds {

/// 10 us steps in a 0.16 m domain, on `threads` threads even for this small world.
inline SimulationConfig shakenBoxConfig(int threads) {
  SimulationConfig cfg;
  cfg.timeStep = 1e-5;
  cfg.domainMin = Vec3::Constant(-0.08);
  cfg.domainMax = Vec3::Constant(0.08);
  cfg.threads = threads;
  cfg.minSpheresPerThread = 1;  // the small box on all its threads
  cfg.trialTeams = false;       // (and never on fewer: the team trials have their own test)
  return cfg;
}

struct ShakenBox {
  MaterialId material;
  TemplateId rod;
};

/// Adds the pellet material (with its self-interaction), the box spinning at `omega` (rad/s)
/// and the rod template (three 3 mm spheres 4 mm apart).
inline ShakenBox addShakenBox(Simulation& sim, double omega) {
  const MaterialId m = sim.materials().add({"pellet", 1389, 1e8, 0.1});
  sim.materials().setInteraction(m, m, {0.3, 0.4, 0.04});
  TriangleMesh box;
  const double h = 0.05;
  box.addQuad({-h, -h, -h}, {h, -h, -h}, {h, h, -h}, {-h, h, -h});
  box.addQuad({-h, -h, h}, {-h, h, h}, {h, h, h}, {h, -h, h});
  box.addQuad({-h, -h, -h}, {-h, h, -h}, {-h, h, h}, {-h, -h, h});
  box.addQuad({h, -h, -h}, {h, -h, h}, {h, h, h}, {h, h, -h});
  box.addQuad({-h, -h, -h}, {-h, -h, h}, {h, -h, h}, {h, -h, -h});
  box.addQuad({-h, h, -h}, {h, h, -h}, {h, h, h}, {-h, h, h});
  WallMotion spin;
  spin.kind = WallMotion::Kind::Rotation;
  spin.axis = Vec3::UnitY();
  spin.angularVelocity = omega;
  sim.addWall("box", box, m, spin);
  const TemplateId rod = sim.addClumpTemplate(ClumpTemplate::fromSpheres(
      "rod", {{Vec3(-0.004, 0, 0), 0.003}, {Vec3(0, 0, 0), 0.003}, {Vec3(0.004, 0, 0), 0.003}}, 1389));
  return {m, rod};
}

}  // namespace pelletdem::solver::test_worlds
