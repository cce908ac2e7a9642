#include "server/simulation_service.hpp"

#include <condition_variable>
#include <thread>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <functional>
#include <mutex>

#include "server/api/scenario_api.hpp"

namespace pelletdem::server {

namespace {

/// Malformed ids are refused before any lookup or path is built from them.
void checkRunId(const std::string& id, const std::string& field = "run_id") {
  if (!ResultsStore::validRunId(id))
    throw api::ValidationError(field, "must be 1-64 characters of [A-Za-z0-9_-], got '" +
                                          api::printable(id) + "'");
}

/// Runs `f`, mapping the errors of the layers below to status codes.
template <class F>
grpc::Status guarded(const char* method, F&& f) {
  try {
    f();
    return grpc::Status::OK;
  } catch (const api::CostLimitError& e) {
    spdlog::warn("{}: refused: {}", method, api::logSafe(e.what()));
    return {grpc::StatusCode::RESOURCE_EXHAUSTED, e.what()};
  } catch (const api::ValidationError& e) {
    spdlog::info("{}: refused: {}", method, api::logSafe(e.what()));
    return {grpc::StatusCode::INVALID_ARGUMENT, e.what()};
  } catch (const RunNotFoundError& e) {
    return {grpc::StatusCode::NOT_FOUND, e.what()};
  } catch (const StoreUnavailableError& e) {
    spdlog::warn("{}: refused: {}", method, e.what());
    return {grpc::StatusCode::UNAVAILABLE, e.what()};
  } catch (const QueueFullError& e) {
    spdlog::warn("{}: refused: {}", method, e.what());
    return {grpc::StatusCode::RESOURCE_EXHAUSTED, e.what()};
  } catch (const WrongStateError& e) {
    return {grpc::StatusCode::FAILED_PRECONDITION, e.what()};
  } catch (const ShuttingDownError& e) {
    return {grpc::StatusCode::UNAVAILABLE, e.what()};
  } catch (const UnauthenticatedError& e) {
    spdlog::warn("{}: refused: {}", method, e.what());
    return {grpc::StatusCode::UNAUTHENTICATED, e.what()};
  } catch (const grpc::Status& st) {  // decided before the call (WatchReactor's `refused`)
    return st;
  } catch (const StoreError& e) {
    // an environment failure below: the client hears why in a few words, not the server's paths
    spdlog::error("{}: {}", method, api::logSafe(e.what()));
    return {grpc::StatusCode::UNAVAILABLE, "the store cannot be read or written (" + storeErrorSummary(e.what()) + ")"};
  } catch (const std::exception& e) {
    spdlog::error("{}: {}", method, api::logSafe(e.what()));
    return {grpc::StatusCode::INTERNAL, "internal error (see the server log)"};
  }
}

grpc::ServerUnaryReactor* finish(grpc::CallbackServerContext* ctx, const grpc::Status& status) {
  auto* r = ctx->DefaultReactor();
  r->Finish(status);
  return r;
}

void fillEvent(const WatchEvent& ev, v1::WatchRunResponse* out) {
  out->Clear();
  switch (ev.type) {
    case WatchEvent::Type::State: out->set_type(v1::WATCH_EVENT_TYPE_STATE); break;
    case WatchEvent::Type::Progress: out->set_type(v1::WATCH_EVENT_TYPE_PROGRESS); break;
    case WatchEvent::Type::Sample: out->set_type(v1::WATCH_EVENT_TYPE_SAMPLE); break;
    case WatchEvent::Type::Finished: out->set_type(v1::WATCH_EVENT_TYPE_FINISHED); break;
  }
  const RunSnapshot& s = ev.snapshot;
  out->set_state(api::toProto(s.state));
  out->set_progress(s.stored.progress);
  out->set_simulated_time(s.simulatedTime);
  out->set_eta_seconds(s.etaSeconds);
  out->set_phase(s.phase);
  if (ev.sample) {
    *out->mutable_sample() = api::toProto(*ev.sample);
    out->set_sample_index(static_cast<std::uint32_t>(ev.sampleIndex));
    out->set_replay(ev.replay);
  } else if (s.latestSample) {
    *out->mutable_sample() = api::toProto(*s.latestSample);
  }
  if (!s.stored.runId.empty()) toProto(s, out->mutable_run());
}

/// WatchRun: a server-write reactor pulling events from the manager whenever it is woken
/// (by the run's worker) or a write completes. One write in flight at a time.
class WatchReactor final : public grpc::ServerWriteReactor<v1::WatchRunResponse> {
 public:
  /// `refused`: a status decided before the stream starts (token, stream limit); `onDone`:
  /// called once when the stream ends (the per-client stream count).
  WatchReactor(RunManager& manager, std::string runId, grpc::Status refused, std::function<void()> onDone)
      : manager_(manager), runId_(std::move(runId)), onDone_(std::move(onDone)) {
    const grpc::Status st = guarded("WatchRun", [&] {
      if (!refused.ok()) throw refused;
      checkRunId(runId_);
      sub_ = manager_.subscribe(runId_, [this] { pump(); });
    });
    if (!st.ok()) {
      finished_ = true;
      Finish(st);
      return;
    }
    pump();
  }

