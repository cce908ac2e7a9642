#pragma once
/// The one format of pelletdem's timestamps (created_at, finished_at, the journal, the lock
/// file's heartbeat, a damaged file's modification time).
#include <chrono>
#include <string>

namespace pelletdem::server {

/// The server's timestamps carry milliseconds, run --local's whole seconds.
enum class TimestampPrecision { Seconds, Milliseconds };

/// ISO 8601 UTC: 2025-03-01T12:00:00.123Z (Milliseconds) or 2025-03-01T12:00:00Z (Seconds).
std::string isoTimestamp(std::chrono::system_clock::time_point t,
                         TimestampPrecision precision = TimestampPrecision::Milliseconds);

}  // namespace pelletdem::server
