#include "gestyle/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>

#include "absl/strings/str_cat.h"

namespace gestyle {
namespace {

// `what` failed with errno `err`. A full disk, a full quota or the
// process's file-size limit is the caller's to relieve (ResourceExhausted);
// anything else is the file system refusing (Unavailable).
absl::Status SystemError(int err, std::string_view what) {
  const std::string message =
      absl::StrCat(std::string(what), ": ", std::strerror(err));
  return err == ENOSPC || err == EDQUOT || err == EFBIG
             ? absl::ResourceExhaustedError(message)
             : absl::UnavailableError(message);
}

absl::Status Prefixed(const std::filesystem::path& path,
                      const absl::Status& status) {
  return absl::Status(status.code(),
                      absl::StrCat(path.string(), ": ", status.message()));
}

// Makes the rename durable. A file system that cannot sync a directory
// (EINVAL) has nothing to flush.
absl::Status SyncDirectory(const std::filesystem::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) {
    return SystemError(errno, absl::StrCat("open directory ", dir.string()));
  }
  absl::Status status;
  if (::fsync(fd) != 0 && errno != EINVAL) {
    status = SystemError(errno, absl::StrCat("fsync directory ", dir.string()));
  }
  ::close(fd);
  return status;
}

}  // namespace

absl::Status AtomicFileSink::Write(std::string_view bytes) {
  while (status_.ok() && !bytes.empty()) {
    const ssize_t n = ::write(fd_, bytes.data(), bytes.size());
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      // A write that makes no progress without an errno is an I/O error.
      status_ = SystemError(n < 0 ? errno : EIO, "write failed");
      break;
    }
    bytes.remove_prefix(static_cast<size_t>(n));
  }
  return status_;
}

absl::Status WriteFileAtomically(const std::filesystem::path& path,
                                 std::string_view bytes) {
  return WriteFileAtomically(
      path, [bytes](AtomicFileSink& sink) { return sink.Write(bytes); });
}

absl::Status WriteFileAtomically(
    const std::filesystem::path& path,
    absl::FunctionRef<absl::Status(AtomicFileSink&)> produce) {
  // Unique per process and call; O_EXCL guards against anything else that
  // happens to use the name. The server's bank store recognises ".tmp." to
  // remove what a killed writer left.
  static std::atomic<uint64_t> counter{0};
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 16 && fd < 0; ++attempt) {
    tmp = absl::StrCat(path.string(), ".tmp.", ::getpid(), ".", counter++);
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) {
    return Prefixed(path,
                    SystemError(errno, absl::StrCat("cannot create temporary "
                                                    "file ",
                                                    tmp)));
  }

  AtomicFileSink sink(fd);
  absl::Status status = produce(sink);
  if (status.ok()) status = sink.status_;
  if (status.ok() && ::fsync(fd) != 0) {
    status = SystemError(errno, absl::StrCat("fsync ", tmp));
  }
  if (::close(fd) != 0 && status.ok()) {
    status = SystemError(errno, absl::StrCat("close ", tmp));
  }
  if (status.ok() && std::rename(tmp.c_str(), path.c_str()) != 0) {
    status = SystemError(errno, absl::StrCat("rename from ", tmp));
  }
  if (!status.ok()) {
    ::unlink(tmp.c_str());
    return Prefixed(path, status);
  }
  const std::filesystem::path dir =
      path.has_parent_path() ? path.parent_path() : std::filesystem::path(".");
  if (absl::Status s = SyncDirectory(dir); !s.ok()) return Prefixed(path, s);
  return absl::OkStatus();
}

}  // namespace gestyle
