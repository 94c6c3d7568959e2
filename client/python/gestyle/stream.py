"""Client.stylize's machinery: the frames a stream takes and the poses it
gives, the thread that pulls the caller's frames into a bounded resume
window, and the calls of one logical stream (the first, and a new one on
another replica whenever a call breaks: gestyle.resume says from where).
"""

import collections
import threading
import time
from typing import Iterable, Iterator, List, NamedTuple, Optional, Sequence, Tuple

import grpc
import numpy as np

from . import bvh
from .resume import (MAX_FAILURES_WITHOUT_PROGRESS, MAX_STREAM_ATTEMPTS,
                     ResumePolicy, Resumed, call_start_frame, frames_ahead,
                     recovery, resume_policy, resume_start, retry_delay)
from .rpc import STYLE_ID_HEADER, _error, pb

MAX_FRAMES_PER_BLOCK = 4096  # frames one PoseBlock may hold
QUATERNION_ORDERS = {
    "wxyz": pb.QUATERNION_ORDER_WXYZ,
    "xyzw": pb.QUATERNION_ORDER_XYZW,
}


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
    """One call: it resends from stream frame `offset`, which it numbers
    `start_frame` (its StreamConfig.start_frame)."""

    def __init__(self, offset: int, start_frame: int):
        self.offset = offset
        self.start_frame = start_frame
        self.dead = False
        self.call = None
        self.lost: Optional[str] = None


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



def stylize_stream(client, frames, style_id, fps, skeleton_bvh, joint_names,
                   method, lookahead, strength, chunk, on_ready,
                   on_resume, rig_message=None,
                   quaternion_order=pb.QUATERNION_ORDER_WXYZ,
                   lower_body=pb.LOWER_BODY_ESTIMATED, model_name="",
                   ) -> Iterator[Pose]:
    """Client.stylize's stream once its arguments are checked: the calls of
    `client` (a gestyle.Client: its channels, metadata, models and the
    clips it registered) that carry `frames` through, resumed on another
    replica whenever one breaks."""
    # The chosen model's latency and band size what a resume resends.
    model = client._model_info_for(model_name)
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
                           client.resume_window)
    # Enough input ahead of the output for the server to emit the next
    # frame; never more, so the window always holds what a resume needs.
    source = _Source(frames, policy.window_frames,
                     frames_ahead(input_fps, model_fps, latency, chunk))
    try:
        yield from _calls(client, source, config, policy, chunk, on_ready,
                          on_resume)
    finally:
        source.close()


def _requests(source: _Source, config, state: _CallState, chunk: int,
              written: List[int]):
    """One call's requests: its config, then the input from state.offset
    (from the resume window) and the flushes past it."""
    call_config = pb.StreamConfig()
    call_config.CopyFrom(config)
    call_config.start_frame = state.start_frame
    yield pb.StylizeRequest(config=call_config)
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
        block = pb.PoseBlock(
            first_frame=index - state.offset + state.start_frame,
            frame_count=count)
        block.rotations.extend(np.concatenate([r for r, _ in taken]).tolist())
        block.hips_translations.extend(
            np.concatenate([t for _, t in taken]).tolist())
        index += count
        written[0] = max(written[0], index)
        yield pb.StylizeRequest(poses=block)


def _check_ready(ready, first_ready, config, address: str) -> None:
    """RuntimeError unless a call's StreamReady confirms the quaternion
    order asked for and, on a resumed call (first_ready: the stream's first
    call's), the same model, latency, strength and joints."""
    if ready.quaternion_order != config.quaternion_order:
        # A server that predates the option reads the poses as w, x, y, z
        # whatever was asked.
        raise RuntimeError(
            f"Stylize: the server on {address} streams quaternion order "
            f"{_order_name(ready.quaternion_order)}, not the "
            f"{_order_name(config.quaternion_order)} asked for")
    if first_ready is not None and (
            ready.model_id != first_ready.model_id or
            ready.latency_frames != first_ready.latency_frames or
            ready.strength != first_ready.strength or
            list(ready.joint_names) != list(first_ready.joint_names)):
        raise RuntimeError(
            f"Stylize: cannot resume on {address}: it serves model "
            f"{ready.model_id}, the stream started on {first_ready.model_id}")


