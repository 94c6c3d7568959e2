#include "testing/process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace gestyle::testing {
namespace {

using Clock = std::chrono::steady_clock;

// argv as execv takes it; built before fork, since the child of a
// multithreaded process may only make async-signal-safe calls.
std::vector<char*> ExecArgs(const std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (const std::string& a : argv)
    args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  return args;
}

[[noreturn]] void ExecChild(char* const* args, pid_t parent) {
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  if (getppid() != parent) _exit(127);
  execv(args[0], args);
  _exit(127);
}

std::string ReadAll(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Waits for `pid` until `deadline`; true with its status when it exited.
bool WaitUntil(pid_t pid, Clock::time_point deadline, int* status) {
  for (;;) {
    const pid_t r = waitpid(pid, status, WNOHANG);
    if (r == pid) return true;
    if (r < 0) return true;  // already reaped or not ours
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace

std::string Describe(const ProcessResult& r) {
  return absl::StrCat("exit ", r.exit_code, r.timed_out ? " (timed out)" : "",
                      "\nstdout:\n", r.out, "\nstderr:\n", r.err);
}

ProcessResult RunProcess(const std::vector<std::string>& argv,
                         std::chrono::milliseconds timeout) {
  ProcessResult result;
  const std::filesystem::path dir = std::filesystem::temp_directory_path();
  const std::string stem =
      absl::StrCat("gestyle-process-", getpid(), "-",
                   Clock::now().time_since_epoch().count());
  const std::filesystem::path out_path = dir / (stem + ".out");
  const std::filesystem::path err_path = dir / (stem + ".err");
  const int out_fd = open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  const int err_fd = open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  if (out_fd < 0 || err_fd < 0) {
    result.err = "cannot create capture files in " + dir.string();
    return result;
  }
  const std::vector<char*> args = ExecArgs(argv);
  const pid_t parent = getpid();
  const Clock::time_point start = Clock::now();
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out_fd, 1);
    dup2(err_fd, 2);
    const int devnull = open("/dev/null", O_RDONLY);
    if (devnull >= 0) dup2(devnull, 0);
    ExecChild(args.data(), parent);
  }
  close(out_fd);
  close(err_fd);
  if (pid < 0) {
    result.err = "fork failed";
    return result;
  }
  int status = 0;
  if (!WaitUntil(pid, start + timeout, &status)) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    result.timed_out = true;
  }
  result.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  result.exit_code =
      !result.timed_out && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.out = ReadAll(out_path);
  result.err = ReadAll(err_path);
  std::filesystem::remove(out_path);
  std::filesystem::remove(err_path);
  return result;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::Start(
    const std::vector<std::string>& argv, std::chrono::milliseconds timeout,
    const std::string& stderr_path) {
  int err_fd = -1;
  if (!stderr_path.empty()) {
    err_fd = open(stderr_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC,
                  0644);
    if (err_fd < 0) {
      return absl::InternalError(absl::StrCat("cannot create ", stderr_path));
    }
  }
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) {
    if (err_fd >= 0) close(err_fd);
    return absl::InternalError("pipe failed");
  }
  const std::vector<char*> args = ExecArgs(argv);
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(fds[1], 1);
    if (err_fd >= 0) dup2(err_fd, 2);
    ExecChild(args.data(), parent);
  }
  close(fds[1]);
  if (err_fd >= 0) close(err_fd);
  if (pid < 0) {
    close(fds[0]);
    return absl::InternalError("fork failed");
  }
  // From here the destructor owns the child, whatever happens.
  std::unique_ptr<ServerProcess> server(new ServerProcess(pid, fds[0], 0));
  const Clock::time_point deadline = Clock::now() + timeout;
  std::string seen;
  // stdout carries JSON lines; the one of event "listening" (the last of the
  // start-up) has the bound port.
  constexpr char kListening[] = "\"event\":\"listening\"";
  constexpr char kPort[] = "\"port\":";
  for (;;) {
    const size_t at = seen.find(kListening);
    const size_t line_end = at == std::string::npos ? at : seen.find('\n', at);
    const size_t port_at = line_end == std::string::npos
                               ? line_end
                               : seen.find(kPort, seen.rfind('\n', at) + 1);
    if (port_at != std::string::npos && port_at < line_end) {
      const size_t begin = port_at + sizeof(kPort) - 1;
      size_t end = begin;
      while (end < line_end &&
             std::isdigit(static_cast<unsigned char>(seen[end])))
        ++end;
      if (end > begin &&
          absl::SimpleAtoi(seen.substr(begin, end - begin), &server->port_) &&
          server->port_ > 0) {
        server->startup_stdout_ = seen.substr(0, line_end + 1);
        return server;
      }
    }
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - Clock::now());
    if (left.count() <= 0) {
      return absl::DeadlineExceededError(
          absl::StrCat(argv[0], " did not report its port within ",
                       timeout.count(), " ms; stdout so far: '", seen, "'"));
    }
    pollfd p{fds[0], POLLIN, 0};
    if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char buffer[512];
    const ssize_t n = read(fds[0], buffer, sizeof(buffer));
    if (n <= 0) {
      return absl::UnavailableError(absl::StrCat(
          argv[0], " exited before reporting its port; stdout: '", seen, "'"));
    }
    seen.append(buffer, static_cast<size_t>(n));
  }
}

std::string ServerProcess::address() const {
  return absl::StrCat("127.0.0.1:", port_);
}

bool ServerProcess::Alive() {
  if (reaped_) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) reaped_ = true;
  return !reaped_;
}

void ServerProcess::Signal(int signal) {
  if (!reaped_) kill(pid_, signal);
}

absl::StatusOr<int> ServerProcess::WaitExit(std::chrono::milliseconds timeout) {
  if (reaped_) return absl::FailedPreconditionError("already reaped");
  int status = 0;
  if (!WaitUntil(pid_, Clock::now() + timeout, &status)) {
    return absl::DeadlineExceededError("the server did not exit in time");
  }
  reaped_ = true;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

ServerProcess::~ServerProcess() {
  if (!reaped_) {
    kill(pid_, SIGTERM);
    int status = 0;
    if (!WaitUntil(pid_, Clock::now() + std::chrono::seconds(5), &status)) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
  }
  close(stdout_fd_);
}

}  // namespace gestyle::testing
