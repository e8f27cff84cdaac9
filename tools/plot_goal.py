"""Where a mode stops beside a goal configuration found by the reachable sets, as a PNG.

    pip install -e ".[figures]"
    python tools/plot_goal.py example3 --mode slide --gap 2.5 --out tools/figures/example3_goal.png

Left: the run (manip.io.drawing.draw_run). Middle: the cells joint n - 4 can occupy, from the
base and from the goal (kernels/reach.py, the scene grown by --gap), and their overlap.
Right: the goal configuration laid inside those sets (manip/planners/plan.py `guided`),
checked exactly, with its exact clearance in the true scene.
"""

from __future__ import annotations

import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from manip.io.drawing import draw_run, draw_scene, save  # noqa: E402
from manip.method.methods import PRESETS, configuration_clearance, preset, solve  # noqa: E402
from manip.planners.plan import grown, guided, reach_sets  # noqa: E402
from manip.scene import geometry  # noqa: E402
from manip.scene.files import load_scene, packaged_names, packaged_scene_path  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", help=f"a scene file or packaged name {packaged_names()}")
    ap.add_argument("--mode", default="slide", choices=sorted(PRESETS))
    ap.add_argument("--gap", type=float, default=2.5)
    ap.add_argument("--cell", type=float, default=2.0)
    ap.add_argument("--angles", type=int, default=400)
    ap.add_argument("--out", default="tools/figures/example3_goal.png")
    args = ap.parse_args(argv)
    name = args.scene
    scene = load_scene(packaged_scene_path(name) if name in packaged_names() else name)
    run = solve([scene], preset(args.mode), keep=True)
    target = grown(scene, args.gap) if args.gap > 0 else scene
    fwd, bwd = reach_sets(target, args.cell, args.angles)
    a, _ = guided(target, args.cell, args.angles, sets=(fwd, bwd))
    if a is None or isinstance(a, str):
        print(f"{scene.name}: no goal configuration found ({a or 'search gave up'})")
        return 1
    assert geometry.chain_collision(scene, a) is None
    n = scene.nlink
    k = max(1, n - 4)
    fwd, bwd = fwd[k], bwd[n - k]

    fig, axes = plt.subplots(1, 3, figsize=(11, 4.6))
    draw_run(axes[0], run, 0)
    ax = axes[1]
    both = np.zeros(fwd.shape + (4,))
    both[fwd] = (0.2, 0.4, 1.0, 0.35)
    both[bwd] = (1.0, 0.6, 0.1, 0.35)
    both[fwd & bwd] = (0.1, 0.7, 0.2, 0.9)
    g = args.gap  # the grown scene's origin sits at (g, g) in the true one
    ax.imshow(
        np.transpose(both, (1, 0, 2)),
        origin="lower",
        extent=(g, g + fwd.shape[0] * args.cell, g, g + fwd.shape[1] * args.cell),
    )
    draw_scene(ax, scene)
    ax.set_title(
        f"joint {k}, scene grown by {g:g}: from the base (blue),\nfrom the goal (orange), both (green)",
        fontsize=9,
    )
    ax = axes[2]
    draw_scene(ax, scene)
    joints = geometry.chain_joints(scene.base, scene.link_length, a)
    ax.plot(joints[:, 0], joints[:, 1], "-o", color="tab:green", lw=2, ms=3)
    ax.set_title(
        f"a goal configuration (reachable sets, gap {args.gap:g})\n"
        f"no collision, clearance {configuration_clearance(scene, a):.2f}",
        fontsize=9,
    )
    save(fig, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
