"""Reach of the default method on drifting random fields against the drift's speed bound.

    python tools/drift_speeds.py                          # 200 fields, bounds 0.005 .. 0.02
    python tools/drift_speeds.py --count 1000 --bounds 0.01 0.02

The same random fields (seeds 0..count-1) with their obstacles drifting (manip.scene.generate.drifting)
at speeds up to each bound times the envelope's larger side a second (`manip batch --random N
--moving` draws up to manip.scene.generate.DRIFT_SPEED, 0.02). Each row counts the runs by status,
from the exact time-aware verifier: reached (no collision), struck (an obstacle was about to
reach an arm that could not get out of its way; no collision), collided, the rest.
"""

from __future__ import annotations

import argparse
import collections
import time

import warp as wp

from manip.method.methods import solve
from manip.scene.generate import drifting, random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200, help="random fields (default 200)")
    ap.add_argument("--bounds", type=float, nargs="+", default=[0.005, 0.01, 0.015, 0.02])
    args = ap.parse_args(argv)
    static = [random_scene(seed) for seed in range(args.count)]
    print(f"{'bound':>6} {'reached':>8} {'struck':>7} {'collided':>9} {'self':>5} {'other':>6} {'s':>6}")
    for bound in args.bounds:
        scenes = [drifting(sc, bound * float(max(sc.envelope_size))) for sc in static]
        t0 = time.perf_counter()
        results = solve(scenes, "default").results
        wall = time.perf_counter() - t0
        status = collections.Counter(r.status for r in results)
        reached = sum(r.reached and not r.collided for r in results)
        collided = sum(r.collided for r in results)
        other = args.count - reached - status["struck"] - collided
        selfs = sum(r.self_collided for r in results)
        pct = 100.0 * reached / args.count
        struck = status["struck"]
        print(f"{bound:6.3f} {pct:7.1f}% {struck:7d} {collided:9d} {selfs:5d} {other:6d} {wall:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
