"""Draw moving scenes' runs over time: a row a scene, a panel a moment, the obstacles and walls
where they are at that moment (manip.io.drawing.draw_moving).

    pip install matplotlib
    python tools/plot_moving.py                               # the packaged moving scenes
    python tools/plot_moving.py gate wiper --panels 8 --out tools/figures/moving.png
    python tools/plot_moving.py --drifting 11 41 --out tools/figures/struck.png  # two that end struck

Each scene runs with the default method (`--method`, `--set KEY=VALUE` as in `manip run`); the
row's title says how the run ended, from the exact verifier. `--drifting SEED...` draws random
fields with drifting obstacles (`manip batch --random N --moving`'s) instead.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import warp as wp  # noqa: E402

import manip  # noqa: E402
from manip.io.drawing import draw_moving, save  # noqa: E402
from manip.scene.generate import drifting, random_scene  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

MOVING = ("gate", "crossing", "wiper", "example2_drift", "revolving_door")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="*", default=list(MOVING), help="moving scene files or packaged names")
    ap.add_argument("--drifting", type=int, nargs="+", default=[], metavar="SEED", help="drifting fields")
    ap.add_argument("--panels", type=int, default=6)
    ap.add_argument("--method", default="default")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default="tools/figures/moving.png")
    args = ap.parse_args(argv)
    if args.drifting:
        scenes = [drifting(random_scene(seed)) for seed in args.drifting]
    else:
        scenes = [manip.load_scene(name) for name in args.scenes]
    fig, rows = plt.subplots(len(scenes), args.panels, figsize=(2.2 * args.panels, 2.5 * len(scenes)))
    rows = [rows] if len(scenes) == 1 else rows
    for axes, scene in zip(rows, scenes, strict=True):
        result = manip.run(scene, args.method, args.set)
        draw_moving(axes, result)
        touched = "COLLIDED" if result.collided else "no collision"
        axes[0].set_ylabel(f"{result.scene.name}\n{result.status}, {touched}", fontsize=8)
        print(f"{result.scene.name}: {result.status} after {result.increments} increments, {touched}")
    save(fig, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
