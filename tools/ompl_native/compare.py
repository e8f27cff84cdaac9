"""Side by side with native OMPL (C++, OMPL 1.5) on manip's exact model, in one command.

    apt-get install -y libompl-dev ompl-demos g++
    python tools/ompl_native/compare.py                         # 5 s CPU a query, 3 seeds
    python tools/ompl_native/compare.py --seeds 1 --time 2 --scenes example1,horn_10
    python tools/ompl_native/compare.py --no-self               # links may cross each other

The planner is tools/ompl_native/plan.cpp, built on first use into a cache folder (`build`);
its docstring gives the model and the proof of its motion resolution. Each scene is written as
a text file (`scene_text`): envelope, base, links, start, goal point and tolerance, ellipses,
wall segments, and the check spacing d = min(half a grid cell, the smallest ellipse semi-axis)
(tools/compare_ompl.py's r); the planner keeps a skin of d / 2 from walls, the envelope's edge,
the ellipses (each scaled by 1 + (d / 2) / its smallest semi-axis) and, with self-contact on,
between non-neighbouring links, halving d until the start passes. The goal is the tip within
the scene's tolerance of the goal point; goal states (for the bidirectional planners'
second tree, and every planner's goal bias) come from a pool sampled before the query
(random smooth arms with the last two links solved analytically, and damped least squares on
the tip), at most 50 in at most 30 % of the limit, that CPU time counted; the horn's own goal
configuration (all links at pi - 0.001) goes in first, as in tools/compare_ompl.py.

One process per planner, seed and scene, `--jobs` at a time; each stops at `--time` seconds of
its own CPU time (pool included). Every returned path is re-checked by manip's exact verifier
(`manip.check_path`, the verifier's `verify_moving` with the base fixed: obstacles, walls, the envelope and
self-contact, neighbours folding anywhere along each straight motion) after each motion is cut
into steps that move no point more than d / 4, 2 states a step; a solution counts only if it
starts at the start, ends with the tip within tolerance and passes (self-contact included
unless --no-self). Beside each scene: the default method (`manip.run(scene)`), wall and CPU
time of the median of three runs after a warm-up run of the same scene, solved where it
reached with no collision and no self-contact.

Start: the scene's `arm.initial` if given, else the default run's start (its route zigzag or
"across" fold); with self-contact on, a start whose links touch is replaced by the "across"
fold (manip.control.start.default_start). Scenes: examples 1-3 and their mirror images
(manip.scene.generate.mirror), the hairpin, random fields (manip.random_scenes) and OMPL's horn at
10, 20, 30, 50 links (manip.scene.generate.horn_toml). Writes tools/results/ompl_native.json and
tools/results/ompl_native.md.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import hashlib
import json
import math
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
SOURCE = HERE / "plan.cpp"
RESULTS = HERE.parent / "results"
PLANNERS = ("RRTConnect", "KPIECE1", "BKPIECE1", "LBKPIECE1", "RRT", "STRIDE", "PDST")
HORNS = (10, 20, 30, 50)
INCLUDES = ("/usr/include/ompl-1.5", "/usr/include/eigen3")


def build_command(out: pathlib.Path) -> list[str]:
    """The one g++ command that builds plan.cpp into `out`."""
    incs = [f"-I{p}" for p in INCLUDES]
    return ["g++", "-O2", "-std=c++17", *incs, str(SOURCE), "-o", str(out), "-lompl"]


def missing() -> str | None:
    """Why plan.cpp cannot be built here (no g++, no OMPL headers or library), or None."""
    if shutil.which("g++") is None:
        return "g++ is not installed"
    if not pathlib.Path(INCLUDES[0], "ompl/base/spaces/SO2StateSpace.h").exists():
        return f"OMPL headers are not in {INCLUDES[0]} (apt-get install libompl-dev)"
    if not pathlib.Path(INCLUDES[1], "Eigen/Core").exists():
        return f"Eigen headers are not in {INCLUDES[1]}"
    libs = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib", "/usr/local/lib")
    if not any(pathlib.Path(d, "libompl.so").exists() for d in libs):
        return "libompl.so is not installed (apt-get install libompl-dev)"
    return None


def build(cache: str | os.PathLike | None = None) -> pathlib.Path:
    """The planner binary, built from plan.cpp into `cache` (default ~/.cache/manip-ompl-native)
    under the source's hash, so an edited source builds anew."""
    root = pathlib.Path(
        cache or os.environ.get("MANIP_OMPL_CACHE", pathlib.Path.home() / ".cache/manip-ompl-native")
    )
    digest = hashlib.sha256(SOURCE.read_bytes()).hexdigest()[:16]
    out = root / digest / "plan"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".{os.getpid()}")
        done = subprocess.run(build_command(tmp), capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"building plan.cpp failed:\n{done.stderr[-2000:]}")
        tmp.replace(out)
    return out


