"""The gestyle.v1 client: gestyle.Client and what its calls take and give.

    import gestyle
    client = gestyle.Client("127.0.0.1:50051")
    bvh_text = client.stylize_clip(content="content.bvh", style="happy.bvh")
    clip = gestyle.bvh.read("content.bvh")
    for pose in client.stylize(clip.poses(), style="happy.bvh", skeleton=clip):
        ...  # pose.index, pose.rotations (J, 4), pose.hips_translation (3,)

A style is given as a BVH file (a path), BVH text, a gestyle.bvh.Clip, a
list of those (a style library: the swap attends over all their tokens),
or a registered style's id or name. `strength` in [0, 1] blends the result
with the content's own motion (0: unchanged, 1: the full swap; None: the
server's ModelInfo.default_strength).

A pose is a (rotations, hips_translation) pair: `rotations` 4 floats
(w, x, y, z, or x, y, z, w with quaternion_order="xyzw") per joint, shape
(J, 4) or flat, local rotations as unit quaternions in the stream's joint
order; `hips_translation` the local translation of the rig's hips joint
(Hips on the model's skeleton, in centimetres; mixamorig:Hips, pelvis, ...
on another rig, in its units). Output pose n arrives once input pose
n + latency_frames has been sent (the server states latency_frames in its
ready message), the tail after the input ends.

Any humanoid rig: content clips and stream skeletons may be on any rig the
server has a profile for (Bandai-Namco, BEAT, Mixamo, HumanIK, SMPL, Poser,
GENEA) or a custom profile; the result comes back on the same rig.
`rig=`, `units=` and `up=` on stylize and stylize_clip override what the
server detects (rig_options).

Several replicas: `Client("a:50051,b:50051,c:50051")` keeps a channel per
address and fails over between them; a gRPC target such as
"dns:///gestyle.default.svc:50051" is one channel balancing round_robin over
what it resolves to. A stream whose call breaks (UNAVAILABLE: a replica
died or drains) resumes on another replica: the client resends the input
the model's band needs and drops the outputs it already yielded, so the
caller sees every frame once and in order. Streams up to `resume_window`
input frames resume exactly; longer ones resend a bounded context and may
differ slightly right after the seam (deploy/README.md has the numbers). A
replica that lacks the style (NOT_FOUND) gets it registered again from the
clips this client registered.

TLS: `Client(address, tls=True)` verifies the server with gRPC's default
roots, `tls="ca.pem"` (a path or PEM bytes) with those, and
`tls=gestyle.TLS(root_certificates=..., certificate_chain=...,
private_key=..., server_name=...)` adds a client certificate (mTLS) or the
name to check. `token` is sent as "authorization: Bearer <token>" on every
call.
"""

import collections
import json
import math
import os
import threading
import time
from typing import (Callable, Dict, Iterable, Iterator, List, NamedTuple,
                    Optional, Sequence, Tuple)

import grpc
import numpy as np

from . import bvh

try:
    from ._proto import gestyle_pb2 as pb
    from ._proto import gestyle_pb2_grpc as pb_grpc
except ImportError as e:
    raise ImportError(
        "gestyle: the generated gRPC stubs (gestyle._proto.gestyle_pb2) are "
        "missing: install the package with pip (its build generates them) "
        "or build the CMake target gestyle_python_client and use "
        f"<build>/client/python ({e})") from None

DEFAULT_SERVER = "127.0.0.1:50051"
# Metadata naming a call's style, for a proxy hashing on it (ring_hash in
# deploy/k8s/envoy) so a style's calls meet the replica holding its bank.
STYLE_ID_HEADER = "x-gestyle-style-id"
STYLE_CHUNK_BYTES = 64 * 1024
MAX_FRAMES_PER_BLOCK = 4096
# Streams up to this many input frames resume exactly (one minute at 60 fps).
DEFAULT_RESUME_WINDOW = 3600
# Calls one stream may make in all, and calls in a row that may fail without
# delivering a new output frame.
MAX_STREAM_ATTEMPTS = 16
MAX_FAILURES_WITHOUT_PROGRESS = 8

METHODS = {
    "soft": pb.METHOD_SOFT_SWAP,
    "hard": pb.METHOD_HARD_SWAP,
    "avatarnet": pb.METHOD_AVATAR_NET,
    "adain": pb.METHOD_ADAIN,
}

_TARGET_SCHEMES = ("dns:", "ipv4:", "ipv6:", "unix:", "unix-abstract:",
                   "vsock:", "xds:")
# round_robin over every resolved address, and client-side health checking
# of the server's overall status, which it sets to NOT_SERVING while
# draining.
_SERVICE_CONFIG = ('{"loadBalancingConfig":[{"round_robin":{}}],'
                   '"healthCheckConfig":{"serviceName":""}}')
_FRAMES_PER_TOKEN = 8          # model frames per token stride
_RECEPTIVE_MARGIN_FRAMES = 32  # encoder, token window and decoders
_IN_FLIGHT_FRAMES = 64


class Frame(NamedTuple):
    """One input pose. Client.stylize also takes a plain
    (rotations, hips_translation) pair, e.g. from gestyle.bvh.Clip.poses()."""
    rotations: Sequence[float]         # (J, 4) or 4 J: w, x, y, z per joint
                                       # (x, y, z, w: quaternion_order="xyzw")
    hips_translation: Sequence[float]  # x, y, z of the rig's hips joint


class Pose(NamedTuple):
    """One stylized pose; `index` is the input frame it stands for and
    `time_code` its time in seconds, index / input fps (the server's
    PoseBlock.time_codes; NaN from a server that predates them)."""
    index: int
    rotations: np.ndarray         # float32, (joints, 4): w, x, y, z (x, y,
                                  # z, w with quaternion_order="xyzw")
    hips_translation: np.ndarray  # float32, (3,): the rig's hips joint
    time_code: float = float("nan")


class Resumed(NamedTuple):
    """Passed to stylize's on_resume when a broken stream resumes."""
    from_server: str
    to_server: str
    code: str              # status code of the broken call
    next_output: int       # first output frame the new call must give
    resent_from: int       # input frame the new call starts at


class GestyleError(Exception):
    """A failed call: `code` is the gRPC status code name (e.g. NOT_FOUND)."""

    def __init__(self, rpc: str, code: str, message: str):
        super().__init__(f"{rpc}: {code}: {message}")
        self.rpc = rpc
        self.code = code
        self.message = message


def _error(rpc: str, e: grpc.RpcError) -> GestyleError:
    code = e.code().name if hasattr(e, "code") and e.code() else "UNKNOWN"
    details = e.details() if hasattr(e, "details") else str(e)
    return GestyleError(rpc, code, details or "")


