#pragma once
/// Shared by the client's remote commands (cmd_remote.cpp, cmd_calibrate.cpp): the global
/// --server option, the gRPC client with deadlines and one-line errors, and the embedded
/// pelletdemd child that `compare` and `calibrate` start when no --server is given.
#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/commands.hpp"
#include "pelletdem/v1/service.grpc.pb.h"

namespace pelletdem::client::remote {

namespace v1 = ::pelletdem::v1;

struct Globals {
  std::string server = "127.0.0.1:50051";
  CLI::Option* serverOption = nullptr;
  std::string tlsCa;      ///< PEM roots: connect with TLS (--tls-ca, $PELLETDEM_TLS_CA)
  std::string tokenFile;  ///< bearer token file (--token-file, $PELLETDEM_TOKEN_FILE)
};
/// The process-wide --server (registered by addRemoteCommands).
Globals& globals();

/// $PELLETDEM_STORE, else ~/.local/share/pelletdem/store.
std::string defaultStore();
const char* codeName(grpc::StatusCode c);
std::string oneLine(std::string s);

/// The client side of the API: each call has a deadline and throws a one-line CommandError.
class Remote {
 public:
  /// `embedded`: a loopback server this process started (plaintext, no token); otherwise the
  /// process-wide --tls-ca and --token-file apply.
  explicit Remote(std::string address, bool embedded = false);

  /// Adds the bearer token (if any) to a context the caller made itself.
  void authorize(grpc::ClientContext& ctx) const {
    if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
  }

  [[nodiscard]] const std::string& address() const { return address_; }
  v1::SimulationService::Stub& stub() { return *stub_; }

  [[noreturn]] void fail(const grpc::Status& st) const {
    const std::string msg = oneLine(st.error_message());
    if (st.error_code() == grpc::StatusCode::UNAVAILABLE)
      throw CommandError("cannot reach pelletdemd at " + address_ + " (UNAVAILABLE: " + msg + ")");
    throw CommandError(std::string(codeName(st.error_code())) + ": " + msg);
  }

  v1::Run submit(const v1::Scenario& s) {
    v1::SubmitRunRequest req;
    *req.mutable_scenario() = s;
    v1::SubmitRunResponse resp;
    check(stub_->SubmitRun(context().get(), req, &resp));
    return resp.run();
  }
  /// As submit, but an empty result when the server's queue is full (RESOURCE_EXHAUSTED), so
  /// that a caller with more runs than the queue holds can submit the rest later.
  std::optional<v1::Run> trySubmit(const v1::Scenario& s) {
    v1::SubmitRunRequest req;
    *req.mutable_scenario() = s;
    v1::SubmitRunResponse resp;
    const grpc::Status st = stub_->SubmitRun(context().get(), req, &resp);
    if (st.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) return std::nullopt;
    check(st);
    return resp.run();
  }
  v1::Run get(const std::string& id) {
    v1::GetRunRequest req;
    req.set_run_id(id);
    v1::GetRunResponse resp;
    check(stub_->GetRun(context().get(), req, &resp));
    return resp.run();
  }
  std::vector<v1::Run> list() {
    v1::ListRunsResponse resp;
    check(stub_->ListRuns(context().get(), v1::ListRunsRequest{}, &resp));
    return {resp.runs().begin(), resp.runs().end()};
  }
  v1::Run cancel(const std::string& id) {
    v1::CancelRunRequest req;
    req.set_run_id(id);
    v1::CancelRunResponse resp;
    check(stub_->CancelRun(context().get(), req, &resp));
    return resp.run();
  }
  v1::Run resume(const std::string& id) {
    v1::ResumeRunRequest req;
    req.set_run_id(id);
    v1::ResumeRunResponse resp;
    check(stub_->ResumeRun(context().get(), req, &resp));
    return resp.run();
  }
  /// Every point of a run's time series (all pages).
  std::vector<v1::ForceSample> series(const std::string& id) {
    std::vector<v1::ForceSample> all;
    for (;;) {
      v1::GetTimeSeriesRequest req;
      req.set_run_id(id);
      req.set_start_index(static_cast<std::uint32_t>(all.size()));
      v1::GetTimeSeriesResponse resp;
      check(stub_->GetTimeSeries(context(60).get(), req, &resp));
      all.insert(all.end(), resp.samples().begin(), resp.samples().end());
      if (resp.samples().empty() || all.size() >= resp.total()) return all;
    }
  }
  v1::GetComparisonTableResponse table(const std::vector<std::string>& ids) {
    v1::GetComparisonTableRequest req;
    for (const auto& id : ids) req.add_run_ids(id);
    v1::GetComparisonTableResponse resp;
    check(stub_->GetComparisonTable(context().get(), req, &resp));
    return resp;
  }
  v1::Sweep submitSweep(const v1::SubmitSweepRequest& req) {
    v1::SubmitSweepResponse resp;
    check(stub_->SubmitSweep(context(120).get(), req, &resp));  // (a large sweep writes many files)
    return resp.sweep();
  }
  v1::Sweep getSweep(const std::string& id) {
    v1::GetSweepRequest req;
    req.set_sweep_id(id);
    v1::GetSweepResponse resp;
    check(stub_->GetSweep(context().get(), req, &resp));
    return resp.sweep();
  }
  std::vector<v1::Sweep> listSweeps() {
    v1::ListSweepsResponse resp;
    check(stub_->ListSweeps(context().get(), v1::ListSweepsRequest{}, &resp));
    return {resp.sweeps().begin(), resp.sweeps().end()};
  }
  v1::Sweep cancelSweep(const std::string& id) {
    v1::CancelSweepRequest req;
    req.set_sweep_id(id);
    v1::CancelSweepResponse resp;
    check(stub_->CancelSweep(context().get(), req, &resp));
    return resp.sweep();
  }
  /// Calls `each` with every event of WatchSweep until the stream ends; throws CommandError
  /// for an error status.
  void watchSweep(const std::string& id, const std::function<void(const v1::WatchSweepResponse&)>& each) {
    v1::WatchSweepRequest req;
    req.set_sweep_id(id);
    grpc::ClientContext ctx;  // no deadline: a sweep takes as long as its runs
    authorize(ctx);
    auto reader = stub_->WatchSweep(&ctx, req);
    v1::WatchSweepResponse ev;
    while (reader->Read(&ev)) each(ev);
    check(reader->Finish());
  }

