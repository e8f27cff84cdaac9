"""The shape planner on random fields, where its family mostly does not apply: what it costs to
give up, and how often it finds a clear path anyway.

    python tools/shape_fields.py --seeds 0-99

For each field (manip.scene.generate.random_scene) and each start, the default start's two folds
(manip.control.start.default_start, `along` and `across`), manip.planners.shape.plan_shape from that start
after a warm-up: its wall time (all fields, and those it gave up on), whether it found a
clear path, and where it gave up (the last candidate's reason). Prints a markdown table.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time

import numpy as np
import warp as wp

from manip.control.start import default_start
from manip.planners.shape import plan_shape
from manip.scene.generate import horn, random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-99", help="random fields, FIRST-LAST")
    args = ap.parse_args(argv)
    first, last = (int(x) for x in args.seeds.split("-"))
    plan_shape(horn(10), horn(10).initial)  # warm up the verifier's kernels
    print(
        "| start | fields | found a path | median [ms] | 90th percentile [ms] | max [ms] "
        "| giving up: median / max [ms] | gave up at |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for fold in ("along", "across"):
        times, found, why, gave_up = [], 0, collections.Counter(), []
        for seed in range(first, last + 1):
            sc = random_scene(seed)
            start = default_start(sc, sc.goal - sc.base, fold)
            t0 = time.perf_counter()
            plan = plan_shape(sc, start)
            times.append(time.perf_counter() - t0)
            if plan.path is not None:
                found += 1
            else:
                gave_up.append(1000 * times[-1])
                why[plan.reason.split(";")[-1].split(":")[-1].strip()] += 1
        ms = 1000 * np.array(times)
        reasons = ", ".join(f"{k} {v}" for k, v in why.most_common())
        print(
            f"| {fold} | {len(times)} | {found} | {np.median(ms):.1f} | {np.percentile(ms, 90):.1f} | "
            f"{ms.max():.1f} | {np.median(gave_up):.1f} / {max(gave_up):.1f} | {reasons} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
