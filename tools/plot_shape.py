"""Render the shape planner's motion on OMPL's horn to PNG: the three legs of its path and the run.

    pip install matplotlib
    python tools/plot_shape.py --links 50 --out tools/figures/horn_shape.png

The default method on `manip.scene.generate.horn(N)` (its shape stage reaches it), with the shape
planner's legs (manip.planners.shape.plan_shape from the scene's start, the path the run begins with):
1. compress: the zigzag's amplitude growing on the channel's arc, the tip backing out along it;
2. rotate: the compact bundle turned about the base (a zoom round the base);
3. extend: the bundle opening straight out toward the goal;
4. the whole run: start and end, the tip's path, and what the verifier found.
Poses go pale to dark along each leg.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
from plot_run import draw_scene, save  # noqa: E402

from manip.method.methods import solve  # noqa: E402
from manip.planners.shape import plan_shape  # noqa: E402
from manip.scene import geometry  # noqa: E402
from manip.scene.generate import horn  # noqa: E402


def draw_poses(ax, scene, angles, count: int, cmap) -> None:
    idx = np.unique(np.linspace(0, len(angles) - 1, count).astype(int))
    for k, i in enumerate(idx):
        joints = geometry.chain_joints(scene.base, scene.link_length, angles[i])
        ax.plot(joints[:, 0], joints[:, 1], "-", color=cmap(0.3 + 0.7 * k / max(1, len(idx) - 1)), lw=1.2)


def zoom(ax, centre, half: float) -> None:
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--links", type=int, default=50)
    ap.add_argument("--out", default="tools/figures/horn_shape.png")
    args = ap.parse_args(argv)
    scene = horn(args.links)
    r = solve([scene], "default", keep=True).results[0]
    plan = plan_shape(scene, scene.initial)
    if plan.path is None or r.stage != "shape":
        print(f"the shape stage did not reach {scene.name}: {plan.reason or r.status}", file=sys.stderr)
        return 1
    opened, compressed, rotated, extended = plan.legs
    legs = [
        ("1. compress", plan.path[opened : compressed + 1], 6, 0.45),
        ("2. rotate about the base", plan.path[compressed : rotated + 1], 9, 0.14),
        ("3. extend", plan.path[rotated : extended + 1], 6, 0.62),
    ]
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.4))
    arc_centre = scene.base + np.array([0.12, 0.32])
    for ax, (title, states, count, half) in zip(axes, legs, strict=False):
        draw_scene(ax, scene)
        draw_poses(ax, scene, states, count, plt.cm.Reds)
        centre = arc_centre if title.startswith("1") else scene.base
        if title.startswith("3"):
            centre = scene.base + np.array([-0.45, 0.0])
        zoom(ax, centre, half)
        ax.set_title(f"{title}\n{len(states) - 1} increments", fontsize=9)
    ax = axes[3]
    draw_scene(ax, scene)
    joints = geometry.chain_joints(scene.base, scene.link_length, r.angles)
    ax.plot(joints[:, -1, 0], joints[:, -1, 1], "-", color="orange", lw=1, label="tip path")
    for i, shade in ((0, "0.6"), (len(r.angles) - 1, "darkred")):
        ax.plot(joints[i, :, 0], joints[i, :, 1], "-", color=shade, lw=1.5)
    zoom(ax, scene.base + np.array([-0.3, 0.2]), 0.75)
    touch = "no self-contact" if not r.self_collided else f"links touch from {r.self_collided_at}"
    ax.set_title(
        f"{scene.name}, default method ({r.stage} stage): {r.status},\n"
        f"{'COLLIDED' if r.collided else 'no collision'}, {touch}, {r.increments} increments",
        fontsize=9,
    )
    save(fig, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
