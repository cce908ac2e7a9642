// Shared by the client's remote commands: see remote_common.hpp. Moved verbatim from
// cmd_remote.cpp (behaviour unchanged).
#include "client/remote_common.hpp"

#include "server/api/endpoint.hpp"
#include "server/api/scenario_api.hpp"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

namespace pelletdem::client::remote {

namespace fs = std::filesystem;
namespace api = pelletdem::server::api;

Globals& globals() {
  static Globals g;
  return g;
}

namespace {
std::string readWhole(const std::string& path, const char* option) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CommandError(std::string(option) + " " + path + ": cannot read (" + std::strerror(errno) + ")");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}
}  // namespace

Remote::Remote(std::string address, bool embedded) : address_(std::move(address)) {
  const Globals& g = globals();
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  if (!embedded) {
    if (!g.tlsCa.empty()) {
      grpc::SslCredentialsOptions ssl;
      ssl.pem_root_certs = readWhole(g.tlsCa, "--tls-ca");
      creds = grpc::SslCredentials(ssl);
    }
    if (!g.tokenFile.empty()) {
      try {
        token_ = api::readBearerToken(g.tokenFile, "--token-file");
      } catch (const std::runtime_error& e) {
        throw CommandError(e.what());
      }
      // a bearer token in clear text can be read off the wire: only to a loopback server
      if (g.tlsCa.empty() && !api::isLoopbackEndpoint(address_))
        throw CommandError("--token-file without --tls-ca to " + address_ +
                           ": the token would cross the network in clear text (give --tls-ca)");
    }
  }
  stub_ = v1::SimulationService::NewStub(grpc::CreateChannel(address_, creds));
}

std::string defaultStore() {
  if (const char* s = std::getenv("PELLETDEM_STORE"); s && *s) return s;
  if (const char* h = std::getenv("HOME"); h && *h)
    return (fs::path(h) / ".local/share/pelletdem/store").string();
  return "pelletdem-store";
}

const char* codeName(grpc::StatusCode c) {
  switch (c) {
    case grpc::StatusCode::OK: return "OK";
    case grpc::StatusCode::CANCELLED: return "CANCELLED";
    case grpc::StatusCode::UNKNOWN: return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT: return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED: return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND: return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS: return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED: return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED: return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION: return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED: return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE: return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED: return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL: return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE: return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS: return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED: return "UNAUTHENTICATED";
    default: return "ERROR";
  }
}

std::string oneLine(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  return s;
}

bool terminal(v1::RunState s) {
  const auto state = api::fromProto(s);
  return state && server::isTerminal(*state);
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CommandError("cannot read " + path + ": " + std::strerror(errno));
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path findDaemon() {
  if (const char* d = std::getenv("PELLETDEMD"); d && *d) return d;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path dir = self.parent_path();
    for (const fs::path& p : {dir / "pelletdemd", dir / ".." / "server" / "pelletdemd",
                              dir / ".." / "bin" / "pelletdemd"})
      if (fs::exists(p)) return fs::weakly_canonical(p);
  }
  if (const char* path = std::getenv("PATH")) {
    std::istringstream in(path);
    for (std::string d; std::getline(in, d, ':');)
      if (!d.empty() && access((fs::path(d) / "pelletdemd").c_str(), X_OK) == 0)
        return fs::path(d) / "pelletdemd";
  }
  throw CommandError("cannot find the pelletdemd binary next to pelletdem or on PATH (or set "
                     "PELLETDEMD); or give --server HOST:PORT");
}

EmbeddedServer::EmbeddedServer(const fs::path& daemon, const std::string& store, int workers) {
  fs::create_directories(store);
  log_ = (fs::path(store) / "pelletdemd.log").string();
  int out[2];
  if (pipe(out) != 0) throw CommandError(std::string("pipe: ") + std::strerror(errno));
  const int logFd = open(log_.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (logFd < 0) throw CommandError("cannot write " + log_ + ": " + std::strerror(errno));
  const std::string w = std::to_string(workers);
  std::vector<std::string> args = {daemon.string(), "--listen", "127.0.0.1:0", "--store", store,
                                   "--workers", w, "--threads-per-run", "1",
                                   // the client bounds its sweeps itself (calibrate --max-points)
                                   "--max-sweep-runs", "100000"};
  pid_ = fork();
  if (pid_ < 0) throw CommandError(std::string("fork: ") + std::strerror(errno));
  if (pid_ == 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    dup2(out[1], STDOUT_FILENO);
    dup2(logFd, STDERR_FILENO);
    close(out[0]);
    close(out[1]);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out[1]);
  close(logFd);
  readFd_ = out[0];
  // "listening on 127.0.0.1:PORT"
  std::string line;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (line.find('\n') == std::string::npos) {
    pollfd p{readFd_, POLLIN, 0};
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0 || poll(&p, 1, static_cast<int>(left)) <= 0) break;
    char buf[256];
    const ssize_t n = read(readFd_, buf, sizeof buf);
    if (n <= 0) break;
    line.append(buf, static_cast<std::size_t>(n));
  }
  const std::string prefix = "listening on ";
  const auto at = line.find(prefix);
  if (at == std::string::npos) {
    stop();
    throw CommandError("the embedded pelletdemd did not start (see " + log_ + ")");
  }
  address_ = line.substr(at + prefix.size());
  address_ = address_.substr(0, address_.find('\n'));
}

void EmbeddedServer::stop() {
  if (pid_ > 0) {
    kill(pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 100 && waitpid(pid_, &status, WNOHANG) == 0; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    if (waitpid(pid_, &status, WNOHANG) == 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
    pid_ = -1;
  }
  if (readFd_ >= 0) close(readFd_);
  readFd_ = -1;
}

}  // namespace pelletdem::client::remote
