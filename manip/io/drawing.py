"""Matplotlib drawings of scenes and runs, for the figures the tools write (the `figures` extra).

`draw_scene(ax, scene)`: the true obstacles, walls, envelope, base and goal; `draw_run(ax, run,
sceneid)`: a kept run over its field's depth (manip.field.potential.field_depth), a few poses pale to dark,
the tip path and the verifier's verdict; `draw_moving(axes, result)`: a moving scene's run
over time, the world at each panel's time; `save(fig, out)`. Nothing here picks a backend: a tool
that writes files chooses Agg before it imports pyplot.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

from manip.field.potential import field_depth
from manip.scene import geometry, motion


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
    if scene.rail is not None:  # the base's rail, clipped to the axes below
        ax.plot(scene.rail[:, 0], scene.rail[:, 1], "-", color="tab:blue", lw=3, alpha=0.6, label="rail")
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
    bases = getattr(res, "base", None)  # a base on a rail moves: its place at every state
    base = scene.base if bases is None else bases
    joints = geometry.chain_joints(base, scene.link_length, angles)
    ax.plot(joints[:, -1, 0], joints[:, -1, 1], "-", color="orange", lw=1, label="tip path")
    idx = np.unique(np.linspace(0, len(angles) - 1, poses).astype(int))
    for n, i in enumerate(idx):
        shade = matplotlib.colormaps["Reds"](0.3 + 0.7 * n / max(1, len(idx) - 1))
        ax.plot(joints[i, :, 0], joints[i, :, 1], "-o", color=shade, lw=1.5, ms=2)
    state = f"{res.status}, {'COLLIDED' if res.collided else 'no collision'}, {res.increments} increments"
    if getattr(res, "self_collided", False):
        state += f"\nlinks cross each other from increment {res.self_collided_at}"
    if res.stage and res.stage not in ("paper", "settle"):
        state += f"\n{res.stage} stage" + (f" ({res.planned})" if res.planned else "")
    ax.set_title(f"{title or f'{scene.name} ({run.control.mode})'}\n{state}", fontsize=9)


def draw_moving(axes, result, panels: int | None = None) -> None:
    """A moving scene's kept run over time, one panel an axis of `axes`: the world where it is
    at that panel's state (manip.scene.motion.scene_at), the arm there, its earlier poses pale and the
    tip's path so far; states evenly spaced from the start to the end."""
    sc = result.scene
    angles = result.angles
    panels = len(axes) if panels is None else panels
    joints = geometry.chain_joints(sc.base, sc.link_length, angles)
    idx = np.unique(np.linspace(0, len(angles) - 1, panels).astype(int))
    for ax, i in zip(axes, idx, strict=False):
        draw_scene(ax, motion.scene_at(sc, i * sc.time_step))
        for j in idx[idx < i]:
            ax.plot(joints[j, :, 0], joints[j, :, 1], "-", color="0.75", lw=1)
        ax.plot(joints[: i + 1, -1, 0], joints[: i + 1, -1, 1], "-", color="orange", lw=1)
        ax.plot(joints[i, :, 0], joints[i, :, 1], "-o", color="tab:red", lw=1.5, ms=2)
        ax.set_title(f"t = {i * sc.time_step:.2f} s (increment {i})", fontsize=8)


def save(fig, out, dpi: int = 110) -> None:
    """Write the figure as a PNG (folders made as needed) and say where."""
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    print(f"wrote {path}")