def method_value(method) -> int:
    """'soft' | 'hard' | 'avatarnet' | 'adain' or an enum value."""
    if isinstance(method, int):
        return method
    try:
        return METHODS[method.lower()]
    except KeyError:
        raise ValueError(f"method '{method}' is not one of {', '.join(METHODS)}") from None


LOWER_BODIES = {"estimated": pb.LOWER_BODY_ESTIMATED,
                "content": pb.LOWER_BODY_CONTENT}


def lower_body_value(lower_body) -> int:
    """'estimated' (the model's legs, feet held on the floor) | 'content'
    (the input's own Hips and legs, unchanged) or an enum value."""
    if isinstance(lower_body, int):
        return lower_body
    try:
        return LOWER_BODIES[str(lower_body).lower()]
    except KeyError:
        raise ValueError(f"lower_body '{lower_body}' is not one of "
                         f"{', '.join(LOWER_BODIES)}") from None


def check_strength(strength) -> float:
    """The strength as a float; ValueError unless it is in [0, 1]."""
    try:
        value = float(strength)
    except (TypeError, ValueError):
        raise ValueError(f"strength {strength!r} is not a number") from None
    if not 0.0 <= value <= 1.0:  # also refuses NaN
        raise ValueError(f"strength {strength!r} is outside [0, 1]")
    return value


# The server's built-in rig profiles, in detection order (ModelInfo.
# rig_profiles lists a server's own; a name it lists is accepted too).
RIG_PROFILES = ("bandai-namco-1", "beat", "mixamo", "humanik", "smpl",
                "poser", "genea")
UNITS = ("cm", "m")
UP_AXES = ("y", "z")
QUATERNION_ORDERS = {
    "wxyz": pb.QUATERNION_ORDER_WXYZ,
    "xyzw": pb.QUATERNION_ORDER_XYZW,
}
# wire::kMaxRigProfileBytes: the longest RigOptions.profile a server takes.
MAX_RIG_PROFILE_BYTES = 64 * 1024


def _is_auto(value) -> bool:
    return value is None or (isinstance(value, str) and
                             value.strip().lower() in ("", "auto"))


def _choice(value, what: str, allowed: Sequence[str]) -> str:
    """"" for None/""/"auto", else `value` lower-cased when it is one of
    `allowed`; ValueError naming `what` otherwise."""
    if _is_auto(value):
        return ""
    if isinstance(value, str) and value.strip().lower() in allowed:
        return value.strip().lower()
    raise ValueError(f"{what} {value!r} is not one of auto, "
                     f"{', '.join(allowed)}")


def quaternion_order_value(order) -> int:
    """'wxyz' | 'xyzw' (either case) or a QuaternionOrder enum value;
    ValueError naming quaternion_order otherwise."""
    if isinstance(order, int) and not isinstance(order, bool):
        if order in QUATERNION_ORDERS.values():
            return order
    elif isinstance(order, str) and order.lower() in QUATERNION_ORDERS:
        return QUATERNION_ORDERS[order.lower()]
    raise ValueError(f"quaternion_order {order!r} is neither 'wxyz' nor 'xyzw'")


def _order_name(order: int) -> str:
    for name, value in QUATERNION_ORDERS.items():
        if value == order:
            return name
    return str(order)


def _profile_json(text: str, source: str) -> str:
    """`text` when it is a JSON object of at most MAX_RIG_PROFILE_BYTES
    (the server checks the rest); ValueError naming `source` otherwise."""
    if len(text.encode("utf-8")) > MAX_RIG_PROFILE_BYTES:
        raise ValueError(f"{source}: the rig profile is more than "
                         f"{MAX_RIG_PROFILE_BYTES} bytes")
    try:
        doc = json.loads(text)
    except ValueError as e:
        raise ValueError(f"{source}: the rig profile is not JSON: {e}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: the rig profile is not a JSON object")
    return text


def rig_options(rig=None, units=None, up=None,
                server_profiles: Optional[Callable[[], Sequence[str]]] = None,
                ) -> "pb.RigOptions":
    """The RigOptions of a clip's or stream's rig (unset fields: detected
    by the server).

    `rig`: None or "auto" (detected from the hierarchy), a built-in
    profile's name (RIG_PROFILES, any case, or one server_profiles() lists),
    a custom profile as JSON text or a dict (json.dumps), or the path of
    a custom profile's JSON file, which is read here and its text sent (the
    server reads no file a request names). `units`: None/"auto", "cm" or
    "m". `up`: None/"auto", "y" or "z". ValueError naming the argument for
    anything else (TypeError for a `rig` of another type)."""
    options = pb.RigOptions(units=_choice(units, "units", UNITS),
                            up=_choice(up, "up", UP_AXES))
    if _is_auto(rig):
        return options
    if isinstance(rig, dict):
        try:
            text = json.dumps(rig)
        except (TypeError, ValueError) as e:
            raise ValueError(f"rig: the profile dict is not JSON: {e}") from None
        options.profile = _profile_json(text, "rig")
        return options
    if isinstance(rig, (bytes, bytearray)):
        try:
            rig = bytes(rig).decode("utf-8")
        except UnicodeDecodeError:
            raise ValueError("rig: the profile is not UTF-8 text") from None
    if not isinstance(rig, (str, os.PathLike)):
        raise TypeError("rig: a built-in profile's name, a profile's JSON "
                        "text, a dict or a JSON file's path, not "
                        f"{type(rig).__name__}")
    if isinstance(rig, str):
        spec = rig.strip()
        if spec.lower() in RIG_PROFILES:
            options.profile = spec.lower()
            return options
        if spec.startswith("{"):
            options.profile = _profile_json(spec, "rig")
            return options
    path = os.fspath(rig)
    if os.path.isfile(path):
        try:
            with open(path, "rb") as f:
                data = f.read(MAX_RIG_PROFILE_BYTES + 4)
        except OSError as e:
            raise ValueError(f"rig: {path}: {e.strerror}") from None
        try:
            text = _strip_bom(data).decode("utf-8")
        except UnicodeDecodeError:
            raise ValueError(f"rig: {path} is not UTF-8 text") from None
        options.profile = _profile_json(text, f"rig: {path}")
        return options
    if isinstance(rig, str) and server_profiles is not None:
        # A profile the server has built in that this client predates.
        names = {n.lower(): n for n in server_profiles()}
        if spec.lower() in names:
            options.profile = names[spec.lower()]
            return options
    raise ValueError(f"rig {path!r} is not auto, a built-in profile "
                     f"({', '.join(RIG_PROFILES)}), a profile's JSON text "
                     "or dict, or a readable profile file")


