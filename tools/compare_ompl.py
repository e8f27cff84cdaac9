"""Side by side with OMPL (pip `ompl` 2.x) on the same problems, in one command.

    pip install -e ".[ompl]"
    python tools/compare_ompl.py                      # about 10 minutes on 2 cores
    python tools/compare_ompl.py --time 2 --seeds 1 --families examples,horn
    python tools/compare_ompl.py --families examples --planners RRTConnect --seeds 1 --time 120 \
        --guided 2.5 --out /tmp/ompl_guided.json    # goal state from the reachable sets

The peer plans over the chain's absolute link angles (a compound of SO2 spaces) with our
exact collision model: links as segments against the true ellipses (manip.scene.geometry), walls,
and joints inside the envelope; walls and the envelope edge get a skin of half the motion
resolution, so the peer solves a slightly stricter problem (nothing else stops a
link hopping across a zero-thickness wall while lying nearly parallel to it). Motions are
checked every r of point displacement, r = min(half a grid cell, the smallest ellipse
semi-axis); a point of the chain moves at most max(l) * sum |d theta| between checks. The
goal is a tip region (radius: the scene's tolerance) around the goal point; goal states for
the bidirectional planners come from a pool sampled before the query (random angles for all
but the last two links and an analytic two-link solve), and that time counts in the peer's
time. Every solution is re-checked by us at 50 states per path segment.

Planners: RRTConnect, RRT, KPIECE1, BKPIECE1, LBKPIECE1 (the tip position is the
projection). Not run: STRIDE and EST (absent from the bindings), PRM (hangs when its roadmap
thread calls a Python checker). One process per planner and seed (the seed takes
effect only before the first random number).

Families: the paper's examples, hairpins (width, link), random fields, and OMPL's own
KinematicChain "horn" (demos/KinematicChainBenchmark.cpp rebuilt as `[[wall]]` polylines:
n links of 1/n, start and goal configurations as in the demo, our tip goal at the tip of its
goal configuration; self-intersection is not checked here, as in the paper).
Our rows: `slide` and `settle` (each scene alone, field included, warm kernel cache), and the
default method (`manip.method.methods.solve`, its shape stage included), whose rows count a run as solved
only where no two links touch either (the verifier's self-contact check, at every state and
between), a stricter rule than the peer's here. Without the `ompl` package, or with
`--planners ''`, only our rows are made.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import math
import multiprocessing as mp
import pathlib
import sys
import time

import numpy as np
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines (workers too)

FAMILIES = ("examples", "hairpin", "random", "horn")
PLANNERS = ("RRTConnect", "RRT", "KPIECE1", "BKPIECE1", "LBKPIECE1")


def horn_toml(n: int) -> tuple[str, np.ndarray]:
    """OMPL's horn environment for n links, moved so the base sits at (1.2, 1.2) in a 2.4 x 2.4
    envelope. Returns the scene text and the start (absolute angles)."""
    eps = math.log(n) / n
    w = 1.0 / n
    base = np.array([1.2, 1.2])
    walls = []
    for sign, scale in ((-1, w * (1 + math.pi * eps)), (1, w * (1 - math.pi * eps))):
        x, y, theta = w, sign * eps, 0.0
        pts = [(x, y)]
        for _ in range(n - 1):
            theta += math.pi / n
            x, y = x + math.cos(theta) * scale, y + math.sin(theta) * scale
            pts.append((x, y))
        walls.append(np.array(pts) + base)
    relative = np.full(n, math.pi / n)
    relative[0] = 0.0
    start = np.cumsum(relative)
    goal_rel = np.zeros(n)
    goal_rel[0] = math.pi - 0.001
    goal_abs = np.cumsum(goal_rel)
    tip = base + np.array([np.sum(np.cos(goal_abs)), np.sum(np.sin(goal_abs))]) / n
    wall_text = "".join(
        "\n[[wall]]\npoints = [" + ", ".join(f"[{float(p[0])!r}, {float(p[1])!r}]" for p in poly) + "]\n"
        for poly in walls
    )
    text = f"""name = "horn_{n}"
note = "OMPL KinematicChain horn, {n} links of 1/{n} (demos/KinematicChainBenchmark.cpp)"

