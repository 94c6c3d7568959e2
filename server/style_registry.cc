#include "style_registry.h"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <system_error>
#include <utility>

#include "absl/strings/str_cat.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/motion/bvh.h"

namespace gestyle::server {
namespace fs = std::filesystem;

namespace {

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

}  // namespace

StyleRegistry::StyleRegistry(std::shared_ptr<const model::Model> model,
                             Options options)
    : model_(std::move(model)), options_(std::move(options)) {
  if (!options_.bank_dir.empty()) {
    std::error_code ec;
    fs::create_directories(options_.bank_dir, ec);
  }
}

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::Build(
    const std::string& bvh_text, const std::string& source,
    StyleRecord* record) const {
  absl::StatusOr<motion::Motion> clip = motion::ParseBvh(bvh_text, source);
  if (!clip.ok()) return clip.status();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      stylize::BuildStyle(*model_, *clip);
  if (!style.ok()) {
    return absl::Status(style.status().code(),
                        absl::StrCat(source, ": ", style.status().message()));
  }
  record->frames = clip->num_frames;
  record->fps = clip->fps;
  record->tokens = (*style)->num_tokens();
  record->bank_bytes = (*style)->bytes();
  return style;
}

absl::StatusOr<StyleRegistry::Registered> StyleRegistry::Register(
    const std::string& name, const std::string& bvh_text) {
  if (bvh_text.size() > options_.max_clip_bytes) {
    return absl::ResourceExhaustedError(
        absl::StrCat("style clip of ", bvh_text.size(),
                     " bytes exceeds the limit of ", options_.max_clip_bytes));
  }
  const std::string id =
      model::ContentHash(absl::StrCat(model_->id(), "\n", bvh_text));
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end() && it->second.style != nullptr) {
      ++stats_.hits;
      return Registered{it->second.record, false};
    }
  }
  StyleRecord record;
  record.id = id;
  record.name = name;
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Build(bvh_text, name.empty() ? "<request>" : name, &record);
  if (!style.ok()) return style.status();
  Persist(record, bvh_text);
  absl::MutexLock lock(&mu_);
  const bool existed = entries_.contains(id);
  Insert(record, *std::move(style));
  return Registered{record, !existed};
}

absl::Status StyleRegistry::RegisterDirectory(const std::string& dir) {
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.path().extension() == ".bvh") files.push_back(e.path());
  }
  if (ec) return absl::NotFoundError(absl::StrCat(dir, ": ", ec.message()));
  std::sort(files.begin(), files.end());
  for (const fs::path& file : files) {
    absl::StatusOr<std::string> text =
        ReadSmallFile(file, options_.max_clip_bytes);
    if (!text.ok()) return text.status();
    absl::StatusOr<Registered> r = Register(file.stem().string(), *text);
    if (!r.ok()) {
      return absl::Status(
          r.status().code(),
          absl::StrCat(file.string(), ": ", r.status().message()));
    }
  }
  return absl::OkStatus();
}

int StyleRegistry::LoadBankDirectory(std::vector<std::string>* skipped) {
  if (options_.bank_dir.empty()) return 0;
  std::error_code ec;
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(options_.bank_dir, ec)) {
    if (e.path().extension() == ".bvh") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  int loaded = 0;
  for (const fs::path& file : files) {
    const std::string id = file.stem().string();
    std::string text;
    absl::StatusOr<StyleRecord> record = LoadPersisted(id, &text);
    if (!record.ok()) {
      skipped->push_back(
          absl::StrCat(file.string(), ": ", record.status().message()));
      continue;
    }
    if (model::ContentHash(absl::StrCat(model_->id(), "\n", text)) != id) {
      skipped->push_back(absl::StrCat(
          file.string(), ": registered under another model (or modified)"));
      continue;
    }
    absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
        Build(text, file.string(), &*record);
    if (!style.ok()) {
      skipped->push_back(std::string(style.status().message()));
      continue;
    }
    absl::MutexLock lock(&mu_);
    Insert(*std::move(record), *std::move(style));
    ++loaded;
  }
  return loaded;
}

