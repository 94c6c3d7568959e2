#!/usr/bin/env python3
"""Tests of the gestyle Python package (client/python) as a user gets it.

    python_package_test.py --source-dir SRC --server-bin BIN [--python PY]

makes a fresh venv (PY -m venv --system-site-packages: Debian's grpcio,
protobuf and numpy come from the system), installs a copy of SRC's
client/python into it with pip --no-build-isolation --no-index (the build
generates the stubs from SRC's proto), and reruns this file inside the venv
(isolated, so only the installed package can be imported), where a live
gestyle-server (BIN, the shipped default model and the bundled styles, as
the README starts it) serves the tests of Client. Any failure to make the
venv or install is a test failure, never a skip: install-deps.sh installs
what they need.

    python_package_test.py --unit-only

runs only the tests that need no server (fps snapping, the BVH reader) on
whatever `gestyle` PYTHONPATH finds (the CMake-built one in ctest).
"""

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

ARGS = None  # the parsed command line, for the tests


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--source-dir", help="the gestyle source tree")
    parser.add_argument("--server-bin", help="gestyle-server to start")
    parser.add_argument("--python", default="/usr/bin/python3",
                        help="interpreter that makes the venv")
    parser.add_argument("--unit-only", action="store_true",
                        help="only the tests that need no server")
    parser.add_argument("--in-venv", action="store_true",
                        help=argparse.SUPPRESS)  # stage two, in the venv
    parser.add_argument("unittest_args", nargs="*")
    return parser.parse_args(argv)


# --- stage one: a fresh venv with the package installed -------------------

def run(command, **kwargs):
    result = subprocess.run(command, capture_output=True, text=True, **kwargs)
    if result.returncode != 0:
        raise SystemExit(
            f"FAILED: {' '.join(command)} (exit {result.returncode})\n"
            f"stdout:\n{result.stdout}\nstderr:\n{result.stderr}")
    return result


def install_and_rerun(args) -> int:
    if not args.source_dir or not args.server_bin:
        raise SystemExit("--source-dir and --server-bin are needed")
    with tempfile.TemporaryDirectory(prefix="gestyle-python-package-") as tmp:
        # A copy of the tree's client/python and proto as a checkout has
        # them: nothing built in the source tree (stubs, build/) can leak
        # into the package, and the test leaves the tree as it was.
        src = os.path.join(tmp, "src")
        shutil.copytree(
            os.path.join(args.source_dir, "client", "python"),
            os.path.join(src, "client", "python"),
            ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__",
                                          "gestyle_pb2*.py"))
        shutil.copytree(os.path.join(args.source_dir, "proto", "gestyle"),
                        os.path.join(src, "proto", "gestyle"))
        venv = os.path.join(tmp, "venv")
        run([args.python, "-m", "venv", "--system-site-packages", venv])
        python = os.path.join(venv, "bin", "python")
        env = dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1",
                   PIP_NO_INPUT="1", PYTHONDONTWRITEBYTECODE="1")
        env.pop("PYTHONPATH", None)
        run([python, "-m", "pip", "install", "--no-build-isolation",
             "--no-index", os.path.join(src, "client", "python")], env=env,
            cwd=tmp)
        # -I: neither this file's directory, PYTHONPATH nor the user's site
        # is on sys.path, only the venv (and the system's packages).
        command = [python, "-I", os.path.abspath(__file__), "--in-venv",
                   "--source-dir", os.path.abspath(args.source_dir),
                   "--server-bin", os.path.abspath(args.server_bin)]
        command += args.unittest_args
        return subprocess.run(command, cwd=tmp, env=env).returncode


# --- stage two: the tests ---------------------------------------------------

def quat_angle(a, b) -> float:
    """Angle (radians) of the rotation between two quaternions (w, x, y,
    z), in float64 and without acos, which float32 inputs near dot 1 would
    make ~1e-3 rad off."""
    a = [float(v) for v in a]
    b = [float(v) for v in b]
    na = math.sqrt(sum(v * v for v in a))
    nb = math.sqrt(sum(v * v for v in b))
    a = [v / na for v in a]
    b = [v / nb for v in b]
    if sum(x * y for x, y in zip(a, b)) < 0:
        b = [-v for v in b]
    diff = math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b)))
    total = math.sqrt(sum((x + y) ** 2 for x, y in zip(a, b)))
    return 4 * math.atan2(diff, total)


def bundled(*parts) -> str:
    return os.path.join(ARGS.source_dir, "data", "bandai-namco-1", *parts)


CONTENT = ("content", "dataset-1_bye_normal_001.bvh")
HAPPY = ("styles", "dataset-1_bye_happy_001.bvh")
OLD = ("styles", "dataset-1_bye_old_001.bvh")

# The dataset's joints under Mixamo's names (joint_Root keeps its own): a
# foreign rig the server detects as "mixamo" whose rest pose is still the
# model's, so it streams exactly as the original does.
MIXAMO_NAMES = {
    "Hips": "Hips", "Spine": "Spine", "Chest": "Spine2", "Neck": "Neck",
    "Head": "Head",
    "Shoulder_L": "LeftShoulder", "UpperArm_L": "LeftArm",
    "LowerArm_L": "LeftForeArm", "Hand_L": "LeftHand",
    "Shoulder_R": "RightShoulder", "UpperArm_R": "RightArm",
    "LowerArm_R": "RightForeArm", "Hand_R": "RightHand",
    "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg",
    "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase",
    "UpperLeg_R": "RightUpLeg", "LowerLeg_R": "RightLeg",
    "Foot_R": "RightFoot", "Toes_R": "RightToeBase",
}
# The model joint names (a custom profile's keys) -> the Bandai names.
MODEL_JOINTS = ["Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L",
                "UpperArm_L", "LowerArm_L", "Hand_L", "Shoulder_R",
                "UpperArm_R", "LowerArm_R", "Hand_R", "UpperLeg_L",
                "LowerLeg_L", "Foot_L", "Toes_L", "UpperLeg_R", "LowerLeg_R",
                "Foot_R", "Toes_R"]


