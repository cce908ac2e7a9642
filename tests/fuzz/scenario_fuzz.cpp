// libFuzzer target over the server boundary's scenario handling: the JSON parser
// (api::parseScenarioJson: the proto's JSON mapping, unknown fields refused), the one place of
// validation (api::prepareScenario) and the fidelity note. Any input must end in a value or a
// ValidationError naming a field; anything else (another exception, a crash, an ASan/UBSan
// report) is a finding. Built and run by run-fuzz.sh (clang, -fsanitize=fuzzer,address,undefined).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "server/api/scenario_api.hpp"

namespace api = pelletdem::server::api;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 64 * 1024) return 0;  // the server refuses larger messages before parsing
  const std::string json(reinterpret_cast<const char*>(data), size);
  try {
    pelletdem::v1::Scenario s = api::parseScenarioJson(json);
    (void)api::fidelityNote(s);
    const api::PreparedScenario p = api::prepareScenario(s);
    // what was accepted must describe itself again without complaint (a stored scenario is
    // parsed back on restart)
    (void)api::prepareScenario(api::parseScenarioJson(p.json));
  } catch (const api::ValidationError& e) {
    const std::string what = e.what();
    if (what.rfind("scenario", 0) != 0) {
      std::fprintf(stderr, "validation error without a field path: %s\n", what.c_str());
      std::abort();
    }
  }
  return 0;
}
