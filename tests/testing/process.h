// Child processes for integration tests: run a command to
// completion with a timeout, or keep a gestyle-server running for a test.
// Every child gets SIGKILL if the test process dies, so a crashed test never
// leaves a server behind.
#ifndef GESTYLE_TESTS_TESTING_PROCESS_H_
#define GESTYLE_TESTS_TESTING_PROCESS_H_

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace gestyle::testing {

struct ProcessResult {
  int exit_code = -1;  // -1 when killed by a signal or the timeout
  bool timed_out = false;
  std::string out;
  std::string err;
  double seconds = 0;
};

// Runs argv[0] (a path) with argv, capturing stdout and stderr; kills it
// after `timeout`.
ProcessResult RunProcess(const std::vector<std::string>& argv,
                         std::chrono::milliseconds timeout);

// A result for a failure message: exit code, whether it timed out, stdout
// and stderr.
std::string Describe(const ProcessResult& r);

class ServerProcess {
 public:
  // Starts the server and waits (up to `timeout`) for the JSON line of
  // event "listening" on its stdout, which gives the bound port; its
  // stderr goes to the test's, or
  // to the file `stderr_path` (created or truncated) when one is given.
  static absl::StatusOr<std::unique_ptr<ServerProcess>> Start(
      const std::vector<std::string>& argv, std::chrono::milliseconds timeout,
      const std::string& stderr_path = "");
  // SIGTERM, then SIGKILL if it has not exited within 5 s.
  ~ServerProcess();

  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  // What the server wrote to stdout up to its "listening" line.
  const std::string& startup_stdout() const { return startup_stdout_; }
  std::string address() const;
  // Whether the process is still running.
  bool Alive();
  void Signal(int signal);
  // Waits for the process to exit; its exit code (-1 if killed by a
  // signal), or DeadlineExceeded.
  absl::StatusOr<int> WaitExit(std::chrono::milliseconds timeout);

 private:
  ServerProcess(pid_t pid, int stdout_fd, int port)
      : pid_(pid), stdout_fd_(stdout_fd), port_(port) {}
  pid_t pid_;
  int stdout_fd_;
  std::string startup_stdout_;
  int port_;
  bool reaped_ = false;
};

}  // namespace gestyle::testing

#endif  // GESTYLE_TESTS_TESTING_PROCESS_H_
