"""Are two checkouts' runs the same, bit for bit? A digest of every run, written by one tree and
compared by another.

    python tools/with_tree.py /work/main tools/same_runs.py --out /tmp/main.json   # the other tree
    python tools/same_runs.py --against /tmp/main.json                             # this tree

Runs random fields (manip.scene.generate.random_scene, seeds --seeds, default 0-299) and, with
--examples, the packaged scenes, with each --mode (a preset of manip.method.methods.PRESETS, through
`solve`; default slide-fast and paper) and each --method (manip.method.methods.solve: `default`,
`paper`, `settle`), random fields in batches of --chunk scenes, every history kept. Each run's
digest: status, increments, collided, collided_at (the first touch), min_clearance and
tip_error (as float reprs, which read back exactly), corrections, net_scaled, the stage and
planned route of a method's run, self_collided_at where the tree reports it, and a SHA-256 of
its whole angle history. --out writes the digests as JSON; --against compares this tree's with
a file's and lists every run and field that differs (exit 1 if any does, 0 if none). Only the
keys both digests have are compared, so a tree that reports more still compares. --self-all:
the verifier's self-contact test keeps testing after a run's first contact (most starts cross
themselves, so it otherwise stops at the start): the runs, obstacle verdicts included, must
still be the other tree's.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np
import warp as wp

from manip.method.methods import METHOD_NAMES, PRESETS, method, preset, solve
from manip.scene.files import load_scene, packaged_names, packaged_scene_path
from manip.scene.generate import random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

FIELDS = ("status", "increments", "collided", "collided_at", "corrections", "net_scaled")
FLOATS = ("min_clearance", "tip_error")
OPTIONAL = ("stage", "planned", "self_collided_at")
"""compared where the tree's RunResult has them"""


def seed_range(text: str) -> list[int]:
    """'0-299' or '5' or '1,4,9-12' as a list of seeds."""
    out: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def self_all(ctl, watch) -> None:
    """solve's on_start hook: the self-contact test keeps testing after a run's first contact
    (kernels/verify.py Check.self_all); a tree without the test is left as it is."""
    if hasattr(ctl.check, "self_all"):
        ctl.check.self_all = 1


def _row(r) -> dict:
    row = {f: getattr(r, f) for f in FIELDS}
    row.update({f: getattr(r, f) for f in OPTIONAL if hasattr(r, f)})
    row.update({f: repr(float(getattr(r, f))) for f in FLOATS})
    history = np.ascontiguousarray(r.angles, np.float64).tobytes()
    row["angles_sha256"] = hashlib.sha256(history).hexdigest()
    return row


def _runner(mode: str, hook):
    """scenes -> results for `mode`: a PRESETS preset, or 'method:NAME'."""
    if mode.startswith("method:"):
        how = method(mode.split(":", 1)[1])
        return lambda scenes: solve(scenes, how, keep=True, on_start=hook).results
    how = preset(mode)
    return lambda scenes: solve(scenes, how, keep=True, on_start=hook).results


def digest(mode: str, seeds: list[int], chunk: int, hook=None, examples: bool = False) -> dict:
    """{scene name: {field: value}} for every seed's run in `mode` (a PRESETS preset, or
    'method:NAME') and, with `examples`, every packaged scene's (hook: on_start)."""
    run = _runner(mode, hook)
    out = {}
    for start in range(0, len(seeds), chunk):
        for r in run([random_scene(s) for s in seeds[start : start + chunk]]):
            out[r.scene.name] = _row(r)
    if examples:
        for name in packaged_names():
            out[f"packaged {name}"] = _row(run([load_scene(packaged_scene_path(name))])[0])
    return out


def compare(mine: dict, theirs: dict) -> list[str]:
    """Every difference between two digests {mode: {scene: row}}, as lines."""
    lines = []
    for mode in sorted(set(mine) | set(theirs)):
        a, b = mine.get(mode), theirs.get(mode)
        if a is None or b is None:
            lines.append(f"{mode}: only in {'the file' if a is None else 'this tree'}")
            continue
        for name in sorted(set(a) | set(b)):
            if name not in a or name not in b:
                lines.append(f"{mode} {name}: only in {'the file' if name not in a else 'this tree'}")
                continue
            for key in sorted(set(a[name]) & set(b[name])):
                if a[name][key] != b[name][key]:
                    mine_v, theirs_v = a[name][key], b[name][key]
                    lines.append(f"{mode} {name} {key}: this tree {mine_v!r}, the file {theirs_v!r}")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", action="append", choices=sorted(PRESETS), help="default: slide-fast and paper")
    ap.add_argument("--method", action="append", choices=METHOD_NAMES, help="a method, through solve")
    ap.add_argument("--examples", action="store_true", help="the packaged scenes too")
    ap.add_argument("--seeds", default="0-299", help="random fields, e.g. 0-299 or 1,4,9-12")
    ap.add_argument("--chunk", type=int, default=100, help="scenes a batch (bounds the kept histories)")
    ap.add_argument("--out", help="write this tree's digests here (JSON)")
    ap.add_argument("--against", help="compare this tree's digests with this file's")
    ap.add_argument("--self-all", action="store_true", help="self-contact tested all along the runs")
    args = ap.parse_args(argv)
    if not args.out and not args.against:
        ap.error("give --out, --against or both")
    modes = (args.mode or ([] if args.method else ["slide-fast", "paper"])) + [
        f"method:{name}" for name in args.method or ()
    ]
    seeds = seed_range(args.seeds)
    hook = self_all if args.self_all else None
    mine = {mode: digest(mode, seeds, args.chunk, hook, args.examples) for mode in modes}
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(mine, fh, indent=0, sort_keys=True)
    if args.against:
        with open(args.against) as fh:
            theirs = json.load(fh)
        lines = compare(mine, theirs)
        for line in lines[:50]:
            print(line)
        nrun = sum(len(v) for v in mine.values())
        if lines:
            print(f"{len(lines)} differences over {nrun} runs ({', '.join(modes)}; seeds {args.seeds})")
            return 1
        print(f"the same, bit for bit: {nrun} runs ({', '.join(modes)}; seeds {args.seeds})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
