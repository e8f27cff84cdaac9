"""The hairpin benchmark (paper §4.2, Fig. 13; SPEC §6): the longest navigable link length.

    python tools/hairpin.py --width 50 --mode slide         # record + picture of the longest
    python tools/hairpin.py --width 40 --width 60 --width 80 --mode slide --mode paper
    python tools/hairpin.py --mode slide --mode slide-persist --lengths 45,46,47,48,49,49.5
    python tools/hairpin.py --mode slide --start bay --lengths 50,55,60,65,70  # an experiment

For each width and mode, every link length 5, 10, ..., 2w runs in one batch; the longest that
reached its goal with no collision is reported beside the paper's 35 (width 50) and the
geometric limit 2w, with the lengths that failed. The longest success's run record goes to
tools/results/hairpin_w<W>_<mode>.npz and its picture to tools/figures/hairpin_w<W>_<mode>.png
(the full sweep with the default start only).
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

from manip import geometry  # noqa: E402
from manip.control import MODES, run_scenes  # noqa: E402
from manip.generate import hairpin  # noqa: E402
from manip.record import record_arrays, save_npz_atomic  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from plot_run import draw_run, save  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def bay_start(scene, width: float) -> np.ndarray | None:
    """An experiment's start, not the benchmark's: links straight up the left corridor while
    their far joint stays a gap (2 m_max) below the divider's top, then each further link laid
    across the bay, the first direction (nearly horizontal first, toward the far side, then
    back) that keeps the gap from everything (geometry.chains_clear); None where none does."""
    n = scene.nlink
    length = scene.link_length[0]
    gap = 2.0 * scene.margin[1]
    top = 6.0 * width  # the divider's top (SPEC §6: 300 at width 50)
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


def sweep(width: float, mode: str, step: float = 5.0, keep: bool = False, lengths=None, start="default"):
    """Every link length step, 2 step, ..., 2w at this width (or `lengths`) in one batch;
    start "default" (the controller's, the benchmark) or "bay" (`bay_start`, an experiment:
    lengths it cannot build are left out).

    Returns (lengths, the BatchRun, reached-with-no-collision flags)."""
    lengths = lengths or [step * k for k in range(1, int(2 * width / step) + 1)]
    scenes = [hairpin(width, length) for length in lengths]
    if start == "bay":
        starts = [bay_start(sc, width) for sc in scenes]
        kept = [i for i, a in enumerate(starts) if a is not None]
        lengths = [lengths[i] for i in kept]
        scenes = [dataclasses.replace(scenes[i], initial=starts[i]) for i in kept]
    run = run_scenes(scenes, MODES[mode], keep=keep)
    return lengths, run, [r.reached and not r.collided for r in run.results]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, action="append")
    ap.add_argument("--mode", action="append", choices=sorted(MODES))
    ap.add_argument("--step", type=float, default=5.0, help="link length step")
    ap.add_argument("--lengths", help="comma-separated link lengths instead of the steps")
    ap.add_argument(
        "--start", choices=("default", "bay"), default="default", help="bay: an experiment (bay_start)"
    )
    args = ap.parse_args(argv)
    print("| mode | width | longest reached | paper | limit 2w | failed below the longest |")
    print("|---|---|---|---|---|---|")
    for mode in args.mode or ["slide"]:
        for width in args.width or [50.0]:
            given = [float(x) for x in args.lengths.split(",")] if args.lengths else None
            lengths, run, ok = sweep(width, mode, args.step, keep=True, lengths=given, start=args.start)
            if args.start == "bay":
                print(f"(bay starts built for lengths {', '.join(f'{x:g}' for x in lengths)})")
            good = [length for length, g in zip(lengths, ok, strict=True) if g]
            longest = max(good, default=0.0)
            failed = [
                f"{length:g}" for length, g in zip(lengths, ok, strict=True) if not g and length < longest
            ]
            paper = "35" if width == 50 else "-"
            print(
                f"| {mode} | {width:g} | {longest:g} | {paper} | {2 * width:g} | {', '.join(failed) or '-'} |"
            )
            for i, plan in sorted(run.plans.items()):  # slide-route: what the planner did
                print(
                    f"  planned for link length {lengths[i]:g}: {plan.configurations} goal configuration(s), "
                    f"{plan.variants} route-field runs, {plan.seconds:.0f} s, "
                    + (f"reached ({plan.route})" if plan.reached else "none reached")
                )
            if longest and not args.lengths and args.start == "default":  # the benchmark's sweep only
                i = lengths.index(longest)
                tag = f"hairpin_w{width:g}_{mode}"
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
