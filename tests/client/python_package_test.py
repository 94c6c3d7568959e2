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


class ServerProcess:
    """gestyle-server on a free port, stopped by stop()."""

    def __init__(self, binary, extra=()):
        self.log = tempfile.TemporaryFile(mode="w+")
        self.process = subprocess.Popen(
            [binary, "--listen=127.0.0.1:0", "--metrics-listen=127.0.0.1:0",
             *extra], stdout=subprocess.PIPE, stderr=self.log, text=True)
        found = {}

        def read_port():
            for line in self.process.stdout:
                m = re.match(r"gestyle-server listening on port (\d+)", line)
                if m:
                    found["port"] = int(m.group(1))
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
        classes = [SnapFpsTest, BvhTest]
    else:
        classes = [SnapFpsTest, BvhTest, InstalledPackageTest, LiveServerTest]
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
