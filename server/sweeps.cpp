#include "server/sweeps.hpp"

#include <google/protobuf/util/json_util.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <set>

#include "server/run/run_record.hpp"
#include "server/simulation_service.hpp"
#include "server/slurm/job_files.hpp"
#include "solver/scenarios/calibration.hpp"

namespace pelletdem::server {

namespace fs = std::filesystem;
namespace sc = solver::scenarios;
using google::protobuf::util::JsonStringToMessage;
using google::protobuf::util::MessageToJsonString;

namespace {

std::string toJson(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions o;
  o.preserve_proto_field_names = true;
  (void)MessageToJsonString(m, &out, o);
  return out;
}

/// The angle of repose of a SUCCEEDED calibration run (NaN without one).
double angleOf(const RunSnapshot& r) {
  if (r.state != RunState::Succeeded || !r.stored.summary) return std::nan("");
  const auto extras = api::toProto(*r.stored.summary).extras();
  const auto it = extras.find("angle_of_repose_deg");
  return it == extras.end() ? std::nan("") : it->second;
}

bool validSweepId(const std::string& id) { return ResultsStore::validRunId(id); }

}  // namespace

SweepRegistry::SweepRegistry(RunManager& manager, fs::path dir, api::SweepLimits limits)
    : manager_(manager), dir_(std::move(dir)), limits_(limits) {
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec) throw StoreError("cannot create " + dir_.string() + ": " + ec.message());
  for (fs::directory_iterator it(dir_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() < 6 || name.compare(name.size() - 5, 5, ".json") != 0 || name[0] == '.' ||
        name.find(".request.json") != std::string::npos)
      continue;
    auto rec = std::make_shared<Record>();
    const auto text = slurm::readText(it->path());
    const auto request = slurm::readText(dir_ / (name.substr(0, name.size() - 5) + ".request.json"));
    if (!text || !JsonStringToMessage(*text, &rec->stored).ok() || !request ||
        !JsonStringToMessage(*request, &rec->request).ok() || !validSweepId(rec->stored.sweep_id())) {
      spdlog::warn("sweeps: {} cannot be read; left out", it->path().string());
      continue;
    }
    sweeps_[rec->stored.sweep_id()] = rec;
  }
  if (!sweeps_.empty()) spdlog::info("sweeps: {} in {}", sweeps_.size(), dir_.string());
}

void SweepRegistry::save(const Record& r) const {
  const std::string id = r.stored.sweep_id();
  slurm::writeTextAtomically(dir_ / (id + ".request.json"), toJson(r.request), true);
  slurm::writeTextAtomically(dir_ / (id + ".json"), toJson(r.stored), true);
}

