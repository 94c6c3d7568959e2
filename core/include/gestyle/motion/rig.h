// Any humanoid rig in, the same rig out (DESIGN.md, "Data and skeleton").
//
// The model runs on the Bandai-Namco skeleton (representation.h). A client
// rig is mapped onto it by a RigProfile (which rig joint plays each of the
// model's 21 joints) or, when no built-in profile's names fit, by the
// automatic mapping (rig_automap.h: the humanoid found by the hierarchy's
// shape and its names), bound to the rig's hierarchy by RigBinding, and
// converted frame by frame by a Retargeter:
//
//   model global G_m(k) = W G_rig(e(k)) A_k
//
// where W turns the rig's world (units, up axis) into the model's (cm,
// Y up), e(k) is the deepest rig joint folded into model joint k (Spine1
// and Spine2 between a Spine and a Chest, Neck1 between Neck and Head), and
// A_k is a constant per-joint alignment computed once from the two rest
// poses: the model skeleton posed in the rig's rest pose by bone directions
// (every child bone of a joint with two or more mapped children, the one
// child bone otherwise, starting from the model's reference pose so that
// the twist about a lone bone is the reference pose's). The model skeleton
// the Retargeter runs on ("proxy") has the model's joint names and frames
// and the rig's bone lengths, so positions of mapped joints agree with the
// rig's exactly where no joint was folded.
//
// Back from the model, rig joint e(k) gets W^-1 G_m(k) A_k^-1; the first
// joint of a folded chain takes the change and the folded ones keep the
// content's local rotations; joints outside the model (fingers, face,
// twist bones, props, joints above the hips) keep the content's local
// rotations and every translation but the hips' is the content's. With a
// model that returned its input, a clip comes back unchanged to float
// error.
#ifndef GESTYLE_MOTION_RIG_H_
#define GESTYLE_MOTION_RIG_H_

#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "Eigen/Core"
#include "Eigen/Geometry"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "gestyle/motion/motion.h"
#include "gestyle/motion/representation.h"
#include "gestyle/motion/skeleton.h"

