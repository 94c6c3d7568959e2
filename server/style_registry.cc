#include "style_registry.h"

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
#include <tuple>
#include <utility>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "gestyle/motion/bvh.h"
#include "log.h"
#include "style_id.h"

namespace gestyle::server {
namespace fs = std::filesystem;

namespace {

// Bank directory layout (DESIGN.md "Style bank"):
//   clips/<digest>.bvh  each clip once, named by the SHA-256 of its bytes;
//   <id>.style          a manifest: kManifestMagic, then "model <id>",
//                       "name <C-escaped name>" and one "clip <digest>" line
//                       per clip.
// Everything a style needs is content-addressed, so a restart or another
// replica rebuilds it, and every load recomputes the id from the clips read.
constexpr char kClipsDir[] = "clips";
constexpr char kManifestMagic[] = "gestyle-style 1";
constexpr uint64_t kMaxManifestBytes = 64 << 10;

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

// Writes through a temporary name unique to this process and call, then
// renames: a replica sharing the directory never reads a half-written
// file, and two writers of the same content-addressed file do not clash.
// The data is on disk (fsync) before the rename, so a registration that
// was acknowledged survives a crash. ResourceExhausted when the disk, the
// quota or the file-size limit is full, Unavailable for another failure;
// both name the path and the system's reason.
absl::Status WriteFileAtomically(const fs::path& path, absl::string_view data) {
  static std::atomic<uint64_t> counter{0};
  const fs::path tmp =
      path.string() + absl::StrCat(".tmp.", ::getpid(), ".", ++counter);
  auto failed = [&tmp](const fs::path& where, int err) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    const std::string why =
        absl::StrCat(where.string(), ": ", std::strerror(err));
    // A full disk, a full quota, or the process's file-size limit.
    return err == ENOSPC || err == EDQUOT || err == EFBIG
               ? absl::ResourceExhaustedError(why)
               : absl::UnavailableError(why);
  };
  const int fd =
      ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return failed(tmp, errno);
  size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int err = n < 0 ? errno : EIO;
      ::close(fd);
      return failed(tmp, err);
    }
    done += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    return failed(tmp, err);
  }
  if (::close(fd) != 0) return failed(tmp, errno);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return failed(path, ec.value());
  return absl::OkStatus();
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

bool IsValidUtf8(absl::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    int more;
    uint32_t cp;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xe0) == 0xc0) {
      more = 1;
      cp = c & 0x1f;
    } else if ((c & 0xf0) == 0xe0) {
      more = 2;
      cp = c & 0x0f;
    } else if ((c & 0xf8) == 0xf0) {
      more = 3;
      cp = c & 0x07;
    } else {
      return false;
    }
    if (i + more >= s.size()) return false;  // truncated sequence
    for (int k = 1; k <= more; ++k) {
      const auto b = static_cast<unsigned char>(s[i + k]);
      if ((b & 0xc0) != 0x80) return false;
      cp = (cp << 6) | (b & 0x3f);
    }
    // Overlong forms, UTF-16 surrogates and values past U+10FFFF are not
    // UTF-8 (RFC 3629).
    static constexpr uint32_t kMin[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[more] || (cp >= 0xd800 && cp <= 0xdfff) || cp > 0x10ffff) {
      return false;
    }
    i += more + 1;
  }
  return true;
}

}  // namespace

