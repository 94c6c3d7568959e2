// DescribeRig and Retargeter (rig.h); the profiles and their binding are in
// rig_profiles.cc, posing the model skeleton in the rig's rest pose in
// rig_fit.cc.
#include "gestyle/motion/rig.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "gestyle/motion/kinematics.h"
#include "gestyle/motion/reference_skeleton.h"
#include "gestyle/motion/rotation.h"
#include "rig_fit.h"

namespace gestyle::motion {
namespace {

using Quat = Eigen::Quaterniond;
using Vec3 = Eigen::Vector3d;

constexpr std::string_view kModelRigProfile = "bandai-namco-1";

// The rotation taking Y up to the rig's up axis back: Z up -> Y up is -90
// degrees about X (+Z to +Y, +Y to -Z), which keeps the frame right-handed.
Quat WorldRotation(UpAxis up) {
  if (up == UpAxis::kZ)
    return Quat(Eigen::AngleAxisd(-M_PI / 2, Vec3::UnitX()));
  return Quat::Identity();
}

double UnitScale(Units units) { return units == Units::kMetres ? 100.0 : 1.0; }

using rig_fit::PoseAtRest;
using rig_fit::ReferenceOf;
using rig_fit::RestFit;

// The world in which a rig's rest pose `rest` is the model skeleton's
// layout (each bone within 5 degrees of the model's): the given up axis,
// else Y (the model's own) before Z; nullopt in none.
std::optional<UpAxis> ModelLayoutUp(const std::vector<Vec3>& rest,
                                    const RigBinding& binding,
                                    UpAxis given_up) {
  const Skeleton& model = BandaiReferenceSkeleton();
  const std::vector<Vec3> model_rest = RestPositions(model);
  const std::array<std::string_view, kModelJoints> names = ModelJointNames();
  auto model_layout_in = [&](UpAxis up) {
    const Quat w = WorldRotation(up);
    for (int k = 1; k < kModelJoints; ++k) {
      const int parent = ModelJointParent(k);
      if (binding.joint[k] < 0) continue;
      const Vec3 v = w * (rest[binding.joint[k]] - rest[binding.joint[parent]]);
      const Vec3 m = model_rest[*model.Find(names[k])] -
                     model_rest[*model.Find(names[parent])];
      if (v.norm() <= 0 || m.norm() <= 0 ||
          v.normalized().dot(m.normalized()) <= std::cos(5.0 * M_PI / 180.0)) {
        return false;
      }
    }
    return true;
  };
  if (given_up != UpAxis::kAuto) {
    if (model_layout_in(given_up)) return given_up;
    return std::nullopt;
  }
  if (model_layout_in(UpAxis::kY)) return UpAxis::kY;
  if (model_layout_in(UpAxis::kZ)) return UpAxis::kZ;
  return std::nullopt;
}

// The rest pose's extent along the up axis, End Sites included.
double RestHeight(const Skeleton& skeleton, const std::vector<Vec3>& rest,
                  UpAxis up) {
  const int axis = up == UpAxis::kZ ? 2 : 1;
  double low = std::numeric_limits<double>::infinity();
  double high = -low;
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    low = std::min(low, rest[j](axis));
    high = std::max(high, rest[j](axis));
    if (const auto& end = skeleton.joint(j).end_site; end.has_value()) {
      high = std::max(high, (rest[j] + *end)(axis));
    }
  }
  return high - low;
}

}  // namespace

