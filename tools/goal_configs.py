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


def search(scene, seconds: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    lengths, n = scene.link_length, scene.nlink
    la, lb = lengths[-2], lengths[-1]
    t0, tries = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        tries += 1
        a = rng.uniform(-math.pi, math.pi, n)
        if tries % 2:
            p = scene.base + np.sum(lengths[: n - 2, None] * np.stack([np.cos(a[:-2]), np.sin(a[:-2])], 1), 0)
            d = scene.goal - p
            dist = float(np.linalg.norm(d))
            if not (abs(la - lb) < dist < la + lb):
                continue
            alpha = math.acos((la * la + dist * dist - lb * lb) / (2 * la * dist))
            a[-2] = math.atan2(d[1], d[0]) + (alpha if tries % 4 == 1 else -alpha)
            e = scene.goal - (p + la * np.array([math.cos(a[-2]), math.sin(a[-2])]))
            a[-1] = math.atan2(e[1], e[0])
        else:
            for _ in range(150):
                cs, sn = np.cos(a), np.sin(a)
                err = scene.goal - (scene.base + np.array([lengths @ cs, lengths @ sn]))
                if np.linalg.norm(err) < 0.1 * scene.goal_tolerance:
                    break
                jac = np.stack([-lengths * sn, lengths * cs])
                lam = 0.1 * float(lengths.max())
                a = a + jac.T @ np.linalg.solve(jac @ jac.T + lam * lam * np.eye(2), err)
        tip = geometry.chain_joints(scene.base, lengths, a)[-1]
        if (
            np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance
            and geometry.chain_collision(scene, a) is None
        ):
            return a, tries, time.perf_counter() - t0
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