  void OnWriteDone(bool ok) override {
    {
      std::lock_guard lock(mutex_);
      writing_ = false;
      if (!ok) cancelled_ = true;
    }
    pump();
  }
  void OnCancel() override {
    {
      std::lock_guard lock(mutex_);
      cancelled_ = true;
    }
    pump();
  }
  void OnDone() override {
    if (sub_) sub_->cancel();
    if (onDone_) onDone_();
    delete this;
  }

 private:
  /// Starts the next write, or finishes the stream when it is over or the client went away.
  void pump() {
    std::optional<grpc::Status> finishWith;
    bool startWrite = false;
    {
      std::lock_guard lock(mutex_);
      if (writing_ || finished_) return;
      if (cancelled_) {
        finishWith = grpc::Status::CANCELLED;
      } else {
        WatchEvent ev;
        bool have = false;
        try {
          have = manager_.nextEvent(runId_, cursor_, ev);
        } catch (const std::exception& e) {
          spdlog::error("WatchRun {}: {}", runId_, api::logSafe(e.what()));
          finishWith = grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                    "the run's series cannot be read (" + storeErrorSummary(e.what()) + ")");
        }
        if (have) {
          fillEvent(ev, &message_);
          writing_ = startWrite = true;
        } else if (!finishWith && cursor_.finishedSent) {
          finishWith = grpc::Status::OK;
        }
      }
      if (finishWith) finished_ = true;
    }
    if (finishWith)
      Finish(*finishWith);
    else if (startWrite)
      StartWrite(&message_);
  }

  RunManager& manager_;
  std::string runId_;
  std::function<void()> onDone_;
  std::shared_ptr<Subscription> sub_;
  std::mutex mutex_;
  WatchCursor cursor_;
  v1::WatchRunResponse message_;
  bool writing_ = false, finished_ = false, cancelled_ = false;
};

}  // namespace

RunRequest runRequest(api::PreparedScenario p, const api::AdmissionLimits& limits) {
  RunRequest r;
  r.threadsGiven = p.complete.has_threads() && p.complete.threads() > 0;
  r.duration = api::measuredDuration(p.complete);
  r.maxRunSeconds = p.maxRunSeconds;
  r.memoryEstimate = p.cost.memoryBytes;
  if (!p.spec.chute.customStlData.empty()) {
    // not held in the queue: read again (links not followed, --stl-dir checked) at the start
    std::string().swap(p.spec.chute.customStlData);
    r.materialize = [stlDir = limits.stlDir](solver::scenarios::ScenarioSpec& spec) {
      spec.chute.customStlData = api::readStlFile(spec.chute.customStlPath, stlDir, "scenario.chute.custom_stl_path");
    };
  }
  r.spec = std::move(p.spec);
  r.scenarioJson = std::move(p.json);
  r.scenarioKind = p.kind;
  r.pelletModel = p.pelletModel;
  r.chuteType = p.chuteType;
  return r;
}

