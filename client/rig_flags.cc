#include "rig_flags.h"

#include <optional>
#include <string>
#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "gestyle/wire/fields.h"
#include "wire.h"

namespace gestyle::client {
namespace {

std::string BuiltinNames() {
  return absl::StrJoin(motion::BuiltinRigProfiles(), ", ",
                       [](std::string* out, const motion::RigProfile& p) {
                         out->append(p.name);
                       });
}

bool IsAuto(absl::string_view value) {
  return value.empty() || absl::EqualsIgnoreCase(value, "auto");
}

}  // namespace

std::vector<options::Option> RigFlagSpecs() {
  return {
      {.name = "rig",
       .value_name = "auto|NAME|FILE.json",
       .help = absl::StrCat(
           "the clip's rig profile: detected, a built-in one (", BuiltinNames(),
           "), or a custom profile's JSON file, whose text "
           "is sent"),
       .default_value = "auto"},
      {.name = "units",
       .value_name = "auto|cm|m",
       .help = "the clip's length unit (auto: from its rest pose's height)",
       .default_value = "auto"},
      {.name = "up",
       .value_name = "auto|y|z",
       .help = "the clip's up axis (auto: from its rest pose)",
       .default_value = "auto"},
      {.name = "quaternion-order",
       .value_name = "wxyz|xyzw",
       .help = "the order of each rotation's 4 floats on the wire, both ways "
               "(xyzw as glTF and three.js)",
       .default_value = "wxyz"},
      {.name = "model",
       .value_name = "NAME",
       .help = "which of the server's models stylizes the stream "
               "(StreamConfig.model: default, realtime, or a model id; "
               "`gestyle-client model-info` lists them)",
       .default_value = "default"},
      {.name = "lower-body",
       .value_name = "estimated|content",
       .help = "the Hips and legs: the model's estimate, feet held on the "
               "floor, or the clip's own, unchanged (only the body above "
               "the Hips stylized)",
       .default_value = "estimated"},
  };
}

absl::StatusOr<StreamRig> StreamRigFromFlags(const options::Values& flags,
                                             bool* usage_error) {
  *usage_error = true;
  StreamRig out;
  const std::string order =
      absl::AsciiStrToLower(flags.GetOr("quaternion-order", "wxyz"));
  if (order == "xyzw") {
    out.quaternion_order = v1::QUATERNION_ORDER_XYZW;
  } else if (order != "wxyz") {
    return absl::InvalidArgumentError(absl::StrCat(
        "option --quaternion-order: '", order, "' is neither wxyz nor xyzw"));
  }

  const absl::StatusOr<stylize::LowerBody> lower_body = stylize::ParseLowerBody(
      absl::AsciiStrToLower(flags.GetOr("lower-body", "estimated")));
  if (!lower_body.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("option --lower-body: ", lower_body.status().message()));
  }
  out.lower_body = wire::LowerBodyToWire(*lower_body);
  out.model = flags.GetOr("model", "");

  // The server reads no files: a profile file's text goes on the wire.
  const std::string spec = flags.GetOr("rig", "auto");
  std::string text = spec;
  std::string source = "option --rig";
  if (!IsAuto(spec) && motion::FindBuiltinRigProfile(spec) == nullptr &&
      !absl::StartsWith(absl::StripLeadingAsciiWhitespace(spec), "{")) {
    absl::StatusOr<std::string> read =
        ReadFileText(spec, static_cast<int64_t>(wire::kMaxRigProfileBytes));
    if (absl::IsNotFound(read.status())) {
      return absl::InvalidArgumentError(absl::StrCat(
          "option --rig: '", spec, "' is not auto, a built-in profile (",
          BuiltinNames(), ") or a readable profile file"));
    }
    if (!read.ok()) {
      *usage_error = false;
      return read.status();
    }
    text = *std::move(read);
    source = spec;
  }
  absl::StatusOr<motion::RigOptions> local = motion::ParseRigOptions(
      text, flags.GetOr("units", ""), flags.GetOr("up", ""),
      /*allow_profile_files=*/false,
      {.profile = source, .units = "option --units", .up = "option --up"});
  if (!local.ok()) {
    // A profile file's errors start with its path: bad input, not usage.
    *usage_error = absl::StartsWith(local.status().message(), "option --");
    return local.status();
  }
  out.local = *std::move(local);
  if (out.local.units != motion::Units::kAuto) {
    out.wire.set_units(std::string(motion::UnitsName(out.local.units)));
  }
  if (out.local.up != motion::UpAxis::kAuto) {
    out.wire.set_up(std::string(motion::UpAxisName(out.local.up)));
  }
  if (!IsAuto(spec)) out.wire.set_profile(std::move(text));
  *usage_error = false;
  return out;
}

absl::StatusOr<int> StreamHipsJoint(const motion::Skeleton& skeleton,
                                    const motion::RigOptions& rig) {
  absl::StatusOr<motion::RigInfo> info = motion::DescribeRig(skeleton, rig);
  if (info.ok()) return info->binding.joint[0];
  if (std::optional<int> hips = skeleton.Find("Hips")) return *hips;
  return info.status();
}

}  // namespace gestyle::client