namespace gestyle::motion {

// The model's joints in BandaiProfile order: upper[0..12], then lower.
inline constexpr int kModelJoints = kUpperJoints + kLowerJoints;  // 21

// Their indices in that order.
enum ModelJoint : int {
  kHips,
  kSpine,
  kChest,
  kNeck,
  kHead,
  kShoulderL,
  kUpperArmL,
  kLowerArmL,
  kHandL,
  kShoulderR,
  kUpperArmR,
  kLowerArmR,
  kHandR,
  kUpperLegL,
  kLowerLegL,
  kFootL,
  kToesL,
  kUpperLegR,
  kLowerLegR,
  kFootR,
  kToesR,
};
static_assert(kToesR + 1 == kModelJoints);

// The model joint names in that order (BandaiProfile's names): the keys of
// a custom profile's JSON.
std::array<std::string_view, kModelJoints> ModelJointNames();

// Model joint i's parent among the model joints (-1 for the Hips).
int ModelJointParent(int model_joint);

// Model joints a rig may lack (the toes: Poser rigs have none). The model
// holds such a joint at its reference rotation, and nothing is written back.
bool ModelJointIsOptional(int model_joint);

// The leg joints (UpperLeg_L .. Toes_R). A rig may lack all of them at
// once (an upper-body rig: many speech-gesture generators make no legs);
// it then binds with every leg joint -1, the model reads its upper body as
// any other's, and the Retargeter can add the model's estimated legs to the
// output (Retargeter::Create's `add_missing_legs`).
bool ModelJointIsLeg(int model_joint);

// Which rig joint plays each model joint.
struct RigProfile {
  std::string name;
  // Per model joint (kModelJoints order), the rig joint names accepted for
  // it, in preference order: the first the rig has is taken. Names compare
  // case-insensitively and ignore a namespace prefix ending in ':' on the
  // rig's side ("mixamorig:LeftArm" and "mixamorig1:leftarm" match
  // "LeftArm"). An empty list only for an optional joint the rig family
  // lacks.
  std::array<std::vector<std::string>, kModelJoints> joints;
};

// The built-in profiles, in detection order: bandai-namco-1, beat, mixamo,
// humanik, smpl, poser, genea.
absl::Span<const RigProfile> BuiltinRigProfiles();

// A built-in profile by name (case-insensitive), or nullptr.
const RigProfile* FindBuiltinRigProfile(std::string_view name);

// A custom profile from JSON text:
//   {"name": "my-rig", "joints": {"Hips": "pelvis", "Spine": ["spine_01"],
//    ...}}
// with a key for every model joint (ModelJointNames; the toes may be
// omitted) whose value is a rig joint name or a list of them. `source` names
// the text in errors (a path, or a request field). InvalidArgument naming
// the key for: text that is not JSON, a missing or unknown key, a value
// that is not a name or a list of names, an empty name, or one rig name
// given to two model joints.
absl::StatusOr<RigProfile> ParseRigProfileJson(std::string_view text,
                                               std::string_view source);

// `spec` as --rig and the wire take it: "" or "auto" -> nullopt (detect);
// a built-in profile's name; JSON text (starting with '{'); or, when
// `allow_files`, the path of a JSON file. InvalidArgument naming the spec
// and listing the built-in names otherwise.
absl::StatusOr<std::optional<RigProfile>> ResolveRigProfile(
    std::string_view spec, bool allow_files);

// A profile located in a concrete skeleton.
struct RigBinding {
  std::string profile;  // the profile's name
  // Rig joint playing each model joint (-1: an optional joint the rig
  // lacks).
  std::array<int, kModelJoints> joint{};
  // The deepest rig joint folded into each model joint: the end of the run
  // of rig joints from joint[k] that every mapped model child of k descends
  // through (joint[k] itself when nothing is folded, and for leaves).
  std::array<int, kModelJoints> chain_end{};
  // For each model joint the rig lacks, the name the profile gives it (its
  // first candidate; "" when it gives none), behind the namespace prefix
  // of the rig's hips joint ("mixamorig:"): the names of the legs added to
  // a legless rig's output.
  std::array<std::string, kModelJoints> absent_names;
  // Per rig joint: the model joint it plays or is folded into, else -1
  // (passed through).
  std::vector<int> model_joint_of;
  // How sure the mapping is: 1 for a profile's names; for the automatic
  // mapping (profile kAutoRigProfile, rig_automap.h) the least sure of its
  // joints', at least kMinRigMapConfidence.
  double confidence = 1.0;

  // Whether the rig has no legs (every leg joint -1).
  bool legless() const { return joint[kUpperLegL] < 0; }

  // Every model joint found (names as the profile says) and each one below
  // its model parent's rig joint. NotFound naming the profile and every
  // missing joint; InvalidArgument when two model joints resolve to one rig
  // joint, or when one lies outside its model parent's subtree ("Spine
  // 'spine_01' is not below Hips 'pelvis'"), naming both. A rig with none
  // of the leg joints binds legless when nothing below its hips but the
  // spine could be a leg (no chain of three joints hangs from the hips
  // beside the spine's): legs under other names are not taken for absent.
  // Some legs but not all are NotFound as any missing joint.
  static absl::StatusOr<RigBinding> Bind(const Skeleton& skeleton,
                                         const RigProfile& profile);

