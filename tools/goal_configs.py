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


def reach_sets(scene, cell: float, nangle: int) -> tuple[list, list]:
    """kernels/reach.py's sets for the scene's joints grown from the base (C_0 .. C_n) and,
    for the reversed arm, from the goal (D_0 .. D_n: where joint n - m can be with m links
    left to reach the goal)."""
    from manip.kernels.reach import reachable_cells

    from manip.field import _executor

    pool = _executor(None)
    rev = dataclasses.replace(scene, base=scene.goal.copy(), link_length=scene.link_length[::-1].copy())
    return reachable_cells(scene, cell, nangle, pool), reachable_cells(rev, cell, nangle, pool)


def guided(scene, cell: float, nangle: int, seed: int = 0, branch: int = 6, budget: int = 20000, sets=None):
    """A goal configuration built link by link inside the reachable sets (`reach_sets`, or
    `sets` given): joint k must lie in a cell reachable from the base by k links and from the
    goal by n - k links. A depth-first search over 7200 sampled directions per link, each
    link checked exactly as it is laid (geometry.chains_clear), the last aimed at the goal.
    Returns (angles, links laid), ("excluded", 0) where the tip's set misses the goal (a proof
    that no configuration exists), or (None, links laid) where the search gave up."""
    from manip.kernels.reach import goal_excluded

    fwd, bwd = sets if sets is not None else reach_sets(scene, cell, nangle)
    if goal_excluded(scene, fwd, cell):
        return "excluded", 0
    n = scene.nlink
    nx, ny = fwd[0].shape
    ok = [fwd[k] & bwd[n - k] for k in range(n + 1)]
    rng = np.random.default_rng(seed)
    th = np.linspace(-math.pi, math.pi, 7200, endpoint=False)
    u = np.stack([np.cos(th), np.sin(th)], axis=-1)
    laid = [0]

    def clear(k, p, angles):
        """Which directions of link k from p touch nothing (the link alone, exactly)."""
        link = dataclasses.replace(scene, base=p, link_length=scene.link_length[k : k + 1])
        return geometry.chains_clear(link, np.asarray(angles)[:, None])

    def dfs(k, p, angles):
        laid[0] += 1
        if laid[0] > budget:
            return None
        length = scene.link_length[k]
        if k == n - 1:
            d = scene.goal - p
            a = math.atan2(d[1], d[0])
            q = p + length * np.array([math.cos(a), math.sin(a)])
            if np.linalg.norm(q - scene.goal) <= scene.goal_tolerance and clear(k, p, [a])[0]:
                return angles + [a]
            return None
        q = p + length * u
        i = np.clip((q[:, 0] // cell).astype(int), 0, nx - 1)
        j = np.clip((q[:, 1] // cell).astype(int), 0, ny - 1)
        cand = np.flatnonzero(ok[k + 1][i, j])
        cand = cand[clear(k, p, th[cand])]
        for c in rng.choice(cand, size=min(branch, len(cand)), replace=False):
            got = dfs(k + 1, q[c], angles + [float(th[c])])
            if got is not None:
                return got
        return None

    angles = dfs(0, scene.base.astype(float), [])
    if angles is None:
        return None, laid[0]
    a = np.array(angles)
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    assert geometry.chain_collision(scene, a) is None
    assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance
    return a, laid[0]


def clearance(scene, a: np.ndarray) -> float:
    """The configuration's smallest exact link clearance, as the controller computes it
    (kernels/control.py: exact within its reach of a few margins, a lower bound beyond) [units]."""
    from manip.batch import SceneBatch
    from manip.control import MODES, Controller
    from manip.field import FieldSettings, solve_field

    batch = SceneBatch([dataclasses.replace(scene, initial=np.asarray(a, float))])
    return float(Controller(batch, solve_field(batch, FieldSettings()), MODES["slide"]).start_clearance()[0])


def grown(scene, gap: float):
    """The scene with every ellipse grown by gap and the envelope shrunk by gap (shifted so
    its corner stays at the origin)."""
    shift = np.array([gap, gap])
    return dataclasses.replace(
        scene,
        obstacle_radii=scene.obstacle_radii + gap,
        obstacle_center=scene.obstacle_center - shift,
        envelope_size=scene.envelope_size - 2 * gap,
        base=scene.base - shift,
        goal=scene.goal - shift,
        wall_start=scene.wall_start - shift,
        wall_end=scene.wall_end - shift,
    )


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
