#include "gestyle/wire/fields.h"

#include <cassert>
#include <cmath>
#include <optional>
#include <string>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gestyle/model/config.h"
#include "gestyle/motion/bvh.h"
#include "gestyle/stylize/stream_session.h"
#include "gestyle/stylize/transfer.h"

namespace gestyle::wire {

absl::StatusOr<stylize::Method> MethodFromWire(v1::Method method,
                                               absl::string_view field) {
  switch (method) {
    case v1::METHOD_UNSPECIFIED:
    case v1::METHOD_SOFT_SWAP:
      return stylize::Method::kSoft;
    case v1::METHOD_HARD_SWAP:
      return stylize::Method::kHard;
    case v1::METHOD_AVATAR_NET:
      return stylize::Method::kAvatarNet;
    case v1::METHOD_ADAIN:
      return stylize::Method::kAdaIN;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": unknown value ", static_cast<int>(method)));
  }
}

v1::Method MethodToWire(stylize::Method method) {
  switch (method) {
    case stylize::Method::kSoft:
      return v1::METHOD_SOFT_SWAP;
    case stylize::Method::kHard:
      return v1::METHOD_HARD_SWAP;
    case stylize::Method::kAvatarNet:
      return v1::METHOD_AVATAR_NET;
    case stylize::Method::kAdaIN:
      return v1::METHOD_ADAIN;
  }
  assert(false && "a stylize::Method without a wire value");
  return v1::METHOD_SOFT_SWAP;
}

absl::StatusOr<stylize::LowerBody> LowerBodyFromWire(v1::LowerBody lower_body,
                                                     absl::string_view field) {
  switch (lower_body) {
    case v1::LOWER_BODY_ESTIMATED:
      return stylize::LowerBody::kEstimated;
    case v1::LOWER_BODY_CONTENT:
      return stylize::LowerBody::kContent;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          field, ": unknown value ", static_cast<int>(lower_body)));
  }
}

v1::LowerBody LowerBodyToWire(stylize::LowerBody lower_body) {
  return lower_body == stylize::LowerBody::kContent ? v1::LOWER_BODY_CONTENT
                                                    : v1::LOWER_BODY_ESTIMATED;
}

// The ranges are core's (stylize/transfer.h); the messages name the field.
absl::StatusOr<int> LookaheadFromWire(int64_t tokens, absl::string_view field) {
  if (!stylize::CheckLookahead(tokens, field).ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", tokens, " is outside 0..", model::kMaxLookahead));
  }
  return static_cast<int>(tokens);
}

absl::Status CheckInputFps(double fps, absl::string_view field) {
  if (!stylize::CheckInputFps(fps, field).ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", fps, " is outside ", kMinInputFps, "..", kMaxInputFps));
  }
  return absl::OkStatus();
}

absl::StatusOr<double> InputFpsFromWire(double fps, absl::string_view field) {
  if (fps == 0) return model::kModelFps;
  // Snapped before the range check: 1000.001 is 1000, as a clip read with
  // a rounded Frame Time would be. A refusal names the value sent.
  const double snapped = motion::SnapFps(fps);
  if (!CheckInputFps(snapped, field).ok()) return CheckInputFps(fps, field);
  return snapped;
}

absl::Status CheckStrength(float strength, absl::string_view field) {
  // Core's range; the message names the request field.
  if (stylize::CheckStrength(strength, field).ok()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(field, ": ", strength, " is outside [0, 1]"));
}

absl::Status CheckRequestId(absl::string_view id, absl::string_view field) {
  if (id.size() > kMaxRequestIdBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", id.size(), " bytes exceeds the limit of ",
                     kMaxRequestIdBytes));
  }
  for (size_t i = 0; i < id.size(); ++i) {
    const auto c = static_cast<unsigned char>(id[i]);
    if (c < 0x20 || c > 0x7e) {
      return absl::InvalidArgumentError(absl::StrCat(
          field, ": byte ", i, " is not printable ASCII (0x20..0x7e)"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> StartFrameFromWire(uint64_t start_frame,
                                           absl::string_view field) {
  if (start_frame > static_cast<uint64_t>(stylize::kMaxStartFrame)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ", start_frame, " is outside 0..", stylize::kMaxStartFrame));
  }
  return static_cast<int64_t>(start_frame);
}

absl::StatusOr<motion::RigOptions> RigOptionsFromWire(const v1::RigOptions& rig,
                                                      absl::string_view field) {
  if (rig.profile().size() > kMaxRigProfileBytes) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".profile: ", rig.profile().size(),
                     " bytes, more than the limit of ", kMaxRigProfileBytes));
  }
  const std::string profile = absl::StrCat(field, ".profile");
  const std::string units = absl::StrCat(field, ".units");
  const std::string up = absl::StrCat(field, ".up");
  // The server never reads a file a request names.
  return motion::ParseRigOptions(
      rig.profile(), rig.units(), rig.up(),
      /*allow_profile_files=*/false,
      {.profile = profile, .units = units, .up = up});
}

v1::RigOptions RigInfoToWire(const motion::RigInfo& info) {
  v1::RigOptions out;
  out.set_profile(info.binding.profile);
  out.set_units(std::string(motion::UnitsName(info.units)));
  out.set_up(std::string(motion::UpAxisName(info.up)));
  return out;
}

absl::StatusOr<v1::QuaternionOrder> QuaternionOrderFromWire(
    v1::QuaternionOrder order, absl::string_view field) {
  if (!v1::QuaternionOrder_IsValid(order)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": unknown value ", static_cast<int>(order)));
  }
  return order;
}

}  // namespace gestyle::wire