absl::StatusOr<RigInfo> DescribeRig(const Skeleton& skeleton,
                                    const RigOptions& options) {
  if (absl::Status s = skeleton.Validate(); !s.ok()) return s;
  absl::StatusOr<std::optional<RigProfile>> profile =
      ResolveRigProfile(options.profile, options.allow_profile_files);
  if (!profile.ok()) return profile.status();
  absl::StatusOr<RigBinding> binding =
      profile->has_value() ? RigBinding::Bind(skeleton, **profile)
                           : DetectRig(skeleton);
  if (!binding.ok()) return binding.status();

  RigInfo info;
  info.binding = *std::move(binding);
  // The model's own rig without legs is retargeted as any upper-body rig;
  // so is the model's rig under other spellings of its names (the profile
  // matches them ignoring case and a namespace prefix, "hips",
  // "mixamorig:Hips"; issue 29 item 9) or with a toe missing, since the
  // representation binds the model's rig by its exact names.
  const bool bandai = info.binding.profile == kModelRigProfile &&
                      !info.binding.legless() &&
                      ProfileBinding::Bind(skeleton).ok();

  const std::vector<Vec3> rest = RestPositions(skeleton);
  const std::optional<UpAxis> layout_up =
      ModelLayoutUp(rest, info.binding, options.up);
  const Skeleton& model = BandaiReferenceSkeleton();
  const std::vector<Vec3> model_rest = RestPositions(model);
  // The model's layout in other units: its spine, Hips to Head, against
  // the model's (in cm).
  const Vec3 head_over_hips =
      rest[info.binding.joint[kHead]] - rest[info.binding.joint[kHips]];
  const Vec3 model_spine =
      model_rest[*model.Find("Head")] - model_rest[*model.Find("Hips")];
  const Units layout_units = head_over_hips.norm() < model_spine.norm() / 20
                                 ? Units::kMetres
                                 : Units::kCentimetres;
  if (bandai) {
    // The model's own rig, joint names exactly (the representation binds by
    // them), runs without retargeting when it is in the model's units and
    // axes (cm, Y up); in others it is retargeted as a renamed one would be.
    const Units units = options.units != Units::kAuto ? options.units
                        : layout_up.has_value()       ? layout_units
                                                      : Units::kCentimetres;
    const UpAxis up = options.up != UpAxis::kAuto ? options.up
                      : layout_up.has_value()     ? *layout_up
                                                  : UpAxis::kY;
    info.is_model_rig = units == Units::kCentimetres && up == UpAxis::kY;
  }
  if (!info.is_model_rig) info.model_rest_pose = layout_up.has_value();

  if (options.up != UpAxis::kAuto) {
    info.up = options.up;
  } else if (info.is_model_rig) {
    info.up = UpAxis::kY;
  } else if (info.model_rest_pose) {
    // The dataset's rest pose lies along X (its frames carry the standing
    // pose): Y up as the model's, or Z up when it matches only so turned.
    info.up = *layout_up;
    info.up_detected = info.up != UpAxis::kY;
  } else if (head_over_hips.y() > 0 &&
             head_over_hips.y() >= std::abs(head_over_hips.z())) {
    info.up = UpAxis::kY;
    info.up_detected = true;
  } else if (head_over_hips.z() > 0 &&
             head_over_hips.z() > std::abs(head_over_hips.y())) {
    info.up = UpAxis::kZ;
    info.up_detected = true;
  } else {
    return absl::InvalidArgumentError(absl::StrFormat(
        "cannot tell the rig's up axis: in its rest pose the head '%s' is not "
        "above the hips '%s' along Y or Z (head - hips = %.3g %.3g %.3g); "
        "pass the up axis (--up y|z)",
        skeleton.joint(info.binding.joint[kHead]).name,
        skeleton.joint(info.binding.joint[kHips]).name, head_over_hips.x(),
        head_over_hips.y(), head_over_hips.z()));
  }

  info.rest_height = RestHeight(skeleton, rest, info.up);
  if (options.units != Units::kAuto) {
    info.units = options.units;
  } else if (info.is_model_rig) {
    info.units = Units::kCentimetres;
  } else if (info.model_rest_pose) {
    info.units = layout_units;
    info.units_detected = info.units != Units::kCentimetres;
  } else {
    // A person stands 1-2 m tall: under 5 units it is metres, and
    // centimetres above (where it is 100-200).
    info.units = info.rest_height < 5.0 ? Units::kMetres : Units::kCentimetres;
    info.units_detected = true;
  }
  return info;
}

