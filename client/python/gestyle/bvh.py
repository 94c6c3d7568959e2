"""A small BVH reader and writer.

Keeps the file's HIERARCHY text verbatim and its frames as channel values;
converts each joint's rotation channels to and from local unit quaternions
(w, x, y, z) the way the wire carries them: the rotation channels apply
intrinsically in file order, R = R_a0 * R_a1 * R_a2 (degrees in the file).

The frame rate is 1 / Frame Time, snapped to the whole rate it stands for
the way the C++ reader (and the server, for StreamConfig.input_fps) does:
exporters print the frame time rounded, and 1 / 0.0333333 is 30, not
30.0000003 (see snap_fps).

    clip = gestyle.bvh.read("content.bvh")
    clip.fps                      # 30.0
    for rotations, hips in clip.poses():
        ...                       # numpy (J, 4) w, x, y, z and (3,)
    clip.with_poses(stylized).text()

Any humanoid rig: the translation a pose carries is the local translation
of the rig's hips joint (Clip.hips_index: the first joint named Hips, else
hip, pelvis or b_root, compared case-insensitively and without a namespace
prefix such as "mixamorig:", else the root), the joint the server's rig
profiles map to the model's Hips. `hips=` names another joint (a custom
profile's), and `quaternion_order="xyzw"` lays rotations out x, y, z, w.
"""

import math
import re
from typing import Iterator, List, Optional, Sequence, Tuple

import numpy as np

# How far (relative) 1 / Frame Time may lie from a whole rate and still be
# taken as it: motion::kFpsSnapTolerance (core/include/gestyle/motion/bvh.h).
FPS_SNAP_TOLERANCE = 1e-5


def snap_fps(fps: float) -> float:
    """The whole rate `fps` stands for when it lies within
    FPS_SNAP_TOLERANCE (relative) of one, else `fps` unchanged:
    snap_fps(1 / 0.0333333) == 30.0, snap_fps(29.97) == 29.97. The same
    rule as the C++ BVH reader and the server (motion::SnapFps)."""
    fps = float(fps)
    if not math.isfinite(fps):
        return fps
    nearest = float(math.floor(fps + 0.5))  # std::round for fps >= 0.5
    if nearest >= 1 and abs(fps - nearest) <= FPS_SNAP_TOLERANCE * nearest:
        return nearest
    return fps


_AXES = {"X": 0, "Y": 1, "Z": 2}

# The names the rig's hips joint goes by, in preference order (compared
# lower-cased, with any namespace prefix up to the last ':' removed): the
# Hips of the Bandai-Namco, BEAT, Mixamo and HumanIK rigs, Poser's hip,
# SMPL's pelvis and GENEA's b_root.
HIPS_NAMES = ("hips", "hip", "pelvis", "b_root")

QUATERNION_ORDERS = ("wxyz", "xyzw")


def bare_joint_name(name: str) -> str:
    """A joint name as rig profiles compare it: lower-cased, without a
    namespace prefix up to the last ':' ("mixamorig:Hips" -> "hips")."""
    return name.rsplit(":", 1)[-1].lower()


def check_quaternion_order(order) -> str:
    """"wxyz" or "xyzw" (either case); ValueError naming quaternion_order
    otherwise."""
    value = order.lower() if isinstance(order, str) else order
    if value not in QUATERNION_ORDERS:
        raise ValueError(f"quaternion_order {order!r} is neither 'wxyz' "
                         "nor 'xyzw'")
    return value


class Joint:
    def __init__(self, name: str, parent: int):
        self.name = name
        self.parent = parent
        self.offset = (0.0, 0.0, 0.0)
        self.channels: List[str] = []
        self.first_channel = 0

    def rotation_order(self) -> List[int]:
        return [_AXES[c[0].upper()] for c in self.channels
                if c.lower().endswith("rotation")]

    def position_channels(self) -> List[Tuple[int, int]]:
        """(channel index within the joint, axis) of its position channels."""
        return [(i, _AXES[c[0].upper()]) for i, c in enumerate(self.channels)
                if c.lower().endswith("position")]

    def rotation_channels(self) -> List[int]:
        return [i for i, c in enumerate(self.channels)
                if c.lower().endswith("rotation")]


