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
#include "bank_store.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/text.h"
#include "gestyle/wire/field_error.h"
#include "log.h"
#include "style_id.h"

namespace gestyle::server {
namespace fs = std::filesystem;
using bank::IsRegularFile;
using bank::kClipsDir;
using bank::ListDirectory;
using bank::NotStored;
using bank::ReadSmallFile;
using bank::RemoveStaleTemporaries;

namespace {}  // namespace

namespace {

absl::Status StyleNameProblem(absl::string_view name, absl::string_view field) {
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

}  // namespace

absl::Status CheckStyleName(absl::string_view name, absl::string_view field) {
  return wire::TagField(StyleNameProblem(name, field), field);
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

absl::StatusOr<StyleRegistry::Registered> StyleRegistry::Register(
    const std::string& name, const std::string& bvh_text) {
  const ClipView clip{bvh_text, name.empty() ? absl::string_view("<request>")
                                             : absl::string_view(name)};
  return Register(name, absl::MakeConstSpan(&clip, 1));
}

absl::StatusOr<std::vector<StyleRegistry::Candidate>>
StyleRegistry::CandidatesOf(const std::string& name,
                            absl::Span<const ClipView> clips,
                            absl::Span<const std::string> compose_style_ids) {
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
  return candidates;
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
  absl::StatusOr<std::vector<Candidate>> candidates =
      CandidatesOf(name, clips, compose_style_ids);
  if (!candidates.ok()) return candidates.status();
  std::vector<std::string> digests;
  for (const Candidate& c : *candidates) digests.push_back(c.digest);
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
  return BuildAndInsert(id, name, previous_name, &*candidates, persistence);
}

absl::StatusOr<StyleRegistry::Registered> StyleRegistry::BuildAndInsert(
    const std::string& id, const std::string& name,
    const std::string& previous_name, std::vector<Candidate>* candidates,
    Persistence persistence) {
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
      Build(*candidates, &record);
  if (!style.ok()) {
    release_name();
    return style.status();
  }
  record.id = id;
  record.name = name.empty() ? previous_name : name;
  ClipTexts texts;
  for (Candidate& c : *candidates) texts.push_back(std::move(c.text));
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
    return wire::FieldError(field, "empty; give a style id or name");
  }
  if (id_or_name.size() > kMaxStyleNameBytes || !IsValidUtf8(id_or_name)) {
    return wire::FieldError(
        field, absl::StrCat("'", QuoteId(id_or_name),
                            "' is neither a style id (", kStyleIdDigits,
                            " lower-case hex digits) nor a style name (",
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

RegistryStats StyleRegistry::stats() {
  absl::MutexLock lock(&mu_);
  RegistryStats s = stats_;
  s.styles = entries_.size();
  return s;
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