namespace {

// The index in the model skeleton of each model joint, each checked to lie
// under its model parent's.
absl::StatusOr<std::array<int, kModelJoints>> FindModelJoints(
    const Skeleton& model_skeleton) {
  const std::array<std::string_view, kModelJoints> names = ModelJointNames();
  std::array<int, kModelJoints> proxy_joint{};
  for (int k = 0; k < kModelJoints; ++k) {
    std::optional<int> j = model_skeleton.Find(names[k]);
    if (!j.has_value()) {
      return absl::InvalidArgumentError(
          absl::StrCat("Retargeter: the model skeleton lacks joint ",
                       std::string(names[k])));
    }
    proxy_joint[k] = *j;
  }
  for (int k = 1; k < kModelJoints; ++k) {
    if (model_skeleton.parent(proxy_joint[k]) !=
        proxy_joint[ModelJointParent(k)]) {
      return absl::InvalidArgumentError(absl::StrCat(
          "Retargeter: in the model skeleton ", std::string(names[k]),
          " is not a child of ", std::string(names[ModelJointParent(k)])));
    }
  }
  return proxy_joint;
}

// The model's reference pose, Hips at the identity: each model joint's
// position.
std::array<Vec3, kModelJoints> ReferencePositions(
    const Skeleton& model_skeleton, const ReferencePose& reference,
    const std::array<int, kModelJoints>& proxy_joint) {
  std::array<Vec3, kModelJoints> position;
  std::array<Quat, kModelJoints> global;
  for (int k = 0; k < kModelJoints; ++k) {
    const int parent = ModelJointParent(k);
    if (parent < 0) {
      global[k] = Quat::Identity();
      position[k] = Vec3::Zero();
      continue;
    }
    global[k] = global[parent] * ReferenceOf(reference, k);
    position[k] = position[parent] +
                  global[parent] * model_skeleton.joint(proxy_joint[k]).offset;
  }
  return position;
}

// The rig's size against the model's: by the shin, or for a legless rig
// by the body from the hips up to the head.
double SizeRatio(const RestFit& fit) {
  const RigBinding& binding = fit.binding;
  double model_size = 0;
  double rig_size = 0;
  if (!binding.legless()) {
    model_size = fit.ModelOffset(kFootL).norm();
    rig_size = (fit.ModelWorld(binding.joint[kFootL]) -
                fit.ModelWorld(binding.joint[kLowerLegL]))
                   .norm();
  } else {
    for (int k : {kSpine, kChest, kNeck, kHead}) {
      model_size += fit.ModelOffset(k).norm();
      rig_size += (fit.ModelWorld(binding.joint[k]) -
                   fit.ModelWorld(binding.joint[ModelJointParent(k)]))
                      .norm();
    }
  }
  return model_size > 0 ? rig_size / model_size : 1.0;
}

// The proxy's joints: the model skeleton with the rig's bones, each
// expressed in its posed parent's frame, so that the rest pose (and any
// pose without folded joints) puts the mapped joints where the rig has
// them.
std::vector<Joint> ProxyJoints(const RestFit& fit,
                               const std::array<Quat, kModelJoints>& posed,
                               int proxy_hips) {
  const RigBinding& binding = fit.binding;
  std::vector<Joint> joints = fit.model.joints();
  const double size_ratio = SizeRatio(fit);
  for (Joint& j : joints) {
    if (j.end_site.has_value()) *j.end_site *= size_ratio;
  }
  for (int k = 0; k < kModelJoints; ++k) {
    Joint& joint = joints[fit.proxy_joint[k]];
    if (binding.joint[k] < 0) {
      joint.offset *= size_ratio;
    } else if (k == kHips) {
      joint.offset = fit.ModelWorld(binding.joint[kHips]);
    } else {
      const int parent = ModelJointParent(k);
      joint.offset =
          posed[parent].conjugate() * (fit.ModelWorld(binding.joint[k]) -
                                       fit.ModelWorld(binding.joint[parent]));
    }
  }
  // Joints above the Hips (the dataset's floor root) stay at the origin.
  for (int j = 0; j < static_cast<int>(joints.size()); ++j) {
    if (j == proxy_hips) break;
    joints[j].offset.setZero();
  }
  return joints;
}

// The output rig and its index maps (Retargeter's members of those names).
struct OutputRig {
  std::vector<Joint> joints;
  std::vector<int> output_joint_of_rig;
  std::vector<int> rig_joint_of_output;
  std::vector<int> model_joint_of_output;
  std::vector<int> added_joints;
};

// The output rig as the rig itself.
OutputRig OutputAsRig(const Skeleton& rig) {
  const int n = rig.num_joints();
  OutputRig out;
  out.joints = rig.joints();
  out.output_joint_of_rig.resize(n);
  for (int j = 0; j < n; ++j) out.output_joint_of_rig[j] = j;
  out.rig_joint_of_output = out.output_joint_of_rig;
  out.model_joint_of_output.assign(n, -1);
  return out;
}

// The model joints added to a legless rig's output, in output order.
std::vector<int> LegsToAdd(const RigBinding& binding) {
  std::vector<int> added;
  for (int k = kUpperLegL; k < kModelJoints; ++k) {
    // Toes the profile names none for (a Poser rig's) are left out.
    if ((k == kToesL || k == kToesR) && !binding.absent_names[k - 1].empty() &&
        binding.absent_names[k].empty()) {
      continue;
    }
    added.push_back(k);
  }
  return added;
}

// The joints of the legs `added` (model joints) under rig joint `under`,
// output joint `under_output`, to follow output joint `last`.
std::vector<Joint> AddedLegs(const RestFit& fit,
                             const std::array<Quat, kModelJoints>& align,
                             const Skeleton& proxy, int under, int under_output,
                             int last, const std::vector<int>& added) {
  const RigBinding& binding = fit.binding;
  const std::array<std::string_view, kModelJoints> names = ModelJointNames();
  const int count = static_cast<int>(added.size());
  // In the rig's rest pose every global rotation is the identity, so an
  // added joint's offset is its model bone turned by its posed parent's
  // alignment, in rig units: A_parent u / scale.
  std::array<int, kModelJoints> out_index;
  out_index.fill(-1);
  for (int i = 0; i < count; ++i) out_index[added[i]] = last + 1 + i;
  JointChannels channels;
  channels.rotation_order =
      fit.rig.joint(binding.joint[kHips]).channels.rotation_order;
  const Vec3 under_offset =
      fit.world.conjugate() *
      (fit.ModelWorld(binding.joint[kHips]) - fit.ModelWorld(under)) /
      fit.scale;
  std::vector<Joint> legs;
  for (int i = 0; i < count; ++i) {
    const int k = added[i];
    const int parent = ModelJointParent(k);
    Joint j;
    j.name = binding.absent_names[k].empty() ? std::string(names[k])
                                             : binding.absent_names[k];
    while (fit.rig.Find(j.name).has_value()) j.name += "_added";
    j.parent = parent == kHips ? under_output : out_index[parent];
    j.offset =
        align[parent] * proxy.joint(fit.proxy_joint[k]).offset / fit.scale;
    if (parent == kHips) j.offset += under_offset;
    j.channels = channels;
    const bool leaf = i + 1 == count || ModelJointParent(added[i + 1]) != k;
    if (leaf) {
      const Joint& model_joint = proxy.joint(fit.proxy_joint[k]);
      Vec3 end = model_joint.end_site.value_or(Vec3::Zero());
      // A foot without toes points at where the model's toes are.
      if (k == kFootL || k == kFootR) {
        end = proxy.joint(fit.proxy_joint[k + 1]).offset;
      }
      j.end_site = Vec3(align[k] * end / fit.scale);
    }
    legs.push_back(std::move(j));
  }
  return legs;
}

// The output rig of a legless rig: the rig with the model's legs added
// under the joint whose global rotation the Hips' target is.
OutputRig OutputWithLegs(const RestFit& fit,
                         const std::array<Quat, kModelJoints>& align,
                         const Skeleton& proxy) {
  const Skeleton& rig = fit.rig;
  const int n = rig.num_joints();
  const int under = fit.binding.chain_end[kHips];
  // The last joint of its subtree: depth-first, the subtree is the run
  // of joints after it whose parents lie in it.
  int last = under;
  while (last + 1 < n && rig.parent(last + 1) >= under) ++last;
  const std::vector<int> added = LegsToAdd(fit.binding);
  const int count = static_cast<int>(added.size());
  OutputRig out;
  out.output_joint_of_rig.resize(n);
  for (int j = 0; j < n; ++j) {
    out.output_joint_of_rig[j] = j <= last ? j : j + count;
  }
  std::vector<Joint> legs = AddedLegs(
      fit, align, proxy, under, out.output_joint_of_rig[under], last, added);
  for (int j = 0; j < n; ++j) {
    Joint joint = rig.joint(j);
    if (joint.parent >= 0) joint.parent = out.output_joint_of_rig[joint.parent];
    out.joints.push_back(std::move(joint));
    if (j == last) {
      for (Joint& leg : legs) out.joints.push_back(leg);
    }
  }
  out.rig_joint_of_output.assign(out.joints.size(), -1);
  out.model_joint_of_output.assign(out.joints.size(), -1);
  for (int j = 0; j < n; ++j) {
    out.rig_joint_of_output[out.output_joint_of_rig[j]] = j;
  }
  for (int i = 0; i < count; ++i) {
    out.added_joints.push_back(last + 1 + i);
    out.model_joint_of_output[last + 1 + i] = added[i];
  }
  return out;
}

}  // namespace

