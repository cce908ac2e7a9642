#pragma once
/// The EN 15210-1 tumbling can: a steel box with one baffle, rotating about the axis through the
/// centres of its two large faces (ARCHITECTURE.md, Scenarios).
#include "solver/walls/mesh.hpp"
#include "solver/scenarios/scenario.hpp"

namespace pelletdem::solver::scenarios {

/// The closed box, centred at the origin: width along x, depth along the rotation axis y,
/// height along z; outward normals.
TriangleMesh tumblingCanBox(const TumblingCanSpec& can);

/// The baffle: a plate of baffleLength along the diagonal (1, 0, 1)/sqrt(2) of the front
/// (y = -depth/2) face, centred on it, reaching baffleWidth into the can along +y.
TriangleMesh tumblingCanBaffle(const TumblingCanSpec& can);

/// Angular velocity of the can, rad/s.
double tumblingCanOmega(const TumblingCanSpec& can);

}  // namespace pelletdem::solver::scenarios
