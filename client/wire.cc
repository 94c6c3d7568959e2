#include "wire.h"

#include <cmath>
#include <fstream>
#include <optional>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"
#include "gestyle/wire/joints.h"
#include "gestyle/wire/poses.h"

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

// The layout's Hips joint in `skeleton`, or nullopt.
std::optional<int> HipsOf(const motion::Skeleton& skeleton,
                          const WireLayout& layout) {
  if (layout.hips < 0) return skeleton.Find("Hips");
  if (layout.hips >= skeleton.num_joints()) return std::nullopt;
  return layout.hips;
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

absl::StatusOr<WireClip> ToWire(const motion::Motion& clip,
                                const WireLayout& layout) {
  const std::optional<int> hips = HipsOf(clip.skeleton, layout);
  if (!hips) {
    return absl::InvalidArgumentError(
        layout.hips < 0 ? std::string("the clip has no joint named Hips")
                        : absl::StrCat("the clip has no joint ", layout.hips));
  }
  if (clip.num_frames <= 0) {
    return absl::InvalidArgumentError("the clip has no frames");
  }
  WireClip out;
  out.num_joints = clip.num_joints();
  out.num_frames = clip.num_frames;
  out.fps = clip.fps;
  const size_t rotation_floats =
      static_cast<size_t>(wire::kRotationFloats) * out.num_joints;
  out.rotations.resize(rotation_floats * clip.num_frames);
  out.hips_translations.resize(static_cast<size_t>(wire::kTranslationFloats) *
                               clip.num_frames);
  const std::vector<int> identity = wire::IdentityJointMap(out.num_joints);
  std::vector<Eigen::Quaterniond> frame(out.num_joints);
  for (int f = 0; f < clip.num_frames; ++f) {
    for (int j = 0; j < out.num_joints; ++j) {
      frame[j] = clip.rotation(f, j).normalized();
    }
    wire::PackRotations(frame, identity,
                        absl::MakeSpan(out.rotations)
                            .subspan(f * rotation_floats, rotation_floats),
                        layout.quaternion_order);
    wire::PackTranslation(
        clip.translation(f, *hips),
        absl::MakeSpan(out.hips_translations)
            .subspan(static_cast<size_t>(f) * wire::kTranslationFloats,
                     wire::kTranslationFloats));
  }
  return out;
}

void AppendFrames(const WireClip& clip, int64_t first, int count,
                  v1::PoseBlock* block) {
  const size_t per_frame =
      static_cast<size_t>(clip.num_joints) * wire::kRotationFloats;
  for (int k = 0; k < count; ++k) {
    const size_t f = static_cast<size_t>((first + k) % clip.num_frames);
    const float* r = clip.rotations.data() + f * per_frame;
    block->mutable_rotations()->Add(r, r + per_frame);
    const float* t =
        clip.hips_translations.data() + f * wire::kTranslationFloats;
    block->mutable_hips_translations()->Add(t, t + wire::kTranslationFloats);
  }
  block->set_frame_count(block->frame_count() + count);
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
  if (absl::Status s = wire::CheckPoseBlockSizes(block, num_joints_, "frames");
      !s.ok()) {
    return absl::InternalError(
        absl::StrCat("output block at frame ", frames_, ": ", s.message()));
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
    const motion::Motion& content, absl::Span<const int> wire_to_joint,
    const WireLayout& layout) const {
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
  const std::optional<int> hips = HipsOf(content.skeleton, layout);
  if (!hips) return absl::InvalidArgumentError("the clip has no Hips joint");
  motion::Motion out = content;
  const size_t rotation_floats =
      static_cast<size_t>(wire::kRotationFloats) * num_joints_;
  for (int f = 0; f < content.num_frames; ++f) {
    const absl::Span<Eigen::Quaterniond> rotations =
        absl::MakeSpan(out.rotations)
            .subspan(static_cast<size_t>(f) * num_joints_, num_joints_);
    wire::UnpackRotations(absl::MakeConstSpan(rotations_)
                              .subspan(f * rotation_floats, rotation_floats),
                          wire_to_joint, rotations, layout.quaternion_order);
    for (int j = 0; j < num_joints_; ++j) {
      const double norm = rotations[j].norm();
      if (!std::isfinite(norm) || norm < 1e-6) {
        return absl::InternalError(absl::StrCat(
            "output frame ", f, " joint '", content.skeleton.joint(j).name,
            "': rotation is not a finite non-zero quaternion"));
      }
      rotations[j].normalize();
    }
    const Eigen::Vector3d t = wire::UnpackTranslation(
        absl::MakeConstSpan(hips_translations_)
            .subspan(static_cast<size_t>(f) * wire::kTranslationFloats,
                     wire::kTranslationFloats));
    if (!t.allFinite()) {
      return absl::InternalError(
          absl::StrCat("output frame ", f, ": Hips translation is not finite"));
    }
    out.translation(f, *hips) = t;
  }
  return out;
}

}  // namespace gestyle::client
