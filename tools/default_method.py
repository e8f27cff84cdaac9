"""The default method measured on everything, in one command: examples and their mirror images,
the hairpin, random and held-out random fields, and batch throughput against the fast stage.

    python tools/default_method.py                                # all of it (about 10 minutes)
    python tools/default_method.py --only examples
    python tools/default_method.py --only random --seeds 0 --seeds 10000 --random 1000
    python tools/default_method.py --only throughput --rounds 3

Prints markdown tables and writes tools/results/default_method.json:
- examples 1-3 and their mirror images (manip.scene.generate.mirror), each alone after a warm-up: the
  stage that reached, increments, collisions (exact verifier), field + run time;
- the hairpin at widths 40, 50, 60, 80: every link length 5, 10, ..., 2w, each alone (a length
  for which no default start exists is not run); the longest reached with no collision;
- OMPL's horn (manip.scene.generate.horn) for 10, 20, 30 and 50 links, each alone after a warm-up: the
  stage that reached, increments, collided, the first increment at which links touch each other
  (which OMPL's benchmark counts invalid; '-' where none do), the whole method's wall and CPU time
  and the shape stage's wall time, each the best of 3 runs;
- random fields from each --seeds S (seeds S .. S + N - 1), written with the --start given (the
  route zigzag, or `across`: the fold at the base): reached by stage, collisions, the scenes no
  stage reached (their seeds), and the reach of each kind of start;
- throughput: `manip batch --random N` end to end (generation, fields, every stage, the CSV), the
  default against the fast stage alone (`--set stages=fast`), alternating, `--rounds` times;
  runs/s and the ratio, median over rounds.
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import statistics
import tempfile
import time

import numpy as np
import warp as wp

from manip.cli import main as manip_main
from manip.control.start import StartError, start_shape
from manip.method.methods import method, solve
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import RANDOM_STARTS, horn, mirror, random_scene
from manip.scene.hairpin import hairpin, hairpin_lengths

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

RESULTS = pathlib.Path(__file__).parent / "results"
WIDTHS = (40, 50, 60, 80)
HORNS = (10, 20, 30, 50)


def examples() -> list[dict]:
    rows = []
    solve([load_scene(packaged_scene_path("example2"))], method("default", {"budget": 50}))  # warm up
    for name in ("example1", "example2", "example3"):
        scene = load_scene(packaged_scene_path(name))
        for sc in (scene, mirror(scene)):
            t0 = time.perf_counter()
            run = solve([sc], "default")
            wall = time.perf_counter() - t0
            r = run.results[0]
            rows.append(
                dict(
                    scene=sc.name,
                    reached=r.reached,
                    collided=r.collided,
                    self_collided=r.self_collided,
                    status=r.status,
                    stage=r.stage,
                    variant=r.planned,
                    increments=r.increments,
                    tip_error=r.tip_error,
                    min_clearance=r.min_clearance,
                    field_ms=1e3 * run.field_s,
                    run_ms=1e3 * run.run_s,
                    wall_ms=1e3 * wall,
                    stage_s=run.stage_s,
                )  # fmt: skip
            )
            print(
                f"  {sc.name}: {r.status} ({r.stage}) in {r.increments} increments, {wall:.2f} s", flush=True
            )
    return rows


def hairpins(step: float = 5.0) -> list[dict]:
    rows = []
    for width in WIDTHS:
        lengths = hairpin_lengths(width, step)
        t0 = time.perf_counter()
        results, unstarted = [], []
        for length in lengths:  # alone: a length with no default start is not run (StartError)
            try:
                results.append(solve([hairpin(width, length)], "default").results[0])
            except StartError:
                results.append(None)
                unstarted.append(length)
        ok = [r is not None and r.reached and not r.collided and not r.self_collided for r in results]
        longest = max((length for length, good in zip(lengths, ok, strict=True) if good), default=0.0)
        failed = [length for length, good in zip(lengths, ok, strict=True) if not good and length < longest]
        collided = sum(r.collided for r in results if r is not None)
        touching = sum(r.self_collided for r in results if r is not None)
        stages = collections.Counter(r.stage for r, good in zip(results, ok, strict=True) if good)
        rows.append(
            dict(
                width=width,
                longest=longest,
                failed_below=failed,
                collided=collided,
                self_collided=touching,
                stages=dict(stages),
            )  # fmt: skip
        )
        print(f"  width {width}: longest {longest:g} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return rows


def horns() -> list[dict]:
    rows = []
    solve([horn(10)], "default")  # warm up
    for n in HORNS:
        walls, cpus, shapes = [], [], []
        for _ in range(3):  # the best of 3: the machine is shared
            t0, c0 = time.perf_counter(), time.process_time()
            r = solve([horn(n)], "default").results[0]
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            shapes.append(r.stage_s.get("shape", np.nan))
        rows.append(
            dict(
                n=n,
                reached=r.reached,
                collided=r.collided,
                self_collided=r.self_collided,
                self_collided_at=r.self_collided_at,
                stage=r.stage,
                planned=r.planned,
                increments=r.increments,
                seconds=min(walls),
                cpu_s=min(cpus),
                shape_s=None if np.isnan(min(shapes)) else min(shapes),
            )  # fmt: skip
        )
        print(f"  horn {n}: {r.status} ({r.stage}), self-contact from {r.self_collided_at}", flush=True)
    return rows


def random_fields(seed: int, n: int, start: str = "route", chunk: int = 250) -> dict:
    stages: collections.Counter = collections.Counter()
    missed, collided, touching, statuses = [], 0, 0, collections.Counter()
    starts: dict = {}  # the start's fold shape: [scenes, reached]
    t0 = time.perf_counter()
    for first in range(seed, seed + n, chunk):
        scenes = [random_scene(s, start=start) for s in range(first, min(first + chunk, seed + n))]
        run = solve(scenes, "default")
        for sc, r in zip(scenes, run.results, strict=True):
            collided += r.collided
            touching += r.self_collided
            kind = starts.setdefault(start_shape(sc), [0, 0])
            kind[0] += 1
            kind[1] += bool(r.reached and not r.collided and not r.self_collided)
            if r.reached and not r.collided and not r.self_collided:
                stages[r.stage] += 1
            else:
                missed.append(int(sc.name.split("_")[-1]))
                statuses[r.status] += 1
    reached = sum(stages.values())
    out = dict(
        seeds=[seed, seed + n - 1], n=n, reached=reached, collided=collided, self_collided=touching,
        stages=dict(stages), starts={k: dict(scenes=v[0], reached=v[1]) for k, v in sorted(starts.items())},
        missed=missed, missed_status=dict(statuses), seconds=time.perf_counter() - t0,
    )  # fmt: skip
    print(
        f"  seeds {seed}-{seed + n - 1}: {reached} reached, {collided} collided, {touching} with links"
        f" touching, stages {dict(stages)}; reached by start fold (scenes, reached)"
        f" {dict(sorted(starts.items()))}",
        flush=True,
    )
    return out


def _batch_rate(n: int, extra: list[str]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "r.csv"
        t0 = time.perf_counter()
        code = manip_main(["batch", "--random", str(n), "--out", str(out), "--quiet", *extra])
        wall = time.perf_counter() - t0
        assert code == 0
    return n / wall


def throughput(n: int, rounds: int) -> dict:
    _batch_rate(50, [])  # warm the kernels of every stage
    default, fast = [], []
    for _ in range(rounds):
        default.append(_batch_rate(n, []))
        fast.append(_batch_rate(n, ["--set", "stages=fast"]))
        print(f"  default {default[-1]:.0f} runs/s, fast stage alone {fast[-1]:.0f} runs/s", flush=True)
    ratios = [d / f for d, f in zip(default, fast, strict=True)]
    return dict(
        n=n, default=default, fast=fast, ratio=ratios,
        default_median=statistics.median(default), fast_median=statistics.median(fast),
        ratio_median=statistics.median(ratios),
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--only", action="append", choices=("examples", "hairpin", "horn", "random", "throughput")
    )
    ap.add_argument("--random", type=int, default=1000, help="random fields a seed set")
    ap.add_argument("--seeds", type=int, action="append", help="first seed of a set (default 0 and 10000)")
    ap.add_argument("--rounds", type=int, default=3, help="throughput rounds")
    ap.add_argument(
        "--start", choices=RANDOM_STARTS, default="route", help="the random fields' start (random_scene)"
    )
    ap.add_argument("--out", default=str(RESULTS / "default_method.json"))
    args = ap.parse_args()
    parts = args.only or ["examples", "hairpin", "horn", "random", "throughput"]
    out = pathlib.Path(args.out)
    report = json.loads(out.read_text()) if out.exists() else {}
    if "examples" in parts:
        print("examples:")
        report["examples"] = examples()
        print(
            "\n| scene | reached | stage | increments | collided | field + run [ms] |"
            "\n|---|---|---|---|---|---|"
        )
        for r in report["examples"]:
            stage = r["stage"] + (f" ({r['variant']})" if r["variant"] else "")
            print(
                f"| {r['scene']} | {'yes' if r['reached'] else r['status']} | {stage} | {r['increments']} | "
                f"{r['collided']} | {r['field_ms'] + r['run_ms']:.0f} |"
            )
    if "hairpin" in parts:
        print("hairpin:")
        report["hairpin"] = hairpins()
        print("\n| width | longest link | shorter ones missed | collided |\n|---|---|---|---|")
        for r in report["hairpin"]:
            print(f"| {r['width']} | {r['longest']:g} | {r['failed_below'] or '-'} | {r['collided']} |")
    if "horn" in parts:
        print("OMPL's horn:")
        report["horn"] = horns()
        print("\n| n | reached | stage | increments | collided | links touch from | time, CPU | shape [s] |")
        print("|---|---|---|---|---|---|---|---|")
        for r in report["horn"]:
            cross = r["self_collided_at"] if r["self_collided"] else "-"
            shape = f"{r['shape_s']:.3f}" if r["shape_s"] is not None else "-"
            head = f"| {r['n']} | {r['reached']} | {r['stage']} | {r['increments']}"
            print(f"{head} | {r['collided']} | {cross} | {r['seconds']:.3f}, {r['cpu_s']:.3f} | {shape} |")
    if "random" in parts:
        print("random fields:")
        report["random"] = [random_fields(s, args.random, args.start) for s in (args.seeds or [0, 10000])]
        print("\n| seeds | reached | by stage | collided | missed |\n|---|---|---|---|---|")
        for r in report["random"]:
            print(
                f"| {r['seeds'][0]}-{r['seeds'][1]} | {r['reached']} ({100 * r['reached'] / r['n']:.1f} %) | "
                f"{r['stages']} | {r['collided']} | {r['missed']} |"
            )
    if "throughput" in parts:
        print("throughput:")
        t = report["throughput"] = throughput(args.random, args.rounds)
        print(
            f"\nmanip batch --random {t['n']}: default {t['default_median']:.0f} runs/s, fast stage alone "
            f"{t['fast_median']:.0f} runs/s, ratio {t['ratio_median']:.2f} (median of {args.rounds})"
        )
    out.parent.mkdir(exist_ok=True)
    out.write_text(
        json.dumps(report, indent=1, default=lambda x: x.tolist() if isinstance(x, np.ndarray) else x)
    )


if __name__ == "__main__":
    main()
