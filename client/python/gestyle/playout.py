"""A playout (jitter) buffer: stylized poses at a steady rate, on their
time codes, for a live avatar that shows one pose per frame period.

The server sends its output in bursts, not one pose per input period: a
token (8 model frames) becomes complete at once. Measured at lookahead 0
(arrival of output frame n after input frame n was sent, in input frames):

| model | input fps | latency_frames | bursts | arrival after its input |
|---|---|---|---|---|
| default | 30 | 11 (367 ms) | 4 frames every 4 (133 ms) | 8 .. 11 frames |
| default | 60 | 21 (350 ms) | 8 frames every 8 (133 ms) | 14 .. 21 frames |
| realtime | 30 | 2 (67 ms) | 3 frames, then 1 (per 4) | 0 .. 2 frames |
| realtime | 60 | 4 (67 ms) | 5 frames, then 1, 1, 1 (per 8) | 0 .. 4 frames |

Playout holds each pose until its due time and yields it then, so the
consumer gets one pose per frame period whatever the bursts. Due times
are absolute (an anchor plus the pose's time code, Pose.time_code, or
index / input_fps from a server without time codes), so sleeping late
once never makes every later pose late. There are two anchors:

- On the input (Client.stylize(..., playout=True), or Playout.stamp on the
  frames handed to stylize): pose n is due at
      t_in0 + (tc_n - tc_0) + latency_seconds + margin
  where t_in0 is when the first input frame was taken from the caller
  and latency_seconds = latency_frames / input_fps.
  The stated latency is a bound (output n leaves once input n +
  latency_frames has arrived), so this covers the bursts too: a pose shows
  latency_seconds + margin after its input, e.g. 77 ms with the real-time
  model. Right for a producer that hands frames over at their time codes
  (a live source) or faster.
- On the output (a wrapper over any iterator of poses, which knows only
  when poses arrive): pose n is due at
      a_0 + (tc_n - tc_0) + playout_delay(ready, margin)
  where a_0 is the first pose's arrival and
      playout_delay = min(latency_frames, B - 1) / input_fps + margin,
      B = ceil(8 * input_fps / model_fps)   (input frames per token)
  min(latency_frames, B - 1) frames is the most two poses' arrivals can
  differ beyond their time codes: no output leaves before its input
  arrived nor after input n + latency_frames, and a token's frames span
  at most B - 1 input frames. Default model: 100 ms at 30 fps, 117 ms at
  60; real-time model: 67 ms at both.

`margin` (default 10 ms) covers delivery jitter (network, the server's
queues, this process's scheduling); raise it on a loaded network.

A late pose (an underrun: it arrived more than a quarter of a frame
period after it was due) is never dropped, skipped or reordered: the
iterator waits for it, so the avatar holds the last pose it was given
(Playout yields nothing in between: it never invents or repeats a pose);
`underruns` counts these events, `late_seconds` sums how late they were,
and on_underrun(pose, late_seconds) is called. The schedule then starts
again from that pose as from a first pose, so the poses after it are
steady again: on its input when it is the first of an utterance (after a
gestyle.FLUSH and a pause, with stamped input: latency_seconds + margin
after its input again), else on its arrival (playout_delay after it). A
consumer that is itself late (it asks for a pose after the pose was due)
gets the due poses at once and the schedule stays.

Time is time.monotonic (never the wall clock, which may step);
`clock` and `sleep` replace it in tests.
"""

import math
import time
from typing import Callable, Dict, Iterable, Iterator, Optional

from .resume import _FRAMES_PER_TOKEN
from .stream import FLUSH, Pose

PLAYOUT_MARGIN = 0.010  # seconds beyond the delay the server states


def burst_frames(input_fps: float, model_fps: float) -> int:
    """Input frames one token's output spans: 8 model frames at the input
    rate, rounded up (4 at 30 fps, 8 at 60 with a 60 fps model)."""
    _check_rate(input_fps, "input_fps")
    _check_rate(model_fps, "model_fps")
    return max(1, math.ceil(_FRAMES_PER_TOKEN * input_fps / model_fps - 1e-9))


def playout_delay(ready, margin: float = PLAYOUT_MARGIN) -> float:
    """Seconds from the first pose's arrival to when it is shown, from the
    server's StreamReady (latency_frames, input_fps, model_fps):
    min(latency_frames, burst_frames - 1) / input_fps + margin."""
    _check_margin(margin)
    spread = min(int(ready.latency_frames),
                 burst_frames(ready.input_fps, ready.model_fps) - 1)
    return spread / ready.input_fps + margin


def _check_rate(value: float, name: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"playout: StreamReady.{name} {value!r} must be a "
                         f"finite rate > 0")


def _check_seconds(value, name: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and
            value >= 0):
        raise ValueError(f"playout: {name} {value!r} must be >= 0 seconds")


def _check_margin(margin) -> None:
    _check_seconds(margin, "margin")