def spacing(scene) -> float:
    """The check spacing d of point displacement: min(half a grid cell, the smallest ellipse
    semi-axis) (tools/compare_ompl.py's r)."""
    r = 0.5 * scene.grid_spacing
    if scene.nobstacle:
        r = min(r, float(scene.obstacle_radii.min()))
    return r


def _num(x) -> str:
    return repr(float(x))


def scene_text(scene, start, goal_states=(), d: float | None = None) -> str:
    """The planner's scene file: one keyword a line, numbers as Python writes floats (exact)."""
    lines = [
        f"name {scene.name}",
        f"envelope {_num(scene.envelope_size[0])} {_num(scene.envelope_size[1])}",
        f"base {_num(scene.base[0])} {_num(scene.base[1])}",
        "links " + " ".join(map(_num, scene.link_length)),
        "start " + " ".join(map(_num, start)),
        f"goal {_num(scene.goal[0])} {_num(scene.goal[1])} {_num(scene.goal_tolerance)}",
        f"spacing {_num(spacing(scene) if d is None else d)}",
    ]
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        lines.append(f"ellipse {_num(c[0])} {_num(c[1])} {_num(r[0])} {_num(r[1])} {_num(a)}")
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        lines.append(f"wall {_num(a[0])} {_num(a[1])} {_num(b[0])} {_num(b[1])}")
    for g in goal_states:
        lines.append("goal_state " + " ".join(map(_num, g)))
    return "\n".join(lines) + "\n"


def check_states(binary, scene, angles, skin: float = 0.0, self_contact: bool = True) -> np.ndarray:
    """plan.cpp's `--check` of many states (m, nlink): what each touches, as bits (1 envelope,
    2 ellipse, 4 wall, 8 non-neighbour links, 16 folded neighbours), (m,) int."""
    angles = np.asarray(angles, float).reshape(-1, scene.nlink)
    with tempfile.TemporaryDirectory() as tmp:
        sp, st = pathlib.Path(tmp, "scene.txt"), pathlib.Path(tmp, "states.txt")
        sp.write_text(scene_text(scene, angles[0]))
        st.write_text(f"{len(angles)}\n" + "\n".join(" ".join(map(_num, a)) for a in angles) + "\n")
        cmd = [str(binary), str(sp), "--check", str(st), "--skin", _num(skin)]
        out = subprocess.run(
            cmd + ([] if self_contact else ["--no-self"]), check=True, capture_output=True, text=True
        )
    return np.array(out.stdout.split(), dtype=int)


def recheck(scene, path, d: float, self_contact: bool = True) -> tuple[bool, str]:
    """manip's exact check of a returned path (absolute angles, unwrapped): each motion cut
    into steps that move no point more than d / 4, the verifier's check at 2 states a step."""
    import manip

    path = np.asarray(path, float)
    dense = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        m = max(1, math.ceil(float(np.sum(scene.link_length * np.abs(b - a))) / (0.25 * d)))
        f = np.arange(1, m + 1)[:, None] / m
        dense.append(a + f * (b - a))
    dense = np.concatenate(dense)
    hit, self_hit = manip.check_path(scene, dense, substeps=2)
    if hit >= 0:
        return False, f"collides at state {hit} of {len(dense)}"
    if self_contact and self_hit >= 0:
        return False, f"links touch at state {self_hit} of {len(dense)}"
    return True, ""


