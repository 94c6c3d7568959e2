#include "bank_store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "gestyle/atomic_file.h"
#include "log.h"
#include "style_id.h"
#include "style_registry.h"

// The bank directory's side of StyleRegistry (style_registry.h): its files,
// their quota and the directory's lock. The in-memory cache and the names
// are style_registry.cc's.
namespace gestyle::server {
namespace fs = std::filesystem;

namespace bank {

absl::StatusOr<std::string> ReadSmallFile(const fs::path& path,
                                          uint64_t max_bytes) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  if (ec)
    return absl::NotFoundError(absl::StrCat(path.string(), ": ", ec.message()));
  if (size > max_bytes) {
    return absl::ResourceExhaustedError(absl::StrCat(
        path.string(), ": ", size, " bytes exceeds the limit of ", max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) {
    return absl::UnavailableError(absl::StrCat(path.string(), ": read failed"));
  }
  return std::move(text).str();
}

// The entries of `dir`, sorted; errors name the directory.
absl::StatusOr<std::vector<fs::directory_entry>> ListDirectory(
    const fs::path& dir) {
  std::error_code ec;
  std::vector<fs::directory_entry> out;
  fs::directory_iterator it(dir, ec);
  for (; !ec && it != fs::directory_iterator(); it.increment(ec)) {
    out.push_back(*it);
  }
  if (ec)
    return absl::NotFoundError(absl::StrCat(dir.string(), ": ", ec.message()));
  std::sort(out.begin(), out.end());
  return out;
}

bool IsRegularFile(const fs::directory_entry& e) {
  std::error_code ec;
  return e.is_regular_file(ec);
}

// A bank write's failure as a client sees it: its code (ResourceExhausted
// for a full disk, else Unavailable) and the system's reason, without the
// path (gestyle::WriteFileAtomically's message ends ": <reason>").
absl::Status NotStored(const absl::Status& write, absl::string_view what) {
  const absl::string_view message = write.message();
  const size_t colon = message.rfind(": ");
  const absl::string_view reason =
      colon == absl::string_view::npos ? message : message.substr(colon + 2);
  return absl::Status(
      write.code(),
      absl::StrCat("the server could not store the style in its bank "
                   "directory (",
                   reason, "), so it was not ", what,
                   "; retry later or on another replica"));
}

// A write's temporary file ("<file>.tmp.<pid>.<n>") left by a server killed
// mid-write (kill -9 during a registration left an 18.9 MB clip that no
// quota counted; issue 29 item 9). Replicas may share the directory, so only
// files older than any write in progress are removed.
constexpr auto kStaleTemporaryAge = std::chrono::minutes(10);

void RemoveStaleTemporaries(const fs::path& dir,
                            std::vector<std::string>* removed) {
  std::error_code ec;
  const auto now = fs::file_time_type::clock::now();
  for (auto it = fs::directory_iterator(dir, ec);
       !ec && it != fs::directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.find(".tmp.") == std::string::npos) continue;
    std::error_code file_ec;
    if (!it->is_regular_file(file_ec)) continue;
    const auto written = fs::last_write_time(it->path(), file_ec);
    if (file_ec || now - written < kStaleTemporaryAge) continue;
    const uintmax_t bytes = fs::file_size(it->path(), file_ec);
    if (fs::remove(it->path(), file_ec)) {
      removed->push_back(absl::StrCat(it->path().string(), ": removed, ", bytes,
                                      " bytes left by an interrupted write"));
    }
  }
}

}  // namespace bank

using bank::kClipsDir;
using bank::kManifestMagic;
using bank::kMaxManifestBytes;
using bank::ListDirectory;
using bank::ReadSmallFile;

absl::Status StyleRegistry::LockBankDirectory() {
  if (options_.bank_dir.empty() || lock_fd_ >= 0) return absl::OkStatus();
  const std::string path = (fs::path(options_.bank_dir) / kLockFile).string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("--bank-dir: cannot open its lock file ", path, ": ",
                     std::strerror(errno)));
  }
  const bool shared = options_.bank_dir_shared;
  if (::flock(fd, (shared ? LOCK_SH : LOCK_EX) | LOCK_NB) != 0) {
    const int err = errno;
    // The holder wrote "<pid> exclusive|shared" when it took the lock.
    char buffer[64] = {};
    const ssize_t n = ::pread(fd, buffer, sizeof(buffer) - 1, 0);
    ::close(fd);
    if (err != EWOULDBLOCK) {
      return absl::UnavailableError(absl::StrCat(
          "--bank-dir: cannot lock ", path, ": ", std::strerror(err)));
    }
    std::vector<std::string> holder =
        absl::StrSplit(absl::StripAsciiWhitespace(absl::string_view(
                           buffer, n > 0 ? static_cast<size_t>(n) : size_t{0})),
                       ' ', absl::SkipEmpty());
    int64_t pid = 0;
    if (holder.empty() || !absl::SimpleAtoi(holder[0], &pid)) pid = 0;
    const std::string who =
        pid > 0 ? absl::StrCat("pid ", pid) : std::string("pid unknown");
    const bool holder_shared = holder.size() > 1 && holder[1] == "shared";
    const std::string why =
        "two servers writing one bank directory unawares give one name to "
        "different styles, and one loses it at restart";
    if (shared) {
      return absl::FailedPreconditionError(absl::StrCat(
          "--bank-dir ", options_.bank_dir,
          " is in use by another gestyle-server (", who,
          ") that holds it alone (started without --bank-dir-shared); ", why,
          ": give this server its own --bank-dir, or start every server "
          "that shares it with --bank-dir-shared"));
    }
    return absl::FailedPreconditionError(absl::StrCat(
        "--bank-dir ", options_.bank_dir,
        " is in use by another gestyle-server (", who,
        holder_shared ? ", one of the servers sharing it with --bank-dir-shared"
                      : "",
        "); ", why,
        ": give each server its own --bank-dir (or, for replicas meant to "
        "share one volume, start every one of them with --bank-dir-shared)"));
  }
  // Names this process for a server that is refused: the last to lock it.
  const std::string me =
      absl::StrCat(::getpid(), shared ? " shared\n" : " exclusive\n");
  if (::ftruncate(fd, 0) != 0 || ::pwrite(fd, me.data(), me.size(), 0) !=
                                     static_cast<ssize_t>(me.size())) {
    LogEvent(LogLevel::kWarning, "bank_lock_pid_not_written",
             {{"path", path}, {"reason", std::string(std::strerror(errno))}});
  }
  lock_fd_ = fd;
  return absl::OkStatus();
}

