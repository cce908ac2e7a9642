#include "solver/scenarios/fidelity.hpp"

#include "solver/number_text.hpp"
#include "solver/scenarios/chutes.hpp"

#include <algorithm>
#include <cmath>

namespace pelletdem::solver::scenarios {

Fidelity fidelityFromName(const std::string& name) {
  if (name == "quick") return Fidelity::Quick;
  if (name == "paper") return Fidelity::Paper;
  throw SetupError("fidelity must be quick or paper, got '" + name + "'");
}

const char* fidelityName(Fidelity f) { return f == Fidelity::Quick ? "quick" : "paper"; }

void applyFidelity(ScenarioSpec& s, Fidelity f) {
  const bool quick = f == Fidelity::Quick;
  switch (s.kind) {
    case ScenarioKind::TumblingCan:
      s.duration = quick ? 2.0 : 30.0;  // 1.7 rotations instead of 25 (0.8 s averaged)
      s.settleTime = quick ? 0.6 : 0.8;
      s.steadyStart = -1;               // one rotation
      break;
    case ScenarioKind::Chute: {
      ChuteSpec& c = s.chute;
      if (c.type == ChuteType::Tralix) c.dropHeight = 11.2;
      // the paper's rate per metre of belt width (1044 t/h over 1.2 m: 242 kg/s per m) at every
      // fidelity; a drop chute runs as a slice of the belt with periodic sides, the Tralix (a
      // helix does not repeat across the belt) between side walls
      const double ratePerWidth = 1044.0 / 1.2;  // t/h per m
      const bool slice = chuteRepeatsAcrossBelt(c.type);
      if (quick) {
        c.beltWidth = kQuickSliceWidth;  // (the Tralix: the same strip of belt into a trough 0.1 m wider)
        c.duration = c.type == ChuteType::Tralix ? 8.0 : 4.0;  // (the stream takes ~4.5 s down the helix)
        c.replicates = 1;
      } else {
        c.beltWidth = slice ? kPaperSliceWidth : 1.2;
        c.duration = c.type == ChuteType::Tralix ? 10.0 : 5.0;
        c.replicates = 2;  // the paper ran each chute twice
      }
      c.periodicSides = slice;
      c.massFlowRate = ratePerWidth * c.beltWidth;
      // belts as long as the stream needs: the feeder's batches land and settle before the head
      // pulley (feedInsertion), the receiving belt holds the landing zone and 0.5 m past it
      // (for every pellet model: a scenario may name its model after the preset)
      double feed = 1.0;
      for (const std::string& model : pelletModelNames())
        feed = std::max(feed, feedInsertion(c, makePelletModel(model), kDesignPelletDensity).minFeedLength);
      c.feedLength = std::ceil(10.0 * feed) / 10.0;
      c.receivingLength = std::max(2.5, std::ceil(10.0 * chuteLayout(c).minReceivingLength) / 10.0);
      break;
    }
    case ScenarioKind::LedgeTest:
      s.ledgeTest.flowTime = quick ? 2.0 : 2.5;
      break;
    case ScenarioKind::LiftingCan:
      s.liftingCan.restTime = quick ? 0.5 : 1.0;
      // quick: the can's rim stops 25 mm above the 0.145 m fill, which is all the pellets need
      // to leave it (the lift is two thirds of the run's cost)
      s.liftingCan.liftHeight = quick ? 0.17 : 0.25;
      break;
    case ScenarioKind::BulkDensity:
      break;
  }
}

std::string fidelityDescription(ScenarioKind kind, Fidelity f) {
  if (f == Fidelity::Paper)
    return kind == ScenarioKind::Chute
               ? "paper: drop chutes on a " + numberText(kPaperSliceWidth) +
                     " m slice of the 1.2 m belt with periodic sides at the paper's rate per metre of width "
                     "(870 t/h per m), the Tralix at 1.2 m and 1044 t/h; 5 s (Tralix 10 s), two replicates"
               : "";
  switch (kind) {
    case ScenarioKind::TumblingCan:
      return "quick: 2 s of rotation (1.7 rotations) instead of 30 s; average over the 0.8 s after the first rotation";
    case ScenarioKind::Chute:
      return "quick: the paper's rate per metre of belt width (870 t/h per m) on a " +
             numberText(kQuickSliceWidth) + " m slice with periodic sides (the Tralix: the same strip of belt between "
             "side walls into a trough 0.1 m wider; paper preset: " + numberText(kPaperSliceWidth) +
             " m slices, the Tralix at 1.2 m), 4 s (Tralix 8 s) instead of 5 s (10 s), one replicate instead of two";
    case ScenarioKind::LedgeTest: return "quick: 2.0 s of flow after the door opens (paper preset 2.5 s)";
    case ScenarioKind::LiftingCan:
      return "quick: the can lifted 0.17 m (25 mm above the fill) instead of 0.25 m, 0.5 s of rest after the lift "
             "(paper preset 1.0 s)";
    case ScenarioKind::BulkDensity: return "";
  }
  return "";
}

}  // namespace pelletdem::solver::scenarios