 private:
  std::unique_ptr<grpc::ClientContext> context(double seconds = 20) const {
    auto ctx = std::make_unique<grpc::ClientContext>();
    authorize(*ctx);
    ctx->set_deadline(std::chrono::system_clock::now() +
                      std::chrono::milliseconds(static_cast<long>(seconds * 1000)));
    return ctx;
  }
  void check(const grpc::Status& st) const {
    if (!st.ok()) fail(st);
  }

  std::string address_, token_;
  std::unique_ptr<v1::SimulationService::Stub> stub_;
};

bool terminal(v1::RunState s);

/// The seven tumbling-can pellet models of `compare` in the paper's order (PHYSICS.md section 4;
/// Figure 7 of `plot`).
inline const std::vector<std::string> kCompareModels = {
    "simple", "simple_bonded", "advanced", "advanced_bonded", "distribution", "distribution_bonded",
    "sphere_equivalent"};
/// The five transfer chutes of `compare` (paper 2.4), run with the simple pellet model; the
/// order of Figure 8's lines.
inline const std::vector<std::string> kCompareChutes = {"rockbox", "sloped", "hood", "hood_spoon", "tralix"};
/// The whole file; a CommandError naming the path if it cannot be read.
std::string readFile(const std::string& path);

/// pelletdemd: $PELLETDEMD, next to pelletdem, or on PATH.
std::filesystem::path findDaemon();

/// A pelletdemd child on 127.0.0.1 (port 0), its log in STORE/pelletdemd.log; stopped with
/// SIGTERM (so running runs are stored INTERRUPTED) when this object goes, or when we die.
class EmbeddedServer {
 public:
  EmbeddedServer(const std::filesystem::path& daemon, const std::string& store, int workers);
  ~EmbeddedServer() { stop(); }
  EmbeddedServer(const EmbeddedServer&) = delete;
  EmbeddedServer& operator=(const EmbeddedServer&) = delete;

  [[nodiscard]] const std::string& address() const { return address_; }
  [[nodiscard]] const std::string& log() const { return log_; }

 private:
  void stop();

  pid_t pid_ = -1;
  int readFd_ = -1;
  std::string address_, log_;
};

}  // namespace pelletdem::client::remote
