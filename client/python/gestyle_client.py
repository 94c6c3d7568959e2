"""Python client of the gestyle service (proto package gestyle.v1).

Register a style clip once, then stream poses through it and get stylized
poses back, frame by frame:

    import gestyle_client as gc
    with gc.Client("127.0.0.1:50051") as client:
        style = client.register_style(open("happy.bvh").read(), name="happy")
        for out in client.stylize_stream(frames, style.style_id, input_fps=30):
            ...  # out.index, out.rotations, out.hips_translation

A pose is `Frame(rotations, hips_translation)`: `rotations` holds 4 floats
(w, x, y, z) per joint, local rotations as unit quaternions in the stream's
joint order; `hips_translation` the Hips' local translation (centimetres).
Output frame n arrives once input frame n + latency_frames has been sent
(the server states latency_frames in its ready message), the tail after the
input ends.

The generated stubs (gestyle/v1/gestyle_pb2.py, gestyle_pb2_grpc.py) are
built by the CMake target gestyle_python_client next to a copy of this
module; elsewhere, point GESTYLE_PYTHON_STUBS at their directory.
"""

import os
import sys
from typing import Callable, Iterable, Iterator, List, NamedTuple, Optional, Sequence

import grpc

try:
    from gestyle.v1 import gestyle_pb2 as pb
    from gestyle.v1 import gestyle_pb2_grpc as pb_grpc
except ImportError:  # stubs elsewhere: GESTYLE_PYTHON_STUBS
    _stubs = os.environ.get("GESTYLE_PYTHON_STUBS")
    if not _stubs:
        raise ImportError(
            "gestyle_client: generated stubs gestyle.v1.gestyle_pb2 not found; "
            "build the CMake target gestyle_python_client and run from "
            "<build>/client/python, or set GESTYLE_PYTHON_STUBS") from None
    sys.path.insert(0, _stubs)
    from gestyle.v1 import gestyle_pb2 as pb
    from gestyle.v1 import gestyle_pb2_grpc as pb_grpc

DEFAULT_SERVER = "127.0.0.1:50051"
STYLE_CHUNK_BYTES = 64 * 1024
MAX_FRAMES_PER_BLOCK = 4096

METHODS = {
    "soft": pb.METHOD_SOFT_SWAP,
    "hard": pb.METHOD_HARD_SWAP,
    "avatarnet": pb.METHOD_AVATAR_NET,
    "adain": pb.METHOD_ADAIN,
}


class Frame(NamedTuple):
    """One input pose."""
    rotations: Sequence[float]         # 4 per joint: w, x, y, z
    hips_translation: Sequence[float]  # x, y, z


class OutputFrame(NamedTuple):
    """One stylized pose; `index` is the input frame it stands for."""
    index: int
    rotations: List[float]
    hips_translation: List[float]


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