class Clip:
    def __init__(self, header: str, joints: List[Joint], frame_time_line: str,
                 frame_time: float, frames: List[List[float]]):
        self.header = header            # text through the MOTION line
        self.joints = joints
        self.frame_time_line = frame_time_line
        self.frame_time = frame_time
        self.frames = frames            # channel values per frame

    @property
    def fps(self) -> float:
        """1 / Frame Time, snapped (snap_fps)."""
        return snap_fps(1.0 / self.frame_time)

    @property
    def num_frames(self) -> int:
        return len(self.frames)

    @property
    def joint_names(self) -> List[str]:
        return [j.name for j in self.joints]

    @property
    def num_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    def joint_index(self, name: str) -> int:
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise KeyError(f"no joint named {name}")

    def hips_index(self, hips=None) -> int:
        """The index of the joint whose local translation a pose carries:
        `hips` (a joint name or index) when given, else the rig's hips, the
        first joint whose bare name (bare_joint_name) is the first of
        HIPS_NAMES any joint has ("Hips", "mixamorig:Hips", "hip",
        "pelvis", "b_root"), else the root joint."""
        if hips is not None:
            if isinstance(hips, (int, np.integer)) and not isinstance(hips, bool):
                hips = int(hips)
                if not 0 <= hips < len(self.joints):
                    raise ValueError(f"hips: joint {hips} is outside "
                                     f"0..{len(self.joints) - 1}")
                return hips
            try:
                return self.joint_index(hips)
            except KeyError:
                raise ValueError(f"hips: no joint named {hips!r}") from None
        bare = [bare_joint_name(j.name) for j in self.joints]
        for name in HIPS_NAMES:
            if name in bare:
                return bare.index(name)
        for i, j in enumerate(self.joints):
            if j.parent < 0:
                return i
        raise ValueError("the clip has no joint")

    @property
    def hips_joint(self) -> str:
        """The name of the joint at hips_index()."""
        return self.joints[self.hips_index()].name

    def skeleton_header(self) -> str:
        """StreamConfig.skeleton_bvh: the hierarchy with no frames."""
        return f"{self.header}Frames: 0\n{self.frame_time_line}\n"

    def pose(self, f: int, *, hips=None,
             quaternion_order: str = "wxyz") -> Tuple[np.ndarray, np.ndarray]:
        """Frame f as numpy float64 arrays: the local rotations, shape
        (joints, 4), w, x, y, z per joint in the file's joint order (x, y,
        z, w with quaternion_order="xyzw"), and the hips joint's local
        translation, shape (3,) (hips_index: the rig's hips, or `hips`)."""
        xyzw = check_quaternion_order(quaternion_order) == "xyzw"
        return self._pose(f, self.hips_index(hips), xyzw)

    def _pose(self, f: int, hips_index: int,
              xyzw: bool) -> Tuple[np.ndarray, np.ndarray]:
        values = self.frames[f]
        rotations = np.empty((len(self.joints), 4))
        for k, j in enumerate(self.joints):
            angles = [values[j.first_channel + i] for i in j.rotation_channels()]
            rotations[k] = euler_to_quat(angles, j.rotation_order())
        if xyzw:
            rotations = rotations[:, [1, 2, 3, 0]]
        hips = self.joints[hips_index]
        translation = np.array(hips.offset, dtype=np.float64)
        for i, axis in hips.position_channels():
            translation[axis] = values[hips.first_channel + i]
        return rotations, translation

    def poses(self, *, hips=None, quaternion_order: str = "wxyz",
              ) -> Iterator[Tuple[np.ndarray, np.ndarray]]:
        """Every frame's pose in order (see pose), as Client.stylize takes
        them; give Client.stylize the same quaternion_order."""
        xyzw = check_quaternion_order(quaternion_order) == "xyzw"
        hips_index = self.hips_index(hips)
        for f in range(len(self.frames)):
            yield self._pose(f, hips_index, xyzw)

    def with_poses(self, poses: Sequence, *, hips=None,
                   quaternion_order: str = "wxyz") -> "Clip":
        """A copy whose frame f takes its rotations and hips translation
        (hips_index: the rig's hips, or `hips`) from poses[f] and every
        other channel from this clip's frame f. A pose is a (rotations,
        hips_translation) pair, e.g. a Client.stylize output (its index is
        ignored): rotations (joints, 4) or flat, w, x, y, z (x, y, z, w
        with quaternion_order="xyzw")."""
        xyzw = check_quaternion_order(quaternion_order) == "xyzw"
        if len(poses) != len(self.frames):
            raise ValueError(f"{len(poses)} poses for {len(self.frames)} frames")
        hips_index = self.hips_index(hips)
        frames = []
        for f, pose in enumerate(poses):
            rotations, translation = _pose_arrays(pose)
            if rotations.shape[0] != len(self.joints):
                raise ValueError(f"pose {f}: {rotations.shape[0]} joints, the "
                                 f"clip has {len(self.joints)}")
            if xyzw:
                rotations = rotations[:, [3, 0, 1, 2]]
            values = list(self.frames[f])
            for k, j in enumerate(self.joints):
                angles = quat_to_euler(rotations[k], j.rotation_order())
                for i, a in zip(j.rotation_channels(), angles):
                    values[j.first_channel + i] = a
                if k == hips_index:
                    for i, axis in j.position_channels():
                        values[j.first_channel + i] = float(translation[axis])
            frames.append(values)
        return Clip(self.header, self.joints, self.frame_time_line,
                    self.frame_time, frames)

    def stylized(self, poses: Sequence, ready, *,
                 quaternion_order: str = "wxyz") -> "Clip":
        """The stylized clip a stream of this clip gave: `poses` in the
        order of `ready` (the stream's StreamReady: its joint_names, its
        hips_joint), one per frame, e.g. list(Client.stylize(clip, ...)).
        On the server's output skeleton when it added joints
        (ready.output_skeleton_bvh: the estimated legs of a rig without
        legs, their channels starting at rest), else on this clip's;
        every channel the poses do not set is this clip's."""
        base = self
        if ready.output_skeleton_bvh:
            out = parse(ready.output_skeleton_bvh, "ready.output_skeleton_bvh")
            mine = {j.name: j for j in self.joints}
            frames = []
            for values in self.frames:
                row = [0.0] * out.num_channels
                for j in out.joints:
                    src = mine.get(j.name)
                    if src is None:
                        continue
                    for i in range(len(j.channels)):
                        row[j.first_channel + i] = values[src.first_channel + i]
                frames.append(row)
            base = Clip(out.header, out.joints, self.frame_time_line,
                        self.frame_time, frames)
        names = list(ready.joint_names)
        if names != base.joint_names:
            order = [names.index(n) for n in base.joint_names]
            poses = [(np.asarray(_pose_arrays(p)[0])[order], _pose_arrays(p)[1])
                     for p in poses]
        hips = ready.hips_joint or None
        return base.with_poses(poses, hips=hips,
                               quaternion_order=quaternion_order)

    def text(self) -> str:
        lines = [self.header.rstrip("\n"), f"Frames: {len(self.frames)}",
                 self.frame_time_line]
        lines += [" ".join(f"{v:.6f}" for v in values) for values in self.frames]
        return "\n".join(lines) + "\n"


