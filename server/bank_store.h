// The bank directory's files (--bank-dir): their layout, reads, and the
// leftovers of interrupted writes. Every file is written through
// gestyle::WriteFileAtomically (core's atomic_file.h: temp file, fsync,
// rename, fsync of the directory), whose temporaries
// RemoveStaleTemporaries recognises. StyleRegistry's members
// for the directory (its lock, quota, manifests and clips) are defined in
// bank_store.cc beside these; the cache and the names in style_registry.cc.
#ifndef GESTYLE_SERVER_BANK_STORE_H_
#define GESTYLE_SERVER_BANK_STORE_H_

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace gestyle::server::bank {

// Bank directory layout (DESIGN.md "Style bank"):
//   clips/<digest>.bvh  each clip once, named by the SHA-256 of its bytes;
//   <id>.style          a manifest: kManifestMagic, then "model <id>",
//                       "name <C-escaped name>" and one "clip <digest>" line
//                       per clip.
// Everything a style needs is content-addressed, so a restart or another
// replica rebuilds it, and every load recomputes the id from the clips read.
inline constexpr char kClipsDir[] = "clips";
inline constexpr char kManifestMagic[] = "gestyle-style 1";
inline constexpr uint64_t kMaxManifestBytes = 64 << 10;

// The file's bytes: NotFound when it cannot be sized, ResourceExhausted
// past `max_bytes`, Unavailable when the read fails; each names the path.
absl::StatusOr<std::string> ReadSmallFile(const std::filesystem::path& path,
                                          uint64_t max_bytes);

// The entries of `dir`, sorted; NotFound naming the directory.
absl::StatusOr<std::vector<std::filesystem::directory_entry>> ListDirectory(
    const std::filesystem::path& dir);
bool IsRegularFile(const std::filesystem::directory_entry& e);

// A bank write's failure as a client sees it: its code (ResourceExhausted
// for a full disk, else Unavailable) and the system's reason, without the
// path; "... so it was not <what>; retry later or on another replica".
absl::Status NotStored(const absl::Status& write, absl::string_view what);

// Removes the temporary files ("<file>.tmp.<pid>.<n>") of writes that a
// killed server left in `dir`, once older than any write in progress,
// adding a line for each to `removed`.
void RemoveStaleTemporaries(const std::filesystem::path& dir,
                            std::vector<std::string>* removed);

}  // namespace gestyle::server::bank

#endif  // GESTYLE_SERVER_BANK_STORE_H_
