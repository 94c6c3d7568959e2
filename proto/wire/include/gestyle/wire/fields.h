// The one definition of each scalar request field's range and of the method
// enum's meaning, for the server (requests) and the client (the values it
// is about to send). Every refusal is InvalidArgument and starts with
// "<field>: ", `field` as the caller names it ("config.lookahead_tokens",
// "lookahead_tokens", "--fps"), so a message says which value was wrong.
#ifndef GESTYLE_WIRE_FIELDS_H_
#define GESTYLE_WIRE_FIELDS_H_

#include <cstdint>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "gestyle/motion/rig.h"
#include "gestyle/stylize/anchor.h"
#include "gestyle/stylize/style.h"
#include "gestyle/stylize/transfer.h"
#include "gestyle/v1/gestyle.pb.h"

namespace gestyle::wire {

// The input rates a stream accepts: core's (stylize/transfer.h), named here
// for the wire's callers.
inline constexpr double kMinInputFps = stylize::kMinInputFps;
inline constexpr double kMaxInputFps = stylize::kMaxInputFps;

// METHOD_UNSPECIFIED is the soft swap. Refuses, "<field>: unknown value N",
// a value this build does not know.
absl::StatusOr<stylize::Method> MethodFromWire(v1::Method method,
                                               absl::string_view field);
// The wire value of `method` (never METHOD_UNSPECIFIED).
v1::Method MethodToWire(stylize::Method method);

// Refuses, "<field>: unknown value N", a value this build does not know.
absl::StatusOr<stylize::LowerBody> LowerBodyFromWire(v1::LowerBody lower_body,
                                                     absl::string_view field);
v1::LowerBody LowerBodyToWire(stylize::LowerBody lower_body);

// A lookahead in 0..model::kMaxLookahead tokens (core's CheckLookahead);
// else "<field>: F is outside 0..20".
absl::StatusOr<int> LookaheadFromWire(int64_t tokens, absl::string_view field);

// OK for a finite rate in kMinInputFps..kMaxInputFps (core's
// CheckInputFps); else "<field>: R is outside 1..1000" (NaN and infinities
// included).
absl::Status CheckInputFps(double fps, absl::string_view field);

// StreamConfig.input_fps: 0 is the model rate (model::kModelFps); any
// other value is snapped (motion::SnapFps), so 30.0000003 is taken as 30 and
// StreamReady.input_fps and the latency say so, then checked as
// CheckInputFps does.
absl::StatusOr<double> InputFpsFromWire(double fps, absl::string_view field);

// OK for a strength in [0, 1] (core's range, stylize::CheckStrength); else
// "<field>: S is outside [0, 1]" (NaN included).
absl::Status CheckStrength(float strength, absl::string_view field);

// The longest client request id (StreamConfig.request_id,
// StylizeClipRequest.request_id), in bytes.
inline constexpr size_t kMaxRequestIdBytes = 128;

// OK for an id of at most kMaxRequestIdBytes printable ASCII characters
// (0x20..0x7e; empty: none given); else "<field>: ..." saying which rule
// it breaks. Ids go into the server's log lines as they are.
absl::Status CheckRequestId(absl::string_view id, absl::string_view field);

// A start frame in 0..stylize::kMaxStartFrame; else "<field>: N is outside
// 0..68719476736".
absl::StatusOr<int64_t> StartFrameFromWire(uint64_t start_frame,
                                           absl::string_view field);

// The longest RigOptions.profile (a custom profile's JSON text), in bytes.
inline constexpr size_t kMaxRigProfileBytes = 64 * 1024;

// A request's RigOptions as core takes them, with allow_profile_files off:
// a request never makes the server read a file. "" is "auto" in each field;
// the profile text is passed on as given once it is known to resolve.
// InvalidArgument naming the field ("<field>.profile: ...", "<field>.units:
// ...", "<field>.up: ...") for a profile longer than kMaxRigProfileBytes or
// one motion::ResolveRigProfile refuses (not auto, a built-in name or
// profile JSON), and for units or an up axis motion::ParseUnits or
// motion::ParseUpAxis refuses.
absl::StatusOr<motion::RigOptions> RigOptionsFromWire(const v1::RigOptions& rig,
                                                      absl::string_view field);

// A rig as resolved (motion::DescribeRig), as StreamReady.rig states it:
// the profile's name, "cm" or "m", "y" or "z".
v1::RigOptions RigInfoToWire(const motion::RigInfo& info);

// QUATERNION_ORDER_WXYZ or _XYZW; "<field>: unknown value N" otherwise.
absl::StatusOr<v1::QuaternionOrder> QuaternionOrderFromWire(
    v1::QuaternionOrder order, absl::string_view field);

}  // namespace gestyle::wire

#endif  // GESTYLE_WIRE_FIELDS_H_