absl::Status CheckStyleName(absl::string_view name, absl::string_view field) {
  if (name.size() > kMaxStyleNameBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", name.size(), " bytes exceeds the limit of ",
                     kMaxStyleNameBytes));
  }
  if (!IsValidUtf8(name)) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": not valid UTF-8"));
  }
  // Names are printed by clients and logged: control characters (C0, DEL,
  // C1) and bidirectional overrides would reach a terminal raw (issue 29
  // item 9: ESC, BEL, CR, NUL, bidi accepted and echoed by `styles list`).
  for (size_t i = 0; i < name.size();) {
    const unsigned char b = static_cast<unsigned char>(name[i]);
    const int len = b < 0x80 ? 1 : b < 0xE0 ? 2 : b < 0xF0 ? 3 : 4;
    uint32_t cp = len == 1   ? b
                  : len == 2 ? b & 0x1Fu
                  : len == 3 ? b & 0x0Fu
                             : b & 0x07u;
    for (int k = 1; k < len; ++k) {
      cp = (cp << 6) | (static_cast<unsigned char>(name[i + k]) & 0x3Fu);
    }
    const bool control = cp < 0x20 || (cp >= 0x7F && cp <= 0x9F);
    const bool bidi = cp == 0x061C || cp == 0x200E || cp == 0x200F ||
                      (cp >= 0x202A && cp <= 0x202E) ||
                      (cp >= 0x2066 && cp <= 0x2069);
    if (control || bidi) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: character U+%04X at byte %d is a %s; names are printable "
          "text",
          field, cp, i,
          control ? "control character" : "bidirectional formatting mark"));
    }
    i += static_cast<size_t>(len);
  }
  if (IsStyleId(name)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": '", name, "' looks like a style id (", kStyleIdDigits,
        " lower-case hex digits), and a name is used wherever an id is; "
        "choose another name"));
  }
  return absl::OkStatus();
}

struct StyleRegistry::Candidate {
  ClipText text;
  std::string digest;
  std::string source;  // names the clip in errors
};

StyleRegistry::StyleRegistry(std::shared_ptr<const model::Model> model,
                             Options options)
    : model_(std::move(model)), options_(std::move(options)) {
  if (!options_.bank_dir.empty()) {
    std::error_code ec;
    fs::create_directories(fs::path(options_.bank_dir) / kClipsDir, ec);
  }
}

