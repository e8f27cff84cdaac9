"""The hairpin benchmark (paper §4.2, Fig. 13; docs/hairpin.md): the longest navigable link length.

    python tools/hairpin.py --width 50 --mode slide         # record + picture of the longest
    python tools/hairpin.py --width 40 --width 60 --width 80 --mode slide --mode paper
    python tools/hairpin.py --mode slide --mode slide-persist --lengths 45,46,47,48,49,49.5
    python tools/hairpin.py --mode slide --start bay --lengths 50,55,60,65,70  # an experiment
    python tools/hairpin.py --method default --start zigzag-left --width 40 --width 50 --width 60 --width 80

For each width and mode (a preset, `--mode`) or method (`--method`, manip.method.methods.solve: the
default method is what `manip.run` runs), every link length 5, 10, ..., 2w runs in one batch;
the longest that reached its goal with no collision is reported beside the paper's 35 (width
50), the turn-round bound sqrt((w - 2c)^2 + (w - c)^2) at c = m_min (tools/hairpin_bound.py)
and the geometric limit 2w, with the lengths that failed and those whose run had two links
of the arm touch (`self_collided`). The starts (`--start`): the controller's (`default`), the
zigzags of manip.scene.hairpin.hairpin_zigzag written into the scene (`zigzag-left`: left of the
divider; `zigzag-bay`: out of the right corridor; `zigzag`: along the route as far as the arm
needs, into the right corridor for long links), or `bay` (an experiment). A zigzag start
exists only for some lengths; the others are left out and listed. With the default start and
the full sweep the longest success's run record goes to tools/results/hairpin_w<W>_<how>.npz
and its picture to tools/figures/hairpin_w<W>_<how>.png; with a zigzag start and `--figure`,
the picture of the longest success beside that of the shortest failure goes to
tools/figures/hairpin_w<W>_<how>_<start>.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from manip.io.drawing import draw_run, save  # noqa: E402
from manip.io.record import record_arrays, save_npz_atomic  # noqa: E402
from manip.method.methods import METHOD_NAMES, PRESETS, preset, solve  # noqa: E402
from manip.scene import geometry  # noqa: E402
from manip.scene.hairpin import HAIRPIN_STARTS, hairpin  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def bay_start(scene, width: float) -> np.ndarray | None:
    """An experiment's start, not the benchmark's: links straight up the left corridor while
    their far joint stays a gap (2 m_max) below the divider's top, then each further link laid
    across the bay, the first direction (nearly horizontal first, toward the far side, then
    back) that keeps the gap from everything (geometry.chains_clear); None where none does."""
    n = scene.nlink
    length = scene.link_length[0]
    gap = 2.0 * scene.margin[1]
    top = 6.0 * width  # the divider's top (300 at width 50)
    angles: list[float] = []
    y = scene.base[1]
    while len(angles) < n and y + length < top - gap:
        angles.append(math.pi / 2)
        y += length
    slopes = np.radians(np.concatenate([np.arange(0, 80, 2), -np.arange(2, 30, 2)]))
    while len(angles) < n:
        tip = geometry.chain_joints(scene.base, scene.link_length[: len(angles)], np.array(angles))[-1]
        toward = 1 if tip[0] < width else -1  # the side of the bay the link should head for
        tried = [d if side > 0 else math.pi - d for side in (toward, -toward) for d in slopes]
        cand = np.array([angles + [th] for th in tried])
        part = scene.replace(link_length=scene.link_length[: len(angles) + 1])
        ok = np.flatnonzero(geometry.chains_clear(part, cand, gap=gap))
        if len(ok) == 0:
            return None
        angles.append(tried[ok[0]])
    return np.array(angles)


def turn_bound(width: float, clearance: float) -> float:
    """The longest link that can turn between forward and backward (docs/hairpin.md; checked by
    tools/hairpin_bound.py): sqrt((w - 2c)^2 + (w - c)^2)."""
    return math.hypot(width - 2.0 * clearance, width - clearance)


def scenes_for(width: float, lengths, start: str):
    """The hairpins of these lengths with this start, and the lengths it could not build."""
    if start in HAIRPIN_STARTS:
        built, missing = [], []
        for length in lengths:
            try:
                built.append((length, hairpin(width, length, start)))
            except ValueError:
                missing.append(length)
        return [length for length, _ in built], [sc for _, sc in built], missing
    scenes = [hairpin(width, length) for length in lengths]  # "bay": an experiment
    starts = [bay_start(sc, width) for sc in scenes]
    kept = [i for i, a in enumerate(starts) if a is not None]
    missing = [lengths[i] for i in range(len(lengths)) if i not in kept]
    return (
        [lengths[i] for i in kept],
        [dataclasses.replace(scenes[i], initial=starts[i]) for i in kept],
        missing,
    )


def sweep(
    width: float, mode: str, step: float = 5.0, keep: bool = False, lengths=None, start="default", method=None
):
    """Every link length step, 2 step, ..., 2w at this width (or `lengths`) in one batch;
    start "default" (the controller's, the benchmark), a zigzag (`HAIRPIN_STARTS`) or "bay"
    (`bay_start`, an experiment); lengths a start cannot build are left out. `method` (a
    method's name) runs instead of the preset `mode`.

    Returns (lengths, the run, reached-with-no-collision flags)."""
    lengths = lengths or [step * k for k in range(1, int(2 * width / step) + 1)]
    lengths, scenes, _ = scenes_for(width, lengths, start)
    run = solve(scenes, method, keep=keep) if method else solve(scenes, preset(mode), keep=keep)
    return lengths, run, [r.reached and not r.collided for r in run.results]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, action="append")
    ap.add_argument("--mode", action="append", choices=sorted(PRESETS), help="a preset")
    ap.add_argument("--method", action="append", choices=METHOD_NAMES, help="a method (default: manip.run's)")
    ap.add_argument("--step", type=float, default=5.0, help="link length step")
    ap.add_argument("--lengths", help="comma-separated link lengths instead of the steps")
    ap.add_argument("--start", choices=("bay", *HAIRPIN_STARTS), default="default", help="bay: an experiment")
    ap.add_argument("--figure", action="store_true", help="zigzag starts: longest success and first failure")
    args = ap.parse_args(argv)
    hows = [("method", m) for m in args.method or []] + [("mode", m) for m in args.mode or []]
    hows = hows or [("mode", "slide")]
    print(
        "| how | start | width | longest reached | paper | turn-round bound (c = m_min) | limit 2w "
        "| failed below the longest | reached with links touching | lengths without this start |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for kind, how in hows:
        for width in args.width or [50.0]:
            given = [float(x) for x in args.lengths.split(",")] if args.lengths else None
            everything = given or [args.step * k for k in range(1, int(2 * width / args.step) + 1)]
            missing = scenes_for(width, everything, args.start)[2] if args.start != "default" else []
            lengths, run, ok = sweep(
                width, how, args.step, keep=True, lengths=given, start=args.start,
                method=how if kind == "method" else None,
            )  # fmt: skip
            good = [length for length, g in zip(lengths, ok, strict=True) if g]
            longest = max(good, default=0.0)
            failed = [
                f"{length:g}" for length, g in zip(lengths, ok, strict=True) if not g and length < longest
            ]
            touched = [
                f"{length:g}"
                for length, g, r in zip(lengths, ok, run.results, strict=True)
                if g and r.self_collided
            ]
            paper = "35" if width == 50 else "-"
            bound = turn_bound(width, hairpin(width, 10.0).margin[0])
            print(
                f"| {how} | {args.start} | {width:g} | {longest:g} | {paper} | {bound:.1f} | {2 * width:g} "
                f"| {', '.join(failed) or '-'} | {', '.join(touched) or '-'} "
                f"| {', '.join(f'{x:g}' for x in missing) or '-'} |",
                flush=True,
            )
            for length, r in zip(lengths, run.results, strict=True):  # what the planner's run followed
                if r.stage == "plan" and r.planned:
                    print(f"  planned for link length {length:g}: reached ({r.planned})")
            tag = f"hairpin_w{width:g}_{how}"
            if longest and not args.lengths and args.start == "default":  # the benchmark's sweep only
                i = lengths.index(longest)
                out = pathlib.Path("tools/results") / f"{tag}.npz"
                out.parent.mkdir(parents=True, exist_ok=True)
                r = run.results[i]
                arrays = record_arrays(
                    r, run.settings_json(), int(run.field.iterations[i]), run.field_s, run.run_s
                )
                save_npz_atomic(out, **arrays)
                fig, ax = plt.subplots(figsize=(3.2, 8))
                draw_run(ax, run, i, poses=6, title=f"hairpin w {width:g}, links {longest:g}")
                save(fig, pathlib.Path("tools/figures") / f"{tag}.png", dpi=100)
                plt.close(fig)
            if args.figure and args.start != "default" and lengths:
                shown = [lengths.index(longest)] if longest else []
                first_fail = next((i for i, g in enumerate(ok) if not g and lengths[i] > longest), None)
                if first_fail is None:  # every length the start has reached: its first missing one
                    first_fail = next((i for i, g in enumerate(ok) if not g), None)
                shown += [first_fail] if first_fail is not None else []
                fig, axes = plt.subplots(1, 2, figsize=(6.4, 8), squeeze=False)
                for ax, i in zip(axes[0], shown, strict=False):
                    draw_run(ax, run, i, poses=6, title=f"w {width:g}, links {lengths[i]:g}, {args.start}")
                for ax in axes[0][len(shown) :]:
                    longer = [x for x in missing if x > longest]
                    ax.set_axis_off()
                    ax.set_title(
                        f"no {args.start} start for links of {longer[0]:g}" if longer else "", fontsize=9
                    )
                save(fig, pathlib.Path("tools/figures") / f"{tag}_{args.start}.png", dpi=100)
                plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
