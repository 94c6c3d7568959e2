#include "gestyle/wire/poses.h"

#include <cassert>
#include <cstddef>

#include "absl/strings/str_cat.h"

namespace gestyle::wire {

absl::Status CheckPoseBlockSizes(const v1::PoseBlock& block, int num_joints,
                                 absl::string_view field) {
  const int64_t count = block.frame_count();
  const int64_t rotations = count * num_joints * kRotationFloats;
  if (block.rotations_size() != rotations) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".rotations: ", block.rotations_size(), " floats for ", count,
        " frames of ", num_joints, " joints, expected ", rotations));
  }
  const int64_t translations = count * kTranslationFloats;
  if (block.hips_translations_size() != translations) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".hips_translations: ", block.hips_translations_size(),
        " floats for ", count, " frames, expected ", translations));
  }
  return absl::OkStatus();
}

void PackRotations(absl::Span<const Eigen::Quaterniond> rotations,
                   absl::Span<const int> wire_to_joint, absl::Span<float> out,
                   v1::QuaternionOrder order) {
  assert(out.size() == kRotationFloats * wire_to_joint.size() &&
         "four floats per wire joint");
  // Where w goes, and where x, y, z start.
  const int w_at = order == v1::QUATERNION_ORDER_XYZW ? 3 : 0;
  const int xyz_at = order == v1::QUATERNION_ORDER_XYZW ? 0 : 1;
  for (size_t i = 0; i < wire_to_joint.size(); ++i) {
    const Eigen::Quaterniond& q = rotations[wire_to_joint[i]];
    float* r = out.data() + kRotationFloats * i;
    r[w_at] = static_cast<float>(q.w());
    r[xyz_at] = static_cast<float>(q.x());
    r[xyz_at + 1] = static_cast<float>(q.y());
    r[xyz_at + 2] = static_cast<float>(q.z());
  }
}

void UnpackRotations(absl::Span<const float> in,
                     absl::Span<const int> wire_to_joint,
                     absl::Span<Eigen::Quaterniond> rotations,
                     v1::QuaternionOrder order) {
  assert(in.size() == kRotationFloats * wire_to_joint.size() &&
         "four floats per wire joint");
  const int w_at = order == v1::QUATERNION_ORDER_XYZW ? 3 : 0;
  const int xyz_at = order == v1::QUATERNION_ORDER_XYZW ? 0 : 1;
  for (size_t i = 0; i < wire_to_joint.size(); ++i) {
    const float* r = in.data() + kRotationFloats * i;
    rotations[wire_to_joint[i]] =
        Eigen::Quaterniond(r[w_at], r[xyz_at], r[xyz_at + 1], r[xyz_at + 2]);
  }
}

void PackTranslation(const Eigen::Vector3d& translation,
                     absl::Span<float> out) {
  assert(out.size() == kTranslationFloats && "three floats");
  for (int a = 0; a < kTranslationFloats; ++a) {
    out[a] = static_cast<float>(translation[a]);
  }
}

Eigen::Vector3d UnpackTranslation(absl::Span<const float> in) {
  assert(in.size() == kTranslationFloats && "three floats");
  return Eigen::Vector3d(in[0], in[1], in[2]);
}

void AppendFrame(absl::Span<const Eigen::Quaterniond> rotations,
                 const Eigen::Vector3d& hips_translation,
                 absl::Span<const int> wire_to_joint, v1::PoseBlock* block,
                 v1::QuaternionOrder order) {
  google::protobuf::RepeatedField<float>* r = block->mutable_rotations();
  const int r_at = r->size();
  const int r_size = kRotationFloats * static_cast<int>(wire_to_joint.size());
  r->Resize(r_at + r_size, 0.0f);
  PackRotations(rotations, wire_to_joint,
                absl::MakeSpan(r->mutable_data() + r_at, r_size), order);
  google::protobuf::RepeatedField<float>* t =
      block->mutable_hips_translations();
  const int t_at = t->size();
  t->Resize(t_at + kTranslationFloats, 0.0f);
  PackTranslation(hips_translation,
                  absl::MakeSpan(t->mutable_data() + t_at, kTranslationFloats));
  block->set_frame_count(block->frame_count() + 1);
}

void ReserveFrames(int frames, int num_joints, v1::PoseBlock* block) {
  const int total = block->frame_count() + frames;
  block->mutable_rotations()->Reserve(kRotationFloats * num_joints * total);
  block->mutable_hips_translations()->Reserve(kTranslationFloats * total);
  block->mutable_time_codes()->Reserve(total);
}

Eigen::Vector3d ReadFrame(const v1::PoseBlock& block, int64_t frame,
                          absl::Span<const int> wire_to_joint,
                          absl::Span<Eigen::Quaterniond> rotations,
                          v1::QuaternionOrder order) {
  const size_t per_frame = kRotationFloats * wire_to_joint.size();
  const size_t first = static_cast<size_t>(frame);
  assert((first + 1) * per_frame <=
             static_cast<size_t>(block.rotations_size()) &&
         (first + 1) * kTranslationFloats <=
             static_cast<size_t>(block.hips_translations_size()) &&
         "ReadFrame of a block CheckPoseBlockSizes did not accept");
  UnpackRotations(absl::MakeConstSpan(
                      block.rotations().data() + first * per_frame, per_frame),
                  wire_to_joint, rotations, order);
  return UnpackTranslation(absl::MakeConstSpan(
      block.hips_translations().data() + first * kTranslationFloats,
      kTranslationFloats));
}

}  // namespace gestyle::wire