absl::StatusOr<Retargeter> Retargeter::Create(const Skeleton& rig,
                                              const RigInfo& info,
                                              const Skeleton& model_skeleton,
                                              const ReferencePose& reference,
                                              bool add_missing_legs) {
  const RigBinding& binding = info.binding;
  if (static_cast<int>(binding.model_joint_of.size()) != rig.num_joints()) {
    return absl::InvalidArgumentError(
        "Retargeter: the rig binding was made for another skeleton");
  }
  absl::StatusOr<std::array<int, kModelJoints>> proxy_joint =
      FindModelJoints(model_skeleton);
  if (!proxy_joint.ok()) return proxy_joint.status();
  Retargeter r;
  r.rig_ = rig;
  r.info_ = info;
  r.world_ = WorldRotation(info.up);
  r.scale_ = UnitScale(info.units);
  r.proxy_joint_ = *proxy_joint;
  r.proxy_hips_ = r.proxy_joint_[kHips];
  for (int k = 0; k < kModelJoints; ++k) {
    r.absent_rotation_[k] = ReferenceOf(reference, k);
  }

  const RestFit fit{
      .rig = rig,
      .binding = binding,
      .model = model_skeleton,
      .reference = reference,
      .proxy_joint = r.proxy_joint_,
      .world = r.world_,
      .scale = r.scale_,
      .rig_rest = RestPositions(rig),
      .reference_position =
          ReferencePositions(model_skeleton, reference, r.proxy_joint_),
  };
  const std::array<Quat, kModelJoints> posed =
      PoseAtRest(fit, info.model_rest_pose);
  for (int k = 0; k < kModelJoints; ++k) {
    // At rest every rig global rotation is the identity, so
    // posed = W * I * A.
    r.align_[k] = (r.world_.conjugate() * posed[k]).normalized();
    r.align_inverse_[k] = r.align_[k].conjugate();
  }
  r.proxy_ = Skeleton(ProxyJoints(fit, posed, r.proxy_hips_));

  OutputRig out = add_missing_legs && binding.legless()
                      ? OutputWithLegs(fit, r.align_, r.proxy_)
                      : OutputAsRig(rig);
  r.output_rig_ = Skeleton(std::move(out.joints));
  r.output_joint_of_rig_ = std::move(out.output_joint_of_rig);
  r.rig_joint_of_output_ = std::move(out.rig_joint_of_output);
  r.model_joint_of_output_ = std::move(out.model_joint_of_output);
  r.added_joints_ = std::move(out.added_joints);
  return r;
}

