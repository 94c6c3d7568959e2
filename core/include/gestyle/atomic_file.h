// The one way gestyle writes a file that others read: models, checkpoints,
// the viewer's files, the server's style bank.
#ifndef GESTYLE_ATOMIC_FILE_H_
#define GESTYLE_ATOMIC_FILE_H_

#include <filesystem>
#include <string_view>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"

namespace gestyle {

// Appends bytes to the temporary file of one WriteFileAtomically call.
class AtomicFileSink {
 public:
  // Writes all of `bytes` (retrying short writes and EINTR). After the
  // first failure every later call returns that failure again.
  absl::Status Write(std::string_view bytes);

 private:
  friend absl::Status WriteFileAtomically(
      const std::filesystem::path& path,
      absl::FunctionRef<absl::Status(AtomicFileSink&)> produce);
  explicit AtomicFileSink(int fd) : fd_(fd) {}

  int fd_;
  absl::Status status_;
};

// Replaces `path` with `bytes` so that a reader (another process, another
// replica sharing the directory, the same program after a crash or a power
// loss) sees either the old file or the whole new one, never a part:
//  1. creates a temporary file "<path>.tmp.<pid>.<n>" in the same directory
//     (unique per process and call, O_EXCL, mode 0666 minus the umask);
//  2. writes all bytes and fsyncs the file, so the data is on disk before
//     the name points at it;
//  3. renames it over `path` (atomic within one file system);
//  4. fsyncs the directory, so the rename itself survives a crash.
// On any failure the temporary file is removed and the error names `path`
// (and the temporary file or the directory when that is what failed) and
// the system's reason (strerror). Codes: ResourceExhausted when the disk,
// the quota or the file-size limit is full (ENOSPC, EDQUOT, EFBIG),
// Unavailable for any other system failure (a missing directory, no
// permission, an I/O error). After a failure of step 4 the new file is in
// place but may not survive a crash.
absl::Status WriteFileAtomically(const std::filesystem::path& path,
                                 std::string_view bytes);

// The same for data produced piece by piece (too big to hold twice in
// memory): `produce` writes the content through the sink. A non-OK status
// from `produce`, or a failed sink write that `produce` ignored, abandons
// the write as above; `produce`'s own status is returned with `path` in
// front. `produce` must not throw.
absl::Status WriteFileAtomically(
    const std::filesystem::path& path,
    absl::FunctionRef<absl::Status(AtomicFileSink&)> produce);

}  // namespace gestyle

#endif  // GESTYLE_ATOMIC_FILE_H_
