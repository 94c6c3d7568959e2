#include "gestyle/eval/dataset.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace gestyle::eval {
namespace {

namespace fs = std::filesystem;

bool AllDigits(absl::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](unsigned char c) {
    return std::isdigit(c) != 0;
  });
}

// Splits one CSV line into fields. Quoted fields keep everything between the
// quotes ("" is a quote); unquoted fields are trimmed of spaces and tabs.
absl::StatusOr<std::vector<std::string>> SplitCsvLine(absl::string_view line) {
  std::vector<std::string> fields;
  size_t i = 0;
  while (true) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    std::string field;
    if (i < line.size() && line[i] == '"') {
      ++i;
      bool closed = false;
      while (i < line.size()) {
        if (line[i] == '"') {
          if (i + 1 < line.size() && line[i + 1] == '"') {
            field += '"';
            i += 2;
            continue;
          }
          closed = true;
          ++i;
          break;
        }
        field += line[i++];
      }
      if (!closed) return absl::InvalidArgumentError("unterminated quote");
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      if (i < line.size() && line[i] != ',') {
        return absl::InvalidArgumentError("text after a closing quote");
      }
    } else {
      const size_t end = std::min(line.find(',', i), line.size());
      field = std::string(absl::StripAsciiWhitespace(line.substr(i, end - i)));
      i = end;
    }
    fields.push_back(std::move(field));
    if (i >= line.size()) break;
    ++i;  // the comma
  }
  return fields;
}

bool IsHeader(const std::vector<std::string>& fields) {
  return fields.size() == 3 && absl::EqualsIgnoreCase(fields[0], "path") &&
         absl::EqualsIgnoreCase(fields[1], "content") &&
         absl::EqualsIgnoreCase(fields[2], "style");
}

}  // namespace

absl::StatusOr<DataSet> ScanDataDir(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrCat(dir, ": not a directory"));
  }
  std::vector<std::string> files;
  fs::recursive_directory_iterator it(
      dir, fs::directory_options::skip_permission_denied, ec);
  for (; !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const fs::path& p = it->path();
    if (!absl::EqualsIgnoreCase(p.extension().string(), ".bvh")) continue;
    std::error_code file_ec;  // an unreadable entry is skipped, not fatal
    if (!it->is_regular_file(file_ec)) continue;
    if (files.size() >= static_cast<size_t>(kMaxClips)) {
      return absl::InvalidArgumentError(
          absl::StrCat(dir, ": more than ", kMaxClips, " .bvh files"));
    }
    files.push_back(p.string());
  }
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": cannot list: ", ec.message()));
  }
  std::sort(files.begin(), files.end());
  DataSet out;
  for (std::string& f : files) {
    if (std::optional<motion::ClipName> name = motion::ParseClipName(f)) {
      out.clips.push_back(ClipEntry{f, std::move(name->content),
                                    std::move(name->style),
                                    std::move(name->id)});
    } else {
      out.unrecognised.push_back(std::move(f));
    }
  }
  return out;
}

absl::StatusOr<std::vector<ClipEntry>> ParseManifest(
    std::string_view text, std::string_view source,
    const std::string& base_dir) {
  std::vector<ClipEntry> out;
  bool first_row = true;
  int line_number = 0;
  const std::string source_name(source);
  for (absl::string_view line :
       absl::StrSplit(absl::string_view(text.data(), text.size()), '\n')) {
    ++line_number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line_number == 1 && absl::StartsWith(line, "\xEF\xBB\xBF")) {
      line.remove_prefix(3);
    }
    const absl::string_view stripped = absl::StripAsciiWhitespace(line);
    if (stripped.empty() || stripped.front() == '#') continue;
    auto fail = [&](absl::string_view what) {
      return absl::InvalidArgumentError(
          absl::StrCat(source_name, ":", line_number, ": ", what));
    };
    absl::StatusOr<std::vector<std::string>> fields = SplitCsvLine(line);
    if (!fields.ok()) return fail(fields.status().message());
    if (first_row && IsHeader(*fields)) {
      first_row = false;
      continue;
    }
    first_row = false;
    if (fields->size() != 3) {
      return fail(absl::StrCat("expected 3 fields (path,content,style), got ",
                               fields->size()));
    }
    static constexpr const char* kNames[] = {"path", "content", "style"};
    for (int k = 0; k < 3; ++k) {
      if ((*fields)[k].empty()) return fail(absl::StrCat("empty ", kNames[k]));
    }
    if (out.size() >= static_cast<size_t>(kMaxClips)) {
      return fail(absl::StrCat("more than ", kMaxClips, " rows"));
    }
    fs::path path((*fields)[0]);
    if (path.is_relative() && !base_dir.empty())
      path = fs::path(base_dir) / path;
    ClipEntry entry{path.string(), (*fields)[1], (*fields)[2],
                    absl::StrCat("line ", line_number)};
    if (std::optional<motion::ClipName> named =
            motion::ParseClipName(entry.path)) {
      entry.id = std::move(named->id);
    }
    out.push_back(std::move(entry));
  }
  return out;
}

absl::StatusOr<std::vector<ClipEntry>> ReadManifest(
    const std::string& path, const std::string& base_dir) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such file"));
  }
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": cannot read: ", ec.message()));
  }
  if (size > static_cast<uintmax_t>(kMaxManifestBytes)) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": ", size, " bytes, more than ", kMaxManifestBytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return absl::InvalidArgumentError(absl::StrCat(path, ": cannot open"));
  std::stringstream ss;
  ss << in.rdbuf();
  return ParseManifest(ss.str(), path, base_dir);
}

std::string ClipGroup::Name() const {
  if (clips.size() == 1) {
    const ClipEntry& c = clips.front();
    if (AllDigits(c.id)) return absl::StrCat(content, "_", style, "_", c.id);
    return fs::path(c.path).stem().string();
  }
  return absl::StrCat(content, "_", style);
}

std::vector<ClipGroup> GroupClips(absl::Span<const ClipEntry> clips,
                                  bool join) {
  std::vector<ClipGroup> groups;
  absl::flat_hash_map<std::pair<std::string, std::string>, size_t> index;
  for (const ClipEntry& c : clips) {
    if (join) {
      auto [it, inserted] =
          index.try_emplace(std::make_pair(c.content, c.style), groups.size());
      if (!inserted) {
        groups[it->second].clips.push_back(c);
        continue;
      }
    }
    groups.push_back(ClipGroup{c.content, c.style, {c}});
  }
  return groups;
}

std::vector<std::string> GestureContents(absl::Span<const ClipEntry> clips) {
  std::set<std::string> neutral, styled;
  for (const ClipEntry& c : clips) {
    if (motion::IsDatasetContent(c.content) &&
        !motion::IsGestureContent(c.content)) {
      continue;
    }
    (c.style == kNeutralStyle ? neutral : styled).insert(c.content);
  }
  std::vector<std::string> out;
  std::set_intersection(neutral.begin(), neutral.end(), styled.begin(),
                        styled.end(), std::back_inserter(out));
  return out;
}

}  // namespace gestyle::eval