StyleRegistry::~StyleRegistry() {
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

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

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::Build(
    const model::Model& model, const std::vector<Candidate>& candidates,
    StyleRecord* record) const {
  std::vector<motion::Motion> clips;
  clips.reserve(candidates.size());
  uint64_t text_bytes = 0;
  for (const Candidate& c : candidates) {
    absl::StatusOr<motion::Motion> clip = motion::ParseBvh(*c.text, c.source);
    if (!clip.ok()) return clip.status();
    clips.push_back(*std::move(clip));
    text_bytes += c.text->size();
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(model, absl::MakeConstSpan(clips));
  if (!style.ok()) {
    // Name the clip as the caller knows it: core numbers the clips of a
    // library by their index in the span ("style clip K: ").
    absl::string_view message = style.status().message();
    absl::string_view rest = message;
    std::string source = candidates.size() == 1 ? candidates[0].source : "";
    if (absl::ConsumePrefix(&rest, "style clip ")) {
      const size_t colon = rest.find(": ");
      int k = -1;
      if (colon != absl::string_view::npos &&
          absl::SimpleAtoi(rest.substr(0, colon), &k) && k >= 0 &&
          k < static_cast<int>(candidates.size())) {
        source = candidates[k].source;
        message = rest.substr(colon + 2);
      }
    }
    if (source.empty()) return style.status();
    return absl::Status(style.status().code(),
                        absl::StrCat(source, ": ", message));
  }
  const stylize::Style& s = **style;
  record->frames = s.frames;
  record->fps = s.fps;
  record->duration_seconds = s.duration_seconds;
  record->clips = s.num_clips();
  record->tokens = s.num_tokens();
  // The clip text stays in memory with the bank (composition needs it), so
  // it counts against the cache budget too.
  record->bank_bytes = s.bytes() + text_bytes;
  record->clip_digests.clear();
  for (const Candidate& c : candidates)
    record->clip_digests.push_back(c.digest);
  return style;
}

namespace {

// A bank write's failure as a client sees it: its code (ResourceExhausted
// for a full disk, else Unavailable) and the system's reason, without the
// path (WriteFileAtomically's message ends ": <reason>").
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

}  // namespace

absl::StatusOr<StyleRegistry::Registered> StyleRegistry::Register(
    const std::string& name, const std::string& bvh_text) {
  const ClipView clip{bvh_text, name.empty() ? absl::string_view("<request>")
                                             : absl::string_view(name)};
  return Register(name, absl::MakeConstSpan(&clip, 1));
}

absl::StatusOr<StyleRegistry::Registered> StyleRegistry::Register(
    const std::string& given_name, absl::Span<const ClipView> clips,
    absl::Span<const std::string> compose_style_ids, bool name_is_default,
    Persistence persistence, bool may_rename) {
  std::string name = given_name;
  if (absl::Status s = CheckStyleName(name, "name"); !s.ok()) return s;
  if (clips.empty() && compose_style_ids.empty()) {
    return absl::InvalidArgumentError("a style needs at least one clip");
  }
  const uint64_t limit = options_.max_clip_bytes;
  uint64_t total = 0;
  for (const ClipView& c : clips) total += c.text.size();
  if (total > limit) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "style clips of ", total, " bytes in all exceed the limit of ", limit));
  }
  // A clip given twice (or shared by composed styles) counts once: the
  // style is the set of its clips, as its id is.
  std::vector<Candidate> candidates;
  absl::flat_hash_set<std::string> seen;
  const bool single = clips.size() == 1 && compose_style_ids.empty();
  for (size_t k = 0; k < clips.size(); ++k) {
    std::string source =
        !clips[k].source.empty()
            ? std::string(clips[k].source)
            : (single && !name.empty() ? name : absl::StrCat("clip ", k));
    if (clips[k].text.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": empty clip"));
    }
    std::string digest = ClipDigest(clips[k].text);
    if (!seen.insert(digest).second) continue;
    candidates.push_back({std::make_shared<const std::string>(clips[k].text),
                          std::move(digest), std::move(source)});
  }
  for (size_t i = 0; i < compose_style_ids.size(); ++i) {
    const std::string field = absl::StrCat("compose_style_ids[", i, "]");
    absl::StatusOr<std::string> resolved = Resolve(compose_style_ids[i], field);
    if (!resolved.ok()) return resolved.status();
    const std::string& id = *resolved;
    absl::StatusOr<ClipTexts> texts = ClipsOf(id, field);
    if (!texts.ok()) return texts.status();
    for (size_t j = 0; j < texts->size(); ++j) {
      std::string digest = ClipDigest(*(*texts)[j]);
      if (!seen.insert(digest).second) continue;
      total += (*texts)[j]->size();
      candidates.push_back({(*texts)[j], std::move(digest),
                            absl::StrCat(field, " ('", id, "') clip ", j)});
    }
  }
  if (total > limit) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the composed style's clips of ", total,
                     " bytes in all exceed the limit of ", limit));
  }
  if (candidates.size() > static_cast<size_t>(stylize::kMaxStyleClips)) {
    return absl::InvalidArgumentError(
        absl::StrCat("a style library holds at most ", stylize::kMaxStyleClips,
                     " clips; this one has ", candidates.size()));
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const Candidate& a, const Candidate& b) {
              return a.digest < b.digest;
            });
  std::vector<std::string> digests;
  for (const Candidate& c : candidates) digests.push_back(c.digest);
  const std::string id = StyleIdOf(model_->id(), digests);
  std::string previous_name;  // of the entry, when there is one
  bool pinned = false;        // from --styles-dir: its name is fixed
  {
    absl::MutexLock lock(&disk_mu_);
    pinned = pinned_.contains(id);
  }
  {
    absl::ReleasableMutexLock lock(&mu_);
    if (name_is_default && !name.empty()) {
      // Only for a new style, and only when free.
      auto holder = names_.find(name);
      if (entries_.contains(id) ||
          (holder != names_.end() && holder->second != id)) {
        name.clear();
      }
    }
    if (!name.empty()) {
      auto holder = names_.find(name);
      if (holder != names_.end() && holder->second != id) {
        return absl::AlreadyExistsError(absl::StrCat(
            "name: '", name, "' is the name of style ", holder->second,
            "; choose another name, or rename or delete that style"));
      }
    }
    auto it = entries_.find(id);
    if (it != entries_.end()) previous_name = it->second.record.name;
    // Clients rely on the operator's names (issue 29 items 7 and 12: a
    // registration renamed a preloaded style and the README's example
    // stopped resolving).
    if (pinned && !name.empty() && !previous_name.empty() &&
        name != previous_name) {
      return absl::FailedPreconditionError(absl::StrCat(
          "name: style ", id, " is '", previous_name,
          "' from the server's --styles-dir, whose names are fixed; "
          "register other clips to make a style of your own"));
    }
    // Other clients may rely on a style's name: only an admin renames
    // (issue 29 item 7).
    if (!may_rename && !name.empty() && !previous_name.empty() &&
        name != previous_name) {
      return absl::PermissionDeniedError(absl::StrCat(
          "name: style ", id, " is '", previous_name, "'; renaming it to '",
          name,
          "' needs a token of scope admin (other clients may rely on its "
          "name); register it without a name, or under its own"));
    }
    if (it != entries_.end() && it->second.style != nullptr) {
      ++stats_.hits;
      Registered existing{it->second.record, false, false, ""};
      const bool renamed = !name.empty() && name != previous_name;
      if (renamed) {
        StyleRecord& record = it->second.record;
        record.name = name;
        IndexName(previous_name, &record);
        // A style without a name is named, not renamed.
        existing = {record, false, !previous_name.empty(), previous_name};
      }
      lock.Release();
      TouchStored(id);
      if (renamed) {
        if (absl::Status s = PersistName(id);
            !s.ok() && persistence == Persistence::kRequired) {
          // Not acknowledged unless stored: the old name comes back.
          absl::MutexLock relock(&mu_);
          auto again = entries_.find(id);
          if (again != entries_.end() && again->second.record.name == name) {
            again->second.record.name = previous_name;
            IndexName(name, &again->second.record);
          }
          return NotStored(s, "renamed");
        }
        LogEvent("style_renamed",
                 {{"style", id}, {"from", previous_name}, {"to", name}});
      }
      return existing;
    }
    // Reserved while the style builds (see names_).
    if (!name.empty()) names_[name] = id;
  }
  auto release_name = [this, &name, &id] {
    if (name.empty()) return;
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it == entries_.end() || it->second.record.name != name) {
      UnindexName(name, id);
    }
  };
  StyleRecord record;
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Build(candidates, &record);
  if (!style.ok()) {
    release_name();
    return style.status();
  }
  record.id = id;
  record.name = name.empty() ? previous_name : name;
  ClipTexts texts;
  for (Candidate& c : candidates) texts.push_back(std::move(c.text));
  if (absl::Status s = Persist(record, texts);
      !s.ok() && persistence == Persistence::kRequired) {
    // Never acknowledged unless stored (issue 29 item 6: on a full disk
    // every registration answered OK and 11 of 16 were gone at restart).
    release_name();
    return NotStored(s, "registered");
  }
  Registered out;
  {
    absl::MutexLock lock(&mu_);
    const bool existed = entries_.contains(id);
    Insert(record, *std::move(style), std::move(texts));
    out.record = entries_.at(id).record;
    out.newly_created = !existed;
  }
  // Registered again (evicted, or concurrently) under another name.
  if (!previous_name.empty() && out.record.name != previous_name) {
    out.renamed = true;
    out.previous_name = previous_name;
    LogEvent("style_renamed",
             {{"style", id}, {"from", previous_name}, {"to", out.record.name}});
  }
  // Renamed concurrently: logged when it cannot be stored.
  if (out.record.name != record.name) PersistName(id).IgnoreError();
  return out;
}

