"""Where a mode stops beside a goal configuration found by the reachable sets, as a PNG.

    pip install -e ".[figures]"
    python tools/plot_goal.py example3 --mode slide --gap 2.5 --out tools/figures/example3_goal.png

Left: the run (tools/plot_run.py's panel). Middle: the cells joint n - 4 can occupy, from the
base and from the goal (kernels/reach.py), and their overlap. Right: a goal configuration
laid inside the sets (tools/goal_configs.py `guided`, the scene grown by --gap), checked
exactly, with its sampled clearance in the true scene.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from goal_configs import grown, guided, sampled_clearance  # noqa: E402
from manip.kernels.reach import reachable_cells  # noqa: E402
from plot_run import draw_run  # noqa: E402

from manip import geometry  # noqa: E402
from manip.control import MODES, run_scenes  # noqa: E402
from manip.field import _executor  # noqa: E402
from manip.scene import load_scene, packaged_names, packaged_scene_path  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def draw_scene(ax, scene) -> None:
    t = np.linspace(0, 2 * np.pi, 400)
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        x, y = r[0] * np.cos(t), r[1] * np.sin(t)
        ax.fill(c[0] + np.cos(a) * x - np.sin(a) * y, c[1] + np.sin(a) * x + np.cos(a) * y, color="0.35")
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="0.2", lw=2)
    w, hh = scene.envelope_size
    ax.plot([0, w, w, 0, 0], [0, 0, hh, hh, 0], "k-", lw=1)
    ax.plot(*scene.base, "ks", ms=5)
    ax.plot(*scene.goal, "y*", ms=14, mec="k")
    ax.set_xlim(-0.02 * w, 1.02 * w)
    ax.set_ylim(-0.02 * hh, 1.02 * hh)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", help=f"a scene file or packaged name {packaged_names()}")
    ap.add_argument("--mode", default="slide", choices=sorted(MODES))
    ap.add_argument("--gap", type=float, default=2.5)
    ap.add_argument("--cell", type=float, default=2.0)
    ap.add_argument("--angles", type=int, default=400)
    ap.add_argument("--out", default="tools/figures/example3_goal.png")
    args = ap.parse_args(argv)
    name = args.scene
    scene = load_scene(packaged_scene_path(name) if name in packaged_names() else name)
    run = run_scenes([scene], MODES[args.mode], keep=True)
    a, _ = guided(grown(scene, args.gap) if args.gap > 0 else scene, args.cell, args.angles)
    if a is None or isinstance(a, str):
        print(f"{scene.name}: no goal configuration found ({a or 'search gave up'})")
        return 1
    assert geometry.chain_collision(scene, a) is None
    n = scene.nlink
    k = max(1, n - 4)
    pool = _executor(None)
    fwd = reachable_cells(scene, args.cell, args.angles, pool)[k]
    rev = dataclasses.replace(scene, base=scene.goal.copy(), link_length=scene.link_length[::-1].copy())
    bwd = reachable_cells(rev, args.cell, args.angles, pool)[n - k]

    fig, axes = plt.subplots(1, 3, figsize=(11, 4.6))
    draw_run(axes[0], run, 0)
    ax = axes[1]
    both = np.zeros(fwd.shape + (4,))
    both[fwd] = (0.2, 0.4, 1.0, 0.35)
    both[bwd] = (1.0, 0.6, 0.1, 0.35)
    both[fwd & bwd] = (0.1, 0.7, 0.2, 0.9)
    w, hh = scene.envelope_size
    ax.imshow(
        np.transpose(both, (1, 0, 2)),
        origin="lower",
        extent=(0, fwd.shape[0] * args.cell, 0, fwd.shape[1] * args.cell),
    )
    draw_scene(ax, scene)
    ax.set_title(f"joint {k}: from the base (blue), from the goal (orange),\nboth (green)", fontsize=9)
    ax = axes[2]
    draw_scene(ax, scene)
    joints = geometry.chain_joints(scene.base, scene.link_length, a)
    ax.plot(joints[:, 0], joints[:, 1], "-o", color="tab:green", lw=2, ms=3)
    ax.set_title(
        f"a goal configuration (reachable sets, gap {args.gap:g})\n"
        f"no collision, clearance {sampled_clearance(scene, a):.2f}",
        fontsize=9,
    )
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
