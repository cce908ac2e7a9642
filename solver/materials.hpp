#pragma once
/// Materials, pair interactions and the pre-computed contact parameters (PHYSICS.md sections 1-3).
#include <limits>
#include <string>
#include <vector>

#include "solver/vec.hpp"

namespace pelletdem::solver {

/// Elastic material of a particle or a wall.
struct Material {
  std::string name;
  double density = 1389.0;      ///< kg/m^3
  double youngsModulus = 1e8;   ///< Pa
  double poissonRatio = 0.1;    ///< -
};

/// Properties of the contact between two materials.
struct Interaction {
  double restitution = 0.02;      ///< coefficient of restitution, (0, 1]
  double staticFriction = 0.4;    ///< Coulomb coefficient mu_s
  double rollingFriction = 0.04;  ///< constant directional torque coefficient mu_r
};

/// The normal force law of every contact of a world (PHYSICS.md section 2).
enum class NormalLaw {
  /// EDEM's Hertz-Mindlin as documented: Fn = 4/3 E* sqrt(R*) d^1.5 - c_n vn with Tsuji's damping
  /// and no clamp, so that the measured restitution is the input; near the end of a damped
  /// contact Fn is briefly attractive (reported as its magnitude).
  HertzTsuji,
  /// The same with the total normal force clamped at zero (no attraction; LIGGGHTS' limitForce);
  /// its damping is solved at set-up (dampingFactorFor) so that it too measures the input.
  HertzTsujiClamped,
  /// A linear spring k_n (MaterialTable::setNormalLaw's stiffness) and a dashpot solved from the
  /// restitution, no clamp (contact/laws/linear_spring_dashpot/).
  LinearSpringDashpot,
};
/// "hertz_tsuji", "hertz_tsuji_clamped" or "linear_spring_dashpot".
const char* normalLawName(NormalLaw law);
/// The laws' names, comma-separated ("hertz_tsuji, hertz_tsuji_clamped, ...": error messages).
const char* normalLawNames();
/// The law by name; throws SetupError naming `field` and the allowed names.
NormalLaw normalLawFromName(const std::string& name, const std::string& field = "normal_law");

/// Everything the contact kernels need for one material pair, computed once at set-up.
struct ContactParams {
  /// The law's normal and tangential stiffness: E* and G* (Pa) under the Hertz laws, k_n and
  /// k_t (N/m) under LinearSpringDashpot
  double normalStiffness = 0;
  double tangentialStiffness = 0;
  double dampingFactor = 0;    ///< D of c_n = D sqrt(Sn m*): dampingFactorFor(restitution, law)
  // the damping coefficients without their sqrt(sqrt(R* d) m*) factor, which the kernel takes
  // once for both: c_n = dampingFactor sqrt(S_n m*) with S_n = 2 E* sqrt(R* d), likewise c_t
  double normalDamping = 0;      ///< dampingFactor sqrt(2 E*)
  double tangentialDamping = 0;  ///< dampingFactor sqrt(8 G*)
  double staticFriction = 0;
  double rollingFriction = 0;
  /// The least total normal force along the normal, N: 0 under HertzTsujiClamped, -infinity
  /// (no clamp) under HertzTsuji. A lane parameter, so that the kernels select without a branch.
  double normalFloor = -std::numeric_limits<double>::infinity();
};

/// Checks a material and throws SetupError naming `field` (e.g. "materials[0].poisson_ratio").
void validateMaterial(const Material& m, const std::string& field);
/// Checks an interaction and throws SetupError naming `field`.
void validateInteraction(const Interaction& i, const std::string& field);

/// beta = ln(e) / sqrt(ln(e)^2 + pi^2) (EDEM's Hertz-Mindlin), 0 for e = 1.
double dampingBeta(double restitution);

/// Material table and per-pair interaction table; `params(a, b)` is symmetric.
class MaterialTable {
 public:
  MaterialId add(const Material& m);
  void setInteraction(MaterialId a, MaterialId b, const Interaction& i);
  [[nodiscard]] const Material& material(MaterialId id) const { return materials_.at(id); }
  [[nodiscard]] std::size_t size() const { return materials_.size(); }
  [[nodiscard]] const Interaction& interaction(MaterialId a, MaterialId b) const;
  /// The normal law of every pair (default HertzTsuji) and, for LinearSpringDashpot, its
  /// stiffness k_n (N/m, > 0; finalize refuses the law without one); call before finalize.
  void setNormalLaw(NormalLaw law, double linearStiffness = 0) {
    law_ = law;
    linearStiffness_ = linearStiffness;
  }
  [[nodiscard]] double linearStiffness() const { return linearStiffness_; }
  [[nodiscard]] NormalLaw normalLaw() const { return law_; }
  [[nodiscard]] bool hasInteraction(MaterialId a, MaterialId b) const;
  /// Pre-computes the pair table; call after the last add/setInteraction. Pairs without an
  /// interaction are left empty (the simulation refuses them if they can touch).
  void finalize();
  [[nodiscard]] const ContactParams& params(MaterialId a, MaterialId b) const {
    return params_[static_cast<std::size_t>(a) * materials_.size() + b];
  }
  [[nodiscard]] MaterialId find(const std::string& name) const;  ///< throws if unknown

 private:
  std::vector<Material> materials_;
  std::vector<Interaction> interactions_;  // n x n, symmetric
  std::vector<bool> interactionSet_;
  std::vector<ContactParams> params_;
  NormalLaw law_ = NormalLaw::HertzTsuji;
  double linearStiffness_ = 0;  // N/m
};

}  // namespace pelletdem::solver