def mixamo_text() -> str:
    """The bundled content clip with its joints renamed to mixamorig:*."""
    with open(bundled(*CONTENT)) as f:
        text = f.read()

    def rename(m):
        name = m.group(2)
        if name == "joint_Root":
            return m.group(0)
        return f"{m.group(1)}mixamorig:{MIXAMO_NAMES[name]}"
    renamed, count = re.subn(r"^(\s*(?:ROOT|JOINT)\s+)(\S+)", rename, text,
                             flags=re.MULTILINE)
    assert count == 1 + len(MIXAMO_NAMES), count
    return renamed


# The dataset's joints under VRoid's (VRM) names: no name the client's
# guess knows (Clip.hips_index falls back to the root, joint_Root, which
# stands still), so only the server can say which joint is the hips.
VROID_NAMES = {
    "Hips": "J_Bip_C_Hips", "Spine": "J_Bip_C_Spine",
    "Chest": "J_Bip_C_Chest", "Neck": "J_Bip_C_Neck", "Head": "J_Bip_C_Head",
}
for _side, _s in (("L", "L"), ("R", "R")):
    VROID_NAMES.update({
        f"Shoulder_{_side}": f"J_Bip_{_s}_Shoulder",
        f"UpperArm_{_side}": f"J_Bip_{_s}_UpperArm",
        f"LowerArm_{_side}": f"J_Bip_{_s}_LowerArm",
        f"Hand_{_side}": f"J_Bip_{_s}_Hand",
        f"UpperLeg_{_side}": f"J_Bip_{_s}_UpperLeg",
        f"LowerLeg_{_side}": f"J_Bip_{_s}_LowerLeg",
        f"Foot_{_side}": f"J_Bip_{_s}_Foot",
        f"Toes_{_side}": f"J_Bip_{_s}_ToeBase",
    })


def vroid_text() -> str:
    """The bundled content clip with its joints renamed as VRoid's."""
    with open(bundled(*CONTENT)) as f:
        text = f.read()

    def rename(m):
        name = m.group(2)
        return m.group(0) if name == "joint_Root" else m.group(1) + VROID_NAMES[name]
    renamed, count = re.subn(r"^(\s*(?:ROOT|JOINT)\s+)(\S+)", rename, text,
                             flags=re.MULTILINE)
    assert count == 1 + len(VROID_NAMES), count
    return renamed


def without_joints(text: str, roots) -> str:
    """BVH text with the JOINT blocks named in `roots` (and all below them)
    cut out of the hierarchy and their channels out of every frame: e.g. a
    rig with its legs cut off."""
    import gestyle
    clip = gestyle.bvh.parse(text, "uncut")
    lines = text.split("\n")
    kept, dropped_joints, depth, skipping = [], set(), 0, None
    for line in lines:
        token = line.split()
        if skipping is None and len(token) >= 2 and token[0] == "JOINT" and \
                token[1] in roots:
            skipping, depth = True, 0
        if skipping:
            if token and token[0] in ("JOINT", "ROOT"):
                dropped_joints.add(token[1])
            depth += line.count("{") - line.count("}")
            if depth == 0 and "}" in line:
                skipping = None
            continue
        kept.append(line)
        if token and token[0] == "MOTION":
            break
    header = "\n".join(kept)
    drop = set()
    for j in clip.joints:
        if j.name in dropped_joints:
            drop.update(range(j.first_channel, j.first_channel + len(j.channels)))
    frames = [" ".join(f"{v:.6f}" for i, v in enumerate(values) if i not in drop)
              for values in clip.frames]
    return "\n".join([header, f"Frames: {len(frames)}", clip.frame_time_line]
                     + frames) + "\n"


def xyzw_to_wxyz(rotations):
    import numpy as np
    return np.asarray(rotations)[..., [3, 0, 1, 2]]


def same_hemisphere(rotations, reference):
    """`rotations` (..., 4) with each quaternion negated where it lies
    opposite its counterpart in `reference` (q and -q are one rotation)."""
    import numpy as np
    rotations = np.asarray(rotations, dtype=np.float64)
    dots = np.sum(rotations * np.asarray(reference, dtype=np.float64), axis=-1)
    return np.where(dots[..., None] < 0, -rotations, rotations)


class SnapFpsTest(unittest.TestCase):
    """The rule of the C++ BVH reader and of the server (wire::SnapFps)."""

    def test_a_rounded_frame_time_is_its_whole_rate(self):
        import gestyle
        self.assertNotEqual(1 / 0.0333333, 30.0)  # what the old client sent
        for frame_time, fps in [(0.0333333, 30.0), (0.0166667, 60.0),
                                (0.04, 25.0), (0.0416667, 24.0),
                                (0.00833333, 120.0), (0.001, 1000.0),
                                (1.0, 1.0)]:
            with self.subTest(frame_time=frame_time):
                snapped = gestyle.snap_fps(1 / frame_time)
                self.assertEqual(snapped, fps)
                self.assertIsInstance(snapped, float)

    def test_rates_of_their_own_are_kept(self):
        import gestyle
        # 1 / 0.016667 is 2e-5 from 60: too far, for the C++ reader too.
        for fps in [29.97, 59.94, 23.976, 30.001, 1 / 0.016667, 0.5, 1e-3,
                    -3.0]:
            with self.subTest(fps=fps):
                self.assertEqual(gestyle.snap_fps(fps), fps)
        self.assertTrue(math.isnan(gestyle.snap_fps(float("nan"))))
        self.assertEqual(gestyle.snap_fps(float("inf")), float("inf"))

    def test_the_tolerance_is_relative_1e_5(self):
        import gestyle
        self.assertEqual(gestyle.snap_fps(30 * (1 + 0.9e-5)), 30.0)
        self.assertNotEqual(gestyle.snap_fps(30 * (1 + 1.1e-5)), 30.0)
        self.assertEqual(gestyle.snap_fps(1000.009), 1000.0)
        self.assertEqual(gestyle.snap_fps(1000.011), 1000.011)


