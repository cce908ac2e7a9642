#include "server/api/sweep_api.hpp"

#include <spdlog/fmt/fmt.h>

#include <cmath>

#include "solver/scenarios/calibration.hpp"
#include "solver/scenarios/scenario.hpp"
#include "solver/vec.hpp"

namespace pelletdem::server::api {

namespace sc = solver::scenarios;

namespace {

std::vector<double> gridOf(const v1::SubmitSweepRequest& r, bool muS) {
  const std::string field = muS ? "mu_s" : "mu_r";
  if (muS ? !r.has_mu_s() : !r.has_mu_r()) throw ValidationError(field, "is required (start, stop, step)");
  const v1::ParameterGrid& g = muS ? r.mu_s() : r.mu_r();
  for (const auto& [name, v] : {std::pair{"start", g.start()}, {"stop", g.stop()}, {"step", g.step()}})
    if (!std::isfinite(v)) throw ValidationError(field + "." + name, "must be finite");
  if (!(g.step() > 0)) throw ValidationError(field + ".step", fmt::format("must be > 0, got {:g}", g.step()));
  if (g.stop() < g.start())
    throw ValidationError(field, fmt::format("is an empty grid: stop {:g} is below start {:g}", g.stop(), g.start()));
  if (g.start() < 0) throw ValidationError(field + ".start", fmt::format("must be >= 0, got {:g}", g.start()));
  if ((g.stop() - g.start()) / g.step() > 1e6)
    throw CostLimitError(field, fmt::format("has more than 1e6 values ({:g}:{:g}:{:g})", g.start(), g.stop(), g.step()));
  try {
    auto v = sc::gridValues(g.start(), g.stop(), g.step());
    if (v.empty()) throw ValidationError(field, "is an empty grid");
    return v;
  } catch (const solver::SetupError& e) {
    throw ValidationError(field, e.what());
  }
}

/// Prefixes a scenario's validation error with the request field that holds the scenario.
PreparedScenario prepareIn(const std::string& field, const v1::Scenario& s, const AdmissionLimits& limits) {
  try {
    return prepareScenario(s, limits);
  } catch (const ValidationError& e) {
    const std::string path = field + "." + e.field(), message = std::string(e.what()).substr(e.field().size() + 1);
    if (dynamic_cast<const CostLimitError*>(&e)) throw CostLimitError(path, message);
    throw ValidationError(path, message);
  }
}

}  // namespace

namespace {
v1::AngleInterval interval(double low, double high, double mean) {
  v1::AngleInterval i;
  i.set_low(low);
  i.set_high(high);
  i.set_mean(mean);
  return i;
}
}  // namespace

v1::AngleInterval defaultLedgeInterval() { return interval(39.9, 42.3, 41.1); }
v1::AngleInterval defaultLiftingCanInterval() { return interval(23.1, 25.7, 24.4); }

std::vector<PlannedSweepRun> planSweep(const v1::SubmitSweepRequest& r, const AdmissionLimits& limits,
                                       const SweepLimits& sweepLimits) {
  const bool calibration = r.kind() == v1::SWEEP_KIND_CALIBRATION;
  if (r.kind() == v1::SWEEP_KIND_LIST) {
    if (r.scenarios().empty()) throw ValidationError("scenarios", "is empty: a list sweep needs at least one scenario");
    if (static_cast<std::size_t>(r.scenarios_size()) > sweepLimits.maxRuns)
      throw CostLimitError("scenarios", fmt::format("holds {} runs, more than the server's --max-sweep-runs {}",
                                                    r.scenarios_size(), sweepLimits.maxRuns));
    if (r.name().size() > 200) throw ValidationError("name", "must be at most 200 characters");
    std::vector<PlannedSweepRun> out;
    for (int k = 0; k < r.scenarios_size(); ++k) {
      PlannedSweepRun p;
      p.point = static_cast<std::size_t>(k);
      p.scenario = r.scenarios(k);
      const std::string field = "scenarios[" + std::to_string(k) + "]";
      if (p.scenario.has_friction_from())
        throw ValidationError(field + ".scenario.friction_from", "is resolved by SubmitRun only; give the frictions");
      p.prepared = prepareIn(field, p.scenario, limits);
      out.push_back(std::move(p));
    }
    return out;
  }
  if (r.kind() != v1::SWEEP_KIND_GRID && !calibration)
    throw ValidationError("kind", "must be SWEEP_KIND_GRID, SWEEP_KIND_CALIBRATION or SWEEP_KIND_LIST");
  if (!calibration && !r.has_base()) throw ValidationError("base", "is required for a grid sweep (the scenario)");
  if (calibration && !r.fidelity().empty() && r.fidelity() != "quick" && r.fidelity() != "paper")
    throw ValidationError("fidelity", "must be quick or paper, got '" + r.fidelity() + "'");
  for (const auto& [name, iv] : {std::pair{"ledge", &r.ledge()}, {"lifting_can", &r.lifting_can()}}) {
    const bool given = name == std::string("ledge") ? r.has_ledge() : r.has_lifting_can();
    if (given && !(iv->low() <= iv->high()))
      throw ValidationError(name, fmt::format("low {:g} must be <= high {:g}", iv->low(), iv->high()));
  }
  if (r.name().size() > 200) throw ValidationError("name", "must be at most 200 characters");
  const int replicates = r.replicates() == 0 ? 1 : static_cast<int>(r.replicates());
  if (replicates > 10 || (!calibration && r.replicates() > 1))
    throw ValidationError("replicates", calibration ? fmt::format("must be in [1, 10], got {}", r.replicates())
                                                    : std::string("is for calibrations (a grid's base sets its seed)"));
  const auto muS = gridOf(r, true);
  const auto muR = gridOf(r, false);
  const std::size_t points = muS.size() * muR.size();
  const std::size_t runs = points * (calibration ? 2 * static_cast<std::size_t>(replicates) : 1);
  if (runs > sweepLimits.maxRuns)
    throw CostLimitError("mu_s", fmt::format("x mu_r is {} x {} points = {} runs, more than the server's "
                                             "--max-sweep-runs {}",
                                             muS.size(), muR.size(), runs, sweepLimits.maxRuns));
  const std::uint64_t defaultSeed = sc::defaultScenario(sc::ScenarioKind::LedgeTest).seed;
  std::vector<PlannedSweepRun> out;
  out.reserve(runs);
  std::size_t point = 0;
  for (double s : muS)
    for (double m : muR) {
      for (int run = 0; run < (calibration ? 2 * replicates : 1); ++run) {
        const int test = run % 2;
        PlannedSweepRun p;
        p.point = point;
        p.muS = s;
        p.muR = m;
        p.ledge = calibration && test == 0;
        p.replicate = calibration ? run / 2 : 0;
        std::string field = "base";
        if (calibration) {
          field = p.ledge ? "ledge_base" : "lifting_can_base";
          p.scenario = p.ledge ? r.ledge_base() : r.lifting_can_base();
          if (p.ledge && !p.scenario.has_ledge_test()) {
            if (p.scenario.setup_case() != v1::Scenario::SETUP_NOT_SET)
              throw ValidationError(field, "must be a ledge test (or leave the setup unset)");
            p.scenario.mutable_ledge_test();
          }
          if (!p.ledge && !p.scenario.has_lifting_can()) {
            if (p.scenario.setup_case() != v1::Scenario::SETUP_NOT_SET)
              throw ValidationError(field, "must be a lifting can (or leave the setup unset)");
            p.scenario.mutable_lifting_can();
          }
          const std::string fidelity = r.fidelity().empty() ? "quick" : r.fidelity();
          // the names `pelletdem calibrate` has always given its runs (reuse finds them)
          p.scenario.set_name(fmt::format("calibrate-{}-mus{:.4g}-mur{:.4g}-{}{}", p.ledge ? "ledge" : "lifting-can",
                                          s, m, fidelity,
                                          replicates > 1 ? fmt::format("-seed{}", p.replicate) : std::string()));
          p.scenario.set_fidelity(fidelity);
          // replicate k: the base's seed + k (replicate 0 is the single run of one replicate)
          if (p.replicate > 0)
            p.scenario.set_seed((p.scenario.has_seed() ? p.scenario.seed() : defaultSeed) +
                                static_cast<std::uint64_t>(p.replicate));
        } else {
          p.scenario = r.base();
          const std::string base = p.scenario.name().empty() ? (r.name().empty() ? "sweep" : r.name())
                                                             : p.scenario.name();
          p.scenario.set_name(fmt::format("{}-mus{:.4g}-mur{:.4g}", base, s, m));
        }
        if (p.scenario.has_friction_from())
          throw ValidationError(field + ".scenario.friction_from", "cannot be swept: the sweep sets the frictions");
        applyInteractionOverrides(p.scenario, s, m, std::nullopt);
        p.prepared = prepareIn(field, p.scenario, limits);
        out.push_back(std::move(p));
      }
      ++point;
    }
  return out;
}

}  // namespace pelletdem::server::api