void Retargeter::ToModel(absl::Span<const Quat> rig_rotations,
                         absl::Span<const Vec3> rig_translations,
                         absl::Span<Quat> model_rotations,
                         absl::Span<Vec3> model_translations) const {
  const int n = rig_.num_joints();
  const int m = proxy_.num_joints();
  if (static_cast<int>(rig_rotations.size()) != n ||
      static_cast<int>(rig_translations.size()) != n ||
      static_cast<int>(model_rotations.size()) != m ||
      static_cast<int>(model_translations.size()) != m) {
    return;
  }
  absl::InlinedVector<Quat, 128> global(n);
  for (int j = 0; j < n; ++j) {
    const int p = rig_.parent(j);
    global[j] = p < 0 ? rig_rotations[j] : global[p] * rig_rotations[j];
  }
  const RigBinding& b = info_.binding;
  std::array<Quat, kModelJoints> model_global;
  for (int j = 0; j < m; ++j) {
    model_rotations[j] = Quat::Identity();
    model_translations[j] = proxy_.joint(j).offset;
  }
  for (int k = 0; k < kModelJoints; ++k) {
    const int parent = ModelJointParent(k);
    const Quat parent_global =
        parent < 0 ? Quat::Identity() : model_global[parent];
    if (b.joint[k] < 0) {
      model_global[k] = parent_global * absent_rotation_[k];
    } else {
      model_global[k] = world_ * global[b.chain_end[k]] * align_[k];
    }
    model_rotations[proxy_joint_[k]] =
        (parent_global.conjugate() * model_global[k]).normalized();
  }
  model_translations[proxy_hips_] =
      scale_ * (world_ * GlobalPosition(rig_, rig_rotations, rig_translations,
                                        b.joint[kHips]));
}

