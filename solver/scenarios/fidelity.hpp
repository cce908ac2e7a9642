#pragma once
/// Fidelity presets (ARCHITECTURE.md): `paper` is the paper's set-up; `quick` scales the work
/// down so the whole comparison runs in minutes on two cores, and says what it scaled.
#include <string>

#include "solver/scenarios/scenario.hpp"

namespace pelletdem::solver::scenarios {

enum class Fidelity { Quick, Paper };

/// The belt slices the presets run drop chutes on (periodic sides), m: three pellet lengths
/// (quick) and about fourteen (paper); both at the paper's rate per metre of width.
inline constexpr double kQuickSliceWidth = 0.066;
inline constexpr double kPaperSliceWidth = 0.3;
/// The pellet density the presets size the feed belt with (paper Table 2), kg/m^3.
inline constexpr double kDesignPelletDensity = 1389.0;

/// "quick" or "paper"; throws SetupError otherwise.
Fidelity fidelityFromName(const std::string& name);
const char* fidelityName(Fidelity f);

/// Applies the preset to the spec's kind-specific fields (durations, chute rate and width).
void applyFidelity(ScenarioSpec& spec, Fidelity f);

/// One line saying what the preset scaled down for this kind (empty for paper).
std::string fidelityDescription(ScenarioKind kind, Fidelity f);

}  // namespace pelletdem::solver::scenarios