void toProto(const RunSnapshot& s, v1::Run* out) {
  out->Clear();
  const StoredRun& r = s.stored;
  out->set_run_id(r.runId);
  out->set_state(api::toProto(s.state));
  if (!r.scenarioJson.empty()) {
    try {
      *out->mutable_scenario() = api::parseScenarioJson(r.scenarioJson);
    } catch (const api::ValidationError& e) {
      spdlog::warn("run {}: stored scenario unreadable: {}", r.runId, e.what());
    }
  }
  out->set_scenario_kind(r.scenarioKind);
  out->set_pellet_model(r.pelletModel);
  out->set_chute_type(r.chuteType);
  out->set_progress(r.progress);
  out->set_phase(s.phase);
  out->set_simulated_time(s.simulatedTime);
  out->set_threads(static_cast<std::uint32_t>(s.threads));
  out->set_duration(out->has_scenario() ? api::measuredDuration(out->scenario()) : s.duration);
  out->set_eta_seconds(s.etaSeconds);
  out->set_wall_seconds(r.wallSeconds);
  out->set_created_at(r.createdAt);
  out->set_started_at(s.startedAt);
  out->set_finished_at(r.finishedAt);
  out->set_error(r.error);
  out->set_samples(static_cast<std::uint32_t>(s.sampleCount));
  if (s.latestSample) *out->mutable_latest_sample() = api::toProto(*s.latestSample);
  if (r.summary) {
    *out->mutable_summary() = api::toProto(*r.summary);
    for (const char* k : {"pellets", "spheres", "steps"})
      if (auto it = r.attributes.find(k); it != r.attributes.end() &&
                                          !out->summary().extras().count(k)) {
        try {
          (*out->mutable_summary()->mutable_extras())[k] = std::stod(it->second);
        } catch (const std::exception&) {
        }
      }
  }
  for (const auto& w : s.warnings) out->add_warnings(w);
  out->set_cancel_requested(s.cancelRequested);
  out->set_solver_version(r.solverVersion);
  if (auto it = r.attributes.find("resumes"); it != r.attributes.end())
    out->set_resumes(static_cast<std::uint32_t>(std::strtoul(it->second.c_str(), nullptr, 10)));
  if (auto it = r.attributes.find("checkpoint_time"); it != r.attributes.end())
    out->set_checkpoint_time(std::strtod(it->second.c_str(), nullptr));
  if (auto it = r.attributes.find("resumed_from"); it != r.attributes.end()) out->set_resumed_from(it->second);
  const auto executor = r.attributes.find("executor");
  out->set_executor(executor == r.attributes.end() ? "local" : executor->second);
  if (auto it = r.attributes.find("slurm_job_id"); it != r.attributes.end()) out->set_slurm_job_id(it->second);
  if (auto it = r.attributes.find("slurm_node"); it != r.attributes.end()) out->set_slurm_node(it->second);
  if (auto it = r.attributes.find("sweep_id"); it != r.attributes.end()) out->set_sweep_id(it->second);
}

void SimulationServiceImpl::authorize(const grpc::CallbackServerContext* ctx) const {
  if (options_.token.empty()) return;
  const auto& md = ctx->client_metadata();
  const auto it = md.find("authorization");
  if (it == md.end()) throw UnauthenticatedError("this server needs a bearer token (authorization metadata)");
  const std::string_view given(it->second.data(), it->second.size());
  const std::string want = "Bearer " + options_.token;
  // constant time in the token's content: no early exit at the first differing byte
  unsigned char diff = given.size() == want.size() ? 0 : 1;
  for (std::size_t k = 0; k < want.size(); ++k)
    diff |= static_cast<unsigned char>(want[k] ^ (k < given.size() ? given[k] : 0));
  if (diff != 0) throw UnauthenticatedError("the bearer token is not valid");
}

