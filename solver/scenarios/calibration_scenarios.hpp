#pragma once
/// The three calibration tests (paper section 2.2): bulk density, ledge test, lifting can.
/// Geometry builders are public so the meshes can be exported as STL and tested.
#include <atomic>

#include "solver/walls/mesh.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/scenarios/scenario_run.hpp"

namespace pelletdem::solver::scenarios {

/// Ledge-test box (x: flow direction, door at x = +width/2; floor at z = 0); separate meshes so
/// that each face carries its own material and the door its own motion.
struct LedgeBoxMeshes {
  TriangleMesh floor, sides, back, frontStrip, door;
};
LedgeBoxMeshes ledgeTestMeshes(const LedgeTestSpec& spec);

/// Open cylinder (axis z, bottom at z0) of `segments` facets; normals outward.
TriangleMesh cylinderMesh(double radius, double z0, double height, int segments = 64);
/// Horizontal disc at height z (triangle fan), normal -z.
TriangleMesh discMesh(double radius, double z, int segments = 64);
/// Square plate of side `size` centred at the origin at height z, normal +z.
TriangleMesh plateMesh(double size, double z);

ScenarioResult runLedgeTest(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel);
ScenarioResult runLiftingCan(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel);
ScenarioResult runBulkDensity(const ScenarioSpec& spec, RunObserver* out, const std::atomic<bool>* cancel);

/// Bulk density of a packing: mass of the pellets whose centre of mass lies inside the vertical
/// cylinder (radius, z in [z0, z0 + height]) divided by its volume, kg/m^3 (strike-off rule:
/// a pellet belongs to the container when its centre is below the rim).
double bulkDensityOf(const Simulation& sim, double radius, double z0, double height);

}  // namespace pelletdem::solver::scenarios