def scenes(names: list[str] | None, nrandom: int) -> list:
    """The compared scenes: examples and their mirrors, the hairpin, random fields, horns."""
    import manip
    from manip.scene.files import parse_scene
    from manip.scene.generate import horn_toml, mirror

    out = []
    for name in ("example1", "example2", "example3"):
        sc = manip.load_scene(name)
        out += [sc, mirror(sc)]
    out.append(manip.load_scene("hairpin"))
    out += manip.random_scenes(nrandom, seed=0) if nrandom else []
    out += [parse_scene(horn_toml(n), f"<horn n={n}>") for n in HORNS]
    if names:
        out = [sc for sc in out if sc.name in names]
    return out


def default_row(scene) -> dict:
    """The default method on one scene: a warm-up run, then three timed runs; the median's wall
    and CPU time."""
    import manip

    try:
        manip.run(scene, settings={"budget": 50})
        runs = []
        for _ in range(3):
            w0, c0 = time.perf_counter(), time.process_time()
            r = manip.run(scene)
            runs.append((time.perf_counter() - w0, time.process_time() - c0))
        wall, cpu = sorted(runs)[1]
    except Exception as e:  # noqa: BLE001 - a scene with no start: its row says why
        return dict(solved=False, wall_s=None, cpu_s=None, status=f"{type(e).__name__}: {e}", start=None)
    solved = bool(r.reached and not r.collided and not r.self_collided)
    return dict(
        solved=solved, wall_s=wall, cpu_s=cpu, status=r.status, stage=r.stage, start=np.asarray(r.initial)
    )


def start_of(scene, default_start, self_contact: bool = True) -> np.ndarray:
    """The planner's start: arm.initial, else the default run's, else the "across" fold; with
    self-contact on, the "across" fold where the chosen one has links touching."""
    from manip.control.start import default_start as fold
    from manip.scene.geometry import chain_self_contact

    start = scene.initial if scene.initial is not None else default_start
    if start is None or (
        self_contact and chain_self_contact(scene.base, scene.link_length, start) is not None
    ):
        start = fold(scene, scene.goal - scene.base, "across")
    return np.asarray(start, float)


def _query(binary, text: str, planner: str, seed: int, limit: float, self_contact: bool) -> dict:
    with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
        f.write(text)
    try:
        cmd = [str(binary), f.name, "--planner", planner, "--seed", str(seed), "--time", str(limit)]
        if not self_contact:
            cmd.append("--no-self")
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=10 * limit + 60)
        if out.returncode != 0:
            return dict(
                planner=planner, seed=seed, solved=False, status=f"exit {out.returncode}: {out.stderr[-300:]}"
            )
        return json.loads(out.stdout)
    except subprocess.TimeoutExpired:
        return dict(planner=planner, seed=seed, solved=False, status="wall-clock timeout")
    finally:
        os.unlink(f.name)


def _cell(rows: list[dict]) -> tuple[int, float | None]:
    ok = [r["cpu_s"] for r in rows if r["verified"]]
    return len(ok), (statistics.median(ok) if ok else None)