grpc::ServerUnaryReactor* SimulationServiceImpl::SubmitRun(grpc::CallbackServerContext* ctx,
                                                           const v1::SubmitRunRequest* req,
                                                           v1::SubmitRunResponse* resp) {
  return finish(ctx, guarded("SubmitRun", [&] {
    authorize(ctx);
    v1::Scenario scenario;
    switch (req->source_case()) {
      case v1::SubmitRunRequest::kScenario: scenario = req->scenario(); break;
      case v1::SubmitRunRequest::kScenarioJson:
        scenario = api::parseScenarioJson(req->scenario_json());
        break;
      case v1::SubmitRunRequest::SOURCE_NOT_SET:
        throw api::ValidationError("scenario", "is required (scenario or scenario_json)");
    }
    api::resolveFrictionReference(scenario, [&](const std::string& id) {
      RunSnapshot ref;
      try {
        ref = manager_.get(id);
      } catch (const RunNotFoundError&) {
        throw api::ValidationError("scenario.friction_from", "names no run of this server: " + id);
      }
      if (ref.state != RunState::Succeeded)
        throw api::ValidationError("scenario.friction_from", "run " + id + " is " + std::string(runStateName(ref.state)) +
                                                                 ", not SUCCEEDED");
      return ref.stored.scenarioJson;
    });
    const std::string frictionFrom = scenario.has_friction_from() ? scenario.friction_from() : "";
    RunRequest r = runRequest(api::prepareScenario(scenario, options_.limits), options_.limits);
    if (!frictionFrom.empty()) r.attributes["friction_from"] = frictionFrom;  // provenance, in the file
    toProto(manager_.submit(std::move(r)), resp->mutable_run());
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::ResumeRun(grpc::CallbackServerContext* ctx,
                                                           const v1::ResumeRunRequest* req,
                                                           v1::ResumeRunResponse* resp) {
  return finish(ctx, guarded("ResumeRun", [&] {
    authorize(ctx);
    checkRunId(req->run_id());
    toProto(resumeRun(manager_, req->run_id(), options_.limits), resp->mutable_run());
  }));
}

RunSnapshot resumeRun(RunManager& manager, const std::string& runId, const api::AdmissionLimits& limits) {
  const RunSnapshot run = manager.get(runId);
  if (run.state != RunState::Interrupted)  // before the scenario is parsed: the clearer error
    throw WrongStateError("run " + runId + " is " + runStateName(run.state) +
                          "; only INTERRUPTED runs can be resumed");
  return manager.resume(runId, runRequest(api::prepareScenario(api::parseScenarioJson(run.stored.scenarioJson), limits),
                                          limits));
}

int resumeInterruptedRuns(RunManager& manager, const api::AdmissionLimits& limits) {
  int queued = 0;
  auto runs = manager.list();
  std::reverse(runs.begin(), runs.end());  // oldest first, as they were submitted
  for (const auto& r : runs) {
    if (r.state != RunState::Interrupted) continue;
    try {
      resumeRun(manager, r.stored.runId, limits);
      ++queued;
    } catch (const std::exception& e) {
      spdlog::warn("run {}: not resumed: {}", r.stored.runId, e.what());
    }
  }
  return queued;
}

grpc::ServerUnaryReactor* SimulationServiceImpl::GetRun(grpc::CallbackServerContext* ctx,
                                                        const v1::GetRunRequest* req,
                                                        v1::GetRunResponse* resp) {
  return finish(ctx, guarded("GetRun", [&] {
    authorize(ctx);
    checkRunId(req->run_id());
    toProto(manager_.get(req->run_id()), resp->mutable_run());
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::ListRuns(grpc::CallbackServerContext* ctx,
                                                          const v1::ListRunsRequest* req,
                                                          v1::ListRunsResponse* resp) {
  return finish(ctx, guarded("ListRuns", [&] {
    authorize(ctx);
    auto keep = [&](RunState s) {
      return req->states_size() == 0 ||
             std::find(req->states().begin(), req->states().end(), api::toProto(s)) != req->states().end();
    };
    const std::size_t limit = req->page_size() == 0 ? 0 : std::min<std::size_t>(req->page_size(), 1000);
    std::string next;
    std::vector<RunSnapshot> page;
    try {
      page = manager_.listPage(keep, req->page_token(), limit, &next);
    } catch (const std::invalid_argument&) {
      throw api::ValidationError("page_token", "is not a page token of this server");
    }
    for (const auto& s : page) toProto(s, resp->add_runs());
    resp->set_next_page_token(next);
  }));
}

grpc::ServerWriteReactor<v1::WatchRunResponse>* SimulationServiceImpl::WatchRun(
    grpc::CallbackServerContext* ctx, const v1::WatchRunRequest* req) {
  try {
    authorize(ctx);
  } catch (const UnauthenticatedError& e) {
    return new WatchReactor(manager_, req->run_id(), grpc::Status(grpc::StatusCode::UNAUTHENTICATED, e.what()), {});
  }
  // streams per client (its address without the port) and in all: a client that opens watches
  // without closing them cannot take all the server's threads and memory, nor all its streams
  std::string client = ctx->peer();
  if (const auto colon = client.rfind(':'); colon != std::string::npos) client = client.substr(0, colon);
  {
    std::lock_guard lock(streamsMutex_);
    int& n = streams_[client];
    std::string refused;
    if (options_.maxStreamsPerClient > 0 && n >= options_.maxStreamsPerClient)
      refused = "this client has " + std::to_string(n) +
                " WatchRun streams open, the most the server allows one client (--max-streams-per-client)";
    else if (options_.maxStreams > 0 && openStreams_ >= options_.maxStreams)
      refused = "the server has " + std::to_string(openStreams_) +
                " WatchRun streams open, the most it allows (--max-streams); try again later";
    if (!refused.empty()) {
      if (n == 0) streams_.erase(client);
      spdlog::warn("WatchRun: refused: {} ({} open, {} in all)", api::printable(client), n, openStreams_);
      return new WatchReactor(manager_, req->run_id(), grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, refused), {});
    }
    ++n;
    ++openStreams_;
  }
  return new WatchReactor(manager_, req->run_id(), grpc::Status::OK, [this, client] {
    std::lock_guard lock(streamsMutex_);
    --openStreams_;
    if (--streams_[client] <= 0) streams_.erase(client);
  });
}

grpc::ServerUnaryReactor* SimulationServiceImpl::CancelRun(grpc::CallbackServerContext* ctx,
                                                           const v1::CancelRunRequest* req,
                                                           v1::CancelRunResponse* resp) {
  return finish(ctx, guarded("CancelRun", [&] {
    authorize(ctx);
    checkRunId(req->run_id());
    toProto(manager_.cancel(req->run_id()), resp->mutable_run());
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::GetTimeSeries(grpc::CallbackServerContext* ctx,
                                                               const v1::GetTimeSeriesRequest* req,
                                                               v1::GetTimeSeriesResponse* resp) {
  return finish(ctx, guarded("GetTimeSeries", [&] {
    authorize(ctx);
    checkRunId(req->run_id());
    std::size_t total = 0;
    RunState state = RunState::Queued;
    const std::size_t page = req->max_samples() == 0 ? kTimeSeriesPage
                                                     : std::min<std::size_t>(req->max_samples(), kTimeSeriesPage);
    const auto samples = manager_.timeSeries(req->run_id(), req->start_index(), page, &total, &state);
    resp->set_run_id(req->run_id());
    resp->set_state(api::toProto(state));
    resp->set_total(static_cast<std::uint32_t>(total));
    for (const auto& s : samples) *resp->add_samples() = api::toProto(s);
    const std::size_t from = req->start_index();
    resp->set_next_index(static_cast<std::uint32_t>(from < total ? from + samples.size() : total));
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::GetComparisonTable(
    grpc::CallbackServerContext* ctx, const v1::GetComparisonTableRequest* req,
    v1::GetComparisonTableResponse* resp) {
  return finish(ctx, guarded("GetComparisonTable", [&] {
    authorize(ctx);
    std::vector<StoredRun> runs;
    if (req->run_ids_size() == 0) {
      for (auto& s : manager_.list()) runs.push_back(std::move(s.stored));
      *resp = api::comparisonTable(runs, true);
    } else {
      for (int i = 0; i < req->run_ids_size(); ++i) {
        checkRunId(req->run_ids(i), "run_ids[" + std::to_string(i) + "]");
        runs.push_back(manager_.get(req->run_ids(i)).stored);
      }
      *resp = api::comparisonTable(runs, false);
    }
  }));
}

SweepRegistry& SimulationServiceImpl::sweeps() const {
  if (!sweeps_) throw grpc::Status(grpc::StatusCode::UNIMPLEMENTED, "this server keeps no sweeps");
  return *sweeps_;
}

grpc::ServerUnaryReactor* SimulationServiceImpl::SubmitSweep(grpc::CallbackServerContext* ctx,
                                                             const v1::SubmitSweepRequest* req,
                                                             v1::SubmitSweepResponse* resp) {
  return finish(ctx, guarded("SubmitSweep", [&] {
    authorize(ctx);
    *resp->mutable_sweep() = sweeps().submit(*req, options_.limits);
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::GetSweep(grpc::CallbackServerContext* ctx,
                                                          const v1::GetSweepRequest* req, v1::GetSweepResponse* resp) {
  return finish(ctx, guarded("GetSweep", [&] {
    authorize(ctx);
    checkRunId(req->sweep_id(), "sweep_id");
    *resp->mutable_sweep() = sweeps().get(req->sweep_id());
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::ListSweeps(grpc::CallbackServerContext* ctx,
                                                            const v1::ListSweepsRequest* /*req*/,
                                                            v1::ListSweepsResponse* resp) {
  return finish(ctx, guarded("ListSweeps", [&] {
    authorize(ctx);
    for (auto& s : sweeps().list()) *resp->add_sweeps() = std::move(s);
  }));
}

grpc::ServerUnaryReactor* SimulationServiceImpl::CancelSweep(grpc::CallbackServerContext* ctx,
                                                             const v1::CancelSweepRequest* req,
                                                             v1::CancelSweepResponse* resp) {
  return finish(ctx, guarded("CancelSweep", [&] {
    authorize(ctx);
    checkRunId(req->sweep_id(), "sweep_id");
    *resp->mutable_sweep() = sweeps().cancel(req->sweep_id());
  }));
}

namespace {

/// WatchSweep: a thread of its own looks at the sweep twice a second and writes it when it
/// changed, until every run has ended (the last write: finished) or the client goes. The
/// thread touches the reactor only before its Finish (OnDone deletes it).
class SweepWatchReactor : public grpc::ServerWriteReactor<v1::WatchSweepResponse> {
 public:
  SweepWatchReactor(const SweepRegistry* registry, std::string sweepId, grpc::Status refused)
      : registry_(registry), id_(std::move(sweepId)) {
    std::thread([this, refused] { loop(refused); }).detach();
  }
  void OnWriteDone(bool ok) override {
    std::lock_guard lock(m_);
    writing_ = false;
    broken_ = broken_ || !ok;
    cv_.notify_all();
  }
  void OnCancel() override {
    std::lock_guard lock(m_);
    broken_ = true;
    cv_.notify_all();
  }
  void OnDone() override { delete this; }

 private:
  void loop(grpc::Status refused) {
    grpc::Status st = refused;
    std::string last;
    while (st.ok()) {
      v1::Sweep s;
      st = guarded("WatchSweep", [&] { s = registry_->get(id_); });
      if (!st.ok()) break;
      const bool finished = s.state() != v1::SWEEP_STATE_RUNNING;
      std::string text = s.SerializeAsString();
      if (text != last || finished) {
        last = std::move(text);
        std::unique_lock lock(m_);
        message_.Clear();
        *message_.mutable_sweep() = std::move(s);
        message_.set_finished(finished);
        writing_ = true;
        StartWrite(&message_);
        cv_.wait(lock, [&] { return !writing_ || broken_; });
        if (broken_) {
          // the client went: Finish once the write is done with
          cv_.wait(lock, [&] { return !writing_; });
          st = grpc::Status::CANCELLED;
          break;
        }
      }
      if (finished) break;
      std::unique_lock lock(m_);
      if (cv_.wait_for(lock, std::chrono::milliseconds(500), [&] { return broken_; })) {
        st = grpc::Status::CANCELLED;
        break;
      }
    }
    Finish(st);  // (the last touch of this object)
  }

  const SweepRegistry* registry_;
  std::string id_;
  std::mutex m_;
  std::condition_variable cv_;
  v1::WatchSweepResponse message_;
  bool writing_ = false, broken_ = false;
};

}  // namespace

grpc::ServerWriteReactor<v1::WatchSweepResponse>* SimulationServiceImpl::WatchSweep(grpc::CallbackServerContext* ctx,
                                                                                   const v1::WatchSweepRequest* req) {
  const grpc::Status refused = guarded("WatchSweep", [&] {
    authorize(ctx);
    checkRunId(req->sweep_id(), "sweep_id");
    (void)sweeps();
  });
  return new SweepWatchReactor(sweeps_, req->sweep_id(), refused);
}

}  // namespace pelletdem::server
