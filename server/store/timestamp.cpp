#include "server/store/timestamp.hpp"

#include <cstdio>
#include <ctime>

namespace pelletdem::server {

std::string isoTimestamp(std::chrono::system_clock::time_point t, TimestampPrecision precision) {
  const std::time_t secs = std::chrono::system_clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&secs, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  if (precision == TimestampPrecision::Seconds) return std::string(buf) + "Z";
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count() % 1000;
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms));
  return out;
}

}  // namespace pelletdem::server
