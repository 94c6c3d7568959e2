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
server has a profile for (Client.rig_profiles() lists them: Bandai-Namco,
BEAT, Mixamo, ...) or a custom profile; the result comes back on the same
rig.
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

import json
import os
import re
from typing import (Callable, Dict, Iterable, Iterator, List, NamedTuple,
                    Optional, Sequence, Tuple)

import grpc

from . import bvh
from .playout import Playout
# The stream and resume machinery lives in gestyle.stream and
# gestyle.resume; its public names stay importable from here too.
from .resume import (DEFAULT_RESUME_WINDOW,  # noqa: F401
                     MAX_FAILURES_WITHOUT_PROGRESS, MAX_STREAM_ATTEMPTS,
                     ResumePolicy, Resumed, resume_policy, resume_start)
from .rpc import STYLE_ID_HEADER, GestyleError, _error, pb, pb_grpc
from .stream import (FLUSH, MAX_FRAMES_PER_BLOCK,  # noqa: F401
                     QUATERNION_ORDERS, Frame, Pose, _ClipPoses,
                     quaternion_order_value, stylize_stream)

DEFAULT_SERVER = "127.0.0.1:50051"
STYLE_CHUNK_BYTES = 64 * 1024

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


UNITS = ("cm", "m")
UP_AXES = ("y", "z")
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


# A rig profile's name as the server's profiles spell theirs: not a path.
_PROFILE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


def _is_profile_name(spec: str) -> bool:
    return (_PROFILE_NAME.match(spec) is not None and
            not spec.lower().endswith(".json"))


def rig_options(rig=None, units=None, up=None,
                server_profiles: Optional[Callable[[], Sequence[str]]] = None,
                ) -> "pb.RigOptions":
    """The RigOptions of a clip's or stream's rig (unset fields: detected
    by the server).

    `rig`: None or "auto" (detected from the hierarchy), the name of a
    profile the server has built in (any case: ModelInfo.rig_profiles, or
    Client.rig_profiles(), lists them), a custom profile as JSON text or a
    dict (json.dumps), or the path of a custom profile's JSON file, which
    is read here and its text sent (the server reads no file a request
    names). The server owns the list of names: `server_profiles()`, when
    given, returns it and a name it lacks is a ValueError here; without it
    any name goes, lower-cased, and the server refuses one it lacks with
    its own message. `units`: None/"auto", "cm" or "m". `up`: None/"auto",
    "y" or "z". ValueError naming the argument for anything else (TypeError
    for a `rig` of another type)."""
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
    spec = rig.strip() if isinstance(rig, str) else ""
    if spec.startswith("{"):
        options.profile = _profile_json(spec, "rig")
        return options
    names = None
    if _is_profile_name(spec) and server_profiles is not None:
        # An empty list: a server that predates ModelInfo.rig_profiles.
        names = {n.lower(): n for n in server_profiles()} or None
        if names is not None and spec.lower() in names:
            options.profile = names[spec.lower()]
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
    if _is_profile_name(spec) and names is None:
        options.profile = spec.lower()  # the server's to accept or refuse
        return options
    built_in = (f"one the server has built in ({', '.join(names.values())})"
                if names is not None else "a built-in profile's name")
    raise ValueError(f"rig {path!r} is not auto, {built_in}, a profile's "
                     "JSON text or dict, or a readable profile file")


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

    def rig_profiles(self) -> List[str]:
        """The names of the rig profiles the server has built in, in its
        detection order (ModelInfo.rig_profiles; fetched once)."""
        return list(self._model_info_for("").rig_profiles)

    def _rig_options(self, rig, units, up) -> "pb.RigOptions":
        """rig_options, with a profile's name checked against the server's
        own list (rig_profiles)."""
        return rig_options(rig, units, up, self.rig_profiles)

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
            # The player needs the ready message's rates before the first
            # pose.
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
        stream = stylize_stream(self, frames, style_id, fps, skeleton_bvh,
                                list(joint_names), method_value(method),
                                lookahead, strength, chunk, on_ready,
                                on_resume, rig_message, order, lower, model)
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
