#include "wire.h"

#include <cmath>
#include <fstream>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace gestyle::client {
namespace {

// The line of `text` starting at `*pos`, without its terminator; advances
// *pos past the terminator.
absl::string_view NextLine(absl::string_view text, size_t* pos) {
  const size_t start = *pos;
  size_t end = text.find('\n', start);
  if (end == absl::string_view::npos) end = text.size();
  *pos = end < text.size() ? end + 1 : end;
  absl::string_view line = text.substr(start, end - start);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  return line;
}

}  // namespace

absl::StatusOr<std::string> ReadFileText(const std::string& path,
                                         int64_t max_bytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) return absl::NotFoundError(absl::StrCat(path, ": cannot read"));
  if (size > max_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": ", size, " bytes exceeds the limit of ", max_bytes));
  }
  std::string text(static_cast<size_t>(size), '\0');
  in.seekg(0, std::ios::beg);
  if (!in.read(text.data(), size)) {
    return absl::NotFoundError(absl::StrCat(path, ": read failed"));
  }
  return text;
}

absl::StatusOr<std::string> SkeletonHeader(absl::string_view bvh_text,
                                           absl::string_view source) {
  size_t pos = 0;
  std::optional<size_t> motion_end;
  int line_number = 0;
  while (pos < bvh_text.size()) {
    ++line_number;
    const absl::string_view line =
        absl::StripAsciiWhitespace(NextLine(bvh_text, &pos));
    if (!motion_end) {
      if (absl::EqualsIgnoreCase(line, "MOTION")) motion_end = pos;
      continue;
    }
    // The Frame Time label may be split by any whitespace ("Frame\tTime:").
    if (absl::StartsWithIgnoreCase(line, "frame")) {
      absl::string_view rest =
          absl::StripLeadingAsciiWhitespace(line.substr(5));
      if (absl::StartsWithIgnoreCase(rest, "time")) {
        std::string header(bvh_text.substr(0, *motion_end));
        if (header.back() != '\n') header += '\n';
        absl::StrAppend(&header, "Frames: 0\n", line, "\n");
        return header;
      }
    }
  }
  return absl::InvalidArgumentError(
      absl::StrCat(source, ": ",
                   motion_end ? "no Frame Time line after MOTION"
                              : "no MOTION line (not a BVH file?)"));
}

absl::StatusOr<WireClip> ToWire(const motion::Motion& clip) {
  const std::optional<int> hips = clip.skeleton.Find("Hips");
  if (!hips) {
    return absl::InvalidArgumentError("the clip has no joint named Hips");
  }
  if (clip.num_frames <= 0) {
    return absl::InvalidArgumentError("the clip has no frames");
  }
  WireClip out;
  out.num_joints = clip.num_joints();
  out.num_frames = clip.num_frames;
  out.fps = clip.fps;
  out.rotations.reserve(static_cast<size_t>(clip.num_frames) * out.num_joints *
                        4);
  out.hips_translations.reserve(static_cast<size_t>(clip.num_frames) * 3);
  for (int f = 0; f < clip.num_frames; ++f) {
    for (int j = 0; j < out.num_joints; ++j) {
      const Eigen::Quaterniond q = clip.rotation(f, j).normalized();
      out.rotations.insert(
          out.rotations.end(),
          {static_cast<float>(q.w()), static_cast<float>(q.x()),
           static_cast<float>(q.y()), static_cast<float>(q.z())});
    }
    const Eigen::Vector3d& t = clip.translation(f, *hips);
    out.hips_translations.insert(
        out.hips_translations.end(),
        {static_cast<float>(t.x()), static_cast<float>(t.y()),
         static_cast<float>(t.z())});
  }
  return out;
}

void AppendFrames(const WireClip& clip, int64_t first, int count,
                  v1::PoseBlock* block) {
  const size_t per_frame = static_cast<size_t>(clip.num_joints) * 4;
  for (int k = 0; k < count; ++k) {
    const size_t f = static_cast<size_t>((first + k) % clip.num_frames);
    const float* r = clip.rotations.data() + f * per_frame;
    block->mutable_rotations()->Add(r, r + per_frame);
    const float* t = clip.hips_translations.data() + f * 3;
    block->mutable_hips_translations()->Add(t, t + 3);
  }
  block->set_frame_count(block->frame_count() + count);
}