class BvhTest(unittest.TestCase):
    def test_a_bundled_clip_reads_at_30_fps_with_numpy_poses(self):
        import numpy as np
        import gestyle
        clip = gestyle.bvh.read(bundled(*CONTENT))
        self.assertIn("Frame Time:\t0.0333333", clip.frame_time_line)
        self.assertEqual(clip.fps, 30.0)
        self.assertEqual(clip.num_frames, 111)
        poses = list(clip.poses())
        self.assertEqual(len(poses), 111)
        rotations, hips = poses[0]
        self.assertIsInstance(rotations, np.ndarray)
        self.assertEqual(rotations.shape, (len(clip.joints), 4))
        self.assertEqual(hips.shape, (3,))
        np.testing.assert_allclose(np.linalg.norm(rotations, axis=1), 1.0,
                                   atol=1e-9)

    def test_the_hips_are_the_rigs_hips_joint(self):
        import gestyle
        clip = gestyle.bvh.read(bundled(*CONTENT))
        self.assertEqual(clip.hips_index(), clip.joint_index("Hips"))
        self.assertEqual(clip.hips_joint, "Hips")
        mixamo = gestyle.bvh.parse(mixamo_text(), "mixamo")
        self.assertEqual(mixamo.hips_joint, "mixamorig:Hips")
        self.assertEqual(mixamo.hips_index(), clip.hips_index())
        for f in (0, 60):
            a, ha = clip.pose(f)
            b, hb = mixamo.pose(f)
            self.assertEqual(a.tolist(), b.tolist())
            self.assertEqual(ha.tolist(), hb.tolist())

        def skeleton(*names):
            # A chain root -> names[0] -> names[1] ..., one frame.
            text = "HIERARCHY\n"
            for depth, name in enumerate(names):
                kind = "ROOT" if depth == 0 else "JOINT"
                text += (f"{kind} {name}\n{{\nOFFSET 0 {depth} 0\n"
                         "CHANNELS 6 Xposition Yposition Zposition "
                         "Zrotation Xrotation Yrotation\n")
            text += "}\n" * len(names)
            text += ("MOTION\nFrames: 1\nFrame Time: 0.0333333\n" +
                     " ".join(str(v) for v in range(6 * len(names))) + "\n")
            return gestyle.bvh.parse(text)
        # Preference order hips, hip, pelvis, b_root, whatever the joint
        # order; case and namespace prefixes do not matter; else the root.
        self.assertEqual(skeleton("root", "pelvis", "HIP").hips_joint, "HIP")
        self.assertEqual(skeleton("pelvis", "b_root").hips_joint, "pelvis")
        self.assertEqual(skeleton("body_world", "b_root").hips_joint, "b_root")
        self.assertEqual(skeleton("a:b:Hips", "hips").hips_joint, "a:b:Hips")
        self.assertEqual(skeleton("Reference", "Torso").hips_joint, "Reference")
        other = skeleton("root", "pelvis", "Hips")
        self.assertEqual(other.pose(0)[1].tolist(), [12.0, 13.0, 14.0])
        self.assertEqual(other.pose(0, hips="pelvis")[1].tolist(), [6.0, 7.0, 8.0])
        self.assertEqual(other.pose(0, hips=0)[1].tolist(), [0.0, 1.0, 2.0])
        with self.assertRaisesRegex(ValueError, "hips"):
            other.pose(0, hips="Pelvis")
        # with_poses writes the translation back on the same joint.
        moved = other.with_poses([(other.pose(0)[0], [7.0, 8.0, 9.0])])
        self.assertEqual(moved.frames[0][12:15], [7.0, 8.0, 9.0])
        self.assertEqual(moved.frames[0][:3], [0.0, 1.0, 2.0])

    def test_poses_in_xyzw_order(self):
        import numpy as np
        import gestyle
        clip = gestyle.bvh.read(bundled(*CONTENT))
        wxyz = list(clip.poses())
        xyzw = list(clip.poses(quaternion_order="xyzw"))
        for (a, ha), (b, hb) in zip(wxyz, xyzw):
            np.testing.assert_array_equal(xyzw_to_wxyz(b), a)
            np.testing.assert_array_equal(ha, hb)
        again = clip.with_poses(xyzw, quaternion_order="XYZW")
        self.assertEqual(again.text(), clip.with_poses(wxyz).text())
        with self.assertRaisesRegex(ValueError, "quaternion_order"):
            clip.pose(0, quaternion_order="zyxw")

    def test_rig_options_validate_their_arguments(self):
        import json
        import gestyle
        options = gestyle.rig_options("Mixamo", "CM", "auto")
        self.assertEqual((options.profile, options.units, options.up),
                         ("mixamo", "cm", ""))
        options = gestyle.rig_options(None, None, "Z")
        self.assertEqual((options.profile, options.units, options.up),
                         ("", "", "z"))
        self.assertEqual(gestyle.rig_options("auto").profile, "")
        profile = {"name": "my-rig", "joints": {k: "x_" + k for k in MODEL_JOINTS}}
        self.assertEqual(json.loads(gestyle.rig_options(profile).profile),
                         profile)
        text = json.dumps(profile, indent=1)
        self.assertEqual(gestyle.rig_options(text).profile, text)
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "my-rig.json")
            with open(path, "w") as f:
                f.write(text)
            self.assertEqual(gestyle.rig_options(path).profile, text)
            with open(path, "w") as f:
                f.write("[1, 2]")
            with self.assertRaisesRegex(ValueError, "rig: .*my-rig.json"):
                gestyle.rig_options(path)
        for kwargs, word in [({"units": "km"}, "units"), ({"up": "x"}, "up"),
                             ({"units": 100}, "units"),
                             ({"rig": "{not json"}, "rig"),
                             ({"rig": "missing/profile.json"}, "rig")]:
            with self.subTest(**kwargs):
                with self.assertRaisesRegex(ValueError, "^" + word):
                    gestyle.rig_options(**kwargs)
        # The server owns the profile names: without its list any name
        # goes (the server refuses one it lacks); with it, one it lacks is
        # refused here, naming the server's profiles, and the rest take the
        # server's spelling.
        self.assertEqual(gestyle.rig_options("No-Such-Rig").profile,
                         "no-such-rig")
        server = lambda: ["bandai-namco-1", "Mixamo"]  # noqa: E731
        self.assertEqual(gestyle.rig_options("MIXAMO", server_profiles=server)
                         .profile, "Mixamo")
        with self.assertRaisesRegex(ValueError,
                                    r"^rig 'no-such-rig' .*bandai-namco-1, Mixamo"):
            gestyle.rig_options("no-such-rig", server_profiles=server)
        self.assertEqual(gestyle.rig_options("beat", server_profiles=list)
                         .profile, "beat")  # a server that lists none
        self.assertFalse(hasattr(gestyle, "RIG_PROFILES"))
        self.assertEqual(gestyle.quaternion_order_value("XYZW"),
                         gestyle.QUATERNION_ORDERS["xyzw"])
        with self.assertRaisesRegex(ValueError, "quaternion_order"):
            gestyle.quaternion_order_value("zwxy")

    def test_with_poses_round_trips_the_rotations(self):
        import numpy as np
        import gestyle
        clip = gestyle.bvh.read(bundled(*CONTENT))
        poses = list(clip.poses())
        again = gestyle.bvh.parse(clip.with_poses(poses).text())
        self.assertEqual(again.fps, 30.0)
        for f in (0, 55, 110):
            a, ha = poses[f]
            b, hb = again.pose(f)
            worst = max(quat_angle(a[j], b[j]) for j in range(len(a)))
            self.assertLess(worst, 1e-5, f"frame {f}")
            np.testing.assert_allclose(ha, hb, atol=1e-5)


