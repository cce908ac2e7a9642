#pragma once
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
/// The gRPC service (callback API): thin handlers that validate and convert through server/api
/// and call the RunManager. Errors map to status codes with the field or run in the message.
#include "pelletdem/v1/service.grpc.pb.h"
#include "server/api/scenario_api.hpp"
#include "server/run_manager.hpp"
#include "server/sweeps.hpp"

namespace pelletdem::server {

/// A request without the server's bearer token (UNAUTHENTICATED).
class UnauthenticatedError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// What the service enforces at its boundary.
struct ServiceOptions {
  /// The bearer token every call of the service must carry as `authorization: Bearer TOKEN`
  /// metadata; empty: no authentication (health and reflection never need one).
  std::string token;
  int maxStreamsPerClient = 64;  ///< WatchRun streams one client address may hold open (0: no limit)
  int maxStreams = 1024;         ///< WatchRun streams open in all (0: no limit)
  api::AdmissionLimits limits;   ///< what a run may cost (SubmitRun, ResumeRun)
};

/// Rows of a GetTimeSeries page at most (about 1 MB of protobuf).
inline constexpr std::size_t kTimeSeriesPage = 10000;

class SimulationServiceImpl final : public pelletdem::v1::SimulationService::CallbackService {
 public:
  /// Without `sweeps` the sweep calls answer UNIMPLEMENTED.
  SimulationServiceImpl(RunManager& manager, ServiceOptions options, SweepRegistry* sweeps = nullptr)
      : manager_(manager), options_(std::move(options)), sweeps_(sweeps) {}

  grpc::ServerUnaryReactor* SubmitRun(grpc::CallbackServerContext* ctx,
                                      const v1::SubmitRunRequest* req,
                                      v1::SubmitRunResponse* resp) override;
  grpc::ServerUnaryReactor* GetRun(grpc::CallbackServerContext* ctx, const v1::GetRunRequest* req,
                                   v1::GetRunResponse* resp) override;
  grpc::ServerUnaryReactor* ListRuns(grpc::CallbackServerContext* ctx,
                                     const v1::ListRunsRequest* req,
                                     v1::ListRunsResponse* resp) override;
  grpc::ServerWriteReactor<v1::WatchRunResponse>* WatchRun(grpc::CallbackServerContext* ctx,
                                                           const v1::WatchRunRequest* req) override;
  grpc::ServerUnaryReactor* CancelRun(grpc::CallbackServerContext* ctx,
                                      const v1::CancelRunRequest* req,
                                      v1::CancelRunResponse* resp) override;
  grpc::ServerUnaryReactor* ResumeRun(grpc::CallbackServerContext* ctx,
                                      const v1::ResumeRunRequest* req,
                                      v1::ResumeRunResponse* resp) override;
  grpc::ServerUnaryReactor* GetTimeSeries(grpc::CallbackServerContext* ctx,
                                          const v1::GetTimeSeriesRequest* req,
                                          v1::GetTimeSeriesResponse* resp) override;
  grpc::ServerUnaryReactor* GetComparisonTable(grpc::CallbackServerContext* ctx,
                                               const v1::GetComparisonTableRequest* req,
                                               v1::GetComparisonTableResponse* resp) override;
  grpc::ServerUnaryReactor* SubmitSweep(grpc::CallbackServerContext* ctx, const v1::SubmitSweepRequest* req,
                                        v1::SubmitSweepResponse* resp) override;
  grpc::ServerUnaryReactor* GetSweep(grpc::CallbackServerContext* ctx, const v1::GetSweepRequest* req,
                                     v1::GetSweepResponse* resp) override;
  grpc::ServerUnaryReactor* ListSweeps(grpc::CallbackServerContext* ctx, const v1::ListSweepsRequest* req,
                                       v1::ListSweepsResponse* resp) override;
  grpc::ServerWriteReactor<v1::WatchSweepResponse>* WatchSweep(grpc::CallbackServerContext* ctx,
                                                               const v1::WatchSweepRequest* req) override;
  grpc::ServerUnaryReactor* CancelSweep(grpc::CallbackServerContext* ctx, const v1::CancelSweepRequest* req,
                                        v1::CancelSweepResponse* resp) override;

 private:
  /// Throws UnauthenticatedError unless the call carries the token (or none is configured).
  void authorize(const grpc::CallbackServerContext* ctx) const;

  /// The registry, or a grpc::Status UNIMPLEMENTED thrown.
  SweepRegistry& sweeps() const;

  RunManager& manager_;
  ServiceOptions options_;
  SweepRegistry* sweeps_ = nullptr;
  std::mutex streamsMutex_;
  std::map<std::string, int> streams_;  // open WatchRun streams per client address
  int openStreams_ = 0;                 // in all
};

/// The run a prepared scenario queues: the spec (a custom chute's STL bytes left out: the run
/// reads the file again, safely, when it starts), its limits and its labels.
RunRequest runRequest(api::PreparedScenario prepared, const api::AdmissionLimits& limits);

/// Queues an INTERRUPTED run again from its stored scenario (RunManager::resume); throws as
/// that, and api::ValidationError if the stored scenario no longer validates under `limits`.
RunSnapshot resumeRun(RunManager& manager, const std::string& runId, const api::AdmissionLimits& limits = {});
/// Resumes every INTERRUPTED run of the manager (pelletdemd --resume-interrupted); returns how
/// many were queued again (the others are logged with the reason).
int resumeInterruptedRuns(RunManager& manager, const api::AdmissionLimits& limits = {});

/// The proto form of a run snapshot (the scenario parsed back from its stored JSON).
void toProto(const RunSnapshot& snapshot, v1::Run* out);

}  // namespace pelletdem::server
