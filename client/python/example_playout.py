#!/usr/bin/env python3
"""Streams a BVH clip live (one pose per frame period, at --fps) through a
gestyle server twice: once to see when the output arrives, once to show
it the way a live avatar would, through gestyle.Playout; and reports:

    example_playout.py --server 127.0.0.1:50051 --in content.bvh \\
        --style dataset-1_bye_happy_001 [--model realtime] [--fps 60] \\
        [--lookahead F] [--margin S] [--anchor input|output]

It prints the server's bursts (output poses that arrived together), when
each output pose arrived after its input was sent (in input frames), the
playout delay, the spacing of the poses shown (min and max; the frame
period is 1 / fps), how long after its input each pose was shown, and the
underruns. --anchor input (Client.stylize(..., playout=True)) shows pose n
latency_seconds + margin after input n; --anchor output (gestyle.Playout
around the stream) playout_delay after the first pose's arrival.
"""

import argparse
import sys
import time

import gestyle


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default=gestyle.DEFAULT_SERVER)
    parser.add_argument("--in", dest="content", required=True, help="content BVH")
    parser.add_argument("--style", required=True,
                        help="a style clip (BVH) or a registered style's id or name")
    parser.add_argument("--model", default="", help="'' (default) or realtime")
    parser.add_argument("--fps", type=float, default=None,
                        help="input rate (default: the clip's)")
    parser.add_argument("--lookahead", type=int, default=0)
    parser.add_argument("--margin", type=float, default=gestyle.PLAYOUT_MARGIN,
                        help="playout margin, seconds (default %(default)s)")
    parser.add_argument("--anchor", choices=("input", "output"), default="input")
    args = parser.parse_args()

    clip = gestyle.bvh.read(args.content)
    fps = gestyle.snap_fps(args.fps or clip.fps)
    poses = list(clip.poses())

    def live(sent):
        start = time.monotonic()
        for n, pose in enumerate(poses):
            wait = start + n / fps - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            sent.append(time.monotonic())
            yield pose

    with gestyle.Client(args.server) as client:
        options = dict(style=args.style, skeleton=clip, fps=fps,
                       model=args.model, lookahead=args.lookahead)
        # As it arrives (the playout reads its source only when a pose is
        # due, so it cannot tell when buffered poses came).
        first_sent = []
        arrived = [time.monotonic()
                   for _ in client.stylize(live(first_sent), **options)]
        sent = []
        player = gestyle.Playout(margin=args.margin)
        frames = live(sent)
        if args.anchor == "input":
            frames = player.stamp(frames)
        player.play(client.stylize(frames, on_ready=player.on_ready, **options))
        shown = [(pose.index, time.monotonic()) for pose in player]
    ready = player.ready
    if [i for i, _ in shown] != list(range(len(poses))):
        print("example_playout: poses missing or out of order", file=sys.stderr)
        return 1
    bursts = [1]
    for a, b in zip(arrived, arrived[1:]):
        if b - a < 0.003:
            bursts[-1] += 1
        else:
            bursts.append(1)
    # The tail (after the last input) comes at once; leave it out.
    body = len(poses) - ready.latency_frames - 1
    after = [(arrived[n] - first_sent[n]) * fps for n in range(body)]
    gaps = [(b - a) * 1e3 for (_, a), (_, b) in zip(shown, shown[1:])]
    latency = [(t - sent[n]) * 1e3 for n, t in shown]
    print(f"model {ready.model_id} at {ready.input_fps:g} fps: latency "
          f"{ready.latency_frames} frames ({ready.latency_seconds * 1e3:.0f} ms)")
    print(f"bursts (poses arriving together): {bursts[:16]}"
          f"{' ...' if len(bursts) > 16 else ''}")
    print(f"output n arrived {min(after):.2f} .. {max(after):.2f} input "
          f"frames after input n")
    print(f"playout ({args.anchor} anchor): delay {player.delay * 1e3:.1f} ms, "
          f"shown every {min(gaps):.2f} .. {max(gaps):.2f} ms (period "
          f"{1e3 / fps:.2f}), {min(latency):.1f} .. {max(latency):.1f} ms "
          f"after its input; {player.underruns} underruns "
          f"({player.late_seconds * 1e3:.1f} ms late in all)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