absl::StatusOr<std::vector<int>> MapJoints(
    const google::protobuf::RepeatedPtrField<std::string>& names,
    const motion::Skeleton& skeleton) {
  if (names.size() != skeleton.num_joints()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the server streams ", names.size(),
                     " joints, the clip has ", skeleton.num_joints()));
  }
  std::vector<int> out(names.size());
  std::vector<bool> seen(names.size(), false);
  for (int i = 0; i < names.size(); ++i) {
    const std::optional<int> j = skeleton.Find(names[i]);
    if (!j || seen[*j]) {
      return absl::InvalidArgumentError(
          absl::StrCat("the server's joint ", i, " '", names[i],
                       j ? "' is repeated" : "' is not in the clip"));
    }
    seen[*j] = true;
    out[i] = *j;
  }
  return out;
}

OutputCollector::OutputCollector(int num_joints, int64_t max_frames)
    : num_joints_(num_joints), max_frames_(max_frames) {}

absl::Status OutputCollector::Add(const v1::PoseBlock& block) {
  const int64_t count = block.frame_count();
  if (static_cast<int64_t>(block.first_frame()) != frames_) {
    return absl::InternalError(
        absl::StrCat("output block starts at frame ", block.first_frame(),
                     ", expected ", frames_, " (output must be contiguous)"));
  }
  if (count > max_frames_ - frames_) {
    return absl::InternalError(
        absl::StrCat("output block of ", count, " frames at frame ", frames_,
                     " goes past the ", max_frames_, " frames expected"));
  }
  if (block.rotations_size() != count * num_joints_ * 4 ||
      block.hips_translations_size() != count * 3) {
    return absl::InternalError(
        absl::StrCat("output block at frame ", frames_, ": ",
                     block.rotations_size(), " rotation and ",
                     block.hips_translations_size(), " translation floats for ",
                     count, " frames of ", num_joints_, " joints"));
  }
  rotations_.insert(rotations_.end(), block.rotations().begin(),
                    block.rotations().end());
  hips_translations_.insert(hips_translations_.end(),
                            block.hips_translations().begin(),
                            block.hips_translations().end());
  frames_ += count;
  return absl::OkStatus();
}

absl::StatusOr<motion::Motion> OutputCollector::Assemble(
    const motion::Motion& content, absl::Span<const int> wire_to_joint) const {
  if (frames_ != content.num_frames) {
    return absl::InternalError(absl::StrCat("the stream returned ", frames_,
                                            " frames for ", content.num_frames,
                                            " sent"));
  }
  if (static_cast<int>(wire_to_joint.size()) != num_joints_ ||
      num_joints_ != content.num_joints()) {
    return absl::InternalError(absl::StrCat(
        "joint map of ", wire_to_joint.size(), " for ", num_joints_,
        " streamed and ", content.num_joints(), " clip joints"));
  }
  const std::optional<int> hips = content.skeleton.Find("Hips");
  if (!hips) return absl::InvalidArgumentError("the clip has no joint Hips");
  motion::Motion out = content;
  for (int f = 0; f < content.num_frames; ++f) {
    const float* r =
        rotations_.data() + static_cast<size_t>(f) * num_joints_ * 4;
    for (int i = 0; i < num_joints_; ++i) {
      const Eigen::Quaterniond q(r[4 * i], r[4 * i + 1], r[4 * i + 2],
                                 r[4 * i + 3]);
      const double norm = q.norm();
      if (!std::isfinite(norm) || norm < 1e-6) {
        return absl::InternalError(
            absl::StrCat("output frame ", f, " joint '",
                         content.skeleton.joint(wire_to_joint[i]).name,
                         "': rotation is not a finite non-zero quaternion"));
      }
      out.rotation(f, wire_to_joint[i]) = q.normalized();
    }
    const float* t = hips_translations_.data() + static_cast<size_t>(f) * 3;
    if (!std::isfinite(t[0]) || !std::isfinite(t[1]) || !std::isfinite(t[2])) {
      return absl::InternalError(
          absl::StrCat("output frame ", f, ": Hips translation is not finite"));
    }
    out.translation(f, *hips) = Eigen::Vector3d(t[0], t[1], t[2]);
  }
  return out;
}

}  // namespace gestyle::client