def _pose_arrays(pose) -> Tuple[np.ndarray, np.ndarray]:
    """(rotations (J, 4), hips (3,)) from a pose: a (rotations, hips) pair
    or anything with .rotations and .hips_translation."""
    if hasattr(pose, "rotations") and hasattr(pose, "hips_translation"):
        rotations, hips = pose.rotations, pose.hips_translation
    else:
        rotations, hips = pose[-2], pose[-1]  # (index, rot, hips) too
    rotations = np.asarray(rotations, dtype=np.float64)
    hips = np.asarray(hips, dtype=np.float64).reshape(-1)
    if rotations.size % 4 or hips.size != 3:
        raise ValueError(f"a pose has {rotations.size} rotation and "
                         f"{hips.size} translation values")
    return rotations.reshape(-1, 4), hips


def parse(text: str, source: str = "<bvh>") -> Clip:
    """A clip from BVH text; ValueError naming `source` when it is not."""
    motion = re.search(r"^[ \t]*MOTION[ \t]*\r?$", text, re.MULTILINE | re.IGNORECASE)
    if motion is None:
        raise ValueError(f"{source}: no MOTION line")
    header_end = text.find("\n", motion.end())
    header_end = len(text) if header_end < 0 else header_end + 1
    header = text[:header_end]
    if not header.endswith("\n"):
        header += "\n"
    joints: List[Joint] = []
    stack: List[int] = []
    tokens = header[:motion.start()].split()
    i = 0
    channel = 0
    pending: Optional[Joint] = None
    in_end_site = 0
    while i < len(tokens):
        t = tokens[i]
        u = t.upper()
        if u in ("ROOT", "JOINT"):
            pending = Joint(tokens[i + 1], stack[-1] if stack else -1)
            i += 2
        elif u == "END":
            in_end_site += 1
            pending = None
            i += 2
        elif t == "{":
            if pending is not None:
                joints.append(pending)
                stack.append(len(joints) - 1)
                pending = None
            elif in_end_site:
                stack.append(-2)
            i += 1
        elif t == "}":
            if stack and stack.pop() == -2:
                in_end_site -= 1
            i += 1
        elif u == "OFFSET":
            if stack and stack[-1] >= 0:
                joints[stack[-1]].offset = tuple(float(v) for v in tokens[i + 1:i + 4])
            i += 4
        elif u == "CHANNELS":
            n = int(tokens[i + 1])
            j = joints[stack[-1]]
            j.channels = tokens[i + 2:i + 2 + n]
            j.first_channel = channel
            channel += n
            i += 2 + n
        else:
            i += 1
    rest = text[header_end:].splitlines()
    lines = [line.strip() for line in rest if line.strip()]
    if len(lines) < 2 or not lines[0].lower().startswith("frames"):
        raise ValueError(f"{source}: no Frames line after MOTION")
    if not re.match(r"frame\s+time", lines[1], re.IGNORECASE):
        raise ValueError(f"{source}: no Frame Time line after Frames")
    count = int(lines[0].split(":", 1)[1])
    frame_time = float(lines[1].split(":", 1)[1])
    frames = [[float(v) for v in line.split()] for line in lines[2:2 + count]]
    if len(frames) != count or any(len(f) != channel for f in frames):
        raise ValueError(f"{source}: expected {count} frames of {channel} channels")
    return Clip(header, joints, lines[1], frame_time, frames)


