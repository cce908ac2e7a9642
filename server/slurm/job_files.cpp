#include "server/slurm/job_files.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace pelletdem::server::slurm {

namespace fs = std::filesystem;

fs::path jobsDir(const fs::path& storeRoot) { return storeRoot / "jobs"; }
fs::path jobScriptPath(const fs::path& storeRoot) { return jobsDir(storeRoot) / "pelletdem-job.sh"; }
fs::path jobIdPath(const fs::path& storeRoot, const std::string& runId) { return jobsDir(storeRoot) / (runId + ".job"); }
fs::path progressPath(const fs::path& storeRoot, const std::string& runId) {
  return jobsDir(storeRoot) / (runId + ".progress");
}
fs::path logPath(const fs::path& storeRoot, const std::string& runId) { return jobsDir(storeRoot) / (runId + ".log"); }
fs::path arrayListPath(const fs::path& storeRoot, const std::string& sweepId) {
  return jobsDir(storeRoot) / (sweepId + ".runs");
}

void writeTextAtomically(const fs::path& path, const std::string& text, bool sync) {
  // the temporary's name carries host and pid: two writers never share one (a requeued job on
  // another node, the server)
  char host[64] = "host";
  ::gethostname(host, sizeof host - 1);
  std::string name = ".";
  name.append(path.filename().string()).append(".").append(host).append(".");
  name.append(std::to_string(::getpid())).append(".tmp");
  const fs::path tmp = path.parent_path() / name;
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot write " + tmp.string() + ": " + std::strerror(errno));
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t w = ::write(fd, text.data() + done, text.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const int e = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      throw std::runtime_error("cannot write " + tmp.string() + ": " + std::strerror(e));
    }
    done += static_cast<std::size_t>(w);
  }
  if (sync && ::fsync(fd) != 0) {
    const int e = errno;
    ::close(fd);
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot sync " + tmp.string() + ": " + std::strerror(e));
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    ::unlink(tmp.c_str());
    throw std::runtime_error("cannot rename onto " + path.string() + ": " + std::strerror(e));
  }
}

std::optional<std::string> readText(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void writeProgress(const fs::path& path, const JobProgress& p) {
  std::ostringstream s;
  s.precision(17);
  s << "state " << p.state << "\nphase " << p.phase << "\nprogress " << p.progress << "\nsimulated_time "
    << p.simulatedTime << "\nsamples " << p.samples << "\nstarted_at " << p.startedAt << "\nnode " << p.node
    << "\njob_id " << p.jobId << "\ncheckpoint_time " << p.checkpointTime << "\n";
  writeTextAtomically(path, s.str(), false);
}

std::optional<JobProgress> readProgress(const fs::path& path) {
  const auto text = readText(path);
  if (!text) return std::nullopt;
  JobProgress p;
  std::istringstream in(*text);
  bool any = false;
  for (std::string line; std::getline(in, line);) {
    const auto sp = line.find(' ');
    const std::string key = line.substr(0, sp);
    const std::string value = sp == std::string::npos ? "" : line.substr(sp + 1);
    if (key == "state") {
      p.state = value;
      any = true;
    } else if (key == "phase") {
      p.phase = value;
    } else if (key == "progress") {
      p.progress = std::strtod(value.c_str(), nullptr);
    } else if (key == "simulated_time") {
      p.simulatedTime = std::strtod(value.c_str(), nullptr);
    } else if (key == "samples") {
      p.samples = std::strtoull(value.c_str(), nullptr, 10);
    } else if (key == "started_at") {
      p.startedAt = value;
    } else if (key == "node") {
      p.node = value;
    } else if (key == "job_id") {
      p.jobId = value;
    } else if (key == "checkpoint_time") {
      p.checkpointTime = std::strtod(value.c_str(), nullptr);
    }
  }
  if (!any) return std::nullopt;
  return p;
}

std::string lastLines(const fs::path& path, std::size_t lines) {
  std::ifstream in(path);
  std::deque<std::string> last;
  for (std::string line; std::getline(in, line);) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    last.push_back(line);
    if (last.size() > lines) last.pop_front();
  }
  std::string out;
  for (const auto& l : last) out += (out.empty() ? "" : " | ") + l;
  return out;
}

void removeRunTemporaries(const fs::path& storeRoot, const std::string& runId) {
  std::error_code ec;
  const std::string prefix = "." + runId + ".";
  for (fs::directory_iterator it(storeRoot / "runs", ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(prefix, 0) == 0 && name.size() > 4 && name.compare(name.size() - 4, 4, ".tmp") == 0) {
      std::error_code rm;
      fs::remove(it->path(), rm);
    }
  }
}

}  // namespace pelletdem::server::slurm
