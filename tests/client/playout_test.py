#!/usr/bin/env python3
"""Tests of gestyle.Playout, the Python client's playout (jitter) buffer.

    playout_test.py [--server-bin BIN] [unittest names...]

On a fake clock, with synthetic pose sources that arrive in the server's
burst patterns (measured, see gestyle/playout.py): the delay formula, one
pose per frame period, the input and output anchors, late poses, a late
consumer, the end of a stream and bad input. With --server-bin, also a
live gestyle-server (--random-init, so that both models are served): every
pose of a stream comes through the playout once and in order, the same
poses as without it. Runs on whatever `gestyle` PYTHONPATH finds (the
CMake-built one in ctest).
"""

import argparse
import inspect
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import unittest

import numpy as np

import gestyle
from gestyle._proto import gestyle_pb2 as pb

ARGS = None
MARGIN = gestyle.PLAYOUT_MARGIN


class FakeClock:
    """Monotonic time that moves only when told: sleep() and the sources
    below (a blocking read returns at the pose's arrival) advance it."""

    def __init__(self, now: float = 100.0):
        self.now = now
        self.sleeps = []

    def monotonic(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds >= 0, seconds
        self.sleeps.append(seconds)
        self.now += seconds

    def until(self, t: float) -> None:
        self.now = max(self.now, t)


def ready(latency_frames: int, input_fps: float, model_fps: float = 60.0):
    return pb.StreamReady(latency_frames=latency_frames, input_fps=input_fps,
                          model_fps=model_fps)


def pose(index: int, fps: float, time_code=None) -> gestyle.Pose:
    return gestyle.Pose(index, np.zeros((1, 4), np.float32),
                        np.zeros(3, np.float32),
                        index / fps if time_code is None else time_code)


def arriving(clock: FakeClock, arrivals, fps: float, log=None):
    """Poses 0, 1, ... each returned when the clock reaches its arrival
    (arrivals[n], absolute), as a blocking network read would."""
    for n, t in enumerate(arrivals):
        clock.until(t)
        if log is not None:
            log.append((n, clock.now))
        yield pose(n, fps)


# Output frame n's arrival after input frame n was sent (at start + n /
# fps), in input frames, as measured against gestyle-server at lookahead 0.
def default_model_arrival(n: int, latency: int, burst: int) -> int:
    # Tokens complete at once, the token's last frame needing all of the
    # latency: 8 .. 11 frames at 30 fps, 14 .. 21 at 60.
    return -(-n // burst) * burst + latency - burst + 1 - n


def realtime_model_arrival(n: int, latency: int, burst: int) -> int:
    # The first frames of a token leave when input token start + latency
    # arrives, the others as their own input arrives.
    return max(0, burst * (n // burst) + latency - n)


PATTERNS = [
    # name, arrival(n, latency, burst) in frames, latency_frames, input fps
    ("default model at 30 fps", default_model_arrival, 11, 30.0),
    ("default model at 60 fps", default_model_arrival, 21, 60.0),
    ("real-time model at 30 fps", realtime_model_arrival, 2, 30.0),
    ("real-time model at 60 fps", realtime_model_arrival, 4, 60.0),
]


def pattern_arrivals(arrival, latency, fps, frames, start=0.0, jitter=0.0,
                     seed=1):
    rng = random.Random(seed)
    burst = gestyle.burst_frames(fps, 60.0)
    times = [start + (n + arrival(n, latency, burst)) / fps +
             rng.uniform(0, jitter) for n in range(frames)]
    # A stream delivers in order: a pose never arrives before the last one.
    for n in range(1, frames):
        times[n] = max(times[n], times[n - 1])
    return times


def play(clock, source, ready_message, **options):
    player = gestyle.Playout(source, ready_message, clock=clock.monotonic,
                             sleep=clock.sleep, **options)
    shown = [(p.index, clock.now) for p in player]
    return player, shown


class DelayTest(unittest.TestCase):
    def test_the_delay_is_the_spread_of_arrivals_plus_the_margin(self):
        cases = [
            # latency_frames, input fps, model fps, expected spread (frames)
            (11, 30.0, 60.0, 3),   # default model: the burst, 4 frames
            (21, 60.0, 60.0, 7),   # default model at 60 fps: 8 frames
            (15, 30.0, 60.0, 3),   # default model, lookahead 1
            (2, 30.0, 60.0, 2),    # real-time model: its latency
            (4, 60.0, 60.0, 4),
            (9, 25.0, 60.0, 3),    # 3.3 input frames a token: up to 4
            (0, 30.0, 60.0, 0),
        ]
        for latency, fps, model_fps, spread in cases:
            with self.subTest(latency=latency, fps=fps):
                r = ready(latency, fps, model_fps)
                self.assertAlmostEqual(gestyle.playout_delay(r),
                                       spread / fps + MARGIN, places=12)
                self.assertAlmostEqual(gestyle.playout_delay(r, margin=0.05),
                                       spread / fps + 0.05, places=12)
                player = gestyle.Playout(ready=r)
                self.assertAlmostEqual(player.delay, spread / fps + MARGIN,
                                       places=12)
        self.assertEqual(gestyle.burst_frames(30.0, 60.0), 4)
        self.assertEqual(gestyle.burst_frames(60.0, 60.0), 8)
        self.assertEqual(gestyle.burst_frames(25.0, 60.0), 4)
        self.assertEqual(gestyle.Playout(ready=ready(11, 30.0),
                                         delay=0.25).delay, 0.25)

    def test_bad_rates_and_settings_are_refused_by_name(self):
        for r, field in [(ready(11, 0.0), "input_fps"),
                         (ready(11, 30.0, 0.0), "model_fps"),
                         (ready(11, float("nan")), "input_fps")]:
            with self.subTest(field=field):
                with self.assertRaisesRegex(ValueError, field):
                    gestyle.Playout(ready=r)
        with self.assertRaisesRegex(ValueError, "margin"):
            gestyle.Playout(margin=-0.01)
        with self.assertRaisesRegex(ValueError, "margin"):
            gestyle.Playout(margin="10 ms")
        with self.assertRaisesRegex(ValueError, "delay"):
            gestyle.Playout(delay=float("inf"))

    def test_its_clock_is_the_monotonic_one(self):
        parameters = inspect.signature(gestyle.Playout).parameters
        self.assertIs(parameters["clock"].default, time.monotonic)
        self.assertIs(parameters["sleep"].default, time.sleep)


class SteadyTest(unittest.TestCase):
    def test_bursts_come_out_one_pose_per_frame_period(self):
        for name, arrival, latency, fps in PATTERNS:
            with self.subTest(pattern=name):
                clock = FakeClock()
                r = ready(latency, fps)
                # Delivery jitter within the margin.
                times = pattern_arrivals(arrival, latency, fps, 200,
                                         start=clock.now, jitter=MARGIN * 0.9)
                player, shown = play(clock, arriving(clock, times, fps), r)
                self.assertEqual([i for i, _ in shown], list(range(200)))
                self.assertEqual(player.underruns, 0)
                # The first pose playout_delay after it arrived, every
                # other on its time code after it.
                first = times[0] + gestyle.playout_delay(r)
                for i, t in shown:
                    self.assertAlmostEqual(t, first + i / fps, places=9,
                                           msg=f"pose {i}")
                    self.assertGreaterEqual(t, times[i])

    def test_without_the_margin_the_jitter_makes_underruns(self):
        # The delay covers the bursts, not jitter: with margin 0, a burst
        # pattern plus jitter has late poses (the test of the one above).
        name, arrival, latency, fps = PATTERNS[0]
        clock = FakeClock()
        times = pattern_arrivals(arrival, latency, fps, 200, start=clock.now,
                                 jitter=0.02)
        player, shown = play(clock, arriving(clock, times, fps),
                             ready(latency, fps), margin=0.0)
        self.assertGreater(player.underruns, 0)
        self.assertEqual([i for i, _ in shown], list(range(200)))

    def test_stamped_input_anchors_on_the_stated_latency(self):
        # A live producer: input frame n taken at t0 + n / fps. Output
        # frame n is shown latency_seconds + margin after its input.
        for name, arrival, latency, fps in PATTERNS:
            with self.subTest(pattern=name):
                clock = FakeClock()
                r = ready(latency, fps)
                player = gestyle.Playout(ready=r, clock=clock.monotonic,
                                         sleep=clock.sleep)
                t0 = clock.now
                inputs = player.stamp(iter(range(3)))
                self.assertEqual(next(inputs), 0)  # taken at t0
                clock.now = t0 + 0.5 / fps
                self.assertEqual(list(inputs), [1, 2])
                times = pattern_arrivals(arrival, latency, fps, 100, start=t0,
                                         jitter=MARGIN * 0.9)
                clock.now = t0
                player.play(arriving(clock, times, fps))
                shown = [(p.index, clock.now) for p in player]
                self.assertEqual([i for i, _ in shown], list(range(100)))
                self.assertEqual(player.underruns, 0)
                for i, t in shown:
                    self.assertAlmostEqual(
                        t, t0 + (i + latency) / fps + MARGIN, places=9,
                        msg=f"pose {i}")

    def test_a_first_pose_later_than_the_stated_latency_anchors_on_itself(self):
        clock = FakeClock()
        r = ready(2, 30.0)
        player = gestyle.Playout(ready=r, clock=clock.monotonic,
                                 sleep=clock.sleep)
        t0 = clock.now
        list(player.stamp([0]))
        # The server took a second to start (a bank built on first use).
        times = [t0 + 1.0 + n / 30.0 for n in range(10)]
        player.play(arriving(clock, times, 30.0))
        shown = [(p.index, clock.now) for p in player]
        self.assertEqual(player.underruns, 0)
        self.assertAlmostEqual(shown[0][1], times[0] + player.delay, places=9)
        self.assertAlmostEqual(shown[9][1], times[0] + player.delay + 9 / 30.0,
                               places=9)

    def test_a_first_pose_a_little_late_for_the_input_anchor_keeps_it(self):
        fps, latency = 30.0, 2
        clock = FakeClock()
        player = gestyle.Playout(ready=ready(latency, fps),
                                 clock=clock.monotonic, sleep=clock.sleep)
        t0 = clock.now
        list(player.stamp([0]))
        anchor = t0 + latency / fps + MARGIN
        times = [anchor + 0.2 / fps] + [t0 + (n + latency) / fps
                                        for n in range(1, 10)]
        player.play(arriving(clock, times, fps))
        shown = [(p.index, clock.now) for p in player]
        self.assertEqual(player.underruns, 0)
        self.assertAlmostEqual(shown[0][1], times[0], places=9)
        for i, t in shown[1:]:
            self.assertAlmostEqual(t, anchor + i / fps, places=9)

    def test_nan_time_codes_play_on_the_index(self):
        clock = FakeClock()
        source = (pose(n, 30.0, float("nan")) for n in range(5))
        player, shown = play(clock, source, ready(11, 30.0))
        start = shown[0][1]
        for i, t in shown:
            self.assertAlmostEqual(t, start + i / 30.0, places=9)


class LateTest(unittest.TestCase):
    def test_a_late_pose_is_waited_for_counted_and_restarts_the_schedule(self):
        fps = 30.0
        clock = FakeClock()
        r = ready(11, fps)
        times = [clock.now + n / fps for n in range(40)]
        for n in range(20, 40):
            times[n] += 0.5  # a half-second stall before pose 20
        reported = []
        player, shown = play(clock, arriving(clock, times, fps), r,
                             on_underrun=lambda p, late: reported.append(
                                 (p.index, late)))
        self.assertEqual([i for i, _ in shown], list(range(40)))
        self.assertEqual(player.underruns, 1)
        delay = player.delay
        old_due = times[0] + delay + 20 / fps
        self.assertEqual(len(reported), 1)
        self.assertEqual(reported[0][0], 20)
        self.assertAlmostEqual(reported[0][1], times[20] - old_due, places=9)
        self.assertAlmostEqual(player.late_seconds, times[20] - old_due,
                               places=9)
        # Pose 20 as a first pose, the rest steady after it.
        for i, t in shown[20:]:
            self.assertAlmostEqual(t, times[20] + delay + (i - 20) / fps,
                                   places=9, msg=f"pose {i}")
        # No pose before it was shown early or twice.
        self.assertAlmostEqual(shown[19][1], times[0] + delay + 19 / fps,
                               places=9)

    def test_a_pose_late_by_less_than_a_quarter_period_is_not_an_underrun(self):
        fps = 60.0
        clock = FakeClock()
        r = ready(4, fps)
        delay = gestyle.playout_delay(r)
        times = [clock.now + n / fps for n in range(20)]
        times[10] = times[0] + delay + 10 / fps + 0.2 / fps
        times[11:] = [max(t, times[10]) for t in times[11:]]
        player, shown = play(clock, arriving(clock, times, fps), r)
        self.assertEqual(player.underruns, 0)
        self.assertAlmostEqual(shown[10][1], times[10], places=9)
        self.assertAlmostEqual(shown[11][1], times[0] + delay + 11 / fps,
                               places=9)

    def test_an_utterance_after_a_pause_starts_at_the_stated_latency(self):
        # Stamped input: frames 0..29, FLUSH, two seconds of silence, frames
        # 30..59. The output of the first utterance ends at the flush.
        fps, latency = 30.0, 11
        clock = FakeClock()
        r = ready(latency, fps)
        player = gestyle.Playout(ready=r, clock=clock.monotonic,
                                 sleep=clock.sleep)
        t0 = clock.now
        taken = {}
        frames = list(range(30)) + [gestyle.FLUSH] + list(range(30, 60))
        resume = t0 + 30 / fps + 2.0
        stamped = player.stamp(frames)
        for frame in stamped:
            if frame is gestyle.FLUSH:
                continue
            clock.now = (t0 + frame / fps if frame < 30
                         else resume + (frame - 30) / fps)
            taken[frame] = clock.now
        burst = gestyle.burst_frames(fps, 60.0)
        times = []
        for n in range(60):
            if n < 30:
                # The tail of the first utterance leaves at the flush.
                t = min(t0 + (n + default_model_arrival(n, latency, burst)) / fps,
                        t0 + 30 / fps)
            else:
                k = n - 30
                t = resume + (k + default_model_arrival(k, latency, burst)) / fps
            times.append(max([t] + times[-1:]))
        clock.now = t0
        player.play(arriving(clock, times, fps))
        shown = [(p.index, clock.now) for p in player]
        self.assertEqual([i for i, _ in shown], list(range(60)))
        self.assertEqual(player.underruns, 1)  # pose 30, after the silence
        for i, t in shown:
            self.assertAlmostEqual(t, taken[i] + latency / fps + MARGIN,
                                   places=9, msg=f"pose {i}")

    def test_a_late_consumer_gets_the_due_poses_at_once_and_the_schedule_stays(self):
        fps = 30.0
        clock = FakeClock()
        r = ready(11, fps)
        times = [clock.now + n / fps for n in range(30)]
        player = gestyle.Playout(arriving(clock, times, fps), r,
                                 clock=clock.monotonic, sleep=clock.sleep)
        shown = []
        for p in player:
            shown.append((p.index, clock.now))
            if p.index == 10:
                clock.now += 5 / fps  # rendering took five periods
        first = times[0] + player.delay
        self.assertEqual(player.underruns, 0)
        for i, t in shown:
            due = first + i / fps
            if 11 <= i <= 15:
                self.assertAlmostEqual(t, first + 15 / fps, places=9)
            else:
                self.assertAlmostEqual(t, due, places=9, msg=f"pose {i}")


class EndTest(unittest.TestCase):
    def test_the_tail_plays_out_steadily_then_the_stream_ends(self):
        # At half-close the server sends its held frames at once.
        fps, latency = 30.0, 11
        clock = FakeClock()
        r = ready(latency, fps)
        times = pattern_arrivals(default_model_arrival, latency, fps, 60,
                                 start=clock.now)
        for n in range(60 - latency, 60):
            times[n] = times[60 - latency - 1]
        player, shown = play(clock, arriving(clock, times, fps), r)
        self.assertEqual([i for i, _ in shown], list(range(60)))
        self.assertEqual(player.underruns, 0)
        first = times[0] + player.delay
        for i, t in shown:
            self.assertAlmostEqual(t, first + i / fps, places=9)
        with self.assertRaises(StopIteration):
            next(player)

    def test_a_source_error_comes_after_the_poses_before_it(self):
        clock = FakeClock()

        def failing():
            for n in range(5):
                yield pose(n, 30.0)
            raise gestyle.GestyleError("Stylize", "UNAVAILABLE", "gone")
        player = gestyle.Playout(failing(), ready(11, 30.0),
                                 clock=clock.monotonic, sleep=clock.sleep)
        got = []
        with self.assertRaises(gestyle.GestyleError):
            for p in player:
                got.append(p.index)
        self.assertEqual(got, [0, 1, 2, 3, 4])

    def test_close_stops_the_source(self):
        clock = FakeClock()
        closed = []

        def source():
            try:
                for n in range(100):
                    yield pose(n, 30.0)
            finally:
                closed.append(True)
        player = gestyle.Playout(source(), ready(11, 30.0),
                                 clock=clock.monotonic, sleep=clock.sleep)
        next(player)
        player.close()
        self.assertEqual(closed, [True])


class BadInputTest(unittest.TestCase):
    def test_poses_out_of_time_order_are_refused_naming_them(self):
        clock = FakeClock()
        source = [pose(0, 30.0), pose(2, 30.0), pose(1, 30.0)]
        player = gestyle.Playout(source, ready(11, 30.0),
                                 clock=clock.monotonic, sleep=clock.sleep)
        self.assertEqual(next(player).index, 0)
        self.assertEqual(next(player).index, 2)
        with self.assertRaisesRegex(ValueError, r"pose 1 .* pose 2"):
            next(player)

    def test_a_pose_before_the_ready_message_is_an_error_saying_what_to_pass(self):
        player = gestyle.Playout([pose(0, 30.0)])
        with self.assertRaisesRegex(RuntimeError, "on_ready"):
            next(player)
        with self.assertRaisesRegex(RuntimeError, "no poses"):
            next(gestyle.Playout(ready=ready(11, 30.0)))


class ServerProcess:
    """gestyle-server on a free port, stopped by stop()."""

    def __init__(self, binary, extra=()):
        self.log = tempfile.TemporaryFile(mode="w+")
        self.process = subprocess.Popen(
            [binary, "--listen=127.0.0.1:0", "--metrics-listen=127.0.0.1:0",
             *extra], stdout=subprocess.PIPE, stderr=self.log, text=True)
        found = {}
        listening = threading.Event()

        def read_port():
            # The text line, or the JSON log line of the listening event;
            # then the rest, so that the server never blocks on its stdout.
            for line in self.process.stdout:
                m = re.match(r"gestyle-server listening on port (\d+)", line)
                if m is None and '"event":"listening"' in line:
                    m = re.search(r'"port":(\d+)', line)
                if m and not listening.is_set():
                    found["port"] = int(m.group(1))
                    listening.set()
            listening.set()
        threading.Thread(target=read_port, daemon=True).start()
        listening.wait(60)
        if "port" not in found:
            self.stop()
            self.log.seek(0)
            raise RuntimeError("gestyle-server did not report its port; "
                               f"stderr:\n{self.log.read()}")
        self.address = f"127.0.0.1:{found['port']}"

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


class LiveServerTest(unittest.TestCase):
    """Both models (a random-init server serves a causal real-time one)."""

    @classmethod
    def setUpClass(cls):
        cls.server = ServerProcess(ARGS.server_bin, ["--random-init", "1"])
        cls.client = gestyle.Client(cls.server.address, timeout=30)
        source = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                              os.pardir, os.pardir)
        cls.bundled = os.path.join(source, "data", "bandai-namco-1")
        cls.clip = gestyle.bvh.read(os.path.join(
            cls.bundled, "content", "dataset-1_bye_normal_001.bvh"))
        cls.style = "dataset-1_bye_happy_001"

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.server.stop()

    def assert_same_poses(self, played, direct):
        self.assertEqual([p.index for p in played],
                         list(range(self.clip.num_frames)))
        self.assertEqual([p.index for p in direct], [p.index for p in played])
        for a, b in zip(played, direct):
            np.testing.assert_array_equal(a.rotations, b.rotations)
            np.testing.assert_array_equal(a.hips_translation,
                                          b.hips_translation)
            self.assertEqual(a.time_code, b.time_code)

    def test_playout_yields_every_pose_once_and_in_order(self):
        for model in ("default", "realtime"):
            with self.subTest(model=model):
                direct = list(self.client.stylize(self.clip, style=self.style,
                                                  model=model))
                readies = []
                player = self.client.stylize(self.clip, style=self.style,
                                             model=model, playout=True,
                                             on_ready=readies.append)
                self.assertIsInstance(player, gestyle.Playout)
                played = list(player)
                self.assert_same_poses(played, direct)
                self.assertEqual(len(readies), 1)  # the caller's on_ready too
                self.assertAlmostEqual(player.delay,
                                       gestyle.playout_delay(readies[0]))
                self.assertGreaterEqual(player.underruns, 0)

    def test_example_playout_runs_and_reports(self):
        example = os.path.join(os.path.dirname(gestyle.__file__), os.pardir,
                               "example_playout.py")
        result = subprocess.run(
            [sys.executable, example, "--server", self.server.address,
             "--in", os.path.join(self.bundled, "content",
                                  "dataset-1_bye_normal_001.bvh"),
             "--style", self.style, "--model", "realtime"],
            capture_output=True, text=True, timeout=60)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("latency 2 frames", result.stdout)
        self.assertIn("playout (input anchor): delay 76.7 ms", result.stdout)
        self.assertRegex(result.stdout, r"\d+ underruns")

    def test_the_wrapper_over_a_stream_with_a_flush(self):
        poses = list(self.clip.poses())
        frames = poses[:40] + [gestyle.FLUSH] + poses[40:]
        direct = list(self.client.stylize(frames, style=self.style,
                                          skeleton=self.clip,
                                          model="realtime"))
        player = gestyle.Playout()
        player.play(self.client.stylize(frames, style=self.style,
                                        skeleton=self.clip, model="realtime",
                                        on_ready=player.on_ready))
        self.assert_same_poses(list(player), direct)


def main(argv) -> int:
    global ARGS
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server-bin", help="gestyle-server for the live tests")
    parser.add_argument("unittest_args", nargs="*")
    ARGS = parser.parse_args(argv)
    classes = [DelayTest, SteadyTest, LateTest, EndTest, BadInputTest]
    if ARGS.server_bin:
        classes.append(LiveServerTest)
    loader = unittest.TestLoader()
    suite = unittest.TestSuite(loader.loadTestsFromTestCase(c) for c in classes)
    if ARGS.unittest_args:
        suite = unittest.TestSuite(
            t for s in suite for t in s
            if any(a in t.id() for a in ARGS.unittest_args))
    result = unittest.TextTestRunner(verbosity=2).run(suite)
    if result.testsRun == 0:
        return 1
    return 0 if result.wasSuccessful() else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