class Client:
    """A channel to one server and the calls of gestyle.v1.GestyleService."""

    def __init__(self, server: str = DEFAULT_SERVER, *, timeout: float = 60.0,
                 channel: Optional[grpc.Channel] = None):
        self._own_channel = channel is None
        self._channel = channel or grpc.insecure_channel(
            server, options=[("grpc.max_receive_message_length", 64 << 20)])
        self._stub = pb_grpc.GestyleServiceStub(self._channel)
        self.timeout = timeout

    def close(self) -> None:
        if self._own_channel:
            self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def register_style(self, bvh_text, name: str = "") -> "pb.StyleInfo":
        """Registers BVH text (str or bytes) as a style; idempotent (the id
        is a hash of the model and the clip; newly_created says whether it
        was new)."""
        data = bvh_text.encode() if isinstance(bvh_text, str) else bytes(bvh_text)
        if not data:
            raise ValueError("register_style: the clip is empty")

        def chunks():
            header = pb.RegisterStyleRequest.Header(name=name, total_bytes=len(data))
            for offset in range(0, len(data), STYLE_CHUNK_BYTES):
                request = pb.RegisterStyleRequest(
                    bvh_chunk=data[offset:offset + STYLE_CHUNK_BYTES])
                if offset == 0:
                    request.header.CopyFrom(header)
                yield request

        try:
            return self._stub.RegisterStyle(chunks(), timeout=self.timeout)
        except grpc.RpcError as e:
            raise _error("RegisterStyle", e) from None

    def list_styles(self) -> List["pb.StyleInfo"]:
        try:
            return list(self._stub.ListStyles(pb.ListStylesRequest(),
                                              timeout=self.timeout).styles)
        except grpc.RpcError as e:
            raise _error("ListStyles", e) from None

    def get_style(self, style_id: str) -> "pb.StyleInfo":
        try:
            return self._stub.GetStyle(pb.GetStyleRequest(style_id=style_id),
                                       timeout=self.timeout)
        except grpc.RpcError as e:
            raise _error("GetStyle", e) from None

    def delete_style(self, style_id: str) -> bool:
        try:
            return self._stub.DeleteStyle(pb.DeleteStyleRequest(style_id=style_id),
                                          timeout=self.timeout).deleted
        except grpc.RpcError as e:
            raise _error("DeleteStyle", e) from None

    def model_info(self) -> "pb.ModelInfo":
        try:
            return self._stub.GetModelInfo(pb.GetModelInfoRequest(),
                                           timeout=self.timeout)
        except grpc.RpcError as e:
            raise _error("GetModelInfo", e) from None

    def stylize_stream(self, frames: Iterable[Frame], style_id: str, *,
                       input_fps: float = 60.0, method="soft", lookahead: int = 0,
                       skeleton_bvh: str = "", joint_names: Sequence[str] = (),
                       chunk: int = 1,
                       on_ready: Optional[Callable[["pb.StreamReady"], None]] = None,
                       ) -> Iterator[OutputFrame]:
        """Streams `frames` (any iterable, consumed lazily on gRPC's sending
        thread, so a live producer can feed it) and yields the stylized
        frames in order as they arrive. `skeleton_bvh`: BVH text whose
        HIERARCHY is the stream's skeleton (empty: the model's); `chunk`
        frames go in one message. `on_ready` receives the server's
        StreamReady (latency, joint order) before the first frame. Raises
        GestyleError when the call fails, ValueError for a malformed frame
        or bad arguments, RuntimeError when the server breaks the order."""
        if not 1 <= chunk <= MAX_FRAMES_PER_BLOCK:
            raise ValueError(f"chunk {chunk} is outside 1..{MAX_FRAMES_PER_BLOCK}")
        config = pb.StreamConfig(style_id=style_id, input_fps=input_fps,
                                 method=method_value(method),
                                 lookahead_tokens=lookahead,
                                 joint_names=list(joint_names),
                                 skeleton_bvh=skeleton_bvh)
        problems: List[Exception] = []

        def requests():
            yield pb.StylizeRequest(config=config)
            block = pb.PoseBlock(first_frame=0)
            sent = 0
            try:
                for frame in frames:
                    if len(frame.hips_translation) != 3 or len(frame.rotations) % 4:
                        raise ValueError(
                            f"frame {sent}: {len(frame.rotations)} rotation and "
                            f"{len(frame.hips_translation)} translation values")
                    block.rotations.extend(frame.rotations)
                    block.hips_translations.extend(frame.hips_translation)
                    block.frame_count += 1
                    sent += 1
                    if block.frame_count == chunk:
                        yield pb.StylizeRequest(poses=block)
                        block = pb.PoseBlock(first_frame=sent)
            except Exception as e:  # reported by the reading side
                problems.append(e)
                call.cancel()
                return
            if block.frame_count:
                yield pb.StylizeRequest(poses=block)

        call = self._stub.Stylize(requests())
        expected = 0
        joints = None
        try:
            for response in call:
                kind = response.WhichOneof("kind")
                if kind == "ready":
                    joints = len(response.ready.joint_names)
                    if on_ready is not None:
                        on_ready(response.ready)
                elif kind == "frames":
                    block = response.frames
                    if joints is None:
                        raise RuntimeError("Stylize: frames before ready")
                    if block.first_frame != expected:
                        raise RuntimeError(
                            f"Stylize: output block at {block.first_frame}, "
                            f"expected {expected}")
                    per = joints * 4
                    if (len(block.rotations) != block.frame_count * per or
                            len(block.hips_translations) != block.frame_count * 3):
                        raise RuntimeError(
                            f"Stylize: output block at {expected} is mis-sized")
                    for k in range(block.frame_count):
                        yield OutputFrame(
                            expected + k,
                            list(block.rotations[k * per:(k + 1) * per]),
                            list(block.hips_translations[3 * k:3 * k + 3]))
                    expected += block.frame_count
        except grpc.RpcError as e:
            if problems:
                raise problems[0] from None
            raise _error("Stylize", e) from None
        finally:
            call.cancel()  # no-op once the call has ended
        if problems:
            raise problems[0]


def register_style(bvh_text, name: str = "", *, server: str = DEFAULT_SERVER,
                   timeout: float = 60.0) -> "pb.StyleInfo":
    """Registers a style on `server` (see Client.register_style)."""
    with Client(server, timeout=timeout) as client:
        return client.register_style(bvh_text, name)


def stylize_stream(frames: Iterable[Frame], style_id: str, *,
                   server: str = DEFAULT_SERVER, **options) -> Iterator[OutputFrame]:
    """Client.stylize_stream on a channel of its own, closed when the
    generator ends."""
    with Client(server) as client:
        yield from client.stylize_stream(frames, style_id, **options)