  // The same checks and folding for rig joint indices given directly
  // (-1 for an absent optional joint; all the leg joints -1 for a legless
  // rig), under the name `profile`; NotFound naming a required joint given
  // as -1.
  static absl::StatusOr<RigBinding> FromJoints(
      const Skeleton& skeleton, std::string_view profile,
      const std::array<int, kModelJoints>& joints);
};

// The profile name of a mapping found by AutoMapRig (rig_automap.h).
inline constexpr std::string_view kAutoRigProfile = "auto";

// The first built-in profile that binds `skeleton`; when none does, the
// automatic mapping (AutoMapRig: the humanoid found by its hierarchy and
// its names), as profile kAutoRigProfile, when it is sure enough. Else
// NotFound naming the joints it could not place or was unsure of, with a
// ready-to-edit JSON profile (ParseRigProfileJson) of its best guess.
absl::StatusOr<RigBinding> DetectRig(const Skeleton& skeleton);

// The rig's world, read off its rest pose or given.
enum class Units { kAuto, kCentimetres, kMetres };
enum class UpAxis { kAuto, kY, kZ };

struct RigOptions {
  std::string profile = "auto";  // ResolveRigProfile's spec
  Units units = Units::kAuto;
  UpAxis up = UpAxis::kAuto;
  bool allow_profile_files = true;  // false on the server
};

// "cm" / "m", "y" / "z" (and "auto") as the flags and the wire spell them.
absl::StatusOr<Units> ParseUnits(std::string_view text);
absl::StatusOr<UpAxis> ParseUpAxis(std::string_view text);
std::string_view UnitsName(Units units);
std::string_view UpAxisName(UpAxis up);

// RigOptions from their text forms, as the CLI's flags, gestyle-client's and
// the wire give them: `profile` as ResolveRigProfile takes it (checked here,
// so that a bad one is refused before any clip is read), `units` and `up` as
// ParseUnits and ParseUpAxis take them ("" is auto too). Every error starts
// with the label of the value it is about, except those of a profile file
// that exists, which start with its path.
struct RigOptionLabels {
  std::string_view profile;  // "option --rig", "config.rig.profile"...
  std::string_view units;
  std::string_view up;
};
absl::StatusOr<RigOptions> ParseRigOptions(std::string_view profile,
                                           std::string_view units,
                                           std::string_view up,
                                           bool allow_profile_files,
                                           const RigOptionLabels& labels);

// What a rig is and how it maps: what `gestyle inspect` prints.
struct RigInfo {
  RigBinding binding;
  Units units = Units::kCentimetres;  // resolved, never kAuto
  UpAxis up = UpAxis::kY;             // resolved, never kAuto
  bool units_detected = false;        // read off the rest pose
  bool up_detected = false;
  double rest_height = 0;  // head top over the lowest foot, in rig units
  // Whether the rig is the model's own (the Bandai profile, legs and all) in
  // the model's units and axes (cm, Y up): streams and clips then run on it
  // unchanged, without retargeting. The model's rig in metres or Z up is
  // retargeted (model_rest_pose).
  bool is_model_rig = false;
  // Whether the rig's rest pose is the model skeleton's up to units and
  // axes (each bone within 5 degrees of the model's once turned from the
  // rig's world: the dataset's layout along X, not a standing pose), as
  // when the dataset's joints are renamed: its joint frames are then taken
  // as the model's turned into the rig's world (no alignment), so that the
  // model sees the clip's own rotations whatever the units and up axis.
  bool model_rest_pose = false;
};

// Binds the profile (given or detected) and resolves units and up axis:
// up is the axis (Y or Z) along which the rest pose's head lies highest
// above its hips; units are metres when the rest pose stands under 5 units
// tall, else centimetres. For a model_rest_pose rig: up is Y when its rest
// pose is the model's as it is, Z when it is so turned Z up, and units are
// metres when its spine is under 1/20 of the model's. InvalidArgument when
// the rest pose's head is not above its hips along Y or Z (a rest pose lying
// down: pass `up`).
absl::StatusOr<RigInfo> DescribeRig(const Skeleton& skeleton,
                                    const RigOptions& options);

// Converts poses between a client rig and the model skeleton.
class Retargeter {
 public:
  // `model_skeleton` is the model's own (BandaiReferenceSkeleton) and
  // `reference` the model's reference pose (Model::reference()), which
  // fixes the twist about lone bones. Errors as DescribeRig.
  //
  // `add_missing_legs` on a legless rig (RigBinding::legless): the output
  // rig (output_rig) is the rig with the model's legs added under its hips
  // (under the deepest joint folded into the Hips, usually the hips
  // itself), right after that joint's last descendant so that the joints
  // stay depth-first: UpperLeg_L, LowerLeg_L, Foot_L, Toes_L, then the
  // right leg (no toes where the profile names none), named as the profile
  // names them (RigBinding::absent_names, else the model's names), each
  // with three rotation channels in the hips' rotation order, the last of
  // each leg with an End Site. Their rest pose is the model's reference
  // legs under the hips as posed in the rig's rest pose, at the rig's size
  // and in its units and axes; FromModel writes the model's legs onto
  // them. Otherwise the output rig is the rig.
  static absl::StatusOr<Retargeter> Create(const Skeleton& rig,
                                           const RigInfo& info,
                                           const Skeleton& model_skeleton,
                                           const ReferencePose& reference,
                                           bool add_missing_legs = false);

