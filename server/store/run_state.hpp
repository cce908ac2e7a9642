#pragma once
/// The states of a run and their names: the one definition used by the run manager, the store's
/// files (StoredRun::state, the journal's "state" field), the API's proto mapping
/// (api::toProto, api::fromProto) and the client.
#include <array>
#include <optional>
#include <string_view>

namespace pelletdem::server {

/// A run goes QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED; it is INTERRUPTED when the
/// server stops (or dies) while it is queued or running. DAMAGED: a run file that exists but
/// cannot be read (listed with the reason, never changed).
enum class RunState { Queued, Running, Succeeded, Failed, Cancelled, Interrupted, Damaged };

/// Every state, in the enum's order.
inline constexpr std::array<RunState, 7> kRunStates = {RunState::Queued,    RunState::Running,
                                                       RunState::Succeeded, RunState::Failed,
                                                       RunState::Cancelled, RunState::Interrupted,
                                                       RunState::Damaged};

/// "QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED", "INTERRUPTED", "DAMAGED": the
/// store's spelling (the proto enum's value names without their RUN_STATE_ prefix).
const char* runStateName(RunState s);
/// Inverse of runStateName; nullopt for anything else.
std::optional<RunState> runStateFromName(std::string_view name);

[[nodiscard]] inline bool isTerminal(RunState s) {
  return s != RunState::Queued && s != RunState::Running;
}

}  // namespace pelletdem::server
