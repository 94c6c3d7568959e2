// A StylizeClip request checked and converted into the settings the clip
// runs with, as stream.h does for a stream's StreamConfig: every check of the
// request's own fields in one place, before any style is built.
#ifndef GESTYLE_WIRE_CLIP_H_
#define GESTYLE_WIRE_CLIP_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/motion/motion.h"
#include "gestyle/stylize/pipeline.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::wire {

// One inline style clip: a view into the request (it must outlive the
// settings) and the field it came from, for error messages.
struct InlineStyleClip {
  absl::string_view text;
  std::string source;  // "style_bvh", "style_library_bvh[2]"
};

struct ClipSettings {
  // Method, lookahead (the request's, else model::kMaxLookahead), strength
  // (the request's, else stylize::kDefaultStrength), rig and lower body.
  stylize::StylizeOptions options;
  // content_bvh, parsed; its skeleton fits options.rig (DescribeRig).
  motion::Motion content;
  std::string request_id;  // request_id (CheckRequestId)
  // Exactly one of the two is given: a registered style's id or name (the
  // server's to resolve), or the inline clips (style_bvh first, then
  // style_library_bvh in order), which the server registers.
  std::string style_id;
  std::vector<InlineStyleClip> inline_style;
  std::string model;  // as StylizeClipRequest.model: the server's to resolve
};

// Every field of `request` but the style's and the model's lookup. Refusals
// are InvalidArgument naming the field (wire/field_error.h), in this order:
// request_id; "give exactly one of style_id and inline style clips" when
// both or neither are given (no field); content_bvh when it is not BVH (with
// the line); method, lookahead_tokens, strength, rig (.profile, .units, .up)
// and lower_body as fields.h refuses them; content_bvh when its skeleton
// fits no rig profile, or not the one asked for (motion::DescribeRig, its
// NotFound as InvalidArgument: the client's argument).
absl::StatusOr<ClipSettings> ParseClipRequest(
    const v1::StylizeClipRequest& request);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_CLIP_H_