[envelope]
size = [2.4, 2.4]

[arm]
base = [{float(base[0])!r}, {float(base[1])!r}]
links = [{", ".join([repr(1.0 / n)] * n)}]
initial = [{", ".join(repr(float(a)) for a in start)}]

[goal]
position = [{float(tip[0])!r}, {float(tip[1])!r}]
{wall_text}
[control]
step = 0.006
margin = [0.004, 0.008]
"""
    return text, start


def problems(families: list[str], nrandom: int) -> list[tuple[str, str, str]]:
    """(family, name, scene TOML) for every problem."""
    from manip.scene.files import packaged_scene_path
    from manip.scene.generate import random_scene_toml
    from manip.scene.hairpin import hairpin_toml

    out = []
    if "examples" in families:
        for name in ("example1", "example2", "example3"):
            out.append(("examples", name, packaged_scene_path(name).read_text()))
    if "hairpin" in families:
        for width, link in ((50, 20), (50, 35), (40, 30), (60, 50)):
            out.append(("hairpin", f"hairpin_w{width}_l{link}", hairpin_toml(width, link)))
    if "random" in families:  # the fields with the fold start at the base, a query OMPL can take
        for seed in range(nrandom):
            out.append(("random", f"random_{seed:05d}", random_scene_toml(seed, start="across")))
    if "horn" in families:
        for n in (10, 20, 30, 50):
            out.append(("horn", f"horn_{n}", horn_toml(n)[0]))
    return out


# ---- the peer ----


def _start_angles(scene) -> np.ndarray:
    from manip.control.start import default_start

    if scene.initial is not None:
        return np.asarray(scene.initial, float)
    return default_start(scene, scene.goal - scene.base)


def _checker(scene, skin: float):
    from manip.scene import geometry

    lengths = scene.link_length
    w, h = scene.envelope_size

    def valid(angles: np.ndarray) -> bool:
        if geometry.chain_collision(scene, angles) is not None:
            return False
        joints = geometry.chain_joints(scene.base, lengths, angles)
        if (joints[:, 0] < skin).any() or (joints[:, 0] > w - skin).any():
            return False
        if (joints[:, 1] < skin).any() or (joints[:, 1] > h - skin).any():
            return False
        p, q = joints[:-1], joints[1:]
        for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
            d = np.minimum(
                np.minimum(
                    geometry.point_segment_distance(p, a, b), geometry.point_segment_distance(q, a, b)
                ),
                np.minimum(
                    geometry.point_segment_distance(a, p, q), geometry.point_segment_distance(b, p, q)
                ),
            )
            if (d < skin).any():
                return False
        return True

    return valid


def _goal_pool(scene, valid, budget_s: float, rng: np.random.Generator, want: int = 50) -> list[np.ndarray]:
    """Goal states for the peer (manip.planners.plan's random samplers): analytic two-link solves
    from random angles, then damped least squares from random valid states, which fills pools
    where the goal is deep in clutter; at most `want`, within `budget_s`."""
    from manip.planners.plan import dls_goal, two_link_goals

    pool = []
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < budget_s and len(pool) < want:
        pool += [a for a in two_link_goals(scene, rng.uniform(-math.pi, math.pi, scene.nlink)) if valid(a)]
    tries = 0
    while time.perf_counter() - t0 < budget_s and len(pool) < want and tries < 200:
        tries += 1
        a = rng.uniform(-math.pi, math.pi, scene.nlink)
        if valid(a):
            a = dls_goal(scene, a, 200, 0.5)
            if a is not None and valid(a):
                pool.append(a)
    return pool


def _path_tip_length(scene, path_angles: np.ndarray) -> float:
    from manip.scene import geometry

    tips = geometry.chain_joints(scene.base, scene.link_length, path_angles)[:, -1]
    return float(np.sum(np.linalg.norm(np.diff(tips, axis=0), axis=1)))


def _peer_worker(args) -> list[dict]:
    planner_name, seed, items, time_limit, guided_gap = args
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    from manip.scene.files import parse_scene

    ou.RNG.setSeed(seed + 1)
    ou.setLogLevel(ou.LOG_NONE)
    rng = np.random.default_rng(seed)
    rows = []
    for family, name, text in items:
        scene = parse_scene(text, f"<{name}>", name)
        n = scene.nlink
        r = min(0.5 * scene.grid_spacing, float(scene.obstacle_radii.min()) if scene.nobstacle else math.inf)
        skin = 0.5 * r
        valid_angles = _checker(scene, skin)
        start = _start_angles(scene)
        t0 = time.perf_counter()
        if guided_gap > 0:  # one goal state from the reachable sets (manip/planners/plan.py)
            from manip.planners.plan import grown, guided

            found, _ = guided(grown(scene, guided_gap), 2.0, 400, seed=seed)
            pool = [found] if found is not None and not isinstance(found, str) and valid_angles(found) else []
        else:
            pool = _goal_pool(scene, valid_angles, 0.3 * time_limit, rng)
        if family == "horn":  # the demo's own goal configuration is a goal state too
            known = np.cumsum(np.r_[math.pi - 0.001, np.zeros(n - 1)])
            if valid_angles(known):
                pool.insert(0, known)
        pool_s = time.perf_counter() - t0
        row = dict(
            family=family,
            scene=name,
            planner=planner_name,
            seed=seed,
            solved=False,
            time_s=None,
            tip_path=None,
            goal_states=len(pool),
            verified=None,
        )
        if not pool or not valid_angles(start):
            row["note"] = "no valid goal state sampled" if not pool else "start invalid with the skin"
            rows.append(row)
            continue
        space = ob.CompoundStateSpace()
        for _ in range(n):
            space.addSubspace(ob.SO2StateSpace(), 1.0)
        ss = og.SimpleSetup(space)

        def to_np(s):
            return np.array([s[i].value for i in range(n)])

        ss.setStateValidityChecker(lambda s: bool(valid_angles(to_np(s))))
        lmax = float(scene.link_length.max())
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(min(1.0, (r / lmax) / si.getMaximumExtent()))
        lengths, base, goal, tol = scene.link_length, scene.base, scene.goal, scene.goal_tolerance

        class TipProjection(ob.ProjectionEvaluator):
            def __init__(self, sp):
                super().__init__(sp)

            def getDimension(self):
                return 2

            def defaultCellSizes(self):
                self.cellSizes_ = [2 * r, 2 * r]

            def project(self, state, out):
                a = to_np(state)
                out[0] = float(base[0] + np.dot(lengths, np.cos(a)))
                out[1] = float(base[1] + np.dot(lengths, np.sin(a)))

        space.registerDefaultProjection(TipProjection(space))
        goal_states = list(pool)

        class TipGoal(ob.GoalSampleableRegion):
            def __init__(self, si_):
                super().__init__(si_)
                self.setThreshold(tol)
                self.k = 0

            def distanceGoal(self, state):
                a = to_np(state)
                tip = base + np.array([np.dot(lengths, np.cos(a)), np.dot(lengths, np.sin(a))])
                return float(np.linalg.norm(tip - goal))

            def sampleGoal(self, state):
                a = goal_states[self.k % len(goal_states)]
                self.k += 1
                for i in range(n):
                    state[i].value = float(math.remainder(a[i], 2 * math.pi))

            def maxSampleCount(self):
                return len(goal_states)

        s0 = space.allocState()
        for i in range(n):
            s0[i].value = float(math.remainder(start[i], 2 * math.pi))
        ss.setStartState(s0)
        ss.setGoal(TipGoal(si))
        ss.setPlanner(getattr(og, planner_name)(si))
        t1 = time.perf_counter()
        status = ss.solve(max(0.1, time_limit - pool_s))
        solve_s = time.perf_counter() - t1
        if ss.haveExactSolutionPath() and "Exact" in str(status):
            path = ss.getSolutionPath()
            path.interpolate(max(2, 50 * (path.getStateCount() - 1)))
            states = np.array(
                [
                    np.unwrap([path.getState(k)[i].value for k in range(path.getStateCount())])
                    for i in range(n)
                ]
            ).T
            ok = all(valid_angles(a) for a in states)
            row.update(
                solved=True, time_s=pool_s + solve_s, tip_path=_path_tip_length(scene, states), verified=ok
            )
        rows.append(row)
    return rows


# ---- ours ----


def ours(items, modes) -> list[dict]:
    """Our rows: each mode of `modes` (a controller preset, or `default`: the default method)
    on each scene alone, after a short warm-up run."""
    from manip.method.methods import method, preset, preset_control, solve
    from manip.scene.files import parse_scene

    rows = []
    for family, name, text in items:
        scene = parse_scene(text, f"<{name}>", name)
        for mode in modes:
            if mode == "default":
                solve([scene], method("default", {"budget": 50}))  # warm
                t0 = time.perf_counter()
                r = solve([scene], "default", keep=True).results[0]
            else:
                solve([scene], dataclasses.replace(preset_control(mode), budget=50))  # warm
                t0 = time.perf_counter()
                r = solve([scene], preset(mode), keep=True).results[0]
            wall = time.perf_counter() - t0
            solved = r.reached and not r.collided and (mode != "default" or not r.self_collided)
            rows.append(
                dict(
                    family=family,
                    scene=name,
                    planner=f"manip {mode}",
                    seed=0,
                    solved=bool(solved),
                    time_s=wall,
                    tip_path=_path_tip_length(scene, r.angles),
                    collided=r.collided,
                    self_collided=r.self_collided,
                    stage=r.stage,
                    status=r.status,
                )
            )
    return rows


def table(rows: list[dict]) -> str:
    out = [
        "| family | method | solved | median time to solution [s] | median tip path "
        "| ours (slide) / peer time |",
        "|---|---|---|---|---|---|",
    ]
    for family in FAMILIES:
        fam = [r for r in rows if r["family"] == family]
        if not fam:
            continue
        slide = {r["scene"]: r for r in fam if r["planner"] == "manip slide"}
        for method in dict.fromkeys(r["planner"] for r in fam):
            rs = [r for r in fam if r["planner"] == method]
            solved = [r for r in rs if r["solved"]]
            t = np.median([r["time_s"] for r in solved]) if solved else None
            tp = np.median([r["tip_path"] for r in solved]) if solved else None
            ratios = [
                slide[r["scene"]]["time_s"] / r["time_s"]
                for r in solved
                if r["scene"] in slide and slide[r["scene"]]["solved"] and not method.startswith("manip")
            ]
            ratio = f"{np.median(ratios):.3f}" if ratios else "-"
            out.append(
                f"| {family} | {method} | {len(solved)}/{len(rs)} | {t:.3g} | {tp:.4g} | {ratio} |"
                if solved
                else f"| {family} | {method} | 0/{len(rs)} | - | - | - |"
            )
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=5.0, help="per-query limit for the peer [s]")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--random", type=int, default=6, help="random fields")
    ap.add_argument("--families", default=",".join(FAMILIES))
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--out", default="tools/results/ompl.json")
    ap.add_argument(
        "--guided",
        type=float,
        default=0.0,
        metavar="GAP",
        help="goal state: the reachable sets' configuration keeping GAP (goal_configs.py), its time counted",
    )
    args = ap.parse_args(argv)
    families = args.families.split(",")
    items = problems(families, args.random)
    rows = ours(items, ["slide", "settle", "default"])
    planners = [p for p in args.planners.split(",") if p]
    if planners and importlib.util.find_spec("ompl") is None:
        print("compare_ompl: the ompl package is not installed: our rows only", file=sys.stderr)
        planners = []
    jobs = [(p, seed, items, args.time, args.guided) for p in planners for seed in range(args.seeds)]
    if jobs:
        with mp.get_context("spawn").Pool(2) as pool:
            for chunk in pool.imap_unordered(_peer_worker, jobs):
                rows += chunk
                print(f"{chunk[0]['planner']} seed {chunk[0]['seed']} done", file=sys.stderr, flush=True)
    bad = [r for r in rows if r.get("verified") is False]
    path = pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=1, default=float))
    print(table(rows))
    if bad:
        print(f"\n{len(bad)} peer solutions failed our re-check: {[(r['scene'], r['planner']) for r in bad]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
