"""Every mode on the same scenes, in one command: the examples, the hairpin, random fields.

    python tools/modes.py                       # all modes, 1000 random fields (a few minutes)
    python tools/modes.py --random 200 --mode paper --mode slide
    python tools/modes.py --mode slide-route --random 0 --no-hairpin   # the planner, examples only

slide-route is not in the default list: it plans for every scene slide-persist-stride misses, about
a minute each (`manip batch --random 1000 --set stages=persist,plan` measures it on random fields).

Prints markdown tables and writes tools/results/modes.json:
- examples 1 (reconstruction), 2 and 3 with the paper's parameters (grid 100, 7 sweeps, the
  scene's d_theta and margins, 14 control points): reached, collided (exact verifier),
  increments, minimum clearance, field and run time (each example alone, warm cache);
- Fig. 9d's contrast: settling alone with a 100-iteration field;
- hairpin (docs/hairpin.md) at widths 40, 50, 60, 80: every link length 5, 10, ... 2w in one batch;
  the longest that reached with no collision (and whether any shorter one failed);
- random fields (manip.scene.generate.random_scene, seeds 0..N-1): reach rate, collisions, stalls,
  median increments of the reached, runs/s of the whole batch.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np
import warp as wp

from manip.method.methods import PRESETS, preset, preset_control, solve
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import RANDOM_STARTS, random_scene
from manip.scene.hairpin import hairpin, hairpin_lengths

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


EXAMPLES = ["example1", "example2", "example3"]
WIDTHS = [40, 50, 60, 80]


def examples(mode: str, iterations: int | None = None) -> list[dict]:
    rows = []
    for name in EXAMPLES:
        scene = load_scene(packaged_scene_path(name))
        if iterations is not None:
            scene = scene.replace(iterations=iterations)
        solve([scene], dataclasses.replace(preset_control(mode), budget=200))  # warm the kernels
        run = solve([scene], preset(mode))
        r = run.results[0]
        rows.append(
            dict(
                scene=name,
                mode=mode,
                iterations=scene.iterations,
                status=r.status,
                reached=r.reached,
                collided=r.collided,
                increments=r.increments,
                tip_error=r.tip_error,
                min_clearance=r.min_clearance,
                field_s=run.field_s,
                run_s=run.run_s,
            )
        )
    return rows


def hairpins(mode: str, widths=WIDTHS) -> list[dict]:
    rows = []
    for w in widths:
        t0 = time.perf_counter()
        lengths = hairpin_lengths(float(w))
        run = solve([hairpin(float(w), length) for length in lengths], preset(mode))
        ok = [r.reached and not r.collided for r in run.results]
        longest = max((length for length, good in zip(lengths, ok, strict=True) if good), default=0)
        first_fail = next((length for length, good in zip(lengths, ok, strict=True) if not good), None)
        rows.append(
            dict(
                mode=mode,
                width=w,
                longest=longest,
                first_failure=first_fail,
                collided=sum(r.collided for r in run.results),
                reached=[lg for lg, g in zip(lengths, ok, strict=True) if g],
                wall_s=time.perf_counter() - t0,
            )
        )
    return rows


def randoms(mode: str, n: int, start: str = "route") -> dict:
    scenes = [random_scene(seed, start=start) for seed in range(n)]
    run = solve(scenes, preset(mode))
    res = run.results
    reached = [r for r in res if r.reached]
    return dict(
        mode=mode,
        n=n,
        reached=len(reached),
        collided=sum(r.collided for r in res),
        stalled=sum(r.status in ("stalled", "frozen") for r in res),
        frozen=sum(r.status == "frozen" for r in res),
        budget=sum(r.status == "budget" for r in res),
        other=sum(r.status not in ("reached", "stalled", "frozen", "budget") for r in res),
        median_increments=float(np.median([r.increments for r in reached])) if reached else None,
        runs_per_s=n / (run.field_s + run.run_s),
        field_s=run.field_s,
        run_s=run.run_s,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", action="append", choices=sorted(PRESETS))
    ap.add_argument("--random", type=int, default=1000, help="random fields (0: skip)")
    ap.add_argument("--no-hairpin", action="store_true")
    ap.add_argument("--widths", default=",".join(map(str, WIDTHS)), help="hairpin widths, e.g. 50")
    ap.add_argument("--out", default="tools/results/modes.json")
    ap.add_argument("--start", choices=RANDOM_STARTS, default="route", help="the random fields' start")
    args = ap.parse_args(argv)
    modes = args.mode or [
        "settle",
        "paper",
        "slide-eq6",
        "slide",
        "slide-follow",
        "slide-shake",
        "slide-persist",
        "slide-explore",
    ]
    widths = [int(w) for w in args.widths.split(",")]
    out = {"examples": [], "fig9d": [], "hairpin": [], "random": []}
    for mode in modes:
        out["examples"] += examples(mode)
        print(f"[{mode}] examples done", file=sys.stderr, flush=True)
        if not args.no_hairpin:
            out["hairpin"] += hairpins(mode, widths)
            print(f"[{mode}] hairpins done", file=sys.stderr, flush=True)
        if args.random:
            out["random"].append(randoms(mode, args.random, args.start))
            print(f"[{mode}] random done", file=sys.stderr, flush=True)
    if "settle" in modes:
        out["fig9d"] = examples("settle", iterations=100)
    path = pathlib.Path(args.out)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, default=float))

    head = (
        "| example | mode | reached | collided | increments | tip error | min clearance | field ms | run ms |"  # noqa: E501
    )
    print("\n" + head)
    print("|---|---|---|---|---|---|---|---|---|")
    for r in out["examples"] + [dict(r, mode="settle, 100 it (Fig. 9d)") for r in out["fig9d"]]:
        print(
            f"| {r['scene']} | {r['mode']} | {'yes' if r['reached'] else r['status']} | "
            f"{'YES' if r['collided'] else 'no'} | {r['increments']} | {r['tip_error']:.1f} | "
            f"{r['min_clearance']:.2f} | {r['field_s'] * 1e3:.0f} | {r['run_s'] * 1e3:.0f} |"
        )
    if out["hairpin"]:
        print("\n| mode | " + " | ".join(f"width {w}" for w in widths) + " |")
        print("|---|" + "---|" * len(widths))
        for mode in modes:
            cells = []
            for r in out["hairpin"]:
                if r["mode"] == mode:
                    note = (
                        f" (fails at {r['first_failure']:g})"
                        if r["first_failure"] and r["first_failure"] < r["longest"]
                        else ""
                    )
                    col = f", {r['collided']} collided" if r["collided"] else ""
                    cells.append(f"{r['longest']:g}{note}{col}")
            print(f"| {mode} | " + " | ".join(cells) + " |")
    if out["random"]:
        print("\n| mode | scenes | reached | collided | stalled (frozen) | median increments | runs/s |")
        print("|---|---|---|---|---|---|---|")
        for r in out["random"]:
            med = f"{r['median_increments']:.0f}" if r["median_increments"] is not None else "-"
            print(
                f"| {r['mode']} | {r['n']} | {100 * r['reached'] / r['n']:.1f} % | {r['collided']} | "
                f"{r['stalled']} ({r.get('frozen', 0)}) | {med} | {r['runs_per_s']:.0f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
