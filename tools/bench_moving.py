"""The cost of an increment in a moving world against one in a static world, in one command.

    python tools/bench_moving.py                       # 200 random fields, 3 rounds
    python tools/bench_moving.py --count 1000 --rounds 1 --set refresh=5

The same random fields (manip.scene.generate.RandomFields, seeds 0..) run static and drifting
(`manip batch --random N --moving`'s scenes) through the default method's first stage alone
(`--set stages=fast`, plus any --set given), the drifting ones also with the field never
re-solved (`refresh=0`, the field of t = 0 throughout) to show the field upkeep's share. Each
run's wall time over the scene-increments it ran is its cost an increment; the rounds alternate
the three and the median of each is reported, with the moving/static ratios.
"""

from __future__ import annotations

import argparse
import statistics
import time

import warp as wp

from manip.method.methods import method, parse_set, solve
from manip.scene.generate import RandomFields

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def cost(scenes, settings: list[str]) -> tuple[float, int, int]:
    """(seconds a scene-increment, scene-increments, reached) of one run of the scenes."""
    how = method("default", parse_set(["stages=fast", *settings]))
    t0 = time.perf_counter()
    run = solve(scenes, how)
    wall = time.perf_counter() - t0
    increments = sum(r.increments for r in run.results)
    return wall / max(1, increments), increments, sum(r.reached and not r.collided for r in run.results)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200, help="random fields (default 200)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="more settings")
    args = ap.parse_args(argv)
    static = RandomFields(0, args.count).scenes()
    moving = RandomFields(0, args.count, moving=True).scenes()
    print(f"{args.count} random fields, {sum(s.moving for s in moving)} with drifting obstacles")
    runs = {
        "static": (static, args.set),
        "moving": (moving, args.set),
        "moving, field of t = 0": (moving, [*args.set, "refresh=0"]),
    }
    cost(static[:4], args.set)  # kernels loaded before timing
    cost(moving[:4], args.set)
    got: dict = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, (scenes, settings) in runs.items():
            got[name].append(cost(scenes, settings))
    base = statistics.median(c for c, _, _ in got["static"])
    print(f"{'run':<24} {'us/increment':>13} {'ratio':>6} {'increments':>11} {'reached':>8}")
    for name, rows in got.items():
        c = statistics.median(r[0] for r in rows)
        print(f"{name:<24} {1e6 * c:13.2f} {c / base:6.2f} {rows[0][1]:11d} {rows[0][2]:8d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
