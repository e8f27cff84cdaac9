"""Controller speed: scene-increments per second, batch 1 / 100 / 1000, and Example 2 alone.

    python tools/bench_control.py            # about a minute on 2 cores
    python tools/bench_control.py --ablate   # where an increment's time goes, random fields
    python tools/bench_control.py --ablate --mode slide-fast
    python tools/bench_control.py --single --mode slide-fast   # one thread, best of 6
    python tools/bench_control.py --single --mode slide-fast --self-all   # self-contact all along
    python tools/bench_control.py --single --hairpin 5 --self-all   # 8 hairpin arms of 150 links

Batches of perturbed copies of Example 2 (6 links, 4 obstacles; each obstacle centre moved by
up to 10 units, seeded), every scene held running for a fixed number of increments (stall and
budget out of the way), the verifier included. Throughput = increments done / wall time of the
increment loop (fields excluded; they are bench_field.py's). Ratios are against batch 1 in the
same process. The target: 1,000,000 scene-increments/s at batch 1000.
Example 2 as a single run: wall time of `solve` (field + run) with a warm kernel cache.
--self-all: the verifier's self-contact test keeps testing after a run's first contact (the
default start crosses itself, so a run's test otherwise ends at its start): the cost a run that
never touches itself pays; results the same (a tree without the test ignores it).
--hairpin L: --single on 8 copies of the width-50 hairpin with links of L (ceil(750 / L) links)
instead of the random fields: long arms.
--ablate: slide (or the first --mode) on random fields (seeds 0..N-1), each held running for
512 increments, with one part of the increment cut at a time (verifier sub-steps 4 -> 1, net advancement steps
4 -> 1, projection sweeps 8 -> 1, control points 14 -> 4), each against the whole increment in
the same process; the saving says what that part costs. Results differ between the rows.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import warp as wp

from manip.method.methods import PRESETS, preset, preset_control, solve
from manip.scene.files import load_scene, packaged_scene_path

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def perturbed(n: int, seed: int = 0):
    base = load_scene(packaged_scene_path("example2"))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        centre = base.obstacle_center + rng.uniform(-10, 10, base.obstacle_center.shape)
        out.append(dataclasses.replace(base, obstacle_center=centre))
    return out


def throughput(mode: str, n: int, increments: int) -> float:
    control = dataclasses.replace(preset_control(mode), budget=increments, stall=10**9)  # the step alone
    scenes = perturbed(n)
    solve(scenes[:1], dataclasses.replace(control, budget=10))  # compile / warm
    run = solve(scenes, control)
    done = sum(r.increments for r in run.results)
    return done / run.run_s


def ablate(n: int, mode: str = "slide") -> None:
    from manip.scene.generate import random_scene

    scenes = [random_scene(seed) for seed in range(n)]
    few_points = [sc.replace(control_points=4) for sc in scenes]
    base = dataclasses.replace(preset_control(mode), budget=512, stall=10**9, freeze=0)
    cuts = [
        ("whole increment", {}, scenes),
        ("verifier sub-steps 4 -> 1", {"substeps": 1}, scenes),
        ("net advancement steps 4 -> 1", {"advance": 1}, scenes),
        ("projection sweeps 8 -> 1", {"sweeps": 1}, scenes),
        ("control points 14 -> 4", {}, few_points),
    ]
    solve(scenes[:2], base)  # compile / warm
    print(f"\n| {mode}, {n} random fields, 512 increments | scene-increments/s | time vs whole |")
    print("|---|---|---|")
    whole = None
    for name, changes, batch in cuts:
        run = solve(batch, dataclasses.replace(base, **changes))
        rate = sum(r.increments for r in run.results) / run.run_s
        whole = whole or rate
        print(f"| {name} | {rate:,.0f} | {whole / rate:.2f} |", flush=True)


def self_all(ctl, watch) -> None:
    """solve's on_start hook: the self-contact test keeps testing after a run's first contact
    (kernels/verify.py Check.self_all); a tree without the test is left as it is."""
    if hasattr(ctl.check, "self_all"):
        ctl.check.self_all = 1


def single(
    mode: str, n: int = 150, increments: int = 400, rounds: int = 6, hook=None, hairpin: float | None = None
) -> None:
    """One thread, random fields 0..n-1 (or 8 hairpins with links of `hairpin`) held running for
    `increments`, best of `rounds`: the steadiest figure this machine gives, for comparing a
    kernel before and after a change."""
    from manip.scene.generate import random_scene
    from manip.scene.hairpin import hairpin as hairpin_scene

    if hairpin is None:
        scenes = [random_scene(seed) for seed in range(n)]
        what = f"{n} random fields"
    else:
        scenes = [hairpin_scene(50.0, hairpin)] * 8
        what = f"8 hairpins of {scenes[0].nlink} links"
    control = dataclasses.replace(preset_control(mode), budget=increments, stall=10**9, freeze=0, threads=1)
    solve(scenes[:2], control, on_start=hook)  # compile / warm
    best = 0.0
    for _ in range(rounds):
        run = solve(scenes, control, on_start=hook)
        best = max(best, sum(r.increments for r in run.results) / run.run_s)
    print(
        f"| {mode} | {what} x {increments} increments | one thread, best of {rounds} "
        f"| {best:,.0f} scene-increments/s | {1e6 / best:.2f} us an increment |"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--increments", type=int, default=1024)
    ap.add_argument("--mode", action="append", choices=sorted(PRESETS))
    ap.add_argument("--ablate", type=int, nargs="?", const=1000, metavar="N", help="the ablation table only")
    ap.add_argument("--single", action="store_true", help="the one-thread best-of-6 figure only")
    ap.add_argument("--self-all", action="store_true", help="with --single: self-contact tested all along")
    ap.add_argument("--hairpin", type=float, metavar="L", help="with --single: 8 hairpins, links of L")
    args = ap.parse_args(argv)
    if (args.self_all or args.hairpin) and not args.single:
        ap.error("--self-all and --hairpin need --single")
    if args.hairpin is not None and not (0 < args.hairpin <= 100):
        ap.error(f"--hairpin must lie in (0, 100], got {args.hairpin}")
    if args.single:
        single(
            (args.mode or ["slide-fast"])[0], hook=self_all if args.self_all else None, hairpin=args.hairpin
        )
        return 0
    if args.ablate:
        ablate(args.ablate, (args.mode or ["slide"])[0])
        return 0
    modes = args.mode or ["paper", "slide"]
    print("| mode | batch | scene-increments/s | vs batch 1 |")
    print("|---|---|---|---|")
    for mode in modes:
        one = None
        for n in (1, 100, 1000):
            rate = throughput(mode, n, args.increments)
            one = one or rate
            print(f"| {mode} | {n} | {rate:,.0f} | {rate / one:.1f}x |", flush=True)
    scene = load_scene(packaged_scene_path("example2"))
    print("\n| Example 2 alone | result | increments | field ms | run ms | total ms |")
    print("|---|---|---|---|---|---|")
    for mode in modes:
        solve([scene], preset(mode))  # warm
        t0 = time.perf_counter()
        run = solve([scene], preset(mode))
        total = time.perf_counter() - t0
        r = run.results[0]
        print(
            f"| {mode} | {r.status} | {r.increments} | {run.field_s * 1e3:.0f} | {run.run_s * 1e3:.0f} | "
            f"{total * 1e3:.0f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