class ResumeConstantsTest(unittest.TestCase):
    """The resume constants have one home, client/python/gestyle/
    resume_constants.def, which the C++ client includes and the package
    ships and reads."""

    def test_the_package_reads_the_file_it_ships(self):
        import gestyle
        from gestyle import resume
        package = os.path.dirname(os.path.abspath(gestyle.__file__))
        self.assertEqual(os.path.dirname(resume.CONSTANTS_PATH), package)
        shipped = resume.read_constants()
        self.assertEqual(resume.DEFAULT_RESUME_WINDOW,
                         shipped["kDefaultResumeWindowFrames"])
        self.assertEqual(resume.MAX_STREAM_ATTEMPTS,
                         shipped["kMaxStreamAttempts"])
        self.assertEqual(resume.MAX_FAILURES_WITHOUT_PROGRESS,
                         shipped["kMaxFailuresWithoutProgress"])
        self.assertEqual(resume.retry_delay(100),
                         shipped["kRetryMaxDelayMs"] / 1000.0)
        source = os.path.join(ARGS.source_dir, "client", "python", "gestyle",
                              "resume_constants.def")
        self.assertEqual(resume.read_constants(source), shipped)
        with open(os.path.join(ARGS.source_dir, "client", "resume.h")) as f:
            self.assertIn('#include "python/gestyle/resume_constants.def"',
                          f.read())

    def test_a_malformed_constants_file_is_refused_naming_its_line(self):
        from gestyle import resume
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "resume_constants.def")
            with open(path, "w") as f:
                f.write("// comment\nGESTYLE_RESUME_CONSTANT(int, kX, 1)\n"
                        "kY = 2\n")
            with self.assertRaisesRegex(RuntimeError,
                                        re.escape(path) + ":3: not a"):
                resume.read_constants(path)
            with open(path, "w") as f:
                f.write("GESTYLE_RESUME_CONSTANT(int, kMaxStreamAttempts, 16)\n")
            with self.assertRaisesRegex(RuntimeError, "lacks kDefaultResume"):
                resume.read_constants(path)


class ResumeStartFrameTest(unittest.TestCase):
    """A resumed call says where it starts (StreamConfig.start_frame, issue
    29 item 10), so its token positions continue the uninterrupted
    stream's: its config, its blocks and the mapping of its output."""

    def test_the_start_frame_is_the_frames_place_in_its_segment(self):
        from gestyle import resume
        self.assertEqual(resume.call_start_frame(0, 0), 0)
        self.assertEqual(resume.call_start_frame(480, 0), 480)
        self.assertEqual(resume.call_start_frame(480, 400), 80)
        self.assertEqual(resume.call_start_frame(400, 400), 0)

    def test_a_resumed_call_numbers_its_input_and_output_from_it(self):
        import numpy as np
        from gestyle import stream
        from gestyle.rpc import pb
        joints = 3
        frames = [(np.tile(np.float32([1, 0, 0, 0]), joints),
                   np.float32([0, 0, f])) for f in range(40)]
        source = stream._Source(frames, window=64, max_ahead=64)
        try:
            with source.cond:
                while not source.done:
                    source.cond.wait(1.0)
            # Resent from stream frame 16, no flush: the call numbers it 16.
            state = stream._CallState(16, 16)
            requests = stream._requests(source, pb.StreamConfig(style_id="s"),
                                        state, 8, [16])
            config = next(requests).config
            self.assertEqual(config.start_frame, 16)
            self.assertEqual(config.style_id, "s")
            block = next(requests).poses
            self.assertEqual(block.first_frame, 16)
            self.assertEqual(block.frame_count, 8)
            self.assertEqual(list(block.hips_translations[:3]), [0, 0, 16])
            state.dead = True
        finally:
            source.close()
        # Its output block at 16 is stream frame 16; frames before
        # next_output (18) were given already.
        out = pb.PoseBlock(first_frame=16, frame_count=4,
                           rotations=[1, 0, 0, 0] * joints * 4,
                           hips_translations=[0] * 12)
        poses = stream._new_poses(out, joints, 16, 16 - 16, 18)
        self.assertEqual([p.index for p in poses], [18, 19])
        # A server that ignored start_frame (output from 0) is refused.
        out.first_frame = 0
        with self.assertRaisesRegex(RuntimeError, "expected 16"):
            stream._new_poses(out, joints, 16, 0, 18)