absl::StatusOr<std::string> StyleRegistry::Resolve(absl::string_view id_or_name,
                                                   absl::string_view field) {
  if (IsStyleId(id_or_name)) return std::string(id_or_name);
  if (id_or_name.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": empty; give a style id or name"));
  }
  if (id_or_name.size() > kMaxStyleNameBytes || !IsValidUtf8(id_or_name)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": '", QuoteId(id_or_name), "' is neither a style id (",
        kStyleIdDigits, " lower-case hex digits) nor a style name (",
        kMaxStyleNameBytes, " bytes of UTF-8 at most)"));
  }
  {
    absl::MutexLock lock(&mu_);
    auto it = names_.find(id_or_name);
    if (it != names_.end()) return it->second;
  }
  return absl::NotFoundError(
      absl::StrCat(field, ": no style is named '", QuoteId(id_or_name),
                   "' on this server (nor is it a style id: ", kStyleIdDigits,
                   " lower-case hex digits)"));
}

absl::Status StyleRegistry::RegisterDirectory(const std::string& dir) {
  absl::StatusOr<std::vector<fs::directory_entry>> entries = ListDirectory(dir);
  if (!entries.ok()) return entries.status();
  // Reads the *.bvh files of `files` (a library when more than one) and
  // registers them as style `name`.
  auto register_files = [this](const std::string& name,
                               const std::vector<fs::path>& files) {
    if (absl::Status s = CheckStyleName(name, files.front().string());
        !s.ok()) {
      return s;
    }
    std::vector<std::string> texts;
    uint64_t total = 0;
    for (const fs::path& file : files) {
      absl::StatusOr<std::string> text =
          ReadSmallFile(file, options_.max_clip_bytes - total);
      if (!text.ok()) return text.status();
      total += text->size();
      texts.push_back(*std::move(text));
    }
    std::vector<std::string> sources;
    std::vector<ClipView> clips;
    for (size_t k = 0; k < files.size(); ++k)
      sources.push_back(files[k].string());
    for (size_t k = 0; k < files.size(); ++k)
      clips.push_back({texts[k], sources[k]});
    // The operator's styles are read from --styles-dir at every start: a
    // bank directory that cannot take them (a full disk) does not stop the
    // server.
    absl::StatusOr<Registered> r =
        Register(name, clips, {}, false, Persistence::kBestEffort);
    if (absl::IsAlreadyExists(r.status())) {
      // The operator's folder names its styles: a style from the bank
      // directory holding the name gives it up.
      std::string holder;
      {
        absl::MutexLock lock(&mu_);
        auto it = names_.find(name);
        if (it != names_.end()) {
          holder = it->second;
          auto entry = entries_.find(holder);
          if (entry != entries_.end()) entry->second.record.name.clear();
          names_.erase(it);
        }
      }
      r = Register(name, clips, {}, false, Persistence::kBestEffort);
      if (!holder.empty()) {
        // Logged when it fails; the name is the folder's either way.
        PersistName(holder).IgnoreError();
        LogEvent("style_name_taken", {{"style", holder},
                                      {"name", name},
                                      {"by", r.ok() ? r->record.id : ""}});
      }
    }
    if (!r.ok()) return r.status();
    absl::MutexLock lock(&disk_mu_);
    pinned_.insert(r->record.id);
    return absl::OkStatus();
  };
  for (const fs::directory_entry& e : *entries) {
    const fs::path& path = e.path();
    std::error_code ec;
    if (IsRegularFile(e) && path.extension() == ".bvh") {
      if (absl::Status s = register_files(path.stem().string(), {path});
          !s.ok()) {
        return s;
      }
    } else if (e.is_directory(ec) &&
               !absl::StartsWith(path.filename().string(), ".")) {
      absl::StatusOr<std::vector<fs::directory_entry>> inner =
          ListDirectory(path);
      if (!inner.ok()) return inner.status();
      std::vector<fs::path> files;
      for (const fs::directory_entry& f : *inner) {
        if (IsRegularFile(f) && f.path().extension() == ".bvh") {
          files.push_back(f.path());
        }
      }
      if (files.empty()) {
        return absl::InvalidArgumentError(absl::StrCat(
            path.string(), ": a style library folder with no .bvh files"));
      }
      if (absl::Status s = register_files(path.filename().string(), files);
          !s.ok()) {
        return s;
      }
    }
  }
  return absl::OkStatus();
}