v1::Sweep SweepRegistry::submit(const v1::SubmitSweepRequest& request, const api::AdmissionLimits& limits) {
  std::vector<api::PlannedSweepRun> plan = api::planSweep(request, limits, limits_);
  auto rec = std::make_shared<Record>();
  rec->request = request;
  v1::Sweep& s = rec->stored;
  {
    std::lock_guard lock(mutex_);
    std::string id;
    do id = newRunId("s");
    while (sweeps_.count(id));
    s.set_sweep_id(id);
  }
  s.set_name(request.name());
  s.set_kind(request.kind());
  s.set_created_at(isoNow());
  s.set_executor(manager_.executorName());
  *s.mutable_ledge() = request.has_ledge() ? request.ledge() : api::defaultLedgeInterval();
  *s.mutable_lifting_can() = request.has_lifting_can() ? request.lifting_can() : api::defaultLiftingCanInterval();
  // reuse: a SUCCEEDED run of the same complete scenario (every default filled in) and solver
  // version gives the same result (the solver is deterministic)
  std::map<std::string, std::string> done;  // complete scenario JSON -> run id
  if (!request.no_reuse())
    for (const auto& r : manager_.list())
      if (r.state == RunState::Succeeded && r.stored.solverVersion == PELLETDEM_VERSION)
        done.emplace(r.stored.scenarioJson, r.stored.runId);
  std::vector<std::string> ids(plan.size());
  std::vector<RunRequest> requests;
  std::vector<std::size_t> slots;
  for (std::size_t k = 0; k < plan.size(); ++k) {
    if (const auto it = done.find(plan[k].prepared.json); it != done.end()) {
      ids[k] = it->second;
      continue;
    }
    slots.push_back(k);
    requests.push_back(runRequest(std::move(plan[k].prepared), limits));
  }
  std::set<std::string> reused;
  for (std::size_t k = 0; k < plan.size(); ++k)
    if (!ids[k].empty()) reused.insert(ids[k]);
  if (!requests.empty()) {
    const auto queued = manager_.submitGroup(std::move(requests), s.sweep_id(), request.max_concurrent());
    for (std::size_t j = 0; j < queued.size(); ++j) ids[slots[j]] = queued[j].stored.runId;
  }
  for (std::size_t k = 0; k < plan.size(); ++k) {
    s.add_run_ids(ids[k]);
    if (request.kind() == v1::SWEEP_KIND_LIST) continue;  // (no grid: no points)
    if (s.points_size() <= static_cast<int>(plan[k].point)) {
      auto* p = s.add_points();
      p->set_mu_s(plan[k].muS);
      p->set_mu_r(plan[k].muR);
    }
    auto* p = s.mutable_points(static_cast<int>(plan[k].point));
    p->add_run_ids(ids[k]);
    if (request.kind() == v1::SWEEP_KIND_CALIBRATION) (plan[k].ledge ? p->add_ledge_run_ids() : p->add_lifting_can_run_ids())->assign(ids[k]);
  }
  s.set_runs_reused(static_cast<std::uint32_t>(reused.size()));
  for (const auto& id : reused) s.add_reused_run_ids(id);
  s.set_replicates(request.replicates() == 0 ? 1 : request.replicates());
  if (request.kind() == v1::SWEEP_KIND_CALIBRATION) s.set_fidelity(request.fidelity().empty() ? "quick" : request.fidelity());
  if (!slots.empty()) {
    const auto first = manager_.get(ids[slots.front()]);
    const auto it = first.stored.attributes.find("slurm_array_job_id");
    if (it != first.stored.attributes.end()) s.set_slurm_array_job_id(it->second);
  }
  try {
    save(*rec);
  } catch (const std::exception& e) {
    // its runs are queued and name it; only GetSweep after a restart would miss it
    spdlog::error("sweep {}: not stored: {}", s.sweep_id(), e.what());
  }
  {
    std::lock_guard lock(mutex_);
    sweeps_[s.sweep_id()] = rec;
  }
  spdlog::info("sweep {}: {} runs ({} reused){}", s.sweep_id(), plan.size(), reused.size(),
               s.slurm_array_job_id().empty() ? "" : ", Slurm job array " + s.slurm_array_job_id());
  return view(*rec, true);
}

v1::Sweep SweepRegistry::get(const std::string& id) const {
  std::shared_ptr<Record> rec;
  {
    std::lock_guard lock(mutex_);
    const auto it = sweeps_.find(id);
    if (it == sweeps_.end()) throw RunNotFoundError("sweep '" + id + "' is not known");
    rec = it->second;
  }
  return view(*rec, true);
}

std::vector<v1::Sweep> SweepRegistry::list() const {
  std::vector<std::shared_ptr<Record>> recs;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, r] : sweeps_) recs.push_back(r);
  }
  std::vector<v1::Sweep> out;
  for (const auto& r : recs) out.push_back(view(*r, false));
  std::sort(out.begin(), out.end(), [](const v1::Sweep& a, const v1::Sweep& b) {
    return std::tie(a.created_at(), a.sweep_id()) > std::tie(b.created_at(), b.sweep_id());
  });
  return out;
}

v1::Sweep SweepRegistry::cancel(const std::string& id) {
  std::shared_ptr<Record> rec;
  {
    std::lock_guard lock(mutex_);
    const auto it = sweeps_.find(id);
    if (it == sweeps_.end()) throw RunNotFoundError("sweep '" + id + "' is not known");
    rec = it->second;
    rec->stored.set_state(v1::SWEEP_STATE_CANCELLED);  // (the stored mark; view() derives the rest)
  }
  for (const auto& runId : rec->stored.run_ids()) {
    try {
      manager_.cancel(runId);
    } catch (const WrongStateError&) {
      // ended already
    } catch (const RunNotFoundError&) {
    }
  }
  try {
    save(*rec);
  } catch (const std::exception& e) {
    spdlog::error("sweep {}: cancel not stored: {}", id, e.what());
  }
  spdlog::info("sweep {}: cancelled", id);
  return view(*rec, true);
}

