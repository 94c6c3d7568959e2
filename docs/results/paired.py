#!/usr/bin/env python3
"""Soft swap against each other method, pair by pair, from `gestyle eval --json` reports.

For each protocol and error (content, style, reference) prints every method's
mean (as in the tables) and, per other method, the number of pairs on which
soft swap's per-pair mean is smaller out of the pairs where both are defined,
with the mean of the paired differences (soft minus other; negative favours
soft swap). Reads the reports only; computes no metric.

usage: docs/results/paired.py REPORT.json [REPORT.json ...]
"""
import json
import sys

METHODS = ["soft", "hard", "avatarnet", "adain"]

for path in sys.argv[1:]:
    with open(path) as f:
        report = json.load(f)
    print(f"== {path}: definition {report['definition']}, trim {report['trim']}")
    for protocol in ["intra", "inter"]:
        block = report["protocols"][protocol]
        for error in ["content", "style", "reference"]:
            means = {m: block["methods"][m][error]["mean"] for m in METHODS}
            defined = {m: v for m, v in means.items() if v is not None}
            best = min(defined, key=defined.get) if defined else "none"
            cells = []
            for other in METHODS[1:]:
                diffs = []
                for pair in block["pair_results"]:
                    a = pair["methods"]["soft"].get(error)
                    b = pair["methods"][other].get(error)
                    if a and b and a["mean"] is not None and b["mean"] is not None:
                        diffs.append(a["mean"] - b["mean"])
                wins = sum(d < 0 for d in diffs)
                avg = sum(diffs) / len(diffs) if diffs else float("nan")
                cells.append(f"vs {other} {wins}/{len(diffs)} ({avg:+.4f})")
            shown = " ".join(
                f"{m}={v:.4f}" if v is not None else f"{m}=n/a" for m, v in means.items())
            print(f"{protocol:5} {error:9} {shown}  best={best}  soft wins: " + ", ".join(cells))