class Playout:
    """An iterator of Pose that yields each pose of `poses` at its due time
    (see the module's doc). `ready` is the stream's StreamReady; when
    wrapping Client.stylize, pass `on_ready=playout.on_ready` to stylize
    instead (the ready message comes before the first pose):

        play = gestyle.Playout()
        for pose in play.play(client.stylize(frames, style,
                                             on_ready=play.on_ready)):
            avatar.show(pose)

    `delay` replaces the computed delay (seconds after the first pose's
    arrival); `on_ready` is also called with the ready message.
    Attributes: `underruns`, `late_seconds`, `delay` and `ready` (once
    the ready message is known)."""

    def __init__(self, poses: Optional[Iterable[Pose]] = None, ready=None, *,
                 margin: float = PLAYOUT_MARGIN, delay: Optional[float] = None,
                 on_ready: Optional[Callable] = None,
                 on_underrun: Optional[Callable[[Pose, float], None]] = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        _check_margin(margin)
        if delay is not None:
            _check_seconds(delay, "delay")
        self._poses = poses
        self._iterator: Optional[Iterator[Pose]] = None
        self._margin = margin
        self._delay_override = delay
        self._then_on_ready = on_ready
        self._on_underrun = on_underrun
        self._clock = clock
        self._sleep = sleep
        self._ready = None
        self.delay: Optional[float] = None
        # Input frame index -> when stamp took it, for the first frame of
        # the stream and of each segment after a FLUSH (written on the
        # thread that takes the frames; single dict stores).
        self._taken: Dict[int, float] = {}
        self.underruns = 0
        self.late_seconds = 0.0
        self._anchor: Optional[float] = None  # due time = anchor + time code
        self._last: Optional[Pose] = None
        self._last_time = 0.0
        if ready is not None:
            self.on_ready(ready)

    def on_ready(self, ready) -> None:
        """Takes the stream's StreamReady (Client.stylize's on_ready)."""
        _check_rate(ready.input_fps, "input_fps")
        self.delay = (self._delay_override if self._delay_override is not None
                      else playout_delay(ready, self._margin))
        self._ready = ready
        if self._then_on_ready is not None:
            self._then_on_ready(ready)

    @property
    def ready(self):
        """The stream's StreamReady, once known (None before)."""
        return self._ready

    def play(self, poses: Iterable[Pose]) -> "Playout":
        """Sets the poses to play (when not given to the constructor)."""
        if self._iterator is not None:
            raise RuntimeError("playout: already playing")
        self._poses = poses
        return self

    def stamp(self, frames: Iterable) -> Iterator:
        """Passes `frames` through, noting when the first one, and the first
        after each gestyle.FLUSH, is taken (Client.stylize takes them on a
        thread of its own): the schedule then anchors on the input,
        latency_seconds + margin after it, at the stream's start and again
        at each utterance that starts late."""
        index = 0
        segment_start = True
        for frame in frames:
            if frame is FLUSH:
                segment_start = True
            else:
                if segment_start:
                    self._taken[index] = self._clock()
                    segment_start = False
                index += 1
            yield frame

    def __iter__(self) -> "Playout":
        return self

    def __next__(self) -> Pose:
        if self._iterator is None:
            if self._poses is None:
                raise RuntimeError("playout: no poses to play (Playout(poses) "
                                   "or Playout.play(poses))")
            self._iterator = iter(self._poses)
        asked = self._clock()
        pose = next(self._iterator)  # StopIteration: the stream ended
        arrived = self._clock()
        if self._ready is None:
            raise RuntimeError(
                f"playout: pose {pose.index} arrived before the stream's "
                f"StreamReady: pass ready=, or on_ready=playout.on_ready to "
                f"Client.stylize")
        t = pose.time_code
        if not math.isfinite(t):  # a server that predates time codes
            t = pose.index / self._ready.input_fps
        if self._last is not None and not t > self._last_time:
            raise ValueError(
                f"playout: pose {pose.index} (time code {t:.6f} s) does not "
                f"come after pose {self._last.index} ({self._last_time:.6f} s): "
                f"poses must be in time order")
        if self._anchor is None:
            self._anchor = self._anchor_at(pose.index, t, arrived)
        due = self._anchor + t
        if arrived - max(asked, due) > self._tolerance():
            # The source kept the pose past its time: start again from it.
            late = arrived - due
            self.underruns += 1
            self.late_seconds += late
            self._anchor = self._anchor_at(pose.index, t, arrived)
            due = self._anchor + t
            if self._on_underrun is not None:
                self._on_underrun(pose, late)
        self._last = pose
        self._last_time = t
        wait = due - self._clock()
        if wait > 0:
            self._sleep(wait)
        return pose

    def _anchor_at(self, index: int, t: float, arrived: float) -> float:
        """The anchor that makes `index` (time code t, arrived at `arrived`)
        the schedule's first pose: on its input when stamp saw it start a
        segment and it came in time for that, else on its arrival."""
        taken = self._taken.get(index)
        if taken is not None:
            latency = self._ready.latency_frames / self._ready.input_fps
            anchor = taken + latency + self._margin - t
            if anchor + t + self._tolerance() >= arrived:
                return anchor
        return arrived + self.delay - t

    def _tolerance(self) -> float:
        """How late a pose may come and still count as on time: a quarter
        of a frame period, too little to see."""
        return 0.25 / self._ready.input_fps

    def close(self) -> None:
        """Stops the poses' source (ends a Client.stylize stream)."""
        close = getattr(self._iterator, "close", None)
        if close is not None:
            close()

