#include "gestyle/wire/stream.h"

#include <string>
#include <utility>

#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/wire/field_error.h"
#include "gestyle/wire/fields.h"
#include "gestyle/wire/joints.h"

namespace gestyle::wire {

absl::StatusOr<StreamSettings> ParseStreamConfig(
    const v1::StreamConfig& config, const motion::Skeleton& default_skeleton) {
  StreamSettings settings;
  stylize::StreamOptions& options = settings.options;
  absl::StatusOr<stylize::Method> method =
      MethodFromWire(config.method(), "config.method");
  if (!method.ok()) return TagField(method.status(), "config.method");
  options.method = *method;
  absl::StatusOr<int> lookahead =
      LookaheadFromWire(config.lookahead_tokens(), "config.lookahead_tokens");
  if (!lookahead.ok())
    return TagField(lookahead.status(), "config.lookahead_tokens");
  options.lookahead_tokens = *lookahead;
  absl::StatusOr<double> fps =
      InputFpsFromWire(config.input_fps(), "config.input_fps");
  if (!fps.ok()) return TagField(fps.status(), "config.input_fps");
  options.input_fps = *fps;
  options.strength = stylize::kDefaultStrength;
  if (config.has_strength()) {
    if (absl::Status s = CheckStrength(config.strength(), "config.strength");
        !s.ok()) {
      return TagField(s, "config.strength");
    }
    options.strength = config.strength();
  }
  absl::StatusOr<int64_t> start_frame =
      StartFrameFromWire(config.start_frame(), "config.start_frame");
  if (!start_frame.ok())
    return TagField(start_frame.status(), "config.start_frame");
  options.start_frame = *start_frame;
  if (absl::Status s = CheckRequestId(config.request_id(), "config.request_id");
      !s.ok()) {
    return TagField(s, "config.request_id");
  }
  settings.request_id = config.request_id();
  absl::StatusOr<v1::QuaternionOrder> order = QuaternionOrderFromWire(
      config.quaternion_order(), "config.quaternion_order");
  if (!order.ok()) return TagField(order.status(), "config.quaternion_order");
  settings.quaternion_order = *order;
  absl::StatusOr<motion::RigOptions> rig =
      RigOptionsFromWire(config.rig(), "config.rig");
  if (!rig.ok()) return TagField(rig.status(), "config.rig");
  options.rig = *std::move(rig);
  absl::StatusOr<stylize::LowerBody> lower_body =
      LowerBodyFromWire(config.lower_body(), "config.lower_body");
  if (!lower_body.ok())
    return TagField(lower_body.status(), "config.lower_body");
  options.lower_body = *lower_body;

  if (config.skeleton_bvh().empty()) {
    settings.skeleton = default_skeleton;
  } else {
    absl::StatusOr<motion::Motion> parsed =
        motion::ParseBvh(config.skeleton_bvh(), "config.skeleton_bvh");
    if (!parsed.ok()) return TagField(parsed.status(), "config.skeleton_bvh");
    settings.skeleton = std::move(parsed->skeleton);
  }
  if (config.joint_names().empty()) {
    settings.wire_to_joint = IdentityJointMap(settings.skeleton.num_joints());
  } else {
    absl::StatusOr<std::vector<int>> map = MapJoints(
        config.joint_names(), settings.skeleton, "config.joint_names");
    if (!map.ok()) return TagField(map.status(), "config.joint_names");
    settings.wire_to_joint = *std::move(map);
  }
  return settings;
}

v1::StreamReady MakeStreamReady(const StreamSettings& settings,
                                absl::string_view model_id, int latency_frames,
                                const motion::RigInfo* rig) {
  const stylize::StreamOptions& options = settings.options;
  v1::StreamReady ready;
  ready.set_model_id(std::string(model_id));
  AppendJointNames(settings.skeleton, settings.wire_to_joint,
                   ready.mutable_joint_names());
  ready.set_model_fps(model::kModelFps);
  ready.set_input_fps(options.input_fps);
  ready.set_latency_frames(latency_frames);
  ready.set_latency_seconds(latency_frames / options.input_fps);
  ready.set_lookahead_tokens(options.lookahead_tokens);
  ready.set_method(MethodToWire(options.method));
  ready.set_strength(options.strength);
  ready.set_request_id(settings.request_id);
  ready.set_quaternion_order(settings.quaternion_order);
  ready.set_lower_body(LowerBodyToWire(options.lower_body));
  if (rig != nullptr) *ready.mutable_rig() = RigInfoToWire(*rig);
  return ready;
}

std::vector<int> SetOutputLayout(const StreamSettings& settings,
                                 const stylize::StreamSession& session,
                                 v1::StreamReady* ready) {
  const motion::Skeleton& out = session.output_skeleton();
  const absl::Span<const int> moved = session.output_joint_of_input();
  std::vector<int> out_wire_to_joint;
  out_wire_to_joint.reserve(settings.wire_to_joint.size() +
                            session.added_joints().size());
  for (int j : settings.wire_to_joint) out_wire_to_joint.push_back(moved[j]);
  ready->clear_added_joint_names();
  for (int j : session.added_joints()) {
    out_wire_to_joint.push_back(j);
    ready->add_added_joint_names(out.joint(j).name);
  }
  ready->clear_joint_names();
  AppendJointNames(out, out_wire_to_joint, ready->mutable_joint_names());
  ready->set_hips_joint(
      settings.skeleton.joint(session.rig().binding.joint[motion::kHips]).name);
  ready->clear_output_skeleton_bvh();
  if (!session.added_joints().empty()) {
    motion::Motion hierarchy;
    hierarchy.skeleton = out;
    hierarchy.fps = settings.options.input_fps;
    ready->set_output_skeleton_bvh(motion::WriteBvh(hierarchy));
  }
  return out_wire_to_joint;
}

}  // namespace gestyle::wire