  const Skeleton& rig() const { return rig_; }
  // The skeleton FromModel writes: rig() itself, or rig() with the legs
  // added (see Create).
  const Skeleton& output_rig() const { return output_rig_; }
  // Output joint of each rig joint (the identity when no legs are added).
  absl::Span<const int> output_joint_of_rig() const {
    return output_joint_of_rig_;
  }
  // The output joints that are not the rig's (the added legs, in the order
  // above); empty when none are added.
  absl::Span<const int> added_joints() const { return added_joints_; }
  const RigInfo& info() const { return info_; }
  // The model skeleton with the rig's bone lengths in cm (the proxy).
  const Skeleton& proxy() const { return proxy_; }
  // Hips joint index in the proxy (its parent is a fixed identity root).
  int proxy_hips() const { return proxy_hips_; }

  // One rig pose (local rotations and translations, rig joint count each)
  // to a proxy pose (proxy joint count each). Allocates only for rigs of
  // more than 128 joints.
  void ToModel(absl::Span<const Eigen::Quaterniond> rig_rotations,
               absl::Span<const Eigen::Vector3d> rig_translations,
               absl::Span<Eigen::Quaterniond> model_rotations,
               absl::Span<Eigen::Vector3d> model_translations) const;

  // A proxy pose back onto the rig: `content_*` is the rig pose the model
  // pose was made from (for passed-through and folded joints, rig joint
  // count each); writes the output rig's pose to `out_*` (output_rig joint
  // count each; they may alias `content_*` when no legs are added).
  // Allocates only for rigs of more than 128 joints.
  void FromModel(absl::Span<const Eigen::Quaterniond> model_rotations,
                 absl::Span<const Eigen::Vector3d> model_translations,
                 absl::Span<const Eigen::Quaterniond> content_rotations,
                 absl::Span<const Eigen::Vector3d> content_translations,
                 absl::Span<Eigen::Quaterniond> out_rotations,
                 absl::Span<Eigen::Vector3d> out_translations) const;

  // Whole clips: `motion` and `content` have rig()'s joints; `model_motion`
  // proxy()'s, and the frame count of `content`; the result is on
  // output_rig(). InvalidArgument when the frame arrays do not match (the
  // joint count, num_frames).
  absl::StatusOr<Motion> ToModel(const Motion& motion) const;
  absl::StatusOr<Motion> FromModel(const Motion& model_motion,
                                   const Motion& content) const;

 private:
  Retargeter() = default;

  Skeleton rig_;
  Skeleton output_rig_;
  std::vector<int> output_joint_of_rig_;
  std::vector<int> added_joints_;
  // Per output joint: the rig joint it is (-1 for an added one) and the
  // model joint an added one plays (-1 for the rig's).
  std::vector<int> rig_joint_of_output_;
  std::vector<int> model_joint_of_output_;
  RigInfo info_;
  Skeleton proxy_;
  int proxy_hips_ = 1;
  // Proxy joint index of each model joint.
  std::array<int, kModelJoints> proxy_joint_{};
  std::array<Eigen::Quaterniond, kModelJoints> align_;          // A_k
  std::array<Eigen::Quaterniond, kModelJoints> align_inverse_;  // A_k^-1
  std::array<Eigen::Quaterniond, kModelJoints> absent_rotation_;
  Eigen::Quaterniond world_;  // W's rotation
  double scale_ = 1;          // W's scale: rig units to cm
};

}  // namespace gestyle::motion

#endif  // GESTYLE_MOTION_RIG_H_
