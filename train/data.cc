#include "train/data.h"

#include <algorithm>
#include <cassert>
#include <filesystem>
#include <fstream>
#include <optional>
#include <system_error>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gestyle/model/config.h"
#include "gestyle/model/safetensors.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/resample.h"

namespace gestyle::train {
namespace {

constexpr absl::string_view kSuffix = ".bvh";

absl::StatusOr<std::string> ReadText(const std::string& path) {
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read its size: ", ec.message()));
  }
  const motion::BvhLimits limits;
  if (size > static_cast<uintmax_t>(limits.max_file_bytes)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", size, " bytes, more than the BVH limit of ",
                     limits.max_file_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  std::string text(static_cast<size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  if (!in || in.gcount() != static_cast<std::streamsize>(size)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": short read"));
  }
  return text;
}

}  // namespace

std::vector<std::string> ParseStyleList(std::string_view csv_std) {
  const absl::string_view csv(csv_std.data(), csv_std.size());
  std::vector<std::string> out;
  for (absl::string_view item : absl::StrSplit(csv, ',')) {
    item = absl::StripAsciiWhitespace(item);
    if (!item.empty()) out.emplace_back(item);
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

absl::StatusOr<std::vector<std::string>> ListBvhFiles(const std::string& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat("data directory '", dir, "' does not exist"));
  }
  std::vector<std::string> out;
  for (auto it = std::filesystem::recursive_directory_iterator(dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator();
       it.increment(ec)) {
    if (it->is_regular_file(ec) &&
        it->path().extension() == std::string(kSuffix)) {
      out.push_back(it->path().string());
    }
  }
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot list '", dir, "': ", ec.message()));
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string ContentKey(const motion::ClipName& name) {
  if (name.prefix == motion::kDatasetPrefix) return name.content;
  return absl::StrCat(name.prefix, ":", name.content);
}

absl::StatusOr<DataSet> LoadDataSet(const std::vector<std::string>& files,
                                    const DataFilter& filter) {
  struct Entry {
    std::string base;
    std::string path;
    motion::ClipName name;
  };
  DataSet out;
  std::vector<Entry> entries;
  for (const std::string& path : files) {
    const std::string base = std::filesystem::path(path).filename().string();
    std::optional<motion::ClipName> name = motion::ParseClipName(base);
    if (!name.has_value() || (name->prefix != motion::kDatasetPrefix &&
                              name->prefix != kSecondDatasetPrefix)) {
      out.skipped.push_back({base, kSkipUnnamed});
    } else if (std::binary_search(filter.holdout_styles.begin(),
                                  filter.holdout_styles.end(), name->style)) {
      out.skipped.push_back({base, kSkipHeldOut});
    } else if (std::binary_search(filter.holdout_contents.begin(),
                                  filter.holdout_contents.end(),
                                  name->content) ||
               std::binary_search(filter.holdout_contents.begin(),
                                  filter.holdout_contents.end(),
                                  ContentKey(*name))) {
      out.skipped.push_back({base, kSkipHeldOutContent});
    } else if (filter.gestures_only &&
               !motion::IsGestureContent(name->content)) {
      out.skipped.push_back({base, kSkipNotGesture});
    } else {
      entries.push_back({base, path, *std::move(name)});
    }
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.base != b.base ? a.base < b.base : a.path < b.path;
  });

  std::string manifest;
  for (Entry& e : entries) {
    absl::StatusOr<std::string> text = ReadText(e.path);
    if (!text.ok()) return text.status();
    absl::StatusOr<motion::Motion> parsed = motion::ParseBvh(*text, e.path);
    if (!parsed.ok()) return parsed.status();
    if (absl::StatusOr<motion::ProfileBinding> binding =
            motion::ProfileBinding::Bind(parsed->skeleton);
        !binding.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(e.path, ": ", binding.status().message()));
    }
    absl::StatusOr<motion::Motion> resampled =
        motion::Resample(*parsed, model::kModelFps);
    if (!resampled.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat(e.path, ": ", resampled.status().message()));
    }
    if (resampled->num_frames < model::kMinFrames) {
      out.skipped.push_back({e.base, kSkipShort});
      continue;
    }
    absl::StrAppend(&manifest, e.base, " ", text->size(), " ",
                    model::ContentHash(*text), "\n");
    out.clips.push_back(
        Clip{std::move(e.path), std::move(e.name), *std::move(resampled)});
  }
  if (out.clips.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no usable clips among ", files.size(), " files (",
                     out.skipped.size(), " skipped)"));
  }
  out.hash = model::ContentHash(manifest);
  return out;
}

uint64_t Rng::Next() {
  uint64_t z = (state_ += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

double Rng::Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }

int64_t Rng::UniformInt(int64_t lo, int64_t hi) {
  if (hi <= lo) return lo;
  const uint64_t span = static_cast<uint64_t>(hi - lo) + 1;
  // Rejection keeps the draw exactly uniform.
  const uint64_t limit = ~uint64_t{0} - (~uint64_t{0} % span);
  uint64_t x = Next();
  while (x >= limit) x = Next();
  return lo + static_cast<int64_t>(x % span);
}

WindowSampler::WindowSampler(std::vector<int64_t> clip_frames, int64_t window)
    : frames_(std::move(clip_frames)), window_(window), total_(0) {
  assert(!frames_.empty() && window_ >= 1 && "WindowSampler arguments");
  cumulative_.reserve(frames_.size());
  for (int64_t f : frames_) {
    assert(f >= 1 && "WindowSampler: empty clip");
    total_ += f;
    cumulative_.push_back(total_);
  }
}

Window WindowSampler::Sample(Rng& rng) const {
  const int64_t frame = rng.UniformInt(0, total_ - 1);
  const int clip = static_cast<int>(
      std::upper_bound(cumulative_.begin(), cumulative_.end(), frame) -
      cumulative_.begin());
  const int64_t length = std::min(window_, frames_[clip]);
  return {clip, rng.UniformInt(0, frames_[clip] - length), length};
}

Window SampleCrop(const std::vector<int64_t>& clip_frames,
                  const std::vector<int>& clips, int64_t min_length,
                  int64_t max_length, Rng& rng) {
  assert(!clips.empty() && "SampleCrop: no clips");
  const int clip = clips[static_cast<size_t>(
      rng.UniformInt(0, static_cast<int64_t>(clips.size()) - 1))];
  const int64_t wanted = rng.UniformInt(min_length, max_length);
  const int64_t length = std::min(wanted, clip_frames[clip]);
  return {clip, rng.UniformInt(0, clip_frames[clip] - length), length};
}

}  // namespace gestyle::train
