#!/usr/bin/env python3
"""Streams a BVH clip through a gestyle server frame by frame, the way a
speech-driven gesture generator would feed it live, and writes the
stylized clip.

    example_stream.py --server 127.0.0.1:50051 --in content.bvh \\
        --style happy.bvh [--style more.bvh ...] [--style-dir DIR] \\
        [--compose ID] [--strength S] -o out.bvh [--realtime] [--lookahead F] \\
        [--tls-ca ca.pem [--tls-cert c.pem --tls-key c.key]] \\
        [--auth-token-file token] [--rig auto|NAME|FILE.json] \\
        [--units auto|cm|m] [--up auto|y|z]

--server takes several addresses (a:1,b:2) or a target such as
dns:///gestyle:50051; a stream that breaks resumes on another replica.

The style options mirror gestyle-client's: --style takes a BVH file or a
registered style id and may be repeated; every clip given (--style FILE,
--style-bvh, --style-dir) and every --compose ID make one style library,
registered in one call. One --style ID alone is used as it is.

The producer is a generator handing over one pose at a time (paced at the
clip's rate with --realtime); stylized poses are consumed as they arrive.
The output keeps the content's skeleton and every channel but the joint
rotations and the hips position, which come from the server. The content
may be on any humanoid rig the server knows (--rig, --units and --up as
gestyle-client takes them; detected by default).
"""

import argparse
import os
import sys
import threading
import time