namespace {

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

}  // namespace

int StyleRegistry::LoadBankDirectory(std::vector<std::string>* skipped) {
  if (options_.bank_dir.empty()) return 0;
  RemoveStaleTemporaries(options_.bank_dir, skipped);
  RemoveStaleTemporaries(fs::path(options_.bank_dir) / kClipsDir, skipped);
  absl::StatusOr<std::vector<fs::directory_entry>> entries =
      ListDirectory(options_.bank_dir);
  if (!entries.ok()) {
    skipped->push_back(std::string(entries.status().message()));
    return 0;
  }
  int loaded = 0;
  for (const fs::directory_entry& e : *entries) {
    if (!IsRegularFile(e)) continue;
    const fs::path& file = e.path();
    const std::string stem = file.stem().string();
    if (file.extension() == ".bvh") {
      // Clips live under clips/; one here is from the layout of 16-digit
      // ids, or dropped in by hand, and is served under no id.
      skipped->push_back(
          absl::StrCat(file.string(),
                       ": not a style manifest (a clip from an older "
                       "release? register it again)"));
      continue;
    }
    if (file.extension() != ".style") continue;
    if (!IsStyleId(stem)) {
      skipped->push_back(
          absl::StrCat(file.string(), ": the name is not a style id"));
      continue;
    }
    absl::StatusOr<Stored> stored = ReadStored(stem);
    if (!stored.ok()) {
      skipped->push_back(std::string(stored.status().message()));
      continue;
    }
    std::vector<Candidate> candidates;
    for (size_t k = 0; k < stored->clips.size(); ++k) {
      const std::string& digest = stored->record.clip_digests[k];
      candidates.push_back({stored->clips[k], digest, ClipPath(digest)});
    }
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        Build(candidates, &stored->record);
    if (!style.ok()) {
      skipped->push_back(
          absl::StrCat(file.string(), ": ", style.status().message()));
      continue;
    }
    TrackStored(stem, stored->manifest_bytes, stored->record, stored->clips);
    const std::string name = stored->record.name;
    absl::MutexLock lock(&mu_);
    Insert(std::move(stored->record), *std::move(style),
           std::move(stored->clips));
    if (!name.empty() && entries_.at(stem).record.name != name) {
      skipped->push_back(absl::StrCat(file.string(), ": its name '", name,
                                      "' is style ", names_.at(name),
                                      "'s; loaded without a name"));
    }
    ++loaded;
  }
  {
    // A directory over a (lowered) quota is brought within it at start.
    absl::MutexLock lock(&files_mu_);
    EnforceQuota("");
  }
  return loaded;
}

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::Get(
    const std::string& id) {
  if (absl::Status s = CheckStyleId(id, "style_id"); !s.ok()) return s;
  {
    absl::ReleasableMutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end() && it->second.style != nullptr) {
      ++stats_.hits;
      lru_.splice(lru_.begin(), lru_, it->second.lru);
      std::shared_ptr<const stylize::Style> style = it->second.style;
      lock.Release();
      TouchStored(id);
      return style;
    }
    ++stats_.misses;
  }
  // Evicted, or registered by an earlier run / another replica sharing the
  // bank directory: rebuild from the stored clips (outside the lock).
  StyleRecord record;
  ClipTexts clips;
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Rebuild(id, &record, &clips);
  if (!style.ok()) return style.status();
  absl::MutexLock lock(&mu_);
  Insert(std::move(record), *style, std::move(clips));
  return *style;
}

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::Rebuild(
    const std::string& id, StyleRecord* record, ClipTexts* clips) {
  // What went wrong on disk goes to the server's log; the caller learns
  // only what it may know: not registered, or stored but unusable.
  auto refuse = [&id](const absl::Status& why) {
    LogEvent("stored_style_refused",
             {{"style", id}, {"reason", std::string(why.message())}});
    if (why.code() == absl::StatusCode::kFailedPrecondition) {
      return absl::FailedPreconditionError(absl::StrCat(
          "stored style '", QuoteId(id), "' was built with another model"));
    }
    return absl::DataLossError(
        absl::StrCat("stored style '", QuoteId(id),
                     "' is corrupt (it does not match its id); register "
                     "its clips again"));
  };
  absl::StatusOr<Stored> stored = ReadStored(id);
  if (!stored.ok()) {
    if (stored.status().code() == absl::StatusCode::kNotFound) {
      return absl::NotFoundError(absl::StrCat(
          "style '", QuoteId(id), "' is not registered on this server"));
    }
    return refuse(stored.status());
  }
  std::vector<Candidate> candidates;
  for (size_t k = 0; k < stored->clips.size(); ++k) {
    const std::string& digest = stored->record.clip_digests[k];
    candidates.push_back({stored->clips[k], digest,
                          absl::StrCat("stored clip ", digest.substr(0, 16))});
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Build(candidates, &stored->record);
  if (!style.ok()) {
    LogEvent("stored_style_refused",
             {{"style", id},
              {"path", ManifestPath(id)},
              {"reason", std::string(style.status().message())}});
    return absl::Status(style.status().code(),
                        absl::StrCat("stored style '", QuoteId(id),
                                     "': ", style.status().message()));
  }
  TrackStored(id, stored->manifest_bytes, stored->record, stored->clips);
  *record = std::move(stored->record);
  *clips = std::move(stored->clips);
  return style;
}

absl::StatusOr<StyleRegistry::ClipTexts> StyleRegistry::ClipsOf(
    const std::string& id, const std::string& field) {
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end() && !it->second.clips.empty()) {
      return it->second.clips;
    }
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style = Get(id);
  if (!style.ok()) {
    return absl::Status(style.status().code(),
                        absl::StrCat(field, ": ", style.status().message()));
  }
  absl::MutexLock lock(&mu_);
  auto it = entries_.find(id);
  if (it == entries_.end() || it->second.clips.empty()) {
    // Evicted again at once by a concurrent registration: rare; the caller
    // retries.
    return absl::UnavailableError(
        absl::StrCat(field, ": style '", QuoteId(id), "' was evicted; retry"));
  }
  return it->second.clips;
}

