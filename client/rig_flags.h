// The rig of the clip a streaming subcommand sends (StreamConfig.rig) and
// the layout of its rotations (StreamConfig.quaternion_order), from its
// options, shared by `stylize` and `load`:
//   --rig auto|NAME|FILE.json  the clip's rig profile: detected, a built-in
//                              profile, or a custom profile's JSON file,
//                              whose text is sent (the server reads no
//                              file a request names)
//   --units auto|cm|m          the clip's units (auto: from its rest pose)
//   --up auto|y|z              its up axis (auto: from its rest pose)
//   --quaternion-order wxyz|xyzw  the order of each rotation's 4 floats on
//                              the wire, both ways
//   --model NAME               which served model (StreamConfig.model)
#ifndef GESTYLE_CLIENT_RIG_FLAGS_H_
#define GESTYLE_CLIENT_RIG_FLAGS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "gestyle/motion/rig.h"
#include "gestyle/options/options.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::client {

// The option table of the options above.
std::vector<options::Option> RigFlagSpecs();

struct StreamRig {
  v1::RigOptions wire;  // StreamConfig.rig: names and JSON text, no path
  // The same options for the client's own motion::DescribeRig (which joint
  // the stream's Hips translation is).
  motion::RigOptions local;
  v1::QuaternionOrder quaternion_order = v1::QUATERNION_ORDER_WXYZ;
  v1::LowerBody lower_body = v1::LOWER_BODY_ESTIMATED;  // --lower-body
  std::string model;  // --model: StreamConfig.model ("" the default)
};

// Reads the options. `*usage_error` tells a usage error (exit 2: a value
// that is none of those above, naming the option and listing the built-in
// profiles) from a bad profile file (exit 1: unreadable, larger than
// wire::kMaxRigProfileBytes, or not a valid profile, naming the file).
absl::StatusOr<StreamRig> StreamRigFromFlags(const options::Values& flags,
                                             bool* usage_error);

// The joint whose local translation a stream of `skeleton` carries as
// PoseBlock.hips_translations: the one its rig profile maps to the model's
// Hips (motion::DescribeRig with `rig`), else the joint named Hips. When
// neither exists, DescribeRig's error.
absl::StatusOr<int> StreamHipsJoint(const motion::Skeleton& skeleton,
                                    const motion::RigOptions& rig);

}  // namespace gestyle::client

#endif  // GESTYLE_CLIENT_RIG_FLAGS_H_