import gestyle


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--server", default=gestyle.DEFAULT_SERVER)
    parser.add_argument("--in", dest="content", required=True, help="content BVH")
    parser.add_argument("--style", action="append", default=[],
                        help="a style clip (BVH) or a registered style id; "
                        "repeat to build a style library")
    parser.add_argument("--style-bvh", action="append", default=[],
                        help="a style clip (BVH), registered first")
    parser.add_argument("--style-dir", action="append", default=[],
                        help="add every .bvh in this directory to the library")
    parser.add_argument("--compose", action="append", default=[],
                        help="a registered style whose clips join the library")
    parser.add_argument("--name", default="", help="label of the library")
    parser.add_argument("--strength", type=float, default=None,
                        help="style strength 0..1 (default: the server's)")
    parser.add_argument("-o", "--out", required=True, help="output BVH")
    parser.add_argument("--lookahead", type=int, default=0,
                        help="lookahead tokens 0..20 (default 0)")
    parser.add_argument("--method", default="soft", choices=sorted(gestyle.METHODS))
    parser.add_argument("--realtime", action="store_true",
                        help="hand frames over at the clip's rate")
    parser.add_argument("--resume-window", type=int, default=gestyle.DEFAULT_RESUME_WINDOW,
                        help="input frames kept for a resume (default %(default)s)")
    parser.add_argument("--tls-ca", help="use TLS, verifying the server with these roots")
    parser.add_argument("--tls-cert", help="client certificate (mTLS)")
    parser.add_argument("--tls-key", help="client private key (mTLS)")
    parser.add_argument("--tls-server-name", help="name to check in the certificate")
    parser.add_argument("--rig", default="auto",
                        help="the content's rig profile: auto, one the server "
                        "has built in (gestyle-client model-info lists them) "
                        "or a custom profile's JSON file")
    parser.add_argument("--units", default="auto", help="auto, cm or m")
    parser.add_argument("--up", default="auto", help="auto, y or z")
    parser.add_argument("--model", default="",
                        help="which served model: default, realtime or an id")
    token = parser.add_mutually_exclusive_group()
    token.add_argument("--auth-token", help="bearer token")
    token.add_argument("--auth-token-file", help="file holding the bearer token")
    args = parser.parse_args()
    if args.strength is not None:
        try:
            gestyle.check_strength(args.strength)
        except ValueError as e:
            parser.error(f"--strength: {e}")
    try:
        # A profile's name is the server's to check (it goes as it is).
        gestyle.rig_options(args.rig, args.units, args.up)
    except ValueError as e:
        parser.error(f"--{e}")
    files = list(args.style_bvh)
    ids = []
    for value in args.style:
        is_file = (value.lower().endswith(".bvh") or "/" in value or
                   os.path.isfile(value))
        (files if is_file else ids).append(value)
    for directory in args.style_dir:
        try:
            files.extend(gestyle.style_dir_clips(directory))
        except ValueError as e:
            parser.error(f"--style-dir: {e}")
    if not files and not ids and not args.compose:
        parser.error("give a style: --style FILE|ID, --style-bvh FILE, "
                     "--style-dir DIR or --compose ID")

    def read(path):
        if path is None:
            return None
        with open(path, "rb") as f:
            return f.read()

    auth_token = args.auth_token
    if args.auth_token_file:
        auth_token = read(args.auth_token_file).decode().strip()

    content = gestyle.bvh.read(args.content)
    resumes = []
    tls = None
    if args.tls_ca:
        tls = gestyle.TLS(root_certificates=read(args.tls_ca),
                          certificate_chain=read(args.tls_cert),
                          private_key=read(args.tls_key),
                          server_name=args.tls_server_name)
    elif args.tls_cert or args.tls_key or args.tls_server_name:
        parser.error("--tls-cert, --tls-key and --tls-server-name need --tls-ca")
    with gestyle.Client(args.server, token=auth_token, tls=tls,
                        resume_window=args.resume_window) as client:
        if not files and not args.compose and len(ids) == 1:
            style_id = ids[0]
        else:
            name = args.name or "+".join(
                os.path.splitext(os.path.basename(p))[0] for p in files[:3]) \
                or "composed"
            info = client.register_style(files, name=name,
                                         compose=ids + args.compose)
            style_id = info.style_id
            clip_count = max(1, info.clips)
            print(f"style {style_id} ({'new' if info.newly_created else 'known'}): "
                  f"{clip_count} clip{'' if clip_count == 1 else 's'}, "
                  f"{info.tokens} tokens")

        sent_at = []
        ready = {}
        named = threading.Event()

        def on_ready(r):
            ready.update(latency=r.latency_frames, names=list(r.joint_names),
                         strength=r.strength, fps=r.input_fps, message=r)
            named.set()

        def live_poses():
            # Each pose carries the translation of the joint the server
            # names as the rig's hips (StreamReady.hips_joint): right for
            # any rig, where a guess by name is not (VRoid's J_Bip_C_Hips).
            named.wait()
            hips = ready["message"].hips_joint or None
            start = time.monotonic()
            for f in range(len(content.frames)):
                if args.realtime:
                    delay = start + f / content.fps - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                pose = content.pose(f, hips=hips)
                sent_at.append(time.monotonic())
                yield pose

        poses = []
        latencies = []  # beyond the stated latency
        end_to_end = []
        for out in client.stylize(
                live_poses(), style_id, skeleton=content, method=args.method,
                lookahead=args.lookahead, strength=args.strength,
                rig=args.rig, units=args.units, up=args.up,
                model=args.model, on_ready=on_ready,
                on_resume=resumes.append):
            now = time.monotonic()
            trigger = min(out.index + ready["latency"], len(sent_at) - 1)
            latencies.append((now - sent_at[trigger]) * 1e3)
            end_to_end.append((now - sent_at[out.index]) * 1e3)
            poses.append(out)

    # The clip's joints, then any the server added (the estimated legs of a
    # rig without legs: StreamReady.added_joint_names).
    names = [j.name for j in content.joints]
    if ready.get("names", [])[:len(names)] != names:
        print("example_stream: the server's joint order differs from the clip's",
              file=sys.stderr)
        return 1
    if len(poses) != len(content.frames):
        print(f"example_stream: {len(poses)} output frames for "
              f"{len(content.frames)} sent", file=sys.stderr)
        return 1
    with open(args.out, "w") as f:
        f.write(content.stylized(poses, ready["message"]).text())
    for r in resumes:
        print(f"resumed: {r.from_server} broke ({r.code}) before output frame "
              f"{r.next_output}; {r.to_server} resent from input frame "
              f"{r.resent_from}")
    # The same two figures, with the same labels, as gestyle-client stylize.
    latencies.sort()
    end_to_end.sort()

    def quantiles(values):
        return (f"p50 {values[len(values) // 2]:.2f} ms, p99 "
                f"{values[min(len(values) - 1, int(0.99 * len(values)))]:.2f} "
                f"ms, max {values[-1]:.2f} ms")
    latency = ready["latency"]
    print(f"stylized {len(poses)} frames -> {args.out}; strength "
          f"{ready['strength']:g}")
    print(f"algorithmic latency (stated by the server): {latency} frames "
          f"({latency * 1e3 / ready['fps']:.1f} ms at {ready['fps']:g} fps)")
    print(f"measured per frame, beyond that (input n+{latency} sent -> "
          f"output n received; input end for the last {latency}): "
          f"{quantiles(latencies)}")
    print(f"measured per frame, end to end (input n sent -> output n "
          f"received): {quantiles(end_to_end)}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except gestyle.GestyleError as e:
        print(f"example_stream: {e}", file=sys.stderr)
        sys.exit(1)
