"""Is there any collision-free configuration with the tip at the goal?

    python tools/goal_configs.py example2 example3             # reachable sets, a few minutes
    python tools/goal_configs.py example3 --gap 2.5            # keeping a gap of 2.5 everywhere
    python tools/goal_configs.py example3 --random-seconds 60  # the random samplers as well
    python tools/goal_configs.py example3 --gap 5 --laid       # the planner's laid arms as well

Reachable sets (kernels/reach.py, `guided`): where joint k can be, from the base and from the
goal, on a grid of --cell units and --angles directions per link; the goal is excluded (a
proof that no configuration exists) where the tip's set misses it, else a depth-first search
lays the links inside both sets and checks each exactly. --gap g: the same in the scene with
every ellipse's semi-axes grown by g (u + g, v + g) and the envelope shrunk by g: what is
found keeps g from the envelope and from round ellipses, less at the sharp ends of thin ones
(the grown ellipse lies inside the true one's g-neighbourhood); its exact clearance in the
true scene is printed.
Random samplers (--random-seconds): (a) random absolute angles for all links but the last two
and an analytic two-link solve onto the goal; (b) damped least squares from random angles.
Laid arms (--laid): the planner's search (manip.planners.plan.laid_configurations, kernels/lay.py: one
state per joint index and cell, the last two links solved onto the goal) in the same grown
scene, timed in the same command as the reachable sets (the ratio compares like with like).
Every candidate is checked exactly (manip.scene.geometry.chain_collision); the tip must be within
the scene's tolerance. A find proves a goal configuration exists.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import warp as wp

from manip.field.potential import launch_pool
from manip.method.methods import configuration_clearance
from manip.planners.plan import PlanSettings, dls_goal, grown, guided, laid_configurations, two_link_goals
from manip.scene import geometry
from manip.scene.files import load_scene, packaged_names, packaged_scene_path

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def search(scene, seconds: float, seed: int = 0):
    """The first collision-free goal configuration, alternating the two samplers."""
    rng = np.random.default_rng(seed)
    t0, tries = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        tries += 1
        a = rng.uniform(-math.pi, math.pi, scene.nlink)
        found = two_link_goals(scene, a) if tries % 2 else [dls_goal(scene, a, 150, 0.1)]
        for cand in found:
            if cand is not None and geometry.chain_collision(scene, cand) is None:
                return cand, tries, time.perf_counter() - t0
    return None, tries, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help=f"scene files or packaged names {packaged_names()}")
    ap.add_argument("--cell", type=float, default=2.0, help="reachable-set cell [units]")
    ap.add_argument("--angles", type=int, default=400, help="directions per link")
    ap.add_argument("--gap", type=float, default=0.0, help="clearance to keep [units]")
    ap.add_argument("--random-seconds", type=float, default=0.0, help="also run the random samplers")
    ap.add_argument("--laid", action="store_true", help="also the planner's laid arms, timed beside the sets")
    args = ap.parse_args(argv)
    for name in args.scenes:
        scene = load_scene(packaged_scene_path(name) if name in packaged_names() else name)
        t0 = time.perf_counter()
        a, laid = guided(grown(scene, args.gap) if args.gap > 0 else scene, args.cell, args.angles)
        took = time.perf_counter() - t0
        if isinstance(a, str):
            print(f"{scene.name}: no configuration (the tip's reachable set misses the goal; {took:.0f} s)")
        elif a is None:
            print(f"{scene.name}: reachable sets hold the goal; search gave up ({laid} links, {took:.0f} s)")
        else:
            report(scene, a, f"reachable sets, {laid} links laid, {took:.0f} s, gap asked {args.gap:g}")
        if args.laid:
            laid_configurations(grown(scene, args.gap), args.gap, PlanSettings(), 1)  # warm the kernel
            t1 = time.perf_counter()
            found = laid_configurations(
                grown(scene, args.gap), args.gap, PlanSettings(), 1, launch_pool(None)
            )
            took_laid = time.perf_counter() - t1
            if found:
                report(scene, found[0], f"laid arms, {took_laid:.2f} s, gap asked {args.gap:g}")
            else:
                print(f"{scene.name}: laid arms: none at gap {args.gap:g} ({took_laid:.2f} s)")
            print(
                f"{scene.name}: reachable sets and search {took:.1f} s, laid arms {took_laid:.2f} s"
                f" (ratio {took / took_laid:.0f})"
            )
        if args.random_seconds > 0:
            a, tries, took = search(scene, args.random_seconds)
            if a is None:
                print(f"{scene.name}: random samplers: none in {tries:,} candidates ({took:.0f} s)")
            else:
                report(scene, a, f"random samplers, {tries:,} candidates, {took:.1f} s")
    return 0


def report(scene, a: np.ndarray, how: str) -> None:
    assert geometry.chain_collision(scene, a) is None
    joints = geometry.chain_joints(scene.base, scene.link_length, a)
    err = float(np.linalg.norm(joints[-1] - scene.goal))
    print(f"{scene.name}: found ({how}); tip {err:.2f} from the goal (tolerance {scene.goal_tolerance:g}),")
    print(f"  clearance {configuration_clearance(scene, a):.2f}; no collision (exact check)")
    print(f"  angles {np.round(a, 4).tolist()}")
    print(f"  joints {np.round(joints, 1).tolist()}")


if __name__ == "__main__":
    sys.exit(main())
