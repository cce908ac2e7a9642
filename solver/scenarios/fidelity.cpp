#include "solver/scenarios/fidelity.hpp"

#include "solver/scenarios/chutes.hpp"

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
    case ScenarioKind::Chute:
      if (s.chute.type == ChuteType::Tralix) s.chute.dropHeight = 11.2;
      if (quick) {
        // a 0.15 m slice of the belt with periodic sides (side walls for the Tralix, which does
        // not repeat across the belt) at 10 t/h (8 % of the paper's rate per metre of belt
        // width), short belts (1.0 m feed: the least its batches need is 0.72-0.90 m), 2.5 s (3.5 s for the 11.2 m Tralix), one replicate
        s.chute.beltWidth = 0.15;
        s.chute.periodicSides = chuteRepeatsAcrossBelt(s.chute.type);
        s.chute.massFlowRate = 10.0;
        s.chute.feedLength = 1.0;  // (each batch lands and settles before the head: feedInsertion)
        s.chute.receivingLength = 2.5;
        s.chute.duration = s.chute.type == ChuteType::Tralix ? 3.5 : 2.5;
        s.chute.replicates = 1;
      } else {
        s.chute.beltWidth = 1.2;
        s.chute.periodicSides = false;  // the whole belt between the chute's side walls
        s.chute.massFlowRate = 1044.0;
        s.chute.feedLength = 2.0;
        s.chute.receivingLength = 5.0;
        s.chute.duration = 5.0;
        s.chute.replicates = 2;  // the paper ran each chute twice
      }
      break;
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
  if (f == Fidelity::Paper) return "";
  switch (kind) {
    case ScenarioKind::TumblingCan:
      return "quick: 2 s of rotation (1.7 rotations) instead of 30 s; average over the 0.8 s after the first rotation";
    case ScenarioKind::Chute:
      return "quick: 0.15 m belt slice with periodic sides (the Tralix between side walls) at 10 t/h (paper: 1.2 m at 1044 t/h, i.e. 8 % of "
             "the rate per metre of width: a sparser stream), 1.0 m feed and 2.5 m receiving belt, 2.5 s "
             "(Tralix 3.5 s), one replicate";
    case ScenarioKind::LedgeTest: return "quick: 2.0 s of flow after the door opens (paper preset 2.5 s)";
    case ScenarioKind::LiftingCan:
      return "quick: the can lifted 0.17 m (25 mm above the fill) instead of 0.25 m, 0.5 s of rest after the lift "
             "(paper preset 1.0 s)";
    case ScenarioKind::BulkDensity: return "";
  }
  return "";
}

}  // namespace pelletdem::solver::scenarios