bool StyleRegistry::RemoveFiles(const std::string& id) {
  // The style's clips go too, unless another stored style uses them. Within
  // this process files_mu_ orders this against Persist; replicas sharing the
  // directory are not coordinated, so one registering a style that shares
  // a clip while another deletes may need to register it again.
  auto clip_lines = [](const std::string& manifest) {
    std::vector<std::string> digests;
    for (absl::string_view line : absl::StrSplit(manifest, '\n')) {
      if (absl::ConsumePrefix(&line, "clip ") && IsClipDigest(line)) {
        digests.emplace_back(line);
      }
    }
    return digests;
  };
  absl::StatusOr<std::string> manifest =
      ReadSmallFile(ManifestPath(id), kMaxManifestBytes);
  std::error_code ec;
  const bool found = fs::remove(ManifestPath(id), ec);
  if (!manifest.ok()) return found;
  const std::vector<std::string> own = clip_lines(*manifest);
  if (own.empty()) return found;
  absl::flat_hash_set<std::string> used;
  absl::StatusOr<std::vector<fs::directory_entry>> entries =
      ListDirectory(options_.bank_dir);
  if (!entries.ok()) return found;  // keep the clips when unsure
  for (const fs::directory_entry& e : *entries) {
    if (e.path().extension() != ".style") continue;
    absl::StatusOr<std::string> other =
        ReadSmallFile(e.path(), kMaxManifestBytes);
    if (!other.ok()) continue;
    for (std::string& d : clip_lines(*other)) used.insert(std::move(d));
  }
  for (const std::string& d : own) {
    if (!used.contains(d)) fs::remove(ClipPath(d), ec);
  }
  return found;
}

void StyleRegistry::TrackStored(const std::string& id, uint64_t manifest_bytes,
                                const StyleRecord& record,
                                const ClipTexts& clips) {
  if (options_.bank_dir.empty()) return;
  absl::MutexLock lock(&disk_mu_);
  auto [it, inserted] = stored_.try_emplace(id);
  StoredFiles& f = it->second;
  if (!inserted) {
    disk_lru_.splice(disk_lru_.begin(), disk_lru_, f.lru);
    return;
  }
  f.manifest_bytes = manifest_bytes;
  f.clip_digests = record.clip_digests;
  disk_bytes_ += manifest_bytes;
  for (size_t k = 0; k < f.clip_digests.size() && k < clips.size(); ++k) {
    StoredClip& c = stored_clips_[f.clip_digests[k]];
    if (c.styles++ == 0) {
      c.bytes = clips[k]->size();
      disk_bytes_ += c.bytes;
    }
  }
  disk_lru_.push_front(id);
  f.lru = disk_lru_.begin();
}