absl::StatusOr<std::shared_ptr<const stylize::Style>> StyleRegistry::Get(
    const std::string& id) {
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end() && it->second.style != nullptr) {
      ++stats_.hits;
      lru_.splice(lru_.begin(), lru_, it->second.lru);
      return it->second.style;
    }
    ++stats_.misses;
  }
  // Evicted, or registered by an earlier run / another replica sharing the
  // bank directory: rebuild from the persisted clip (outside the lock).
  std::string text;
  absl::StatusOr<StyleRecord> record = LoadPersisted(id, &text);
  if (!record.ok()) return record.status();
  absl::StatusOr<std::shared_ptr<const stylize::Style>> style =
      Build(text, ClipPath(id), &*record);
  if (!style.ok()) return style.status();
  absl::MutexLock lock(&mu_);
  Insert(*record, *style);
  return *style;
}

absl::StatusOr<StyleRecord> StyleRegistry::Describe(const std::string& id) {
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

bool StyleRegistry::Delete(const std::string& id) {
  bool found = false;
  {
    absl::MutexLock lock(&mu_);
    auto it = entries_.find(id);
    if (it != entries_.end()) {
      if (it->second.style != nullptr) {
        stats_.bytes -= it->second.record.bank_bytes;
        lru_.erase(it->second.lru);
      }
      entries_.erase(it);
      found = true;
    }
  }
  if (!options_.bank_dir.empty()) {
    std::error_code ec;
    found |= fs::remove(ClipPath(id), ec);
    fs::remove(NamePath(id), ec);
  }
  return found;
}

RegistryStats StyleRegistry::stats() {
  absl::MutexLock lock(&mu_);
  RegistryStats s = stats_;
  s.styles = entries_.size();
  return s;
}

std::string StyleRegistry::ClipPath(const std::string& id) const {
  return (fs::path(options_.bank_dir) / (id + ".bvh")).string();
}
std::string StyleRegistry::NamePath(const std::string& id) const {
  return (fs::path(options_.bank_dir) / (id + ".name")).string();
}

void StyleRegistry::Persist(const StyleRecord& record,
                            const std::string& bvh_text) {
  if (options_.bank_dir.empty()) return;
  // Write to a temporary name and rename, so that a replica sharing the
  // directory never reads a half-written clip.
  for (const auto& [path, data] :
       {std::pair{ClipPath(record.id), &bvh_text},
        std::pair{NamePath(record.id), &record.name}}) {
    const std::string tmp = path + ".tmp";
    {
      std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
      out << *data;
      if (!out) continue;
    }
    std::error_code ec;
    fs::rename(tmp, path, ec);
  }
}

absl::StatusOr<StyleRecord> StyleRegistry::LoadPersisted(
    const std::string& id, std::string* bvh_text) const {
  // Ids are hex hashes; anything else must not become a path.
  const bool well_formed =
      !id.empty() && id.size() <= 64 &&
      std::all_of(id.begin(), id.end(), [](char c) {
        return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'f');
      });
  if (options_.bank_dir.empty() || !well_formed || !fs::exists(ClipPath(id))) {
    return absl::NotFoundError(
        absl::StrCat("style '", id, "' is not registered on this server"));
  }
  absl::StatusOr<std::string> text =
      ReadSmallFile(ClipPath(id), options_.max_clip_bytes);
  if (!text.ok()) return text.status();
  *bvh_text = *std::move(text);
  StyleRecord record;
  record.id = id;
  absl::StatusOr<std::string> name = ReadSmallFile(NamePath(id), 4096);
  if (name.ok()) record.name = *name;
  return record;
}

void StyleRegistry::Insert(StyleRecord record,
                           std::shared_ptr<const stylize::Style> style) {
  auto [it, inserted] = entries_.try_emplace(record.id);
  Entry& e = it->second;
  if (e.style != nullptr) {  // built twice concurrently: keep the first
    lru_.splice(lru_.begin(), lru_, e.lru);
    return;
  }
  if (!inserted && record.name.empty()) record.name = e.record.name;
  e.record = std::move(record);
  e.style = std::move(style);
  lru_.push_front(e.record.id);
  e.lru = lru_.begin();
  stats_.bytes += e.record.bank_bytes;
  EvictOverBudget(e.record.id);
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
    ++stats_.evictions;
    if (options_.bank_dir.empty()) entries_.erase(victim);
  }
}

}  // namespace gestyle::server