def style_dir_clips(directory: str) -> List[str]:
    """The .bvh files (either case) of `directory`, sorted by name, as a
    style library takes them; ValueError naming it when it holds none."""
    try:
        names = os.listdir(directory)
    except OSError as e:
        raise ValueError(f"style dir {directory}: {e.strerror}") from None
    found = sorted(os.path.join(directory, n) for n in names
                   if n.lower().endswith(".bvh") and
                   os.path.isfile(os.path.join(directory, n)))
    if not found:
        raise ValueError(f"style dir {directory} holds no .bvh file")
    return found


def split_server_spec(spec: str) -> List[str]:
    """'a:1,b:2' -> ['a:1', 'b:2']; a target URI (dns:///..., ipv4:...)
    stays one target."""
    spec = spec.strip()
    if not spec:
        raise ValueError("server: no address given")
    if spec.startswith(_TARGET_SCHEMES):
        return [spec]
    items = [s.strip() for s in spec.split(",")]
    if any(not s for s in items):
        raise ValueError(f"server: empty address in '{spec}'")
    return items


class ResumePolicy(NamedTuple):
    context_frames: int  # input frames resent before the first missing output
    grid_frames: int     # resume points are multiples of this (whole tokens)
    window_frames: int   # most recent input frames kept for a resume