absl::StatusOr<StyleRecord> StyleRegistry::Describe(const std::string& id) {
  if (absl::Status s = CheckStyleId(id, "style_id"); !s.ok()) return s;
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end()) return it->second.record;
  }
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style = Get(id);
  if (!style.ok()) return style.status();
  absl::MutexLock lock(&mu_);
  return entries_.at(id).record;
}

std::vector<StyleRecord> StyleRegistry::List() {
  absl::MutexLock lock(&mu_);
  std::vector<StyleRecord> out;
  out.reserve(entries_.size());
  for (const auto& [id, entry] : entries_) out.push_back(entry.record);
  std::sort(out.begin(), out.end(),
            [](const StyleRecord& a, const StyleRecord& b) {
              return a.name != b.name ? a.name < b.name : a.id < b.id;
            });
  return out;
}

std::vector<StyleRecord> StyleRegistry::ListPage(
    const std::optional<ListCursor>& after, size_t limit, bool* more) {
  auto key = [](const StyleRecord& r) { return std::tie(r.name, r.id); };
  absl::MutexLock lock(&mu_);
  std::vector<const StyleRecord*> page;
  for (const auto& [id, entry] : entries_) {
    if (after && !(key(entry.record) > std::tie(after->name, after->id))) {
      continue;
    }
    page.push_back(&entry.record);
  }
  auto less = [&key](const StyleRecord* a, const StyleRecord* b) {
    return key(*a) < key(*b);
  };
  *more = page.size() > limit;
  if (*more) {
    std::partial_sort(page.begin(), page.begin() + limit, page.end(), less);
    page.resize(limit);
  } else {
    std::sort(page.begin(), page.end(), less);
  }
  std::vector<StyleRecord> out;
  out.reserve(page.size());
  for (const StyleRecord* r : page) out.push_back(*r);
  return out;
}

