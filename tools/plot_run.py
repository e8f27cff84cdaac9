"""Render runs to PNG: the field's depth, the true obstacles, a few arm poses and the tip path.

    pip install matplotlib
    python tools/plot_run.py example2 hairpin --mode slide --out tools/figures/runs.png
    python tools/plot_run.py example1 example2 example3 hairpin --method paper --method default
    python tools/plot_run.py random:144 random:190 --method default --out tools/figures/missed.png

Scenes are files, packaged names, `mirror:NAME` (manip.generate.mirror), `random:SEED` or
`horn:N` (manip.generate.horn, OMPL's horn). Rows
are methods (`--method`, manip.method) or presets (`--mode`, manip.control.MODES).

One panel per scene: background ln(2^126 / |phi|) (the field the arm follows), obstacles as
their true ellipses and walls, arm poses at evenly spaced increments (pale to dark), the tip
path, and the final state in the title (reached / stalled, collided or not, from the verifier).
Where slide-route planned the run, the goal configuration its route field was built round is
drawn dashed green (the background stays the scene's own field).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from manip import geometry  # noqa: E402
from manip.control import MODES, run_scenes  # noqa: E402
from manip.field import FieldSettings, field_depth  # noqa: E402
from manip.generate import horn, mirror, random_scene  # noqa: E402
from manip.method import METHOD_NAMES, plan_scene, solve  # noqa: E402
from manip.scene import load_scene, packaged_names, scene_path  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def draw_scene(ax, scene) -> None:
    """The true obstacles, walls, envelope, base and goal, and the axes set to the envelope."""
    t = np.linspace(0, 2 * np.pi, 400)
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        x, y = r[0] * np.cos(t), r[1] * np.sin(t)
        ax.fill(c[0] + np.cos(a) * x - np.sin(a) * y, c[1] + np.sin(a) * x + np.cos(a) * y, color="0.35")
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="0.2", lw=2)
    w, hh = scene.envelope_size
    ax.plot([0, w, w, 0, 0], [0, 0, hh, hh, 0], "k-", lw=1)
    ax.plot(*scene.base, "ks", ms=5, zorder=5)
    ax.plot(*scene.goal, "y*", ms=14, mec="k", zorder=5)
    ax.set_xlim(-0.02 * w, 1.02 * w)
    ax.set_ylim(-0.02 * hh, 1.02 * hh)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def draw_run(ax, run, sceneid: int = 0, poses: int = 8, title: str | None = None) -> None:
    """Draw one scene of a `BatchRun` whose history was kept."""
    res = run.results[sceneid]
    scene = res.scene
    phi, fixed = run.field.phi_scene(sceneid), run.field.fixed_scene(sceneid)
    h = scene.grid_spacing
    depth = field_depth(phi)
    depth = np.ma.masked_where(fixed | (phi == 0), depth)
    nx, ny = phi.shape
    extent = (-h / 2, (nx - 0.5) * h, -h / 2, (ny - 0.5) * h)
    ax.imshow(depth.T, origin="lower", extent=extent, cmap="viridis_r", interpolation="nearest", alpha=0.6)
    draw_scene(ax, scene)
    angles = res.angles
    joints = geometry.chain_joints(scene.base, scene.link_length, angles)
    ax.plot(joints[:, -1, 0], joints[:, -1, 1], "-", color="orange", lw=1, label="tip path")
    idx = np.unique(np.linspace(0, len(angles) - 1, poses).astype(int))
    for n, i in enumerate(idx):
        shade = plt.cm.Reds(0.3 + 0.7 * n / max(1, len(idx) - 1))
        ax.plot(joints[i, :, 0], joints[i, :, 1], "-o", color=shade, lw=1.5, ms=2)
    plan = run.plans.get(sceneid)
    if plan is not None and plan.reached:  # slide-route: the goal configuration its tube was round
        route = geometry.chain_joints(scene.base, scene.link_length, plan.configuration)
        ax.plot(route[:, 0], route[:, 1], "--", color="green", lw=1.2, label="planned shape")
    state = f"{res.status}, {'COLLIDED' if res.collided else 'no collision'}, {res.increments} increments"
    if getattr(res, "self_collided", False):
        state += f"\nlinks cross each other from increment {res.self_collided_at}"
    if res.stage and res.stage not in ("paper", "settle"):
        state += f"\n{res.stage} stage" + (f" ({res.planned})" if res.planned else "")
    ax.set_title(f"{title or f'{scene.name} ({run.control.mode})'}\n{state}", fontsize=9)


def save(fig, out, dpi: int = 110) -> None:
    """Write the figure as a PNG (folders made as needed) and say where."""
    fig.tight_layout()
    path = pathlib.Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    print(f"wrote {path}")


def scene_of(spec: str):
    """A file, a packaged name, `mirror:NAME`, `random:SEED` or `horn:N` (OMPL's horn)."""
    if spec.startswith("mirror:"):
        return mirror(scene_of(spec.split(":", 1)[1]))
    if spec.startswith("random:"):
        return random_scene(int(spec.split(":", 1)[1]))
    if spec.startswith("horn:"):
        return horn(int(spec.split(":", 1)[1]))
    return load_scene(scene_path(spec))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help=f"scene files, {packaged_names()}, mirror:NAME or random:SEED")
    ap.add_argument("--method", action="append", choices=METHOD_NAMES, help="a row per method")
    ap.add_argument("--mode", action="append", choices=sorted(MODES), help="a row per preset")
    ap.add_argument("--converge", action="store_true")
    ap.add_argument("--out", default="tools/figures/runs.png")
    args = ap.parse_args(argv)
    rows = [("method", m) for m in args.method or []] + [("mode", m) for m in args.mode or []]
    rows = rows or [("method", "default")]
    scenes = [scene_of(s) for s in args.scenes]
    fig, axes = plt.subplots(
        len(rows), len(scenes), figsize=(3.6 * len(scenes), 4.4 * len(rows)), squeeze=False
    )
    field = FieldSettings(converge=args.converge)
    for row, (kind, name) in enumerate(rows):
        if kind == "method":
            run = solve(scenes, name, field, keep=True)
        else:
            run = run_scenes(scenes, MODES[name], field, keep=True, planner=plan_scene)
        for col in range(len(scenes)):
            draw_run(axes[row, col], run, col, title=f"{scenes[col].name} ({name})")
    save(fig, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
