#include "server/store/run_state.hpp"

namespace pelletdem::server {

const char* runStateName(RunState s) {
  switch (s) {
    case RunState::Queued: return "QUEUED";
    case RunState::Running: return "RUNNING";
    case RunState::Succeeded: return "SUCCEEDED";
    case RunState::Failed: return "FAILED";
    case RunState::Cancelled: return "CANCELLED";
    case RunState::Interrupted: return "INTERRUPTED";
    case RunState::Damaged: return "DAMAGED";
  }
  return "UNSPECIFIED";
}

std::optional<RunState> runStateFromName(std::string_view name) {
  for (RunState s : kRunStates)
    if (name == runStateName(s)) return s;
  return std::nullopt;
}

}  // namespace pelletdem::server
