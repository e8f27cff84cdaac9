"""Is there any collision-free configuration with the tip at the goal?

    python tools/goal_configs.py example2 example3             # reachable sets, a few minutes
    python tools/goal_configs.py example3 --gap 2.5            # keeping a gap of 2.5 everywhere
    python tools/goal_configs.py example3 --random-seconds 60  # the random samplers as well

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
Every candidate is checked exactly (manip.geometry.chain_collision); the tip must be within
the scene's tolerance. A find proves a goal configuration exists.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np
import warp as wp

from manip import geometry
from manip.plan import grown, guided
from manip.scene import load_scene, packaged_names, packaged_scene_path

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def two_link_goals(scene, a: np.ndarray) -> list[np.ndarray]:
    """Keep a's angles for all links but the last two and solve those two onto the goal: both
    elbows, or none where the goal is out of their reach."""
    lengths, n = scene.link_length, scene.nlink
    la, lb = lengths[-2], lengths[-1]
    p = scene.base + np.sum(lengths[: n - 2, None] * np.stack([np.cos(a[: n - 2]), np.sin(a[: n - 2])], 1), 0)
    d = scene.goal - p
    dist = float(np.linalg.norm(d))
    if not (abs(la - lb) <= dist <= la + lb) or dist == 0:
        return []
    alpha = math.acos(max(-1.0, min(1.0, (la * la + dist * dist - lb * lb) / (2 * la * dist))))
    out = []
    for sign in (1, -1):
        a2 = a.copy()
        a2[n - 2] = math.atan2(d[1], d[0]) + sign * alpha
        e = scene.goal - (p + la * np.array([math.cos(a2[n - 2]), math.sin(a2[n - 2])]))
        a2[n - 1] = math.atan2(e[1], e[0])
        out.append(a2)
    return out


def dls_goal(scene, a: np.ndarray, steps: int, close: float) -> np.ndarray | None:
    """Damped least squares on all angles from a toward the goal; the result where its tip
    ends within the tolerance (stopping early within close x tolerance), else None."""
    lengths = scene.link_length
    lam = 0.1 * float(lengths.max())
    for _ in range(steps):
        cs, sn = np.cos(a), np.sin(a)
        err = scene.goal - (scene.base + np.array([lengths @ cs, lengths @ sn]))
        if np.linalg.norm(err) < close * scene.goal_tolerance:
            break
        jac = np.stack([-lengths * sn, lengths * cs])
        a = a + jac.T @ np.linalg.solve(jac @ jac.T + lam * lam * np.eye(2), err)
    tip = scene.base + np.array([lengths @ np.cos(a), lengths @ np.sin(a)])
    return a if np.linalg.norm(scene.goal - tip) <= scene.goal_tolerance else None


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


def clearance(scene, a: np.ndarray) -> float:
    """The configuration's smallest exact link clearance, as the controller computes it
    (kernels/control.py: exact within its reach of a few margins, a lower bound beyond) [units]."""
    from manip.batch import SceneBatch
    from manip.control import MODES, Controller
    from manip.field import FieldSettings, solve_field

    batch = SceneBatch([dataclasses.replace(scene, initial=np.asarray(a, float))])
    return float(Controller(batch, solve_field(batch, FieldSettings()), MODES["slide"]).start_clearance()[0])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help=f"scene files or packaged names {packaged_names()}")
    ap.add_argument("--cell", type=float, default=2.0, help="reachable-set cell [units]")
    ap.add_argument("--angles", type=int, default=400, help="directions per link")
    ap.add_argument("--gap", type=float, default=0.0, help="clearance to keep [units]")
    ap.add_argument("--random-seconds", type=float, default=0.0, help="also run the random samplers")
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
    print(f"  clearance {clearance(scene, a):.2f}; no collision (exact check)")
    print(f"  angles {np.round(a, 4).tolist()}")
    print(f"  joints {np.round(joints, 1).tolist()}")


if __name__ == "__main__":
    sys.exit(main())
