// libFuzzer target over SubmitRun requests as the server receives them: the bytes are
// a SubmitRunRequest in protobuf's wire format, its `scenario` message or its `scenario_json`
// text goes through the server boundary (api::parseScenarioJson, api::prepareScenario with the
// default limits, the cost estimate). Any input must end in a prepared run within the limits or
// in a one-line ValidationError naming a field; anything else (another exception, a crash, an
// ASan/UBSan report, an accepted run whose estimate passes a limit or is not finite) is a finding.
// Built and run by run-fuzz.sh BUILD SECONDS submit_fuzz.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "pelletdem/v1/service.pb.h"
#include "server/api/scenario_api.hpp"

namespace api = pelletdem::server::api;

namespace {
[[noreturn]] void finding(const char* what, const std::string& detail) {
  std::fprintf(stderr, "%s: %s\n", what, detail.c_str());
  std::abort();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size > 64 * 1024) return 0;  // the server refuses larger messages before parsing
  pelletdem::v1::SubmitRunRequest request;
  if (!request.ParseFromArray(data, static_cast<int>(size))) return 0;  // gRPC refuses it (INTERNAL)
  const api::AdmissionLimits limits;
  try {
    pelletdem::v1::Scenario s;
    switch (request.source_case()) {
      case pelletdem::v1::SubmitRunRequest::kScenario: s = request.scenario(); break;
      case pelletdem::v1::SubmitRunRequest::kScenarioJson: s = api::parseScenarioJson(request.scenario_json()); break;
      case pelletdem::v1::SubmitRunRequest::SOURCE_NOT_SET: return 0;
    }
    (void)api::fidelityNote(s);
    const api::PreparedScenario p = api::prepareScenario(s, limits);
    const api::CostEstimate& c = p.cost;
    for (const double v : {c.pellets, c.spheres, c.samples, c.steps, c.memoryBytes, c.simulatedSeconds})
      if (!std::isfinite(v) || v < 0) finding("a cost that is not a finite number", p.json);
    if (c.spheres > limits.maxSpheres || c.samples > limits.maxSamples || c.steps > limits.maxSteps ||
        c.memoryBytes > limits.maxRunMemory)
      finding("accepted past a limit", p.json);
    // what was accepted describes itself again without complaint (stored, parsed back on restart)
    (void)api::prepareScenario(api::parseScenarioJson(p.json), limits);
  } catch (const api::ValidationError& e) {
    const std::string what = e.what();
    if (what.rfind("scenario", 0) != 0) finding("validation error without a field path", what);
    if (what.find('\n') != std::string::npos || what.find('\r') != std::string::npos)
      finding("validation error on more than one line", what);
  }
  return 0;
}
