#pragma once
/// The contact-law registry: which lane kernel (and scalar reference) serves each NormalLaw.
/// A law is one folder (laws/<name>/: its scalar reference and its lane kernel side by side),
/// one entry here and in NormalLaw's name table (materials.cpp), and one test. The law is chosen
/// once per pass (pairContactKernel / wallContactKernel return the pass's function), never per
/// contact.
#include "solver/contact/laws/hertz_tsuji/hertz_tsuji_lanes.hpp"
#include "solver/contact/laws/linear_spring_dashpot/linear_spring_dashpot_lanes.hpp"
#include "solver/materials.hpp"

namespace pelletdem::solver {

/// Calls f(Lanes{}) with the lane kernel of `law` and returns its result.
template <class F>
decltype(auto) withLaneKernel(NormalLaw law, F&& f) {
  switch (law) {
    case NormalLaw::LinearSpringDashpot:
      return f(LinearSpringDashpotLanes{});
    case NormalLaw::HertzTsuji:
    case NormalLaw::HertzTsujiClamped:  // (the clamp is the pair's normalFloor)
      break;
  }
  return f(HertzTsujiLanes{});
}

}  // namespace pelletdem::solver
