"""Is there any collision-free configuration with the tip at the goal? A random search.

    python tools/goal_configs.py example2 example3 --seconds 60

Two samplers, alternating, until one collision-free goal configuration is found or the time
is up: (a) random absolute angles for all links but the last two and an analytic two-link
solve onto the goal; (b) damped least squares from random angles. Every candidate is checked
exactly (manip.geometry.chain_collision); the tip must be within the scene's tolerance. A find
proves a goal configuration exists; no find is evidence, not proof, that none does.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from manip import geometry
from manip.scene import load_scene, packaged_names, packaged_scene_path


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help=f"scene files or packaged names {packaged_names()}")
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args(argv)
    for name in args.scenes:
        scene = load_scene(packaged_scene_path(name) if name in packaged_names() else name)
        a, tries, took = search(scene, args.seconds)
        if a is None:
            print(f"{scene.name}: none found in {tries:,} candidates ({took:.0f} s)")
        else:
            joints = geometry.chain_joints(scene.base, scene.link_length, a)
            print(f"{scene.name}: found after {tries:,} candidates ({took:.1f} s)")
            print(f"  angles {np.round(a, 4).tolist()}")
            print(f"  joints {np.round(joints, 1).tolist()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