def resume_policy(input_fps: float, model_fps: float, omega: int,
                  model_latency_frames: int, chunk: int,
                  window_frames: int) -> ResumePolicy:
    """The same policy as the C++ client (client/resume.h): the window is
    at least the context plus what a stream holds ahead of its output."""
    ratio = model_fps / input_fps
    grid = 1
    for l in range(1, 100001):
        tokens = l * ratio / _FRAMES_PER_TOKEN
        if abs(tokens - round(tokens)) < 1e-6 and tokens >= 0.5:
            grid = l
            break
    context = math.ceil((_FRAMES_PER_TOKEN * max(0, omega) +
                         _RECEPTIVE_MARGIN_FRAMES) / ratio - 1e-6)
    context = -(-context // grid) * grid
    window = max(window_frames, context + _frames_ahead(
        input_fps, model_fps, model_latency_frames, chunk))
    return ResumePolicy(context, grid, window)


def _frames_ahead(input_fps: float, model_fps: float, model_latency_frames: int,
                  chunk: int) -> int:
    """Input a stream holds ahead of its output: the latency, two messages
    and frames in flight."""
    return (math.ceil(max(0, model_latency_frames) * input_fps / model_fps) +
            2 * max(1, chunk) + _IN_FLIGHT_FRAMES)


def resume_start(policy: ResumePolicy, next_output: int, frames_sent: int) -> int:
    """Input frame a new call resumes from: 0 while the whole stream so far
    fits the window (exact), else the band's left context before
    next_output on the grid, no earlier than the oldest frame kept."""
    if frames_sent <= policy.window_frames:
        return 0
    oldest = frames_sent - policy.window_frames
    if next_output < oldest:
        raise RuntimeError(
            f"cannot resume: output frame {next_output} is missing but the "
            f"resume window ({policy.window_frames} frames) starts at input "
            f"frame {oldest}")
    start = max(0, next_output - policy.context_frames)
    start -= start % policy.grid_frames
    if start < oldest:
        aligned = -(-oldest // policy.grid_frames) * policy.grid_frames
        start = aligned if aligned <= next_output else oldest
    return start


def _recovery(code: grpc.StatusCode, had_ready: bool) -> str:
    """'retry', 'register' or 'fail' (see client/resume.h Classify)."""
    if code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED):
        return "retry"
    if code == grpc.StatusCode.RESOURCE_EXHAUSTED and not had_ready:
        return "retry"
    if code == grpc.StatusCode.NOT_FOUND and not had_ready:
        return "register"
    return "fail"


def _retry_delay(failures: int) -> float:
    if failures <= 0:
        return 0.0
    return min(1.0, 0.025 * (2 ** min(failures - 1, 6)))


def _frame_arrays(frame, index: int) -> Tuple[np.ndarray, np.ndarray]:
    """Flat float32 copies (compact: a resume window holds thousands) of a
    frame's rotations and Hips translation; ValueError naming the frame."""
    if hasattr(frame, "rotations") and hasattr(frame, "hips_translation"):
        rotations, hips = frame.rotations, frame.hips_translation
    else:
        try:
            rotations, hips = frame
        except (TypeError, ValueError):
            raise ValueError(f"frame {index}: not a (rotations, "
                             "hips_translation) pair") from None
    try:
        rotations = np.array(rotations, dtype=np.float32).reshape(-1)
        hips = np.array(hips, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError) as e:
        raise ValueError(f"frame {index}: {e}") from None
    if hips.size != 3 or rotations.size % 4 or not rotations.size:
        raise ValueError(f"frame {index}: {rotations.size} rotation and "
                         f"{hips.size} translation values")
    return rotations, hips


class _Flush:
    """The type of FLUSH."""
    def __repr__(self) -> str:
        return "gestyle.FLUSH"


# Yielded among the frames given to Client.stylize, at the end of an
# utterance: the server emits every frame it holds at once (the last ones
# edge-padded, as at the end of a clip) and the stream stays open; the
# frames after it start a new segment, stylized as a fresh stream would
# stylize them. Their indices keep counting.
FLUSH = _Flush()


class _Source:
    """Pulls the caller's frames on a thread of its own into a bounded
    window, so that calls can come and go (a resumed call resends from the
    window) while the iterable is consumed exactly once. Never runs more
    than `max_ahead` frames ahead of the output."""

    def __init__(self, frames: Iterable[Frame], window: int, max_ahead: int):
        self._frames = iter(frames)
        self.window = window
        self.max_ahead = max_ahead
        self.cond = threading.Condition()
        self.buffer: collections.deque = collections.deque()
        self.frames_in = 0      # frames pulled from the iterable
        self.done = False       # the iterable is exhausted
        self.error: Optional[Exception] = None
        self.next_output = 0    # the consumer's progress (backpressure)
        self.closed = False
        self.joints: Optional[int] = None
        # Where the caller flushed: the frame counts FLUSH came after.
        self.flushes: List[int] = []
        self._thread = threading.Thread(target=self._pump, daemon=True)
        self._thread.start()

    def oldest(self) -> int:
        return self.frames_in - len(self.buffer)

    def _pump(self) -> None:
        try:
            while True:
                with self.cond:
                    while (not self.closed and
                           self.frames_in - self.next_output >= self.max_ahead):
                        self.cond.wait()
                    if self.closed:
                        return
                try:
                    frame = next(self._frames)
                except StopIteration:
                    with self.cond:
                        self.done = True
                        self.cond.notify_all()
                    return
                if frame is FLUSH:
                    with self.cond:
                        if self.frames_in > 0 and (
                                not self.flushes or
                                self.flushes[-1] < self.frames_in):
                            self.flushes.append(self.frames_in)
                            self.cond.notify_all()
                    continue
                rotations, hips = _frame_arrays(frame, self.frames_in)
                with self.cond:
                    if self.joints is None:
                        self.joints = rotations.size // 4
                    elif rotations.size != 4 * self.joints:
                        raise ValueError(
                            f"frame {self.frames_in}: {rotations.size // 4} joints, "
                            f"earlier frames had {self.joints}")
                    self.buffer.append((rotations, hips))
                    self.frames_in += 1
                    while len(self.buffer) > self.window:
                        self.buffer.popleft()
                    self.cond.notify_all()
        except Exception as e:  # reported by the consuming side
            with self.cond:
                self.error = e
                self.cond.notify_all()

    def advance_output(self, next_output: int) -> None:
        with self.cond:
            self.next_output = next_output
            self.cond.notify_all()

    def close(self) -> None:
        with self.cond:
            self.closed = True
            self.cond.notify_all()


class _CallState:
    def __init__(self, offset: int):
        self.offset = offset
        self.dead = False
        self.call = None
        self.lost: Optional[str] = None



class TLS(NamedTuple):
    """TLS settings for Client(tls=...); PEM bytes, as
    grpc.ssl_channel_credentials takes them."""
    root_certificates: Optional[bytes] = None  # None: gRPC's default roots
    certificate_chain: Optional[bytes] = None  # with private_key: mutual TLS
    private_key: Optional[bytes] = None
    server_name: Optional[str] = None          # to check in the certificate


def _tls_settings(tls) -> Optional[TLS]:
    """None (plaintext) or the TLS settings `tls` stands for: False/None,
    True (default roots), a path or PEM bytes of the roots, or a TLS."""
    if tls is None or tls is False:
        return None
    if tls is True:
        return TLS()
    if isinstance(tls, TLS):
        settings = tls
    elif isinstance(tls, (bytes, bytearray)):
        settings = TLS(root_certificates=bytes(tls))
    elif isinstance(tls, (str, os.PathLike)):
        with open(tls, "rb") as f:
            settings = TLS(root_certificates=f.read())
    else:
        raise TypeError("tls: True, a path or PEM bytes of the root "
                        f"certificates, or a gestyle.TLS, not {type(tls).__name__}")
    if (settings.certificate_chain is None) != (settings.private_key is None):
        raise ValueError("tls: certificate_chain and private_key go together")
    return settings


def _strip_bom(data: bytes) -> bytes:
    # A byte-order mark is not part of the clip (nor of its content id).
    return data[3:] if data.startswith(b"\xef\xbb\xbf") else data


def _is_bvh_text(value: str) -> bool:
    return value.lstrip("\ufeff \t\r\n")[:9].upper() == "HIERARCHY"


def _names_a_file(value: str) -> bool:
    """Whether a style string is a file rather than an id or name, as
    gestyle-client decides: it exists, ends in .bvh or has a directory
    part."""
    return (value.lower().endswith(".bvh") or "/" in value or os.sep in value
            or os.path.isfile(value))


def _clip_bytes(item, what: str) -> Tuple[bytes, str]:
    """(BVH text, label) of one clip given as a path, BVH text (str or
    bytes) or a gestyle.bvh.Clip; the label is a file's stem, else ""."""
    if isinstance(item, bvh.Clip):
        return item.text().encode(), ""
    if isinstance(item, (bytes, bytearray, memoryview)):
        return _strip_bom(bytes(item)), ""
    if isinstance(item, str) and _is_bvh_text(item):
        return _strip_bom(item.encode()), ""
    if isinstance(item, (str, os.PathLike)):
        path = os.fspath(item)
        try:
            with open(path, "rb") as f:
                data = f.read()
        except OSError as e:
            raise ValueError(f"{what}: {path}: {e.strerror}") from None
        if not data:
            raise ValueError(f"{what}: {path} is empty")
        return _strip_bom(data), os.path.splitext(os.path.basename(path))[0]
    raise TypeError(f"{what}: a path, BVH text, or a gestyle.bvh.Clip, not "
                    f"{type(item).__name__}")


def _join_stems(stems: Sequence[str]) -> str:
    """A library's default name, as gestyle-client gives it."""
    shown = "+".join(stems[:3])
    return shown + (f"+{len(stems) - 3} more" if len(stems) > 3 else "")


class _StyleParts(NamedTuple):
    clips: List[bytes]      # BVH text of each clip given
    stems: List[str]        # labels of the clips given as files
    refs: List[str]         # registered styles given by id or name


def _style_parts(style, what: str = "style",
                 allow_empty: bool = False) -> _StyleParts:
    """Splits a style argument into clips and references to registered
    styles: a list or tuple is a library of several."""
    items = list(style) if isinstance(style, (list, tuple)) else [style]
    if not items and not allow_empty:
        raise ValueError(f"{what}: no clip or style given")
    parts = _StyleParts([], [], [])
    for item in items:
        if (isinstance(item, str) and not _is_bvh_text(item) and
                not _names_a_file(item)):
            if not item.strip():
                raise ValueError(f"{what}: an empty style id")
            parts.refs.append(item)
            continue
        data, stem = _clip_bytes(item, what)
        parts.clips.append(data)
        if stem:
            parts.stems.append(stem)
    return parts


class _ClipPoses:
    """A clip's poses for Client.stylize(clip, ...), made once the server
    has named the rig's hips joint (StreamReady.hips_joint): the pose's
    translation is that joint's, whatever the rig calls it (J_Bip_C_Hips,
    CC_Base_Hip, ...). A server that names none leaves the clip's own guess
    (Clip.hips_index)."""

    def __init__(self, clip: bvh.Clip, xyzw: bool):
        self._clip = clip
        self._xyzw = xyzw
        self._cond = threading.Condition()
        self._hips: Optional[int] = None
        self._cancelled = False

    def ready(self, ready) -> None:
        name = ready.hips_joint
        hips = (self._clip.joint_index(name) if name in self._clip.joint_names
                else self._clip.hips_index())
        with self._cond:
            self._hips = hips
            self._cond.notify_all()

    def cancel(self) -> None:
        with self._cond:
            self._cancelled = True
            self._cond.notify_all()

    def __iter__(self):
        with self._cond:
            while self._hips is None and not self._cancelled:
                self._cond.wait()
            if self._cancelled:
                return
            hips = self._hips
        for f in range(self._clip.num_frames):
            yield self._clip._pose(f, hips, self._xyzw)


def _skeleton_clip(skeleton) -> Optional[bvh.Clip]:
    """The clip a stream's skeleton is given as: a Clip, BVH text or a BVH
    path (None: the model's skeleton)."""
    if skeleton is None or isinstance(skeleton, bvh.Clip):
        return skeleton
    data, _ = _clip_bytes(skeleton, "skeleton")
    return bvh.parse(data.decode("utf-8"), "skeleton")


class Client:
    """Channels to one or several gestyle servers and the calls of
    gestyle.v1.GestyleService.

    `address`: "host:port", several as "a:1,b:2", or a gRPC target
    ("dns:///..."). `token`: a bearer token (or None). `tls`: None/False for
    plaintext, True for TLS with the default roots, a path or PEM bytes of
    the roots, or a TLS for a client certificate or server name. `timeout`
    bounds each unary call (seconds); streams have none. `channel` uses a
    channel of the caller's instead (address is then only its label).
    Usable as a context manager (closes its channels)."""

    def __init__(self, address: str = DEFAULT_SERVER, token: Optional[str] = None,
                 tls=None, *, timeout: float = 60.0,
                 channel: Optional[grpc.Channel] = None,
                 resume_window: int = DEFAULT_RESUME_WINDOW):
        settings = _tls_settings(tls)
        self.timeout = timeout
        self.resume_window = resume_window
        self._metadata: Tuple[Tuple[str, str], ...] = ()
        if token and token.strip():
            self._metadata = (("authorization", f"Bearer {token.strip()}"),)
        self._own_channels = channel is None
        # style id -> (name, clips, composed ids), to register it again.
        self._clips: Dict[str, Tuple[str, List[bytes], Tuple[str, ...]]] = {}
        self._model: Optional["pb.ModelInfo"] = None
        # model_info of the other served models, by name (_model_info_for).
        self._model_infos: Dict[str, "pb.ModelInfo"] = {}
        if channel is not None:
            self._addresses = [address]
            self._channels = [channel]
        else:
            self._addresses = split_server_spec(address)
            options = [("grpc.max_receive_message_length", 64 << 20),
                       ("grpc.service_config", _SERVICE_CONFIG),
                       ("grpc.initial_reconnect_backoff_ms", 200),
                       ("grpc.max_reconnect_backoff_ms", 2000)]
            if settings is not None and settings.server_name:
                options.append(("grpc.ssl_target_name_override",
                                settings.server_name))
            if settings is not None:
                credentials = grpc.ssl_channel_credentials(
                    root_certificates=settings.root_certificates,
                    private_key=settings.private_key,
                    certificate_chain=settings.certificate_chain)
                self._channels = [grpc.secure_channel(a, credentials, options=options)
                                  for a in self._addresses]
            else:
                self._channels = [grpc.insecure_channel(a, options=options)
                                  for a in self._addresses]
        self._stubs = [pb_grpc.GestyleServiceStub(c) for c in self._channels]

    @property
    def addresses(self) -> List[str]:
        return list(self._addresses)

    def close(self) -> None:
        if self._own_channels:
            for c in self._channels:
                c.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _on_any(self, rpc: str, call: Callable):
        """call(stub) on each address in turn until one does not answer
        UNAVAILABLE."""
        last = None
        for stub in self._stubs:
            try:
                return call(stub)
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.UNAVAILABLE:
                    raise _error(rpc, e) from None
                last = e
        raise _error(rpc, last) from None

    def _register_on(self, stub, name: str, clips: Sequence[bytes],
                     compose: Sequence[str] = (),
                     style_id: str = "",
                     name_is_default: bool = False) -> "pb.StyleInfo":
        def requests():
            # A default name neither renames a registered style nor
            # collides with another's (Header.name_is_default).
            header = pb.RegisterStyleRequest.Header(
                name=name, total_bytes=sum(len(c) for c in clips),
                compose_style_ids=list(compose),
                name_is_default=name_is_default)
            first = True
            for k, data in enumerate(clips):
                for offset in range(0, len(data), STYLE_CHUNK_BYTES):
                    request = pb.RegisterStyleRequest(
                        bvh_chunk=data[offset:offset + STYLE_CHUNK_BYTES],
                        clip_start=k > 0 and offset == 0)
                    if first:
                        request.header.CopyFrom(header)
                        first = False
                    yield request
            if first:  # composed styles only: the header alone
                yield pb.RegisterStyleRequest(header=header)
        metadata = self._metadata
        if style_id:  # known already: routed like the style's streams
            metadata = metadata + ((STYLE_ID_HEADER, style_id),)
        return stub.RegisterStyle(requests(), timeout=self.timeout,
                                  metadata=metadata)

    def register_style(self, paths, name: Optional[str] = None, *,
                       compose: Sequence[str] = ()) -> "pb.StyleInfo":
        """Registers a style on the first replica that answers and returns
        its StyleInfo (.style_id, .name, .clips, .tokens, .newly_created).

        `paths`: one clip or a list of clips forming one style library; a
        clip is a BVH file's path, BVH text (str or bytes) or a
        gestyle.bvh.Clip, and an id or name of a registered style in the
        list joins its clips to the library (as `compose` does). `name`
        labels it (None: the files' stems joined with "+", as
        gestyle-client names it). Idempotent: the id is a hash of the model
        and the set of clips, whatever their order. The client keeps the
        clips to register them again on a replica that lacks the style.
        ValueError for an empty or unreadable clip."""
        parts = _style_parts(paths, "register_style", allow_empty=bool(compose))
        refs = [self.resolve_style(r) for r in list(parts.refs) + list(compose)]
        name_is_default = name is None
        if name is None:
            name = _join_stems(parts.stems) if parts.stems else (
                "composed" if not parts.clips else "")
        return self._register(name, parts.clips, tuple(refs), name_is_default)

    def _register(self, name: str, clips: List[bytes],
                  compose: Tuple[str, ...],
                  name_is_default: bool = False) -> "pb.StyleInfo":
        info = self._on_any("RegisterStyle",
                            lambda stub: self._register_on(
                                stub, name, clips, compose,
                                name_is_default=name_is_default))
        self._clips[info.style_id] = (name, clips, compose)
        return info

    def styles(self) -> List["pb.StyleInfo"]:
        """Every registered style, in (name, id) order: all the pages of
        ListStyles, from the first replica that answers."""
        def all_pages(stub):
            styles, token, pages = [], "", 0
            while True:
                page = stub.ListStyles(pb.ListStylesRequest(page_token=token),
                                       timeout=self.timeout,
                                       metadata=self._metadata)
                styles.extend(page.styles)
                if not page.next_page_token:
                    return styles
                pages += 1
                if page.next_page_token == token or pages >= 100000:
                    raise RuntimeError("ListStyles: the server's pages do "
                                       f"not end (page {pages})")
                token = page.next_page_token
        return self._on_any("ListStyles", all_pages)

    def get_style(self, style_id: str) -> "pb.StyleInfo":
        return self._on_any("GetStyle", lambda stub: stub.GetStyle(
            pb.GetStyleRequest(style_id=style_id), timeout=self.timeout,
            metadata=self._metadata))

    def resolve_style(self, style: str) -> str:
        """The id of the registered style whose id or name is `style`.
        GestyleError NOT_FOUND when none has it; ValueError when several
        styles share the name."""
        try:
            return self.get_style(style).style_id
        except GestyleError as e:
            if e.code not in ("NOT_FOUND", "INVALID_ARGUMENT"):
                raise
        named = [s.style_id for s in self.styles() if s.name == style]
        if len(named) == 1:
            return named[0]
        if not named:
            raise GestyleError(
                "GetStyle", "NOT_FOUND",
                f"style '{style}' is neither a registered style's id or name "
                "nor a BVH file")
        raise ValueError(f"style name '{style}' is ambiguous: styles "
                         f"{', '.join(named)} have it; give an id")

    def delete_style(self, style_id: str) -> bool:
        """Deletes on every replica; True when any had it."""
        deleted = False
        for stub in self._stubs:
            try:
                deleted |= stub.DeleteStyle(pb.DeleteStyleRequest(style_id=style_id),
                                            timeout=self.timeout,
                                            metadata=self._metadata).deleted
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.NOT_FOUND:
                    raise _error("DeleteStyle", e) from None
        if not deleted:
            raise GestyleError("DeleteStyle", "NOT_FOUND",
                               f"style '{style_id}' is not registered")
        self._clips.pop(style_id, None)
        return deleted

    def model_info(self, model: str = "") -> "pb.ModelInfo":
        """The served model `model` names ("" or "default" the default one,
        "realtime" the low-latency one, or a model id): ModelInfo.models
        lists the names this server accepts."""
        return self._on_any("GetModelInfo", lambda stub: stub.GetModelInfo(
            pb.GetModelInfoRequest(model=model), timeout=self.timeout,
            metadata=self._metadata))

    def _model_info_for(self, model: str) -> "pb.ModelInfo":
        """model_info(model), fetched once per model."""
        if model in ("", "default"):
            if self._model is None:
                self._model = self.model_info()
            return self._model
        if model not in self._model_infos:
            self._model_infos[model] = self.model_info(model)
        return self._model_infos[model]

    def _style_id(self, style) -> str:
        """A registered style's id for `style` (see stylize), registering
        clips given as such."""
        parts = _style_parts(style)
        if not parts.clips and len(parts.refs) == 1:
            return self.resolve_style(parts.refs[0])
        return self.register_style(style).style_id

    def _rig_options(self, rig, units, up) -> "pb.RigOptions":
        """rig_options, asking the server (ModelInfo.rig_profiles) about a
        profile name this client does not know."""
        def server_profiles():
            if self._model is None:
                self._model = self.model_info()
            return list(self._model.rig_profiles)
        return rig_options(rig, units, up, server_profiles)

    def stylize_clip(self, content, style, *, method="soft",
                     lookahead: Optional[int] = None,
                     strength: Optional[float] = None,
                     rig=None, units: Optional[str] = None,
                     up: Optional[str] = None,
                     lower_body="estimated", model: str = "") -> str:
        """Stylizes a whole clip in one call (StylizeClip) and returns the
        result as BVH text, on the content's skeleton at its rate.

        `content`: a BVH file's path, BVH text (str or bytes) or a
        gestyle.bvh.Clip, on any humanoid rig: the result comes back on
        the content's rig, rest pose, units and axes. `style`: as for
        stylize (style clips' rigs are always detected); clips given as
        files or text go inline (the server registers them on the fly).
        `lookahead` None is the offline result (20 tokens); `strength` None
        the server's default. `rig`, `units`, `up`: the content's rig
        (None: detected): see rig_options. `lower_body` "content" keeps the
        content's own Hips and legs (only the body above the Hips is
        stylized); "estimated" (default) gives the model's legs. `model`:
        which served model ("" the default; see model_info)."""
        rig_message = self._rig_options(rig, units, up)
        lower = lower_body_value(lower_body)
        content_bvh, _ = _clip_bytes(content, "content")
        parts = _style_parts(style)
        request = pb.StylizeClipRequest(content_bvh=content_bvh,
                                        method=method_value(method),
                                        rig=rig_message, lower_body=lower,
                                        model=model)
        if parts.refs and parts.clips or len(parts.refs) > 1:
            # A library mixing clips and registered styles: composed
            # through a registration, then used by id.
            request.style_id = self._style_id(style)
        elif parts.refs:
            request.style_id = self.resolve_style(parts.refs[0])
        else:
            request.style_library_bvh.extend(parts.clips)
        if lookahead is not None:
            request.lookahead_tokens = lookahead
        if strength is not None:
            request.strength = check_strength(strength)
        metadata = self._metadata
        if request.style_id:
            metadata = metadata + ((STYLE_ID_HEADER, request.style_id),)
        response = self._on_any("StylizeClip", lambda stub: stub.StylizeClip(
            request, timeout=self.timeout, metadata=metadata))
        return response.result_bvh.decode("utf-8")

    def stylize(self, frames: Iterable, style, *, fps: Optional[float] = None,
                skeleton=None, joint_names: Sequence[str] = (),
                method="soft", lookahead: int = 0,
                strength: Optional[float] = None, chunk: int = 1,
                on_ready: Optional[Callable[["pb.StreamReady"], None]] = None,
                on_resume: Optional[Callable[[Resumed], None]] = None,
                rig=None, units: Optional[str] = None,
                up: Optional[str] = None, quaternion_order="wxyz",
                lower_body="estimated", model: str = "",
                playout: bool = False) -> Iterator[Pose]:
        """Streams poses through the server (Stylize) and yields the
        stylized poses in order as they arrive, each a Pose(index,
        rotations (J, 4) float32, hips_translation (3,) float32, time_code
        seconds), exactly
        once even when the stream resumes on another replica.

        `frames`: a gestyle.bvh.Clip (its poses are sent, each with the
        translation of the joint the server names as the rig's hips in
        StreamReady.hips_joint, and the clip is the skeleton unless
        `skeleton` says otherwise), or any iterable of (rotations,
        hips_translation) pairs (numpy
        arrays or sequences; rotations (J, 4) or flat, w x y z unless
        quaternion_order says otherwise), or of
        Frame, e.g. gestyle.bvh.Clip.poses(); it is consumed lazily on a
        thread of the client's, so a live producer can feed it. A
        gestyle.FLUSH among them ends an utterance: every pose before it
        comes back without waiting for more input, and the poses after it
        start a new segment (indices keep counting).
        `style`: a BVH file's path, BVH text, a gestyle.bvh.Clip, a
        registered style's id or name, or a list of these (one style
        library); clips are registered first. `skeleton`: the poses'
        skeleton as a Clip, BVH text or a BVH path (None: the model's, in
        ModelInfo.joint_names order); `joint_names` the order the poses
        come in, if not the skeleton's. `fps`: the input rate, snapped as
        the BVH reader snaps it (None: the skeleton's clip's rate, else the
        model's). `lookahead` future tokens the model may see (0: the
        lowest latency; 20: the offline result); `chunk` frames go in one
        message. `on_ready` receives the server's StreamReady (latency,
        input rate, joint order, strength, rig) before the first pose,
        `on_resume` a Resumed record whenever a broken call is resumed.

        Any humanoid rig: `skeleton` may be on any rig the server knows
        (its profile, units and up axis are detected; `rig`, `units` and
        `up` set them, see rig_options); the poses' hips translation is
        the local translation of the rig's hips joint, the one
        StreamReady.hips_joint names (Clip.poses() guesses it by name; pass
        the Clip itself to have the server's), and the output comes back on
        the same rig. A rig without legs (an upper-body rig) comes back
        with the model's estimated legs added (StreamReady.
        added_joint_names, last in each pose), unless lower_body is
        "content"; Clip.stylized(poses, ready) writes either as a clip. `quaternion_order` "xyzw" (as glTF and three.js): the
        rotations sent and the Pose rotations yielded are x, y, z, w
        (default "wxyz"); RuntimeError when the server does not confirm it
        in StreamReady.quaternion_order. `lower_body` "content" returns the
        input's own Hips translation and rotation and legs unchanged and
        stylizes only the body above the Hips (for a client that drives its
        own legs, or a walk); "estimated" (default) the model's legs, with
        the feet held on the floor. `model`: which served model stylizes
        the stream ("" the default, "realtime" the low-latency one, or a
        model id; see model_info). `playout=True` yields each pose at its
        time code, latency_seconds + 10 ms after its input was taken, one
        per frame period whatever the server's bursts: a gestyle.Playout
        (its `underruns` counts poses that came late; see
        gestyle.playout for the delay and for a wrapper with other settings).

        Raises GestyleError when the call fails for good, ValueError for a
        malformed frame or bad arguments, RuntimeError when the server
        breaks the order."""
        if not 1 <= chunk <= MAX_FRAMES_PER_BLOCK:
            raise ValueError(f"chunk {chunk} is outside 1..{MAX_FRAMES_PER_BLOCK}")
        player = None
        if playout:
            # gestyle.playout imports this module, so not at its top. The
            # player needs the ready message's rates before the first pose.
            from .playout import Playout
            player = Playout(on_ready=on_ready)
            on_ready = player.on_ready
        clip_poses = None
        if isinstance(frames, bvh.Clip):
            if skeleton is None:
                skeleton = frames
            clip_poses = _ClipPoses(
                frames, bvh.check_quaternion_order(quaternion_order) == "xyzw")
            frames = clip_poses
            user_on_ready = on_ready

            def on_ready(ready, user_on_ready=user_on_ready):
                clip_poses.ready(ready)
                if user_on_ready is not None:
                    user_on_ready(ready)
        if player is not None:
            frames = player.stamp(frames)
        skeleton = _skeleton_clip(skeleton)
        if fps is None and skeleton is not None:
            fps = skeleton.fps
        if fps is not None:
            fps = bvh.snap_fps(fps)
            if not fps > 0:
                raise ValueError(f"fps {fps} must be > 0")
        if strength is not None:
            strength = check_strength(strength)
        order = quaternion_order_value(quaternion_order)
        lower = lower_body_value(lower_body)
        rig_message = self._rig_options(rig, units, up)
        skeleton_bvh = "" if skeleton is None else skeleton.skeleton_header()
        style_id = self._style_id(style)
        stream = self._stylize_stream(frames, style_id, fps, skeleton_bvh,
                                      list(joint_names), method_value(method),
                                      lookahead, strength, chunk, on_ready,
                                      on_resume, rig_message, order, lower,
                                      model)
        if clip_poses is None:
            return stream if player is None else player.play(stream)

        def released():
            # The poses wait for the ready message; a stream that ends
            # without one must not leave them waiting.
            try:
                yield from stream
            finally:
                clip_poses.cancel()
        return released() if player is None else player.play(released())

    def _stylize_stream(self, frames, style_id, fps, skeleton_bvh, joint_names,
                        method, lookahead, strength, chunk, on_ready,
                        on_resume, rig_message=None,
                        quaternion_order=pb.QUATERNION_ORDER_WXYZ,
                        lower_body=pb.LOWER_BODY_ESTIMATED, model_name="",
                        ) -> Iterator[Pose]:
        # The chosen model's latency and band size what a resume resends.
        model = self._model_info_for(model_name)
        model_fps = model.model_fps or 60.0
        input_fps = fps if fps is not None else model_fps
        config = pb.StreamConfig(style_id=style_id, input_fps=input_fps,
                                 method=method, lookahead_tokens=lookahead,
                                 joint_names=joint_names,
                                 skeleton_bvh=skeleton_bvh, rig=rig_message,
                                 quaternion_order=quaternion_order,
                                 lower_body=lower_body, model=model_name)
        if strength is not None:
            config.strength = strength
        by_f = list(model.latency_frames_by_lookahead)
        latency = by_f[min(lookahead, len(by_f) - 1)] if by_f else 21 + 8 * lookahead
        policy = resume_policy(input_fps, model_fps, model.omega, latency, chunk,
                               self.resume_window)
        # Enough input ahead of the output for the server to emit the next
        # frame; never more, so the window always holds what a resume needs.
        source = _Source(frames, policy.window_frames,
                         _frames_ahead(input_fps, model_fps, latency, chunk))
        try:
            yield from self._stream(source, config, policy, chunk, on_ready,
                                    on_resume)
        finally:
            source.close()

    def _requests(self, source: _Source, config, state: _CallState,
                  chunk: int, written: List[int]):
        yield pb.StylizeRequest(config=config)
        index = state.offset
        flushed = index  # flushes at or before it are not this call's to send

        def next_flush() -> Optional[int]:
            return next((f for f in source.flushes if f > flushed), None)

        while True:
            with source.cond:
                # A block is due at `chunk` frames, or at a flush point with
                # fewer; the flush itself once every frame before it is sent.
                def due() -> bool:
                    f = next_flush()
                    return (source.frames_in - index >= chunk or
                            (f is not None and f <= source.frames_in))
                while (not state.dead and source.error is None and
                       not source.done and not due()):
                    source.cond.wait(0.1)
                if state.dead:
                    return
                if source.error is not None:
                    if state.call is not None:
                        state.call.cancel()
                    return
                flush_at = next_flush()
                if flush_at is not None and flush_at == index:
                    flushed = flush_at
                    flush_now = True
                else:
                    flush_now = False
            if flush_now:
                yield pb.StylizeRequest(flush=pb.Flush())
                continue
            with source.cond:
                available = source.frames_in - index
                if flush_at is not None and flush_at > index:
                    available = min(available, flush_at - index)
                if available <= 0:
                    return  # the input ended: half-close flushes the tail
                if index < source.oldest():
                    state.lost = (f"input frame {index} is no longer in the "
                                  f"resume window")
                    if state.call is not None:
                        state.call.cancel()
                    return
                catching_up = index < written[0]
                count = min(available, max(chunk, 256) if catching_up else chunk)
                base = source.oldest()
                taken = [source.buffer[index - base + k] for k in range(count)]
            block = pb.PoseBlock(first_frame=index - state.offset, frame_count=count)
            block.rotations.extend(np.concatenate([r for r, _ in taken]).tolist())
            block.hips_translations.extend(
                np.concatenate([t for _, t in taken]).tolist())
            index += count
            written[0] = max(written[0], index)
            yield pb.StylizeRequest(poses=block)

    def _stream(self, source: _Source, config, policy: ResumePolicy, chunk: int,
                on_ready, on_resume) -> Iterator[Pose]:
        endpoint = 0
        next_output = 0
        calls = 0
        failures = 0
        written = [0]
        first_ready = None
        broken: Optional[Tuple[str, str]] = None  # (address, code) to report
        while True:
            with source.cond:
                frames_in = source.frames_in
            offset = resume_start(policy, next_output, frames_in)
            if broken is not None and on_resume is not None:
                on_resume(Resumed(broken[0], self._addresses[endpoint], broken[1],
                                  next_output, offset))
            broken = None
            state = _CallState(offset)
            calls += 1
            call = self._stubs[endpoint].Stylize(
                self._requests(source, config, state, chunk, written),
                metadata=self._metadata + ((STYLE_ID_HEADER, config.style_id),))
            state.call = call
            had_ready = False
            delivered = False
            local = 0
            joints = None
            try:
                for response in call:
                    kind = response.WhichOneof("kind")
                    if kind == "ready":
                        if had_ready:
                            raise RuntimeError("Stylize: a second ready message")
                        had_ready = True
                        ready = response.ready
                        if ready.quaternion_order != config.quaternion_order:
                            # A server that predates the option reads the
                            # poses as w, x, y, z whatever was asked.
                            raise RuntimeError(
                                "Stylize: the server on "
                                f"{self._addresses[endpoint]} streams "
                                f"quaternion order "
                                f"{_order_name(ready.quaternion_order)}, not the "
                                f"{_order_name(config.quaternion_order)} asked for")
                        joints = len(ready.joint_names)
                        if first_ready is None:
                            first_ready = ready
                            if on_ready is not None:
                                on_ready(ready)
                        elif (ready.model_id != first_ready.model_id or
                              ready.latency_frames != first_ready.latency_frames or
                              ready.strength != first_ready.strength or
                              list(ready.joint_names) != list(first_ready.joint_names)):
                            raise RuntimeError(
                                f"Stylize: cannot resume on {self._addresses[endpoint]}: "
                                f"it serves model {ready.model_id}, the stream "
                                f"started on {first_ready.model_id}")
                    elif kind == "frames":
                        block = response.frames
                        if joints is None:
                            raise RuntimeError("Stylize: frames before ready")
                        if block.first_frame != local:
                            raise RuntimeError(
                                f"Stylize: output block at {block.first_frame} of "
                                f"this call, expected {local}")
                        per = joints * 4
                        if (len(block.rotations) != block.frame_count * per or
                                len(block.hips_translations) != block.frame_count * 3):
                            raise RuntimeError(
                                f"Stylize: output block at {local} is mis-sized")
                        first = offset + local
                        if first > next_output:
                            raise RuntimeError(
                                f"Stylize: output resumes at frame {first} but "
                                f"frame {next_output} was never received")
                        local += block.frame_count
                        skip = next_output - first
                        if skip < block.frame_count:
                            rotations = np.array(
                                block.rotations, dtype=np.float32).reshape(
                                    block.frame_count, joints, 4)
                            hips = np.array(
                                block.hips_translations,
                                dtype=np.float32).reshape(block.frame_count, 3)
                        codes = (block.time_codes
                                 if len(block.time_codes) == block.frame_count
                                 else None)
                        for k in range(skip, block.frame_count):
                            yield Pose(first + k, rotations[k], hips[k],
                                       codes[k] if codes else float("nan"))
                            next_output = first + k + 1
                            delivered = True
                        source.advance_output(next_output)
                if source.error is not None:
                    raise source.error
                with source.cond:
                    expected = source.frames_in
                if next_output != expected:
                    raise RuntimeError(f"Stylize: the stream ended after "
                                       f"{next_output} of {expected} output frames")
                return
            except grpc.RpcError as e:
                state.dead = True
                with source.cond:
                    source.cond.notify_all()
                if source.error is not None:
                    raise source.error from None
                if state.lost is not None:
                    raise RuntimeError(f"Stylize: {state.lost}") from None
                failures = 0 if delivered else failures + 1
                action = _recovery(e.code(), had_ready)
                if (action == "fail" or calls >= MAX_STREAM_ATTEMPTS or
                        failures > MAX_FAILURES_WITHOUT_PROGRESS or
                        (action == "register" and config.style_id not in self._clips)):
                    raise _error("Stylize", e) from None
                if had_ready:
                    broken = (self._addresses[endpoint], e.code().name)
                if action == "register":
                    # Every clip of a library goes again.
                    name, data, compose = self._clips[config.style_id]
                    try:
                        info = self._register_on(self._stubs[endpoint], name, data,
                                                 compose, config.style_id,
                                                 name_is_default=True)
                        if info.style_id != config.style_id:
                            endpoint = (endpoint + 1) % len(self._stubs)
                    except grpc.RpcError:
                        endpoint = (endpoint + 1) % len(self._stubs)
                else:
                    endpoint = (endpoint + 1) % len(self._stubs)
                    time.sleep(_retry_delay(failures))
            finally:
                state.dead = True
                call.cancel()  # no-op once the call has ended

