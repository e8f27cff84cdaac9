"""The hairpin benchmark (paper §4.2, Fig. 13; SPEC §6): the longest navigable link length.

    python tools/hairpin.py --width 50 --mode slide         # record + picture of the longest
    python tools/hairpin.py --width 40 --width 60 --width 80 --mode slide --mode paper

For each width and mode, every link length 5, 10, ..., 2w runs in one batch; the longest that
reached its goal with no collision is reported beside the paper's 35 (width 50) and the
geometric limit 2w, with the lengths that failed. The longest success's run record goes to
tools/results/hairpin_w<W>_<mode>.npz and its picture to tools/figures/hairpin_w<W>_<mode>.png.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import warp as wp  # noqa: E402

from manip.control import MODES, run_scenes  # noqa: E402
from manip.generate import hairpin  # noqa: E402
from manip.record import record_arrays, save_npz_atomic  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from plot_run import draw_run  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def sweep(width: float, mode: str, step: float = 5.0, keep: bool = False):
    """Every link length step, 2 step, ..., 2w at this width in one batch.

    Returns (lengths, the BatchRun, reached-with-no-collision flags)."""
    lengths = [step * k for k in range(1, int(2 * width / step) + 1)]
    run = run_scenes([hairpin(width, length) for length in lengths], MODES[mode], keep=keep)
    return lengths, run, [r.reached and not r.collided for r in run.results]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, action="append")
    ap.add_argument("--mode", action="append", choices=sorted(MODES))
    ap.add_argument("--step", type=float, default=5.0, help="link length step")
    args = ap.parse_args(argv)
    print("| mode | width | longest reached | paper | limit 2w | failed below the longest |")
    print("|---|---|---|---|---|---|")
    for mode in args.mode or ["slide"]:
        for width in args.width or [50.0]:
            lengths, run, ok = sweep(width, mode, args.step, keep=True)
            good = [length for length, g in zip(lengths, ok, strict=True) if g]
            longest = max(good, default=0.0)
            failed = [
                f"{length:g}" for length, g in zip(lengths, ok, strict=True) if not g and length < longest
            ]
            paper = "35" if width == 50 else "-"
            print(
                f"| {mode} | {width:g} | {longest:g} | {paper} | {2 * width:g} | {', '.join(failed) or '-'} |"
            )
            if longest:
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
                fig.tight_layout()
                png = pathlib.Path("tools/figures") / f"{tag}.png"
                fig.savefig(png, dpi=100)
                plt.close(fig)
    return 0


if __name__ == "__main__":
    sys.exit(main())
