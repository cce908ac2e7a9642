#include "solver/materials.hpp"

#include "solver/contact/laws/linear_spring_dashpot/linear_spring_dashpot.hpp"
#include "solver/normal_impact.hpp"
#include "solver/number_text.hpp"

#include <cmath>
#include <numbers>
#include <utility>

namespace pelletdem::solver {
namespace {
}  // namespace

void validateMaterial(const Material& m, const std::string& field) {
  if (!(m.density > 0 && std::isfinite(m.density)))
    throw SetupError(field + ".density must be > 0 kg/m^3, got " + numberText(m.density));
  if (!(m.youngsModulus > 0 && std::isfinite(m.youngsModulus)))
    throw SetupError(field + ".youngs_modulus must be > 0 Pa, got " + numberText(m.youngsModulus));
  if (!(m.poissonRatio > -1.0 && m.poissonRatio < 0.5))
    throw SetupError(field + ".poisson_ratio must be in (-1, 0.5), got " + numberText(m.poissonRatio));
}

void validateInteraction(const Interaction& i, const std::string& field) {
  if (!(i.restitution > 0 && i.restitution <= 1))
    throw SetupError(field + ".restitution must be in (0, 1], got " + numberText(i.restitution));
  if (!(i.staticFriction >= 0 && i.staticFriction <= 10))
    throw SetupError(field + ".static_friction must be in [0, 10], got " + numberText(i.staticFriction));
  if (!(i.rollingFriction >= 0 && i.rollingFriction <= 10))
    throw SetupError(field + ".rolling_friction must be in [0, 10], got " + numberText(i.rollingFriction));
}

double dampingBeta(double restitution) {
  if (restitution >= 1.0) return 0.0;
  const double l = std::log(restitution);
  return l / std::sqrt(l * l + std::numbers::pi * std::numbers::pi);
}

namespace {
// the laws by name (a new law: its enumerator here, and its lane kernel in
// contact/contact_laws.hpp)
constexpr std::pair<NormalLaw, const char*> kNormalLaws[] = {
    {NormalLaw::HertzTsuji, "hertz_tsuji"},
    {NormalLaw::HertzTsujiClamped, "hertz_tsuji_clamped"},
    {NormalLaw::LinearSpringDashpot, "linear_spring_dashpot"},
};
}  // namespace

const char* normalLawName(NormalLaw law) {
  for (const auto& [l, name] : kNormalLaws)
    if (l == law) return name;
  return "hertz_tsuji";
}

const char* normalLawNames() { return "hertz_tsuji, hertz_tsuji_clamped, linear_spring_dashpot"; }

NormalLaw normalLawFromName(const std::string& name, const std::string& field) {
  for (const auto& [law, n] : kNormalLaws)
    if (name == n) return law;
  throw SetupError(field + " must be one of " + normalLawNames() + "; got '" + name + "'");
}

MaterialId MaterialTable::add(const Material& m) {
  validateMaterial(m, "material '" + m.name + "'");
  const std::size_t n = materials_.size() + 1;
  std::vector<Interaction> inter(n * n);
  std::vector<bool> set(n * n, false);
  for (std::size_t a = 0; a + 1 < n; ++a)
    for (std::size_t b = 0; b + 1 < n; ++b) {
      inter[a * n + b] = interactions_[a * (n - 1) + b];
      set[a * n + b] = interactionSet_[a * (n - 1) + b];
    }
  materials_.push_back(m);
  interactions_ = std::move(inter);
  interactionSet_ = std::move(set);
  return static_cast<MaterialId>(n - 1);
}

void MaterialTable::setInteraction(MaterialId a, MaterialId b, const Interaction& i) {
  const std::size_t n = materials_.size();
  if (a >= n || b >= n) throw SetupError("interaction refers to an unknown material");
  validateInteraction(i, "interaction(" + materials_[a].name + ", " + materials_[b].name + ")");
  interactions_[a * n + b] = i;
  interactions_[b * n + a] = i;
  interactionSet_[a * n + b] = interactionSet_[b * n + a] = true;
}

const Interaction& MaterialTable::interaction(MaterialId a, MaterialId b) const {
  return interactions_.at(static_cast<std::size_t>(a) * materials_.size() + b);
}

bool MaterialTable::hasInteraction(MaterialId a, MaterialId b) const {
  return interactionSet_.at(static_cast<std::size_t>(a) * materials_.size() + b);
}

MaterialId MaterialTable::find(const std::string& name) const {
  for (std::size_t i = 0; i < materials_.size(); ++i)
    if (materials_[i].name == name) return static_cast<MaterialId>(i);
  throw SetupError("unknown material '" + name + "'");
}

void MaterialTable::finalize() {
  const std::size_t n = materials_.size();
  params_.assign(n * n, {});
  for (std::size_t a = 0; a < n; ++a)
    for (std::size_t b = 0; b < n; ++b) {
      const Material& ma = materials_[a];
      const Material& mb = materials_[b];
      if (!interactionSet_[a * n + b]) continue;  // checked for the pairs in use by hasInteraction
      const Interaction& in = interactions_[a * n + b];
      if (law_ == NormalLaw::LinearSpringDashpot) {
        if (!(linearStiffness_ > 0 && std::isfinite(linearStiffness_)))
          throw SetupError("normal_stiffness must be > 0 N/m under linear_spring_dashpot, got " +
                           numberText(linearStiffness_));
        params_[a * n + b] = LinearSpringDashpot::params(linearStiffness_, in);
        continue;
      }
      ContactParams p;
      p.normalStiffness = 1.0 / ((1 - ma.poissonRatio * ma.poissonRatio) / ma.youngsModulus +
                                 (1 - mb.poissonRatio * mb.poissonRatio) / mb.youngsModulus);
      p.tangentialStiffness =
          1.0 / (2 * (2 - ma.poissonRatio) * (1 + ma.poissonRatio) / ma.youngsModulus +
                 2 * (2 - mb.poissonRatio) * (1 + mb.poissonRatio) / mb.youngsModulus);
      p.dampingFactor = dampingFactorFor(in.restitution, law_);
      if (law_ == NormalLaw::HertzTsujiClamped) p.normalFloor = 0.0;
      p.normalDamping = p.dampingFactor * std::sqrt(2.0 * p.normalStiffness);
      p.tangentialDamping = p.dampingFactor * std::sqrt(8.0 * p.tangentialStiffness);
      p.staticFriction = in.staticFriction;
      p.rollingFriction = in.rollingFriction;
      params_[a * n + b] = p;
    }
}

}  // namespace pelletdem::solver
