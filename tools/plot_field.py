"""Render fields to PNG: depth ln(2^126 / |phi|) in nats, held cells, obstacles, descent line.

    pip install matplotlib
    python tools/plot_field.py --out tools/figures/fields.png   # example 2 (7 sweeps, converged), hairpin

The descent line is the steepest 4-neighbour descent from the base over the grid: what the
field tells a point at the base to do. Obstacles are drawn as their true ellipses and walls.
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402

from manip.field.potential import FieldSettings, descent_path, field_depth, solve_field  # noqa: E402
from manip.scene.arrays import SceneBatch  # noqa: E402
from manip.scene.files import load_scene, packaged_scene_path  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def draw(ax, scene, settings, title):
    field = solve_field(SceneBatch([scene]), settings)
    phi, fixed = field.phi_scene(0), field.fixed_scene(0)
    h = scene.grid_spacing
    depth = field_depth(phi)
    depth = np.ma.masked_where(fixed | (phi == 0), depth)
    nx, ny = phi.shape
    extent = (-h / 2, (nx - 0.5) * h, -h / 2, (ny - 0.5) * h)
    ax.imshow(
        np.where(fixed, 1.0, np.nan).T,
        origin="lower",
        extent=extent,
        cmap="Greys",
        vmin=0,
        vmax=2,
        interpolation="nearest",
    )
    im = ax.imshow(depth.T, origin="lower", extent=extent, cmap="viridis_r", interpolation="nearest")
    t = np.linspace(0, 2 * np.pi, 200)
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        x, y = r[0] * np.cos(t), r[1] * np.sin(t)
        ax.plot(c[0] + np.cos(a) * x - np.sin(a) * y, c[1] + np.sin(a) * x + np.cos(a) * y, "w-", lw=1)
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        ax.plot([a[0], b[0]], [a[1], b[1]], "w-", lw=1.5)
    w, hh = scene.envelope_size
    ax.plot([0, w, w, 0, 0], [0, 0, hh, hh, 0], "k-", lw=1)
    path = np.array(descent_path(phi, fixed, scene.node(scene.base))) * h
    ax.plot(path[:, 0], path[:, 1], "r-", lw=1.5, label="steepest descent from base")
    ax.plot(*scene.base, "ro", ms=5)
    ax.plot(*scene.goal, "y*", ms=12, mec="k")
    how = f"converged, {field.iterations[0]} it" if settings.converge else f"{field.iterations[0]} sweeps"
    ax.set_title(f"{title}\n{how}", fontsize=9)
    ax.set_xlim(min(0, extent[0]), max(w, extent[1]))
    ax.set_ylim(min(0, extent[2]), max(hh, extent[3]))
    ax.set_aspect("equal")
    plt.colorbar(im, ax=ax, shrink=0.7, label="depth [nats]")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tools/figures/fields.png")
    args = ap.parse_args(argv)
    e2 = load_scene(packaged_scene_path("example2"))
    hp = load_scene(packaged_scene_path("hairpin"))
    fig, axes = plt.subplots(1, 3, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1, 0.55]})
    draw(axes[0], e2, FieldSettings(), "Example 2 (Table II), the paper's 7 iterations")
    draw(axes[1], e2, FieldSettings(converge=True), "Example 2, converged")
    draw(axes[2], hp, FieldSettings(converge=True), "hairpin, width 50")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
