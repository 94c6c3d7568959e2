// The rig options' words (RigOptions in rig.h): units, up axis and the
// profile given on a command line or a request, checked and named in
// errors; and the names of units and axes.
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gestyle/enum_names.h"
#include "gestyle/motion/rig.h"

namespace gestyle::motion {
namespace {

absl::string_view Av(std::string_view s) { return {s.data(), s.size()}; }

}  // namespace

constexpr EnumName<Units> kUnitsNames[] = {
    {Units::kAuto, "auto"}, {Units::kCentimetres, "cm"}, {Units::kMetres, "m"}};
constexpr EnumName<UpAxis> kUpAxisNames[] = {
    {UpAxis::kAuto, "auto"}, {UpAxis::kY, "y"}, {UpAxis::kZ, "z"}};

absl::StatusOr<Units> ParseUnits(std::string_view text) {
  if (std::optional<Units> v = ValueOf(kUnitsNames, text, true)) return *v;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown units \"", absl::CHexEscape(Av(text)),
                   "\" (expected auto, cm or m)"));
}

absl::StatusOr<UpAxis> ParseUpAxis(std::string_view text) {
  if (std::optional<UpAxis> v = ValueOf(kUpAxisNames, text, true)) return *v;
  return absl::InvalidArgumentError(absl::StrCat("unknown up axis \"",
                                                 absl::CHexEscape(Av(text)),
                                                 "\" (expected auto, y or z)"));
}

absl::StatusOr<RigOptions> ParseRigOptions(std::string_view profile,
                                           std::string_view units,
                                           std::string_view up,
                                           bool allow_profile_files,
                                           const RigOptionLabels& labels) {
  auto labelled = [](std::string_view label, const absl::Status& status) {
    return absl::Status(status.code(),
                        absl::StrCat(Av(label), ": ", status.message()));
  };
  RigOptions out;
  out.allow_profile_files = allow_profile_files;
  if (!units.empty()) {
    absl::StatusOr<Units> parsed = ParseUnits(units);
    if (!parsed.ok()) return labelled(labels.units, parsed.status());
    out.units = *parsed;
  }
  if (!up.empty()) {
    absl::StatusOr<UpAxis> parsed = ParseUpAxis(up);
    if (!parsed.ok()) return labelled(labels.up, parsed.status());
    out.up = *parsed;
  }
  const absl::string_view trimmed = absl::StripAsciiWhitespace(Av(profile));
  out.profile = trimmed.empty() ? "auto" : std::string(profile);
  if (absl::StartsWith(trimmed, "{")) {
    // The label is the text's source: its errors start with it.
    absl::StatusOr<RigProfile> parsed =
        ParseRigProfileJson(profile, labels.profile);
    if (!parsed.ok()) return parsed.status();
    return out;
  }
  absl::StatusOr<std::optional<RigProfile>> resolved =
      ResolveRigProfile(profile, allow_profile_files);
  if (!resolved.ok()) {
    std::error_code ec;
    const bool file = allow_profile_files &&
                      std::filesystem::exists(std::string(trimmed), ec);
    return file ? resolved.status()
                : labelled(labels.profile, resolved.status());
  }
  return out;
}

std::string_view UnitsName(Units units) {
  return NameOf(kUnitsNames, units, "auto");
}

std::string_view UpAxisName(UpAxis up) {
  return NameOf(kUpAxisNames, up, "auto");
}

}  // namespace gestyle::motion
