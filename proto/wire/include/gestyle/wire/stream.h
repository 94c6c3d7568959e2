// A Stylize stream's first exchange: the StreamConfig a client opens it with,
// checked and converted into the settings the stream runs with, and the
// StreamReady the server answers with.
#ifndef GESTYLE_WIRE_STREAM_H_
#define GESTYLE_WIRE_STREAM_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/motion/rig.h"
#include "gestyle/motion/skeleton.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::wire {

struct StreamSettings {
  // Method, lookahead, input rate, strength (stylize::kDefaultStrength when
  // the config leaves it unset), start frame and rig (RigOptionsFromWire).
  stylize::StreamOptions options;
  // config.skeleton_bvh's hierarchy, or the server's default skeleton.
  motion::Skeleton skeleton;
  // Wire joint i -> skeleton joint (joints.h); the identity when
  // config.joint_names is empty.
  std::vector<int> wire_to_joint;
  std::string request_id;  // config.request_id (CheckRequestId)
  // The order of the 4 floats of every rotation, in and out.
  v1::QuaternionOrder quaternion_order = v1::QUATERNION_ORDER_WXYZ;
};

// Every field of `config` but style_id, which is the server's to resolve.
// InvalidArgument naming the field (as data too: wire/field_error.h), in
// this order: config.method,
// config.lookahead_tokens, config.input_fps, config.strength,
// config.start_frame, config.request_id, config.quaternion_order and
// config.rig (.profile, .units, .up) as fields.h refuses them;
// config.skeleton_bvh when it is not BVH (with the line);
// config.joint_names as MapJoints refuses them. The skeleton is not checked
// against the model or the rig profile here (StreamSession::Create does
// that).
absl::StatusOr<StreamSettings> ParseStreamConfig(
    const v1::StreamConfig& config, const motion::Skeleton& default_skeleton);

// The answer to a config: `model_id`, the joint names in wire order, the
// model and input rates, the method, lookahead, strength and quaternion
// order in effect, the client's request id, the latency (`latency_frames`
// input frames; 0 where nothing is computed) and, when `rig` is given, the
// stream skeleton's rig as resolved (RigInfoToWire).
v1::StreamReady MakeStreamReady(const StreamSettings& settings,
                                absl::string_view model_id, int latency_frames,
                                const motion::RigInfo* rig = nullptr);

// The output's layout once the session is open: output wire joint i is
// joint [i] of session.output_skeleton(): the stream's wire joints
// (settings.wire_to_joint, on the output skeleton), then the joints the
// session adds (the estimated legs of an upper-body rig). Sets `ready`'s
// joint_names to that order, its hips_joint, added_joint_names and, when
// joints are added, output_skeleton_bvh.
std::vector<int> SetOutputLayout(const StreamSettings& settings,
                                 const stylize::StreamSession& session,
                                 v1::StreamReady* ready);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_STREAM_H_
