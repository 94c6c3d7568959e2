#include "gestyle/wire/clip.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/motion/rig.h"
#include "gestyle/wire/field_error.h"
#include "gestyle/wire/fields.h"

namespace gestyle::wire {

absl::StatusOr<ClipSettings> ParseClipRequest(
    const v1::StylizeClipRequest& request) {
  ClipSettings settings;
  if (absl::Status s = CheckRequestId(request.request_id(), "request_id");
      !s.ok()) {
    return TagField(s, "request_id");
  }
  settings.request_id = request.request_id();
  const bool inline_style =
      !request.style_bvh().empty() || request.style_library_bvh_size() > 0;
  if (request.style_id().empty() == !inline_style) {
    return absl::InvalidArgumentError(
        "give exactly one of style_id and inline style clips (style_bvh "
        "and/or style_library_bvh)");
  }
  settings.style_id = request.style_id();
  if (!request.style_bvh().empty()) {
    settings.inline_style.push_back({request.style_bvh(), "style_bvh"});
  }
  for (int i = 0; i < request.style_library_bvh_size(); ++i) {
    settings.inline_style.push_back(
        {request.style_library_bvh(i),
         absl::StrCat("style_library_bvh[", i, "]")});
  }
  settings.model = request.model();
  absl::StatusOr<motion::Motion> content =
      motion::ParseBvh(request.content_bvh(), "content_bvh");
  if (!content.ok()) return TagField(content.status(), "content_bvh");

  stylize::StylizeOptions& options = settings.options;
  absl::StatusOr<stylize::Method> method =
      MethodFromWire(request.method(), "method");
  if (!method.ok()) return TagField(method.status(), "method");
  options.method = *method;
  if (request.has_lookahead_tokens()) {
    absl::StatusOr<int> lookahead =
        LookaheadFromWire(request.lookahead_tokens(), "lookahead_tokens");
    if (!lookahead.ok())
      return TagField(lookahead.status(), "lookahead_tokens");
    options.lookahead_tokens = *lookahead;
  }
  if (request.has_strength()) {
    if (absl::Status s = CheckStrength(request.strength(), "strength");
        !s.ok()) {
      return TagField(s, "strength");
    }
    options.strength = request.strength();
  }
  absl::StatusOr<motion::RigOptions> rig =
      RigOptionsFromWire(request.rig(), "rig");
  if (!rig.ok()) return TagField(rig.status(), "rig");
  options.rig = *std::move(rig);
  absl::StatusOr<stylize::LowerBody> lower_body =
      LowerBodyFromWire(request.lower_body(), "lower_body");
  if (!lower_body.ok()) return TagField(lower_body.status(), "lower_body");
  options.lower_body = *lower_body;

  // The content's rig, checked here so that a skeleton no profile fits (or
  // whose up axis cannot be told) is named as the content's.
  if (absl::StatusOr<motion::RigInfo> info =
          motion::DescribeRig(content->skeleton, options.rig);
      !info.ok()) {
    return ClientArgument(info.status(), "content_bvh");
  }
  settings.content = *std::move(content);
  return settings;
}

}  // namespace gestyle::wire