def read(path) -> Clip:
    """The clip in the BVH file at `path` (a byte-order mark is skipped)."""
    with open(path, encoding="utf-8-sig") as f:
        return parse(f.read(), path)


def _axis_quat(axis: int, degrees: float) -> List[float]:
    half = math.radians(degrees) / 2
    q = [math.cos(half), 0.0, 0.0, 0.0]
    q[1 + axis] = math.sin(half)
    return q


def _mul(a: Sequence[float], b: Sequence[float]) -> List[float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw]


def euler_to_quat(angles: Sequence[float], order: Sequence[int]) -> List[float]:
    q = [1.0, 0.0, 0.0, 0.0]
    for axis, a in zip(order, angles):
        q = _mul(q, _axis_quat(axis, a))
    return q


def _matrix(q: Sequence[float]) -> List[List[float]]:
    n = math.sqrt(sum(v * v for v in q))
    if not n > 1e-12 or not math.isfinite(n):
        raise ValueError("rotation is not a finite non-zero quaternion")
    w, x, y, z = (v / n for v in q)
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def quat_to_euler(q: Sequence[float], order: Sequence[int]) -> List[float]:
    """Degrees (a, b, c) with R = R_i(a) R_j(b) R_k(c) for order (i, j, k),
    the middle angle in [-90, 90]."""
    i, j, k = order
    m = _matrix(q)
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for XYZ, YZX, ZXY
    b = math.asin(max(-1.0, min(1.0, s * m[i][k])))
    if abs(m[i][k]) < 1 - 1e-9:
        a = math.atan2(-s * m[j][k], m[k][k])
        c = math.atan2(-s * m[i][j], m[i][i])
    else:  # gimbal lock: only a + c (or a - c) is defined; put it all in a
        a = math.atan2(s * m[k][j], m[j][j])
        c = 0.0
    return [math.degrees(a), math.degrees(b), math.degrees(c)]