void Retargeter::FromModel(absl::Span<const Quat> model_rotations,
                           absl::Span<const Vec3> model_translations,
                           absl::Span<const Quat> content_rotations,
                           absl::Span<const Vec3> content_translations,
                           absl::Span<Quat> out_rotations,
                           absl::Span<Vec3> out_translations) const {
  const int n = rig_.num_joints();
  const int m = proxy_.num_joints();
  const int out_n = output_rig_.num_joints();
  if (static_cast<int>(model_rotations.size()) != m ||
      static_cast<int>(model_translations.size()) != m ||
      static_cast<int>(content_rotations.size()) != n ||
      static_cast<int>(content_translations.size()) != n ||
      static_cast<int>(out_rotations.size()) != out_n ||
      static_cast<int>(out_translations.size()) != out_n) {
    return;
  }
  const RigBinding& b = info_.binding;
  // The model's globals, then the rig globals they ask for at each chain's
  // end.
  std::array<Quat, kModelJoints> target;
  {
    std::array<Quat, kModelJoints> model_global;
    for (int k = 0; k < kModelJoints; ++k) {
      const int parent = ModelJointParent(k);
      // Joints above the proxy's Hips are the identity root.
      const Quat parent_global =
          parent < 0 ? Quat::Identity() : model_global[parent];
      model_global[k] = parent_global * model_rotations[proxy_joint_[k]];
      target[k] = world_.conjugate() * model_global[k] * align_inverse_[k];
    }
  }
  const Vec3 hips_world =
      world_.conjugate() * model_translations[proxy_hips_] / scale_;

  // Output joint o is rig joint rig_joint_of_output_[o] (the same index
  // when no legs are added, so that `out_*` may alias `content_*`: joint o
  // reads only content joints at o and below it, not yet written) or an
  // added leg joint, which takes its model joint's target.
  absl::InlinedVector<Quat, 128> global(out_n);
  for (int o = 0; o < out_n; ++o) {
    const int p = output_rig_.parent(o);
    const Quat parent_global = p < 0 ? Quat::Identity() : global[p];
    const int j = rig_joint_of_output_[o];
    Quat local;
    if (j < 0) {
      local = (parent_global.conjugate() * target[model_joint_of_output_[o]])
                  .normalized();
      out_translations[o] = output_rig_.joint(o).offset;
    } else {
      const int k = b.model_joint_of[j];
      local = content_rotations[j];
      if (k >= 0 && b.joint[k] == j) {
        // The first joint of the chain takes the change; the folded joints
        // below it keep their content rotations.
        Quat folded = Quat::Identity();
        for (int c = b.chain_end[k]; c != j; c = rig_.parent(c)) {
          folded = content_rotations[c] * folded;
        }
        local = NearestHemisphere(
            (parent_global.conjugate() * target[k] * folded.conjugate())
                .normalized(),
            content_rotations[j]);
      }
      out_translations[o] = content_translations[j];
    }
    out_rotations[o] = local;
    global[o] = parent_global * local;
  }
  const int hips = output_joint_of_rig_[b.joint[kHips]];
  const int hips_parent = output_rig_.parent(hips);
  if (hips_parent < 0) {
    out_translations[hips] = hips_world;
  } else {
    // Joints above the hips are passed through, so their pose is final.
    const Vec3 parent_position = GlobalPosition(output_rig_, out_rotations,
                                                out_translations, hips_parent);
    out_translations[hips] =
        global[hips_parent].conjugate() * (hips_world - parent_position);
  }
}