void StyleRegistry::TouchStored(const std::string& id) {
  if (options_.bank_dir.empty()) return;
  absl::MutexLock lock(&disk_mu_);
  auto it = stored_.find(id);
  if (it != stored_.end()) {
    disk_lru_.splice(disk_lru_.begin(), disk_lru_, it->second.lru);
  }
}

void StyleRegistry::UntrackStored(const std::string& id) {
  absl::MutexLock lock(&disk_mu_);
  auto it = stored_.find(id);
  if (it == stored_.end()) return;
  const StoredFiles& f = it->second;
  disk_bytes_ -= f.manifest_bytes;
  for (const std::string& d : f.clip_digests) {
    auto c = stored_clips_.find(d);
    if (c == stored_clips_.end()) continue;
    if (--c->second.styles == 0) {
      disk_bytes_ -= c->second.bytes;
      stored_clips_.erase(c);
    }
  }
  disk_lru_.erase(f.lru);
  stored_.erase(it);
  pinned_.erase(id);
}

void StyleRegistry::EnforceQuota(const std::string& keep) {
  const uint64_t quota = options_.bank_dir_max_bytes;
  if (quota == 0) return;
  for (;;) {
    std::string victim;
    uint64_t bytes = 0;
    {
      absl::MutexLock lock(&disk_mu_);
      if (disk_bytes_ <= quota) return;
      for (auto it = disk_lru_.rbegin(); it != disk_lru_.rend(); ++it) {
        if (*it != keep && !pinned_.contains(*it)) {
          victim = *it;
          break;
        }
      }
      if (victim.empty()) {
        LogEvent("bank_over_quota",
                 {{"style", keep},
                  {"bytes", static_cast<int64_t>(disk_bytes_)},
                  {"quota", static_cast<int64_t>(quota)}});
        return;
      }
      bytes = disk_bytes_;
    }
    {
      absl::MutexLock lock(&mu_);
      Forget(victim);
      ++stats_.disk_evictions;
    }
    RemoveFiles(victim);
    UntrackStored(victim);
    LogEvent("bank_style_evicted", {{"style", victim},
                                    {"bytes", static_cast<int64_t>(bytes)},
                                    {"quota", static_cast<int64_t>(quota)}});
  }
}

uint64_t StyleRegistry::bank_dir_bytes() {
  absl::MutexLock lock(&disk_mu_);
  return disk_bytes_;
}

// Only ever called with ids that passed IsStyleId and digests that passed
// IsClipDigest (or were computed here).
std::string StyleRegistry::ManifestPath(const std::string& id) const {
  return (fs::path(options_.bank_dir) / (id + ".style")).string();
}
std::string StyleRegistry::ClipPath(const std::string& digest) const {
  return (fs::path(options_.bank_dir) / kClipsDir / (digest + ".bvh")).string();
}

absl::Status StyleRegistry::Persist(const StyleRecord& record,
                                    const ClipTexts& clips) {
  if (options_.bank_dir.empty()) return absl::OkStatus();
  absl::MutexLock lock(&files_mu_);
  std::error_code ec;
  fs::create_directories(fs::path(options_.bank_dir) / kClipsDir, ec);
  // Clips this call adds, removed again when the style cannot be stored:
  // on a full disk they would only take the space another write needs.
  std::vector<std::string> added;
  auto failed = [&](const absl::Status& s) {
    for (const std::string& path : added) {
      std::error_code ignored;
      fs::remove(path, ignored);
    }
    LogEvent("bank_write_failed",
             {{"style", record.id}, {"reason", std::string(s.message())}});
    return s;
  };
  // Clips before the manifest: whoever sees the manifest finds its clips.
  for (size_t k = 0; k < clips.size(); ++k) {
    const std::string path = ClipPath(record.clip_digests[k]);
    const bool existed = fs::exists(path, ec);
    if (absl::Status s = WriteFileAtomically(path, *clips[k]); !s.ok()) {
      return failed(s);
    }
    if (!existed) added.push_back(path);
  }
  std::string manifest =
      absl::StrCat(kManifestMagic, "\nmodel ", model_->id(), "\nname ",
                   absl::CEscape(record.name), "\n");
  for (const std::string& d : record.clip_digests) {
    absl::StrAppend(&manifest, "clip ", d, "\n");
  }
  if (absl::Status s = WriteFileAtomically(ManifestPath(record.id), manifest);
      !s.ok()) {
    return failed(s);
  }
  TrackStored(record.id, manifest.size(), record, clips);
  EnforceQuota(record.id);
  return absl::OkStatus();
}