def table(result: dict) -> str:
    """Markdown: per scene the default's verdict and time, then per planner solved/runs and
    median CPU seconds of the verified solutions, and the best planner."""
    planners = result["planners"]
    head = "| scene | links | default: solved, wall s (CPU s) | best native | " + " | ".join(planners) + " |"
    out = [head, "|" + "---|" * (4 + len(planners))]
    for sc in result["scenes"]:
        d = sc["default"]
        dflt = (
            f"{'yes' if d['solved'] else 'no'}, {d['wall_s']:.2f} ({d['cpu_s']:.2f})"
            if d["wall_s"]
            else d["status"]
        )
        cells, best = [], None
        for p in planners:
            rows = [q for q in sc["queries"] if q["planner"] == p]
            k, med = _cell(rows)
            cells.append(f"{k}/{len(rows)}, {med:.3g} s" if med is not None else f"0/{len(rows)}")
            if k and (best is None or (k, -med) > (best[1], -best[2])):
                best = (p, k, med, len(rows))
        b = f"{best[0]} {best[1]}/{best[3]}, {best[2]:.3g} s" if best else "none"
        out.append(f"| {sc['scene']} | {sc['links']} | {dflt} | {b} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time", type=float, default=5.0, help="CPU seconds a query (goal pool included)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--random", type=int, default=3, help="random fields (manip.random_scenes, seeds 0..)")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--scenes", default="", help="comma-separated scene names (default: all)")
    ap.add_argument("--jobs", type=int, default=2, help="planner processes at once")
    ap.add_argument("--no-self", action="store_true", help="links may touch each other")
    ap.add_argument("--no-default", action="store_true", help="skip the default method's runs")
    ap.add_argument("--out", default=str(RESULTS / "ompl_native"), help="writes OUT.json and OUT.md")
    args = ap.parse_args(argv)
    why = missing()
    if why:
        print(f"compare: {why}", file=sys.stderr)
        return 2
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    binary = build()
    self_contact = not args.no_self
    planners = [p for p in args.planners.split(",") if p]
    todo = scenes([s for s in args.scenes.split(",") if s] or None, args.random)
    items = []
    for sc in todo:
        dflt = (
            dict(solved=False, wall_s=None, cpu_s=None, status="not run", start=None)
            if args.no_default
            else default_row(sc)
        )
        start = start_of(sc, dflt.pop("start"), self_contact)
        goals = [np.full(sc.nlink, math.pi - 0.001)] if sc.name.startswith("horn_") else []
        d = spacing(sc)
        items.append((sc, dflt, start, d, scene_text(sc, start, goals, d)))
        print(f"{sc.name}: default {dflt['status']} {dflt['wall_s']}", file=sys.stderr, flush=True)
    jobs = [(k, p, seed) for k in range(len(items)) for p in planners for seed in range(args.seeds)]
    answers: dict = {}
    t0 = time.perf_counter()
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        futures = {
            pool.submit(_query, binary, items[k][4], p, seed, args.time, self_contact): (k, p, seed)
            for k, p, seed in jobs
        }
        for fut in concurrent.futures.as_completed(futures):
            answers[futures[fut]] = fut.result()
    plan_s = time.perf_counter() - t0
    result = dict(
        time_s=args.time,
        seeds=args.seeds,
        self_contact=self_contact,
        planners=planners,
        plan_wall_s=plan_s,
        scenes=[],
    )
    bad = []
    for k, (sc, dflt, start, d, _) in enumerate(items):
        queries = []
        for p in planners:
            for seed in range(args.seeds):
                q = answers[(k, p, seed)]
                path = q.pop("path", [])
                q["verified"], q["why"] = False, ""
                if q.get("solved"):
                    p_ = np.asarray(path, float)
                    tip = np.linalg.norm(
                        sc.base
                        + np.array([sc.link_length @ np.cos(p_[-1]), sc.link_length @ np.sin(p_[-1])])
                        - sc.goal
                    )
                    if np.max(np.abs(p_[0] - start)) > 1e-9:
                        q["why"] = "does not start at the start"
                    elif tip > sc.goal_tolerance:
                        q["why"] = f"tip {tip:.3g} from the goal"
                    else:
                        q["verified"], q["why"] = recheck(sc, p_, q["spacing"], self_contact)
                    if not q["verified"]:
                        bad.append((sc.name, p, seed, q["why"]))
                    q["states"] = len(path)
                queries.append(q)
        result["scenes"].append(
            dict(
                scene=sc.name, links=sc.nlink, spacing=d, start=start.tolist(), default=dflt, queries=queries
            )
        )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=1, default=float))
    md = table(result)
    command = " ".join(["python tools/ompl_native/compare.py", *(sys.argv[1:] if argv is None else argv)])
    note = (
        f"{args.seeds} seeds, {args.time:g} s CPU a query, self-contact {'on' if self_contact else 'off'}; "
        f"cells: verified solutions / runs, median CPU s (goal pool included). `{command}`"
    )
    out.with_suffix(".md").write_text(note + "\n\n" + md + "\n")
    print(md)
    if bad:
        print(f"\n{len(bad)} solutions failed the re-check: {bad}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