namespace {

absl::Status CheckClip(const Motion& motion, const Skeleton& skeleton,
                       std::string_view what) {
  const size_t samples = static_cast<size_t>(std::max(motion.num_frames, 0)) *
                         static_cast<size_t>(skeleton.num_joints());
  if (motion.num_joints() != skeleton.num_joints() ||
      motion.rotations.size() != samples ||
      motion.translations.size() != samples) {
    return absl::InvalidArgumentError(absl::StrCat(
        std::string(what), ": ", motion.rotations.size(), " rotations and ",
        motion.translations.size(), " translations for ", motion.num_frames,
        " frames of ", motion.num_joints(), " joints; the ", std::string(what),
        " rig has ", skeleton.num_joints()));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Motion> Retargeter::ToModel(const Motion& motion) const {
  if (absl::Status s = CheckClip(motion, rig_, "clip"); !s.ok()) return s;
  Motion out;
  out.skeleton = proxy_;
  out.fps = motion.fps;
  out.Resize(motion.num_frames);
  const int m = proxy_.num_joints();
  for (int f = 0; f < motion.num_frames; ++f) {
    ToModel(
        FrameRotations(motion, f), FrameTranslations(motion, f),
        absl::MakeSpan(out.rotations).subspan(static_cast<size_t>(f) * m, m),
        absl::MakeSpan(out.translations)
            .subspan(static_cast<size_t>(f) * m, m));
  }
  return out;
}

absl::StatusOr<Motion> Retargeter::FromModel(const Motion& model_motion,
                                             const Motion& content) const {
  if (absl::Status s = CheckClip(content, rig_, "content"); !s.ok()) return s;
  if (absl::Status s = CheckClip(model_motion, proxy_, "model clip"); !s.ok()) {
    return s;
  }
  if (model_motion.num_frames != content.num_frames) {
    return absl::InvalidArgumentError(
        absl::StrCat("model clip has ", model_motion.num_frames,
                     " frames, the content ", content.num_frames));
  }
  Motion out;
  out.skeleton = output_rig_;
  out.fps = content.fps;
  out.Resize(content.num_frames);
  const int n = output_rig_.num_joints();
  for (int f = 0; f < content.num_frames; ++f) {
    FromModel(
        FrameRotations(model_motion, f), FrameTranslations(model_motion, f),
        FrameRotations(content, f), FrameTranslations(content, f),
        absl::MakeSpan(out.rotations).subspan(static_cast<size_t>(f) * n, n),
        absl::MakeSpan(out.translations)
            .subspan(static_cast<size_t>(f) * n, n));
  }
  return out;
}

}  // namespace gestyle::motion