def _new_poses(block, joints: int, local: int, offset: int,
               next_output: int) -> List[Pose]:
    """The poses of output block `block` (a call's frames from `local` on,
    the stream's from offset + local, `offset` the stream frame of the
    call's index 0) from stream frame `next_output` on:
    those before it were given already. RuntimeError when the block does
    not continue the call's output, is mis-sized or leaves a hole."""
    if block.first_frame != local:
        raise RuntimeError(f"Stylize: output block at {block.first_frame} of "
                           f"this call, expected {local}")
    count = block.frame_count
    if (len(block.rotations) != count * joints * 4 or
            len(block.hips_translations) != count * 3):
        raise RuntimeError(f"Stylize: output block at {local} is mis-sized")
    first = offset + local
    if first > next_output:
        raise RuntimeError(f"Stylize: output resumes at frame {first} but "
                           f"frame {next_output} was never received")
    skip = next_output - first
    if skip >= count:
        return []
    rotations = np.array(block.rotations, dtype=np.float32).reshape(
        count, joints, 4)
    hips = np.array(block.hips_translations, dtype=np.float32).reshape(count, 3)
    codes = block.time_codes if len(block.time_codes) == count else None
    return [Pose(first + k, rotations[k], hips[k],
                 codes[k] if codes else float("nan"))
            for k in range(skip, count)]


def _endpoint_after(client, endpoint: int, action: str, style_id: str) -> int:
    """Where the call after a failed one goes: the same replica once it has
    the style again (action "register": every clip of a library goes
    again), else the next one."""
    if action == "register":
        name, data, compose = client._clips[style_id]
        try:
            info = client._register_on(client._stubs[endpoint], name, data,
                                       compose, style_id, name_is_default=True)
            if info.style_id == style_id:
                return endpoint
        except grpc.RpcError:
            pass
    return (endpoint + 1) % len(client._stubs)


def _calls(client, source: _Source, config, policy: ResumePolicy, chunk: int,
           on_ready, on_resume) -> Iterator[Pose]:
    """The calls of one logical stream, each pose once and in order."""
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
            on_resume(Resumed(broken[0], client._addresses[endpoint], broken[1],
                              next_output, offset))
        broken = None
        with source.cond:
            segment_start = max((f for f in source.flushes if f <= offset),
                                default=0)
        state = _CallState(offset, call_start_frame(offset, segment_start))
        calls += 1
        call = client._stubs[endpoint].Stylize(
            _requests(source, config, state, chunk, written),
            metadata=client._metadata + ((STYLE_ID_HEADER, config.style_id),))
        state.call = call
        had_ready = False
        delivered = False
        local = state.start_frame
        joints = None
        try:
            for response in call:
                kind = response.WhichOneof("kind")
                if kind == "ready":
                    if had_ready:
                        raise RuntimeError("Stylize: a second ready message")
                    had_ready = True
                    ready = response.ready
                    _check_ready(ready, first_ready, config,
                                 client._addresses[endpoint])
                    joints = len(ready.joint_names)
                    if first_ready is None:
                        first_ready = ready
                        if on_ready is not None:
                            on_ready(ready)
                elif kind == "frames":
                    if joints is None:
                        raise RuntimeError("Stylize: frames before ready")
                    poses = _new_poses(response.frames, joints, local,
                                       offset - state.start_frame, next_output)
                    local += response.frames.frame_count
                    for pose in poses:
                        yield pose
                        next_output = pose.index + 1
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
            action = recovery(e.code(), had_ready)
            if (action == "fail" or calls >= MAX_STREAM_ATTEMPTS or
                    failures > MAX_FAILURES_WITHOUT_PROGRESS or
                    (action == "register" and config.style_id not in client._clips)):
                raise _error("Stylize", e) from None
            if had_ready:
                broken = (client._addresses[endpoint], e.code().name)
            endpoint = _endpoint_after(client, endpoint, action,
                                       config.style_id)
            if action != "register":
                time.sleep(retry_delay(failures))
        finally:
            state.dead = True
            call.cancel()  # no-op once the call has ended