class ServerProcess:
    """gestyle-server on a free port, stopped by stop()."""

    def __init__(self, binary, extra=()):
        self.log = tempfile.TemporaryFile(mode="w+")
        self.process = subprocess.Popen(
            [binary, "--listen=127.0.0.1:0", "--metrics-listen=127.0.0.1:0",
             *extra], stdout=subprocess.PIPE, stderr=self.log, text=True)
        found = {}

        def read_port():
            # stdout carries JSON lines; "listening" gives the port.
            for line in self.process.stdout:
                event = json.loads(line)
                if event.get("event") == "listening":
                    found["port"] = int(event["port"])
                    break
        reader = threading.Thread(target=read_port, daemon=True)
        reader.start()
        reader.join(60)
        if "port" not in found:
            self.stop()
            raise RuntimeError("gestyle-server did not report its port; "
                               f"stderr:\n{self.stderr()}")
        self.address = f"127.0.0.1:{found['port']}"

    def stderr(self) -> str:
        self.log.seek(0)
        return self.log.read()

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class InstalledPackageTest(unittest.TestCase):
    def test_gestyle_is_the_installed_package_with_its_stubs(self):
        import gestyle
        import gestyle._proto.gestyle_pb2 as pb
        self.assertNotEqual(sys.prefix, sys.base_prefix, "not in a venv")
        site = os.path.join(sys.prefix, "lib")
        self.assertTrue(gestyle.__file__.startswith(site), gestyle.__file__)
        self.assertTrue(pb.__file__.startswith(site), pb.__file__)
        self.assertEqual(pb.DESCRIPTOR.package, "gestyle.v1")


