// pelletdemd: the pelletdem simulation service (ARCHITECTURE.md, "CLI contract").
//   pelletdemd [--listen 127.0.0.1:50051] [--store DIR] [--workers N] [--threads-per-run T]
//              [--max-queue N] [--tls-cert PEM --tls-key PEM] [--token-file FILE] [--insecure]
//              [--executor local|slurm [--slurm-partition P] [--slurm-account A] [--slurm-time T]
//               [--slurm-cores-per-run N] [--slurm-sbatch-arg ARG]...]
//   pelletdemd --run-job RUN_ID --store DIR   (a Slurm job: one run of the store, server/run_job.hpp)
// With port 0 the chosen port is printed on stdout as `listening on HOST:PORT`. SIGTERM and
// SIGINT shut down gracefully: running runs are stored INTERRUPTED with their partial series.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <pthread.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <ctime>
#include <memory>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "server/api/endpoint.hpp"
#include "server/run_job.hpp"
#include "server/run_manager.hpp"
#include "server/simulation_service.hpp"
#include "server/slurm/slurm_executor.hpp"

namespace {

std::string defaultStore() {
  if (const char* s = std::getenv("PELLETDEM_STORE"); s && *s) return s;
  if (const char* h = std::getenv("HOME"); h && *h)
    return (std::filesystem::path(h) / ".local/share/pelletdem/store").string();
  return "pelletdem-store";
}

/// Bytes of memory this process may use: the machine's, or its cgroup's limit when lower (a
/// container sees the host's memory in sysconf).
double machineMemory() {
  double bytes = static_cast<double>(::sysconf(_SC_PHYS_PAGES)) * static_cast<double>(::sysconf(_SC_PAGESIZE));
  for (const char* limit : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
    std::ifstream in(limit);
    std::string text;
    if (!(in >> text) || text == "max") continue;
    try {
      const double v = std::stod(text);
      if (v > 0 && v < bytes) bytes = v;
    } catch (const std::exception&) {
    }
  }
  return bytes;
}

std::string readFileOrThrow(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(std::string(what) + " " + path + " cannot be read");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"pelletdemd - the pelletdem DEM simulation service (gRPC)"};
  std::string listen = "127.0.0.1:50051";
  std::string storeDir = defaultStore();
  pelletdem::server::RunManager::Options opts;
  std::string logLevel = "info";
  app.add_option("--listen", listen, "HOST:PORT to serve on (port 0: any free port, printed)")
      ->capture_default_str();
  app.add_option("--store", storeDir, "results store folder (default $PELLETDEM_STORE or "
                                      "~/.local/share/pelletdem/store)")
      ->capture_default_str();
  app.add_option("--workers", opts.workers, "runs computed at once")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--threads-per-run", opts.threadsPerRun, "OpenMP threads of each run")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  bool fixedThreads = false;
  app.add_flag("--fixed-threads", fixedThreads,
               "never lend an idle worker's threads to a running run (by default a run that did "
               "not ask for a thread count gets them, up to workers x threads-per-run in all)");
  app.add_option("--max-queue", opts.maxQueue, "runs waiting for a worker (more: RESOURCE_EXHAUSTED)")
      ->check(CLI::Range(std::size_t{1}, std::size_t{1000000}))
      ->capture_default_str();
  app.add_option("--persist-interval", opts.persistInterval,
                 "seconds between writes of a running run's file")
      ->check(CLI::Range(0.1, 3600.0))
      ->capture_default_str();
  app.add_option("--checkpoint-interval", opts.checkpointInterval,
                 "seconds of wall-clock time between checkpoints of a running tumbling can or chute (its complete "
                 "state, STORE/checkpoints/RUN.ckpt; 0: none)")
      ->check(CLI::Range(0.0, 86400.0))
      ->capture_default_str();
  bool resumeInterrupted = false;
  app.add_flag("--resume-interrupted", resumeInterrupted,
               "at start, queue every INTERRUPTED run again: it goes on from its last checkpoint, or "
               "from the beginning without one (else: pelletdem resume RUN)");
  pelletdem::server::ServiceOptions service;
  app.add_option("--max-streams-per-client", service.maxStreamsPerClient,
                 "WatchRun streams one client address may hold open (more: RESOURCE_EXHAUSTED; 0: no limit)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  app.add_option("--max-streams", service.maxStreams,
                 "WatchRun streams open in all, every client together (more: RESOURCE_EXHAUSTED; 0: no limit)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str();
  // admission by cost: what one run may hold and do (estimated before it is queued)
  auto& limits = service.limits;
  app.add_option("--max-spheres", limits.maxSpheres, "spheres one run may hold at once (more: RESOURCE_EXHAUSTED)")
      ->check(CLI::Range(1.0, 1e9))
      ->capture_default_str();
  app.add_option("--max-samples", limits.maxSamples, "time-series samples one run may record")
      ->check(CLI::Range(1.0, 1e9))
      ->capture_default_str();
  app.add_option("--max-steps", limits.maxSteps, "time steps one run may take")
      ->check(CLI::Range(1.0, 1e13))
      ->capture_default_str();
  double maxRunMemory = 0;
  app.add_option("--max-run-memory", maxRunMemory,
                 "bytes of memory one run may hold (estimated at submission, measured while it runs; suffixes "
                 "k, M, G; default: 3/4 of the machine's memory, or of the cgroup's limit, shared by --workers)")
      ->transform(CLI::AsSizeValue(false));
  app.add_option("--max-run-seconds", limits.maxRunSeconds,
                 "seconds of wall time one run may compute before it ends FAILED (a scenario's max_run_seconds "
                 "may lower it; 0: no limit)")
      ->check(CLI::Range(0.0, 1e9))
      ->capture_default_str();
  app.add_option("--max-interactions", limits.maxInteractions, "entries of a scenario's interactions")
      ->check(CLI::Range(std::size_t{1}, std::size_t{1000000}))
      ->capture_default_str();
  app.add_option("--stl-dir", limits.stlDir,
                 "folder a custom chute's STL must lie in (its path absolute or relative to it; checked after "
                 "opening); without it any absolute path. Links are never followed");
  std::string tlsCert, tlsKey, tokenFile;
  bool insecure = false;
  app.add_option("--tls-cert", tlsCert, "PEM certificate chain: serve TLS (with --tls-key)");
  app.add_option("--tls-key", tlsKey, "PEM private key of --tls-cert");
  app.add_option("--token-file", tokenFile,
                 "file whose first line is the bearer token every SimulationService call must carry "
                 "(authorization: Bearer TOKEN; health and reflection stay open for probes)");
  app.add_flag("--insecure", insecure, "allow listening beyond loopback without TLS (plaintext on the network)");
  app.add_option("--log-level", logLevel, "trace, debug, info, warn, error")->capture_default_str();
  // where runs compute
  std::string executor = "local";
  app.add_option("--executor", executor,
                 "where runs compute: local (this process's workers) or slurm (one batch job a run, writing into the "
                 "store; the store must be on a file system the compute nodes share)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  pelletdem::server::slurm::SlurmOptions slurmOpts;
  app.add_option("--slurm-partition", slurmOpts.partition, "sbatch --partition of the runs' jobs");
  app.add_option("--slurm-account", slurmOpts.account, "sbatch --account of the runs' jobs");
  app.add_option("--slurm-time", slurmOpts.timeLimit, "sbatch --time of a run's job (e.g. 02:00:00)");
  app.add_option("--slurm-cores-per-run", slurmOpts.coresPerRun, "sbatch --cpus-per-task: a run's cores and threads")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  app.add_option("--slurm-sbatch-arg", slurmOpts.sbatchArgs,
                 "one more sbatch argument (repeatable; each is one argument, e.g. --slurm-sbatch-arg=--qos=long)");
  app.add_option("--slurm-poll-interval", slurmOpts.pollInterval, "seconds between looks at the Slurm queue")
      ->check(CLI::Range(0.1, 600.0))
      ->capture_default_str();
  app.add_option("--slurm-signal-seconds", slurmOpts.signalSeconds,
                 "USR1 this many seconds before a job's time limit: it checkpoints and is requeued "
                 "(--signal=B:USR1@N --requeue; 0: neither)")
      ->check(CLI::Range(0, 86400))
      ->capture_default_str();
  pelletdem::server::api::SweepLimits sweepLimits;
  sweepLimits.maxRuns = 256;
  app.add_option("--max-sweep-runs", sweepLimits.maxRuns, "runs one sweep may hold (more: RESOURCE_EXHAUSTED)")
      ->check(CLI::Range(std::size_t{1}, std::size_t{100000}))
      ->capture_default_str();
  std::string runJobId;
  app.add_option("--run-job", runJobId,
                 "compute the run RUN_ID of --store in this process and write its file, then exit (what a Slurm "
                 "job of --executor slurm runs; @LIST: the run on line SLURM_ARRAY_TASK_ID of LIST)");
  app.set_version_flag("--version", PELLETDEM_VERSION);
  CLI11_PARSE(app, argc, argv);
  if (!runJobId.empty()) {
    spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
    spdlog::set_level(spdlog::level::from_str(logLevel));
    pelletdem::server::JobOptions job;
    job.runId = runJobId;
    job.store = storeDir;
    job.threads = opts.threadsPerRun;
    job.checkpointInterval = opts.checkpointInterval;
    // the server admitted the run with its own limits: the job checks the scenario again but
    // not its cost (only the STL folder stays, for a custom chute)
    job.limits.stlDir = limits.stlDir;
    job.limits.maxSpheres = job.limits.maxSamples = job.limits.maxSteps = job.limits.maxRunMemory = 1e300;
    job.limits.maxInteractions = std::numeric_limits<std::size_t>::max();
    job.limits.maxRunSeconds = 0;
    return pelletdem::server::runJob(job);
  }
  opts.lendIdleThreads = !fixedThreads;
  if (maxRunMemory <= 0) {
    const double machine = machineMemory();
    maxRunMemory = machine > 0 ? 0.75 * machine / opts.workers : limits.maxRunMemory;
  }
  limits.maxRunMemory = maxRunMemory;
  opts.maxRunMemory = maxRunMemory;

  // Signals go to sigwait in main only: block them before any thread starts.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::signal(SIGPIPE, SIG_IGN);

  auto logger = spdlog::stderr_color_mt("pelletdemd");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  spdlog::set_level(spdlog::level::from_str(logLevel));

  if (tlsCert.empty() != tlsKey.empty()) {
    std::fprintf(stderr, "pelletdemd: error: --tls-cert and --tls-key go together\n");
    return 1;
  }
  if (tlsCert.empty() && !insecure && !pelletdem::server::api::isLoopbackEndpoint(listen)) {
    std::fprintf(stderr,
                 "pelletdemd: error: --listen %s is beyond loopback: give --tls-cert and --tls-key, or --insecure "
                 "for plaintext\n",
                 listen.c_str());
    return 1;
  }
  if (!pelletdem::server::api::isLoopbackEndpoint(listen) && tokenFile.empty())
    std::fprintf(stderr, "pelletdemd: warning: --listen %s is beyond loopback without --token-file: any client that "
                         "reaches it can submit and cancel runs\n", listen.c_str());
  std::string token;
  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  try {
    if (!tokenFile.empty()) {
      token = pelletdem::server::api::readBearerToken(tokenFile, "--token-file");
      service.token = token;
      if (token.size() < 16)
        throw std::runtime_error("--token-file " + tokenFile + ": the token (first line) must have at least 16 characters");
    }
    if (!tlsCert.empty()) {
      grpc::SslServerCredentialsOptions ssl;
      ssl.pem_key_cert_pairs.push_back({readFileOrThrow(tlsKey, "--tls-key"), readFileOrThrow(tlsCert, "--tls-cert")});
      credentials = grpc::SslServerCredentials(ssl);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pelletdemd: error: %s\n", e.what());
    return 1;
  }

  const bool slurm = executor == "slurm";
  if (slurm) {
    try {
      pelletdem::server::slurm::checkController();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "pelletdemd: error: %s\n", e.what());
      return 1;
    }
  }
  std::unique_ptr<pelletdem::server::ResultsStore> storePtr;
  try {
    // the store's lock first: one server per store. With Slurm, jobs on other machines write
    // into it: their temporaries are removed per run once its job ended, not here.
    storePtr = std::make_unique<pelletdem::server::ResultsStore>(storeDir, true, !slurm);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pelletdemd: error: %s\n", e.what());
    return 1;
  }
  try {
    pelletdem::server::ResultsStore& store = *storePtr;
    if (slurm) {
      std::error_code ec;
      slurmOpts.storeRoot = std::filesystem::absolute(store.root(), ec);
      slurmOpts.jobProgram = std::filesystem::read_symlink("/proc/self/exe", ec);
      if (ec) slurmOpts.jobProgram = std::filesystem::absolute(argv[0]);
      slurmOpts.checkpointInterval = opts.checkpointInterval;
      slurmOpts.stlDir = limits.stlDir;
      // the jobs compute: the one worker only submits them
      opts.workers = 1;
      opts.executor = [slurmOpts](pelletdem::server::RunPersistence& persistence) {
        return std::make_unique<pelletdem::server::slurm::SlurmExecutor>(persistence, slurmOpts);
      };
    }
    pelletdem::server::RunManager manager(store, opts);
    pelletdem::server::SweepRegistry sweeps(manager, store.root() / "sweeps", sweepLimits);
    pelletdem::server::SimulationServiceImpl serviceImpl(manager, service, &sweeps);

    grpc::EnableDefaultHealthCheckService(true);
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort(listen, credentials, &port);
    builder.RegisterService(&serviceImpl);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    if (!server || port == 0) {
      std::fprintf(stderr, "pelletdemd: error: cannot listen on %s\n", listen.c_str());
      manager.shutdown();
      return 1;
    }
    if (resumeInterrupted) {
      const int n = pelletdem::server::resumeInterruptedRuns(manager, limits);
      spdlog::info("--resume-interrupted: {} run{} queued again", n, n == 1 ? "" : "s");
    }
    // health follows the store: NOT_SERVING while it cannot be written
    grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService();
    manager.setStoreHealthListener([health](bool writable) {
      if (!health) return;
      health->SetServingStatus("", writable);
      health->SetServingStatus(pelletdem::v1::SimulationService::service_full_name(), writable);
    });
    const std::string host = listen.substr(0, listen.rfind(':'));
    {
      const std::time_t now = std::time(nullptr);
      std::tm tm{};
      gmtime_r(&now, &tm);
      char since[32];
      std::strftime(since, sizeof since, "%Y-%m-%dT%H:%M:%SZ", &tm);
      manager.setHolderDescription("pelletdemd pid " + std::to_string(::getpid()) + ", listening on " + host + ":" +
                                   std::to_string(port) + ", since " + since);
    }
    std::printf("listening on %s:%d\n", host.c_str(), port);
    std::fflush(stdout);
    spdlog::info("listening on {}:{} (store {}, executor {}, {} workers x {} threads, queue {}, {}, {}; a run at "
                 "most {:.3g} spheres, {:.3g} samples, {:.0f} MB, {:.0f} s)",
                 host, port, store.root().string(), executor, opts.workers, opts.threadsPerRun, opts.maxQueue,
                 tlsCert.empty() ? "plaintext" : "TLS", token.empty() ? "no token" : "bearer token", limits.maxSpheres,
                 limits.maxSamples, limits.maxRunMemory / 1e6, limits.maxRunSeconds);

    int sig = 0;
    sigwait(&signals, &sig);
    spdlog::info("signal {}: shutting down", sig == SIGTERM ? "SIGTERM" : "SIGINT");
    manager.setStoreHealthListener({});
    if (health) health->SetServingStatus(false);
    // running runs end INTERRUPTED and are stored; their watchers get the end
    if (!manager.shutdown(std::chrono::seconds(10))) {
      spdlog::error("a run did not stop; exiting without waiting for it");
      server->Shutdown(std::chrono::system_clock::now());
      std::fflush(nullptr);
      std::_Exit(3);
    }
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server->Wait();
    spdlog::info("stopped");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pelletdemd: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