absl::StatusOr<StyleRegistry::Stored> StyleRegistry::ReadStored(
    const std::string& id) const {
  if (options_.bank_dir.empty() || !IsStyleId(id)) {
    return absl::NotFoundError(absl::StrCat("style '", QuoteId(id), "'"));
  }
  const std::string path = ManifestPath(id);
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such file"));
  }
  absl::StatusOr<std::string> manifest = ReadSmallFile(path, kMaxManifestBytes);
  if (!manifest.ok()) {
    return absl::DataLossError(std::string(manifest.status().message()));
  }
  auto corrupt = [&path](int line, absl::string_view why) {
    return absl::DataLossError(absl::StrCat(path, ":", line, ": ", why));
  };
  Stored out;
  out.record.id = id;
  out.manifest_bytes = manifest->size();
  std::vector<absl::string_view> lines = absl::StrSplit(*manifest, '\n');
  if (lines.empty() || lines[0] != kManifestMagic) {
    return corrupt(1, absl::StrCat("expected '", kManifestMagic, "'"));
  }
  std::string model_id;
  absl::flat_hash_set<absl::string_view> seen;
  for (size_t n = 1; n < lines.size(); ++n) {
    absl::string_view line = lines[n];
    const int at = static_cast<int>(n) + 1;
    if (line.empty() && n + 1 == lines.size()) break;  // final newline
    if (absl::ConsumePrefix(&line, "model ")) {
      model_id = std::string(line);
    } else if (absl::ConsumePrefix(&line, "name ")) {
      std::string error;
      if (!absl::CUnescape(line, &out.record.name, &error)) {
        return corrupt(at, absl::StrCat("name: ", error));
      }
    } else if (absl::ConsumePrefix(&line, "clip ")) {
      if (!IsClipDigest(line)) return corrupt(at, "not a clip digest");
      if (!seen.insert(line).second) return corrupt(at, "clip listed twice");
      out.record.clip_digests.emplace_back(line);
    } else {
      return corrupt(at, "unknown line");
    }
  }
  if (model_id != model_->id()) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": built with model '", model_id,
                     "', this server runs '", model_->id(), "'"));
  }
  if (out.record.clip_digests.empty() ||
      out.record.clip_digests.size() >
          static_cast<size_t>(stylize::kMaxStyleClips)) {
    return corrupt(
        static_cast<int>(lines.size()),
        absl::StrCat(out.record.clip_digests.size(), " clips, expected 1..",
                     stylize::kMaxStyleClips));
  }
  std::sort(out.record.clip_digests.begin(), out.record.clip_digests.end());
  // The id is recomputed from the bytes read, never taken from the file
  // name: an edited clip or a hand-made manifest does not pass.
  uint64_t total = 0;
  for (const std::string& digest : out.record.clip_digests) {
    const std::string clip_path = ClipPath(digest);
    absl::StatusOr<std::string> text =
        ReadSmallFile(clip_path, options_.max_clip_bytes - total);
    if (!text.ok()) {
      return absl::DataLossError(std::string(text.status().message()));
    }
    if (ClipDigest(*text) != digest) {
      return absl::DataLossError(absl::StrCat(
          clip_path, ": the content does not match its name (modified)"));
    }
    total += text->size();
    out.clips.push_back(std::make_shared<const std::string>(*std::move(text)));
  }
  const std::string actual = StyleIdOf(model_->id(), out.record.clip_digests);
  if (actual != id) {
    return absl::DataLossError(absl::StrCat(path, ": its clips make style ",
                                            actual, ", not the file's name"));
  }
  return out;
}

absl::Status StyleRegistry::PersistName(const std::string& id) {
  if (options_.bank_dir.empty()) return absl::OkStatus();
  absl::MutexLock files_lock(&files_mu_);
  absl::StatusOr<std::string> manifest =
      ReadSmallFile(ManifestPath(id), kMaxManifestBytes);
  // Deleted meanwhile, or never written (a style kept in memory only).
  if (!manifest.ok()) return absl::OkStatus();
  std::string name;
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it == entries_.end()) return absl::OkStatus();
    name = it->second.record.name;
  }
  std::string out;
  for (absl::string_view line : absl::StrSplit(*manifest, '\n')) {
    if (line.empty()) continue;
    if (absl::StartsWith(line, "name ")) {
      absl::StrAppend(&out, "name ", absl::CEscape(name), "\n");
    } else {
      absl::StrAppend(&out, line, "\n");
    }
  }
  if (absl::Status s = WriteFileAtomically(ManifestPath(id), out); !s.ok()) {
    LogEvent("bank_write_failed",
             {{"style", id}, {"reason", std::string(s.message())}});
    return s;
  }
  return absl::OkStatus();
}

}  // namespace gestyle::server