class LiveServerTest(unittest.TestCase):
    """Client against the shipped model with the bundled styles."""

    @classmethod
    def setUpClass(cls):
        import gestyle
        cls.server = ServerProcess(ARGS.server_bin)
        cls.client = gestyle.Client(cls.server.address, timeout=30)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.server.stop()

    def content(self):
        import gestyle
        return gestyle.bvh.read(bundled(*CONTENT))

    def max_angle(self, clip_a, clip_b) -> float:
        worst = 0.0
        for f in range(clip_a.num_frames):
            a, _ = clip_a.pose(f)
            b, _ = clip_b.pose(f)
            worst = max(worst, max(quat_angle(a[j], b[j]) for j in range(len(a))))
        return worst

    def test_stylize_clip_returns_the_stylized_bvh(self):
        import gestyle
        content = self.content()
        text = self.client.stylize_clip(content=bundled(*CONTENT),
                                        style=bundled(*HAPPY))
        self.assertIsInstance(text, str)
        result = gestyle.bvh.parse(text, "result")
        self.assertEqual(result.num_frames, content.num_frames)
        self.assertEqual(result.joint_names, content.joint_names)
        self.assertEqual(result.fps, 30.0)
        # The server's poses, not the content's.
        self.assertGreater(self.max_angle(result, content), 1e-2)

    def test_a_style_by_path_text_id_or_name_is_the_same_style(self):
        import gestyle
        with open(bundled(*CONTENT)) as f:
            content_text = f.read()
        by_path = gestyle.bvh.parse(self.client.stylize_clip(
            content=bundled(*CONTENT), style=bundled(*OLD)))
        with open(bundled(*OLD), "rb") as f:
            info = self.client.register_style(f.read())
        # The bundled styles are registered at start under their stems.
        self.assertFalse(info.newly_created)
        self.assertEqual(info.name, "dataset-1_bye_old_001")
        for style in (info.style_id, "dataset-1_bye_old_001"):
            with self.subTest(style=style):
                self.assertEqual(self.client.resolve_style(style), info.style_id)
                other = gestyle.bvh.parse(self.client.stylize_clip(
                    content=content_text, style=style))
                self.assertLess(self.max_angle(other, by_path), 1e-5)
        happy = gestyle.bvh.parse(self.client.stylize_clip(
            content=content_text, style="dataset-1_bye_happy_001"))
        self.assertGreater(self.max_angle(happy, by_path), 1e-3)

    def test_an_unknown_style_is_not_found(self):
        import gestyle
        with self.assertRaises(gestyle.GestyleError) as caught:
            self.client.stylize_clip(content=bundled(*CONTENT),
                                     style="no-such-style")
        self.assertEqual(caught.exception.code, "NOT_FOUND")
        self.assertIn("no-such-style", str(caught.exception))
        with self.assertRaises(ValueError):
            self.client.stylize_clip(content=bundled(*CONTENT),
                                     style="missing/clip.bvh")

    def test_register_style_and_styles(self):
        names = {s.name for s in self.client.styles()}
        self.assertIn("dataset-1_bye_happy_001", names)
        library = self.client.register_style([bundled(*HAPPY), bundled(*OLD)])
        self.assertEqual(library.clips, 2)
        self.assertEqual(library.name,
                         "dataset-1_bye_happy_001+dataset-1_bye_old_001")
        again = self.client.register_style([bundled(*OLD), bundled(*HAPPY)],
                                           name="both")
        self.assertEqual(again.style_id, library.style_id)  # order-free id
        self.assertIn(library.style_id,
                      {s.style_id for s in self.client.styles()})

    def test_streaming_takes_and_yields_numpy_and_states_30_fps(self):
        import numpy as np
        content = self.content()
        ready = []
        poses = list(self.client.stylize(content.poses(), style=bundled(*HAPPY),
                                         skeleton=content, on_ready=ready.append))
        self.assertEqual(len(ready), 1)
        # 1 / 0.0333333 snapped as the C++ client does: 30 fps, whose
        # latency at lookahead 0 is 11 frames (the README's table), not
        # the 12 that 30.0000003 gave.
        self.assertEqual(ready[0].input_fps, 30.0)
        self.assertEqual(ready[0].latency_frames, 11)
        self.assertEqual(list(ready[0].joint_names), content.joint_names)
        self.assertEqual([p.index for p in poses], list(range(content.num_frames)))
        for pose in poses:
            self.assertIsInstance(pose.rotations, np.ndarray)
            self.assertEqual(pose.rotations.shape, (len(content.joints), 4))
            self.assertEqual(pose.rotations.dtype, np.float32)
            self.assertEqual(pose.hips_translation.shape, (3,))
        np.testing.assert_allclose(
            np.linalg.norm(np.stack([p.rotations for p in poses]), axis=2),
            1.0, atol=1e-4)

    def test_a_full_lookahead_stream_equals_stylize_clip(self):
        import gestyle
        content = self.content()
        # A live producer: a generator handing over one pose at a time.
        def live():
            for f in range(content.num_frames):
                rotations, hips = content.pose(f)
                yield rotations.reshape(-1).tolist(), list(hips)
        streamed = list(self.client.stylize(
            live(), style=bundled(*OLD), skeleton=content, lookahead=20,
            strength=0.8, chunk=7))
        offline = gestyle.bvh.parse(self.client.stylize_clip(
            content=content, style=bundled(*OLD), strength=0.8))
        worst = 0.0
        for pose in streamed:
            expected, _ = offline.pose(pose.index)
            worst = max(worst, max(quat_angle(pose.rotations[j], expected[j])
                                   for j in range(len(expected))))
        # The writer's 6 decimals of degrees bound the difference.
        self.assertLess(worst, 1e-4)
        written = gestyle.bvh.parse(content.with_poses(streamed).text())
        self.assertLess(self.max_angle(written, offline), 1e-4)

    def test_a_mixamo_clip_streams_in_xyzw_as_the_original_in_wxyz(self):
        import numpy as np
        import gestyle
        import gestyle._proto.gestyle_pb2 as pb
        content = self.content()
        mixamo = gestyle.bvh.parse(mixamo_text(), "mixamo")
        ready = []
        foreign = list(self.client.stylize(
            mixamo.poses(quaternion_order="xyzw"), style=bundled(*HAPPY),
            skeleton=mixamo, quaternion_order="xyzw", lookahead=2,
            on_ready=ready.append))
        original = list(self.client.stylize(
            content.poses(), style=bundled(*HAPPY), skeleton=content,
            lookahead=2))
        self.assertEqual(len(ready), 1)
        self.assertEqual(ready[0].quaternion_order, pb.QUATERNION_ORDER_XYZW)
        self.assertEqual(ready[0].rig.profile, "mixamo")
        self.assertEqual(list(ready[0].joint_names), mixamo.joint_names)
        self.assertEqual(len(foreign), mixamo.num_frames)
        self.assertEqual([p.index for p in foreign], list(range(mixamo.num_frames)))
        rotations = np.stack([p.rotations for p in foreign])
        np.testing.assert_allclose(np.linalg.norm(rotations, axis=2), 1.0,
                                   atol=1e-4)
        expected = np.stack([p.rotations for p in original])
        # The same rotations; the retargeted path may give some as -q.
        np.testing.assert_allclose(
            same_hemisphere(xyzw_to_wxyz(rotations), expected), expected,
            atol=1e-4)
        np.testing.assert_allclose(
            np.stack([p.hips_translation for p in foreign]),
            np.stack([p.hips_translation for p in original]), atol=1e-4)
        # Written back on the renamed clip: the original's stylized motion.
        written = mixamo.with_poses(foreign, quaternion_order="xyzw")
        self.assertLess(self.max_angle(
            written, content.with_poses(original)), 1e-4)

    def test_stylize_clip_of_a_mixamo_clip_keeps_its_joint_names(self):
        import json
        import gestyle
        mixamo_bvh = mixamo_text()
        mixamo = gestyle.bvh.parse(mixamo_bvh, "mixamo")
        original = gestyle.bvh.parse(self.client.stylize_clip(
            content=bundled(*CONTENT), style=bundled(*OLD)))
        detected = gestyle.bvh.parse(self.client.stylize_clip(
            content=mixamo_bvh, style=bundled(*OLD)), "result")
        self.assertEqual(detected.joint_names, mixamo.joint_names)
        self.assertTrue(all(n.startswith("mixamorig:")
                            for n in detected.joint_names[1:]))
        self.assertEqual(detected.num_frames, mixamo.num_frames)
        self.assertLess(self.max_angle(detected, original), 1e-4)
        # The same rig named: built in, and as a custom profile's file
        # (read by the client), with the units and axis given.
        profile = {"name": "renamed-bandai",
                   "joints": {k: "mixamorig:" + MIXAMO_NAMES[k]
                              for k in MODEL_JOINTS}}
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "renamed-bandai.json")
            with open(path, "w") as f:
                json.dump(profile, f)
            for rig in ("mixamo", path, profile):
                with self.subTest(rig=rig if isinstance(rig, str) else "dict"):
                    named = gestyle.bvh.parse(self.client.stylize_clip(
                        content=mixamo, style=bundled(*OLD), rig=rig,
                        units="cm", up="y"))
                    self.assertEqual(named.joint_names, mixamo.joint_names)
                    self.assertLess(self.max_angle(named, detected), 1e-4)
        ready = []
        streamed = list(self.client.stylize(
            mixamo.poses(), style=bundled(*OLD), skeleton=mixamo,
            rig=profile, on_ready=ready.append))
        self.assertEqual(ready[0].rig.profile, "renamed-bandai")
        self.assertEqual(ready[0].quaternion_order, 0)  # wxyz, the default
        self.assertEqual(len(streamed), mixamo.num_frames)

    def test_the_realtime_model_streams_within_100_ms(self):
        import gestyle
        info = self.client.model_info("realtime")
        self.assertEqual(info.name, "realtime")
        self.assertEqual(list(info.models), ["default", "realtime"])
        self.assertEqual(info.geometry, "causal")
        self.assertLessEqual(info.latency_frames_at_30fps_by_lookahead[0], 3)
        self.assertNotEqual(info.model_id, self.client.model_info().model_id)
        clip = gestyle.bvh.read(bundled(*CONTENT))
        ready = []
        poses = list(self.client.stylize(
            clip, style=bundled(*HAPPY), model="realtime",
            on_ready=ready.append))
        self.assertEqual(ready[0].model_id, info.model_id)
        self.assertLessEqual(ready[0].latency_seconds, 0.1)
        self.assertEqual(len(poses), clip.num_frames)
        with self.assertRaises(gestyle.GestyleError) as refused:
            list(self.client.stylize(clip, style=bundled(*HAPPY),
                                     model="turbo"))
        self.assertIn("no model 'turbo'", str(refused.exception))

    def test_lower_body_content_returns_the_clips_own_hips_and_legs(self):
        import numpy as np
        import gestyle
        import gestyle._proto.gestyle_pb2 as pb
        mixamo = gestyle.bvh.parse(mixamo_text(), "mixamo")
        names = mixamo.joint_names
        legs = [names.index("mixamorig:" + MIXAMO_NAMES[k]) for k in
                ("Hips", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
                 "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")]
        arm = names.index("mixamorig:" + MIXAMO_NAMES["UpperArm_L"])
        own = gestyle.bvh.parse(self.client.stylize_clip(
            content=mixamo, style=bundled(*OLD), strength=1.0,
            lower_body="content"))
        ready = []
        streamed = list(self.client.stylize(
            mixamo.poses(), style=bundled(*OLD), skeleton=mixamo,
            strength=1.0, lower_body="content", on_ready=ready.append))
        self.assertEqual(ready[0].lower_body, pb.LOWER_BODY_CONTENT)
        self.assertEqual(len(streamed), mixamo.num_frames)
        arm_moved = 0.0
        for f in range(mixamo.num_frames):
            given, given_hips = mixamo.pose(f)
            got, got_hips = own.pose(f)
            for j in legs:
                self.assertLess(quat_angle(got[j], given[j]), 1e-4,
                                f"frame {f} joint {names[j]}")
                self.assertLess(quat_angle(streamed[f].rotations[j],
                                           given[j]), 1e-4)
            np.testing.assert_allclose(got_hips, given_hips, atol=1e-4)
            np.testing.assert_allclose(streamed[f].hips_translation,
                                       given_hips, atol=1e-3)
            arm_moved = max(arm_moved, quat_angle(got[arm], given[arm]))
        self.assertGreater(arm_moved, 0.01)  # the arms are stylized
        with self.assertRaisesRegex(ValueError, "lower_body"):
            self.client.stylize_clip(content=mixamo, style=bundled(*OLD),
                                     lower_body="legs")

    def test_the_server_names_the_hips_of_a_rig_the_client_cannot_guess(self):
        import numpy as np
        import gestyle
        content = self.content()
        vroid = gestyle.bvh.parse(vroid_text(), "vroid")
        # What the client's own guess takes: the root, which stands still.
        self.assertEqual(vroid.hips_joint, "joint_Root")
        ready = []
        streamed = list(self.client.stylize(
            vroid, style=bundled(*HAPPY), lookahead=2, on_ready=ready.append))
        original = list(self.client.stylize(
            content.poses(), style=bundled(*HAPPY), skeleton=content,
            lookahead=2))
        self.assertEqual(ready[0].hips_joint, "J_Bip_C_Hips")
        self.assertEqual(list(ready[0].added_joint_names), [])
        self.assertEqual(len(streamed), vroid.num_frames)
        got = np.stack([p.rotations for p in streamed])
        want = np.stack([p.rotations for p in original])
        np.testing.assert_allclose(same_hemisphere(got, want), want, atol=1e-4)
        np.testing.assert_allclose(
            np.stack([p.hips_translation for p in streamed]),
            np.stack([p.hips_translation for p in original]), atol=1e-3)
        # Written back with the hips the server named: the original's
        # stylized motion, the Hips translation on J_Bip_C_Hips.
        written = vroid.stylized(streamed, ready[0])
        self.assertEqual(written.joint_names, vroid.joint_names)
        self.assertLess(self.max_angle(written, content.with_poses(original)),
                        1e-4)
        hips = written.joint_index("J_Bip_C_Hips")
        np.testing.assert_allclose(
            written.pose(vroid.num_frames // 2, hips=hips)[1],
            original[vroid.num_frames // 2].hips_translation, atol=1e-3)

    def test_a_rig_without_legs_gets_the_estimated_legs_named_in_ready(self):
        import numpy as np
        import gestyle
        legs = ["mixamorig:LeftUpLeg", "mixamorig:LeftLeg",
                "mixamorig:LeftFoot", "mixamorig:LeftToeBase",
                "mixamorig:RightUpLeg", "mixamorig:RightLeg",
                "mixamorig:RightFoot", "mixamorig:RightToeBase"]
        legless = gestyle.bvh.parse(without_joints(
            mixamo_text(), {"mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"}),
            "legless")
        self.assertFalse(set(legs) & set(legless.joint_names))
        ready = []
        streamed = list(self.client.stylize(
            legless, style=bundled(*HAPPY), on_ready=ready.append))
        self.assertEqual(ready[0].hips_joint, "mixamorig:Hips")
        self.assertEqual(list(ready[0].added_joint_names), legs)
        self.assertEqual(list(ready[0].joint_names),
                         legless.joint_names + legs)
        self.assertEqual(len(streamed), legless.num_frames)
        self.assertEqual(streamed[0].rotations.shape,
                         (len(legless.joint_names) + 8, 4))
        written = legless.stylized(streamed, ready[0])
        self.assertEqual(set(written.joint_names),
                         set(legless.joint_names + legs))
        hips = written.joint_index("mixamorig:Hips")
        for name in ("mixamorig:LeftUpLeg", "mixamorig:RightUpLeg"):
            self.assertEqual(written.joints[written.joint_index(name)].parent,
                             hips)
        again = gestyle.bvh.parse(written.text(), "written")
        self.assertEqual(again.joint_names, written.joint_names)
        # The legs move: the model's estimate, not a rest pose.
        knee = written.joint_index("mixamorig:LeftLeg")
        angles = [quat_angle(written.pose(f)[0][knee], written.pose(0)[0][knee])
                  for f in range(written.num_frames)]
        self.assertGreater(max(angles), 1e-3)
        # StylizeClip adds the same legs; lower_body content adds none.
        clip = gestyle.bvh.parse(self.client.stylize_clip(
            content=legless, style=bundled(*HAPPY)), "clip")
        self.assertEqual(set(clip.joint_names), set(written.joint_names))
        ready = []
        own = list(self.client.stylize(
            legless, style=bundled(*HAPPY), lower_body="content",
            on_ready=ready.append))
        self.assertEqual(list(ready[0].added_joint_names), [])
        self.assertEqual(ready[0].output_skeleton_bvh, "")
        self.assertEqual(own[0].rotations.shape, (len(legless.joint_names), 4))
        self.assertEqual(legless.stylized(own, ready[0]).joint_names,
                         legless.joint_names)

    def test_a_flush_ends_an_utterance_without_ending_the_stream(self):
        import threading
        import gestyle
        content = self.content()
        poses = list(content.poses())
        first = 40
        arrived = threading.Event()
        waited = []

        def live():
            yield from poses[:first]
            yield gestyle.FLUSH
            # A live producer: the next utterance only once the first one
            # has come back whole.
            waited.append(arrived.wait(10))
            yield from poses[first:]
            yield gestyle.FLUSH

        out = []
        for pose in self.client.stylize(live(), style=bundled(*HAPPY),
                                        skeleton=content, lookahead=1):
            out.append(pose)
            if len(out) == first:
                arrived.set()
        self.assertEqual(waited, [True], "the first utterance was held back")
        self.assertEqual([p.index for p in out], list(range(len(poses))))
        # Each segment as a stream of its poses alone.
        for lo, hi in ((0, first), (first, len(poses))):
            alone = list(self.client.stylize(
                iter(poses[lo:hi]), style=bundled(*HAPPY), skeleton=content,
                lookahead=1))
            self.assertEqual(len(alone), hi - lo)
            worst = max(quat_angle(out[lo + k].rotations[j],
                                   alone[k].rotations[j])
                        for k in range(hi - lo)
                        for j in range(len(alone[k].rotations)))
            self.assertLess(worst, 1e-4, f"segment {lo}..{hi}")

    def test_the_rig_profiles_are_the_servers(self):
        profiles = self.client.rig_profiles()
        self.assertEqual(profiles[0], "bandai-namco-1")
        self.assertIn("mixamo", profiles)
        with self.assertRaisesRegex(ValueError, "^rig 'unreal' .*mixamo"):
            self.client.stylize_clip(content=mixamo_text(),
                                     style=bundled(*OLD), rig="unreal")
        # Made before connecting (no list), the name goes as it is and the
        # server refuses it with its own message.
        import grpc
        import gestyle
        import gestyle._proto.gestyle_pb2 as pb
        import gestyle._proto.gestyle_pb2_grpc as pb_grpc
        request = pb.StylizeClipRequest(
            content_bvh=mixamo_text().encode(),
            style_id=self.client.resolve_style("dataset-1_bye_happy_001"),
            rig=gestyle.rig_options("unreal"))
        with grpc.insecure_channel(self.server.address) as channel:
            with self.assertRaises(grpc.RpcError) as caught:
                pb_grpc.GestyleServiceStub(channel).StylizeClip(request,
                                                                timeout=30)
        self.assertEqual(caught.exception.code(),
                         grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("unreal", caught.exception.details())

    def test_bad_rig_arguments_are_value_errors(self):
        mixamo = mixamo_text()
        for kwargs, word in [({"units": "km"}, "units"), ({"up": "x"}, "up"),
                             ({"rig": "unreal"}, "rig")]:
            with self.subTest(**kwargs):
                with self.assertRaisesRegex(ValueError, "^" + word):
                    self.client.stylize_clip(content=mixamo,
                                             style=bundled(*OLD), **kwargs)
                with self.assertRaisesRegex(ValueError, "^" + word):
                    self.client.stylize(iter(()), style=bundled(*OLD),
                                        skeleton=mixamo, **kwargs)
        with self.assertRaisesRegex(ValueError, "^quaternion_order"):
            self.client.stylize(iter(()), style=bundled(*OLD),
                                quaternion_order="zyxw")

    def test_the_server_snaps_an_unsnapped_rate_itself(self):
        # An old client's rate, sent as is through the raw stubs.
        import gestyle._proto.gestyle_pb2 as pb
        import gestyle._proto.gestyle_pb2_grpc as pb_grpc
        import grpc
        with grpc.insecure_channel(self.server.address) as channel:
            stub = pb_grpc.GestyleServiceStub(channel)
            style_id = self.client.resolve_style("dataset-1_bye_happy_001")
            config = pb.StreamConfig(style_id=style_id, input_fps=1 / 0.0333333)
            responses = stub.Stylize(iter([pb.StylizeRequest(config=config)]),
                                     timeout=30)
            first = next(responses)
            responses.cancel()
        self.assertEqual(first.WhichOneof("kind"), "ready")
        self.assertEqual(first.ready.input_fps, 30.0)
        self.assertEqual(first.ready.latency_frames, 11)

    def test_the_readme_example_runs_as_given(self):
        with open(os.path.join(ARGS.source_dir, "README.md")) as f:
            readme = f.read()
        # The indented block that starts "import gestyle" in the Python
        # section.
        m = re.search(r"\n\n((?:    import gestyle\n)(?:    .*\n)+)", readme)
        self.assertIsNotNone(m, "no example starting 'import gestyle'")
        example = "\n".join(line[4:] for line in m.group(1).splitlines())
        self.assertIn('gestyle.Client("127.0.0.1:50051")', example)
        self.assertLessEqual(len(example.splitlines()), 5)
        # The one change: this test's server instead of the default port.
        code = example.replace("127.0.0.1:50051", self.server.address)
        scope = {}
        cwd = os.getcwd()
        os.chdir(ARGS.source_dir)  # the README's paths are the tree's
        try:
            exec(compile(code, "README.md example", "exec"), scope)
        finally:
            os.chdir(cwd)
        import gestyle
        content = self.content()
        result = gestyle.bvh.parse(scope["happy_bvh"])
        self.assertEqual(result.num_frames, content.num_frames)
        self.assertEqual(len(scope["poses"]), content.num_frames)
        scope["client"].close()


def main(argv) -> int:
    global ARGS
    ARGS = parse_args(argv)
    if not ARGS.in_venv and not ARGS.unit_only:
        return install_and_rerun(ARGS)
    if ARGS.unit_only:
        here = os.path.dirname(os.path.abspath(__file__))
        ARGS.source_dir = ARGS.source_dir or os.path.join(here, os.pardir,
                                                          os.pardir)
        classes = [SnapFpsTest, BvhTest, ResumeConstantsTest,
                   ResumeStartFrameTest]
    else:
        classes = [SnapFpsTest, BvhTest, ResumeConstantsTest,
                   ResumeStartFrameTest, InstalledPackageTest, LiveServerTest]
    loader = unittest.TestLoader()
    suite = unittest.TestSuite(loader.loadTestsFromTestCase(c) for c in classes)
    if ARGS.unittest_args:
        suite = unittest.TestSuite(
            t for s in suite for t in s
            if any(a in t.id() for a in ARGS.unittest_args))
    started = time.monotonic()
    result = unittest.TextTestRunner(verbosity=2).run(suite)
    print(f"{result.testsRun} tests in {time.monotonic() - started:.1f} s")
    if result.testsRun == 0:
        return 1
    return 0 if result.wasSuccessful() else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