v1::Sweep SweepRegistry::view(const Record& rec, bool withPoints) const {
  v1::Sweep s;
  bool cancelled;
  {
    std::lock_guard lock(mutex_);
    s = rec.stored;
    cancelled = rec.stored.state() == v1::SWEEP_STATE_CANCELLED;
  }
  std::map<std::string, RunSnapshot> runs;
  double progress = 0;
  std::uint32_t doneCount = 0, succeeded = 0;
  s.clear_failures();
  for (const auto& id : s.run_ids()) {
    if (runs.count(id)) continue;
    try {
      runs[id] = manager_.get(id);
    } catch (const RunNotFoundError&) {
      RunSnapshot missing;
      missing.state = RunState::Failed;
      missing.stored.runId = id;
      missing.stored.error = "the run is not in the store";
      runs[id] = missing;
    }
  }
  for (const auto& id : s.run_ids()) {
    const RunSnapshot& r = runs.at(id);
    const bool ended = isTerminal(r.state);
    progress += ended ? 1.0 : r.stored.progress;
    doneCount += ended ? 1 : 0;
    succeeded += r.state == RunState::Succeeded ? 1 : 0;
    if (ended && r.state != RunState::Succeeded)
      s.add_failures("run " + id + ": " + runStateName(r.state) + (r.stored.error.empty() ? "" : ": " + r.stored.error));
  }
  const auto n = static_cast<std::uint32_t>(s.run_ids_size());
  s.set_runs(n);
  s.set_runs_done(doneCount);
  s.set_runs_succeeded(succeeded);
  s.set_progress(n ? progress / n : 1.0);
  if (doneCount < n)
    s.set_state(v1::SWEEP_STATE_RUNNING);
  else if (cancelled && succeeded < n)
    s.set_state(v1::SWEEP_STATE_CANCELLED);
  else
    s.set_state(succeeded == n ? v1::SWEEP_STATE_SUCCEEDED : v1::SWEEP_STATE_FAILED);
  if (s.kind() == v1::SWEEP_KIND_CALIBRATION && doneCount == n) {
    // the ranking, from the stored runs' angles
    std::vector<sc::CalibrationPoint> points;
    // a point's angle per test: the mean over its replicates (all must have one), with their
    // sample standard deviation when there are several
    auto meanOf = [&](const google::protobuf::RepeatedPtrField<std::string>& ids, double* sd) {
      double m = 0;
      bool ok = ids.size() > 0;
      std::vector<double> v;
      for (const auto& id : ids) {
        v.push_back(angleOf(runs.at(id)));
        ok = ok && std::isfinite(v.back());
        m += v.back();
      }
      m /= std::max(1, ids.size());
      *sd = std::nan("");
      if (ok && v.size() > 1) {
        double s2 = 0;
        for (double a : v) s2 += (a - m) * (a - m);
        *sd = std::sqrt(s2 / static_cast<double>(v.size() - 1));
      }
      return ok ? m : std::nan("");
    };
    std::vector<std::array<double, 2>> spread;
    for (const auto& p : s.points()) {
      sc::CalibrationPoint c;
      c.muS = p.mu_s();
      c.muR = p.mu_r();
      std::array<double, 2> sd{};
      const double ledge = meanOf(p.ledge_run_ids(), &sd[0]);
      const double lift = meanOf(p.lifting_can_run_ids(), &sd[1]);
      spread.push_back(sd);
      c.ledgeAngleDeg = ledge;
      c.liftingCanAngleDeg = lift;
      c.ledgeValid = std::isfinite(ledge);
      c.liftingCanValid = std::isfinite(lift);
      points.push_back(c);
    }
    const auto best = sc::rankCalibration(points, {s.ledge().low(), s.ledge().high(), s.ledge().mean()},
                                          {s.lifting_can().low(), s.lifting_can().high(), s.lifting_can().mean()});
    for (int k = 0; k < s.points_size(); ++k) {
      auto* p = s.mutable_points(k);
      const auto& c = points[static_cast<std::size_t>(k)];
      if (c.ledgeValid) p->set_ledge_angle_deg(c.ledgeAngleDeg);
      if (c.liftingCanValid) p->set_lifting_can_angle_deg(c.liftingCanAngleDeg);
      p->set_within_both(c.withinBoth);
      if (c.rankSum) p->set_rank_sum(*c.rankSum);
      if (c.ledgeRank) p->set_ledge_rank(*c.ledgeRank);
      if (c.liftingCanRank) p->set_lifting_can_rank(*c.liftingCanRank);
      const auto& sd = spread[static_cast<std::size_t>(k)];
      if (std::isfinite(sd[0])) p->set_ledge_angle_sd_deg(sd[0]);
      if (std::isfinite(sd[1])) p->set_lifting_can_angle_sd_deg(sd[1]);
    }
    if (best) *s.mutable_best() = s.points(static_cast<int>(*best));
    // ranked: inside both intervals first, by rank sum (stable: grid order otherwise)
    std::vector<v1::SweepPoint> ordered(s.points().begin(), s.points().end());
    std::stable_sort(ordered.begin(), ordered.end(), [](const v1::SweepPoint& a, const v1::SweepPoint& b) {
      if (a.within_both() != b.within_both()) return a.within_both();
      return a.within_both() && a.rank_sum() < b.rank_sum();
    });
    s.clear_points();
    for (auto& p : ordered) *s.add_points() = std::move(p);
  }
  if (!withPoints) s.clear_points();
  return s;
}

}  // namespace pelletdem::server
