"""Resuming a broken Stylize stream on another replica: the policy of the
C++ client (client/resume.h), with its constants read from the file both
clients share (resume_constants.def, shipped in this package).

A stream's output frame n needs input from about n - (8 omega + 32) model
frames to n + latency, so a new call resends from shortly before the first
missing output (or from 0, which is exact, while the whole stream fits the
resume window), numbers its frames from that offset's place in its segment
(StreamConfig.start_frame, so token positions continue the uninterrupted
stream's), maps them back and drops what the caller already has.
"""

import math
import os
import re
from typing import Dict, NamedTuple

import grpc

# One GESTYLE_RESUME_CONSTANT(type, name, integer) per line; comments and
# blank lines between them.
_CONSTANT = re.compile(
    r"^\s*GESTYLE_RESUME_CONSTANT\(\s*\w+\s*,\s*(k\w+)\s*,\s*(\d+)\s*\)\s*$")
_NAMES = ("kDefaultResumeWindowFrames", "kMaxStreamAttempts",
          "kMaxFailuresWithoutProgress", "kTokenStrideFrames",
          "kReceptiveMarginFrames", "kMaxGridFrames", "kInFlightFrames",
          "kRetryFirstDelayMs", "kRetryMaxDoublings", "kRetryMaxDelayMs")
CONSTANTS_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                              "resume_constants.def")


def read_constants(path: str = CONSTANTS_PATH) -> Dict[str, int]:
    """The constants of resume_constants.def by their C++ names; RuntimeError
    naming the file and line for a line of another shape or a name missing
    (the package would otherwise resume unlike the C++ client)."""
    values: Dict[str, int] = {}
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except OSError as e:
        raise RuntimeError(f"gestyle: {path}: {e.strerror} (the package's "
                           "resume constants)") from None
    for number, line in enumerate(lines, 1):
        if not line.strip() or line.lstrip().startswith("//"):
            continue
        match = _CONSTANT.match(line)
        if match is None:
            raise RuntimeError(f"gestyle: {path}:{number}: not a "
                               "GESTYLE_RESUME_CONSTANT(type, name, integer) "
                               f"line: {line.strip()!r}")
        values[match.group(1)] = int(match.group(2))
    missing = [n for n in _NAMES if n not in values]
    if missing:
        raise RuntimeError(f"gestyle: {path} lacks {', '.join(missing)}")
    return values


_C = read_constants()
# Streams up to this many input frames resume exactly (one minute at 60 fps).
DEFAULT_RESUME_WINDOW = _C["kDefaultResumeWindowFrames"]
# Calls one stream may make in all, and calls in a row that may fail without
# delivering a new output frame.
MAX_STREAM_ATTEMPTS = _C["kMaxStreamAttempts"]
MAX_FAILURES_WITHOUT_PROGRESS = _C["kMaxFailuresWithoutProgress"]
_FRAMES_PER_TOKEN = _C["kTokenStrideFrames"]  # model frames per token stride
_RECEPTIVE_MARGIN_FRAMES = _C["kReceptiveMarginFrames"]
_MAX_GRID_FRAMES = _C["kMaxGridFrames"]
_IN_FLIGHT_FRAMES = _C["kInFlightFrames"]


class Resumed(NamedTuple):
    """Passed to stylize's on_resume when a broken stream resumes."""
    from_server: str
    to_server: str
    code: str              # status code of the broken call
    next_output: int       # first output frame the new call must give
    resent_from: int       # input frame the new call starts at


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
    for l in range(1, _MAX_GRID_FRAMES + 1):
        tokens = l * ratio / _FRAMES_PER_TOKEN
        if abs(tokens - round(tokens)) < 1e-6 and tokens >= 0.5:
            grid = l
            break
    context = math.ceil((_FRAMES_PER_TOKEN * max(0, omega) +
                         _RECEPTIVE_MARGIN_FRAMES) / ratio - 1e-6)
    context = -(-context // grid) * grid
    window = max(window_frames, context + frames_ahead(
        input_fps, model_fps, model_latency_frames, chunk))
    return ResumePolicy(context, grid, window)


def frames_ahead(input_fps: float, model_fps: float, model_latency_frames: int,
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


def call_start_frame(offset: int, segment_start: int) -> int:
    """StreamConfig.start_frame of a call that resends from stream frame
    `offset` in the segment that began at `segment_start` (the last flush at
    or before it, 0 without one): the frame's index in its segment, so the
    call's token positions continue the uninterrupted stream's (a flush
    restarts them as a fresh stream would). The call numbers its blocks,
    and the server its output, from it (client/resume.h CallStartFrame)."""
    return max(0, offset - segment_start)


def recovery(code: grpc.StatusCode, had_ready: bool) -> str:
    """'retry', 'register' or 'fail' (see client/resume.h Classify)."""
    if code in (grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED):
        return "retry"
    if code == grpc.StatusCode.RESOURCE_EXHAUSTED and not had_ready:
        return "retry"
    if code == grpc.StatusCode.NOT_FOUND and not had_ready:
        return "register"
    return "fail"


def retry_delay(failures: int) -> float:
    """Seconds to pause after `failures` calls in a row ended without a new
    output frame (client/resume.h RetryDelay)."""
    if failures <= 0:
        return 0.0
    doublings = min(failures - 1, _C["kRetryMaxDoublings"])
    return min(_C["kRetryMaxDelayMs"],
               _C["kRetryFirstDelayMs"] * 2 ** doublings) / 1000.0