absl::StatusOr<bool> StyleRegistry::Delete(const std::string& id) {
  // The id becomes a file name below: nothing but a well-formed id may pass.
  if (absl::Status s = CheckStyleId(id, "style_id"); !s.ok()) return s;
  {
    absl::MutexLock lock(&disk_mu_);
    if (pinned_.contains(id)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "style_id: style ", id,
          " comes from the server's --styles-dir and is read-only; the "
          "operator removes it from that directory"));
    }
  }
  bool found = false;
  {
    absl::MutexLock lock(&mu_);
    found = Forget(id);
  }
  if (options_.bank_dir.empty()) return found;
  absl::MutexLock lock(&files_mu_);
  found |= RemoveFiles(id);
  UntrackStored(id);
  return found;
}

bool StyleRegistry::Forget(const std::string& id) {
  auto it = entries_.find(id);
  if (it == entries_.end()) return false;
  if (it->second.style != nullptr) {
    stats_.bytes -= it->second.record.bank_bytes;
    lru_.erase(it->second.lru);
  }
  UnindexName(it->second.record.name, id);
  entries_.erase(it);
  return true;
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

RegistryStats StyleRegistry::stats() {
  absl::MutexLock lock(&mu_);
  RegistryStats s = stats_;
  s.styles = entries_.size();
  return s;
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

void StyleRegistry::Insert(StyleRecord record,
                           std::shared_ptr<const stylize::Style> style,
                           ClipTexts clips) {
  auto [it, inserted] = entries_.try_emplace(record.id);
  Entry& e = it->second;
  const std::string old_name = inserted ? "" : e.record.name;
  if (e.style != nullptr) {  // built twice concurrently: keep the first
    lru_.splice(lru_.begin(), lru_, e.lru);
    if (!record.name.empty() && record.name != old_name) {
      e.record.name = record.name;  // and the later name
      IndexName(old_name, &e.record);
    }
    return;
  }
  if (!inserted && record.name.empty()) record.name = e.record.name;
  IndexName(old_name, &record);
  e.record = std::move(record);
  e.style = std::move(style);
  e.clips = std::move(clips);
  lru_.push_front(e.record.id);
  e.lru = lru_.begin();
  stats_.bytes += e.record.bank_bytes;
  EvictOverBudget(e.record.id);
}

void StyleRegistry::IndexName(const std::string& old_name,
                              StyleRecord* record) {
  if (old_name != record->name) UnindexName(old_name, record->id);
  if (record->name.empty()) return;
  auto [it, inserted] = names_.try_emplace(record->name, record->id);
  if (!inserted && it->second != record->id) {
    // Rebuilt from a manifest another replica wrote under a name taken
    // here: the style stays usable by its id.
    LogEvent("style_name_conflict", {{"style", record->id},
                                     {"name", record->name},
                                     {"holder", it->second}});
    record->name.clear();
  }
}

void StyleRegistry::UnindexName(const std::string& name,
                                const std::string& id) {
  if (name.empty()) return;
  auto it = names_.find(name);
  if (it != names_.end() && it->second == id) names_.erase(it);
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

void StyleRegistry::EvictOverBudget(const std::string& keep) {
  // Evicted entries keep their record (List/Describe still answer) and are
  // rebuilt from the bank directory on next use; without a bank directory
  // an evicted style is forgotten and the client re-registers it.
  while (stats_.bytes > options_.max_bytes && !lru_.empty() &&
         lru_.back() != keep) {
    const std::string victim = lru_.back();
    lru_.pop_back();
    Entry& e = entries_.at(victim);
    stats_.bytes -= e.record.bank_bytes;
    e.style.reset();
    e.clips.clear();
    ++stats_.evictions;
    if (options_.bank_dir.empty()) {
      UnindexName(e.record.name, victim);
      entries_.erase(victim);
    }
  }
}

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::GetFor(
    const std::string& id, const model::Model& model) {
  if (model.id() == model_->id()) return Get(id);
  if (absl::Status s = CheckStyleId(id, "style_id"); !s.ok()) return s;
  bool known = false;
  {
    absl::MutexLock lock(&mu_);
    known = entries_.contains(id);
  }
  if (!known) {
    // Deleted, or never seen here: Get says which (and rebuilds a style
    // another replica stored).
    if (absl::StatusOr<std::shared_ptr<const stylize::Style>> own = Get(id);
        !own.ok()) {
      return own.status();
    }
  }
  const std::string key = absl::StrCat(model.id(), "/", id);
  {
    absl::MutexLock lock(&other_mu_);
    if (auto it = other_.find(key); it != other_.end()) {
      other_lru_.splice(other_lru_.begin(), other_lru_, it->second.lru);
      return it->second.style;
    }
  }
  absl::StatusOr<ClipTexts> texts = ClipsOf(id, "style_id");
  if (!texts.ok()) return texts.status();
  // The registry's own build, with the other model (the record it fills is
  // the style's already).
  std::vector<Candidate> candidates;
  candidates.reserve(texts->size());
  for (size_t k = 0; k < texts->size(); ++k) {
    candidates.push_back({(*texts)[k], "", absl::StrCat("clip ", k + 1)});
  }
  StyleRecord scratch;
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Build(model, candidates, &scratch);
  if (!style.ok()) return style.status();
  absl::MutexLock lock(&other_mu_);
  auto [it, inserted] = other_.try_emplace(key);
  if (inserted) {
    other_lru_.push_front(key);
    it->second = {*style, other_lru_.begin()};
    while (other_.size() > kOtherModelStyles) {
      other_.erase(other_lru_.back());
      other_lru_.pop_back();
    }
  }
  return it->second.style;
}

}  // namespace gestyle::server
