"""Measure where a float32 field loses its direction: long straight corridors (docs/method.md, The field).

    python tools/float32_limit.py            # corridors of 10 cells width, L / w from 10 to 80

Each corridor has the goal at one end and the base at the other. Both dtypes are solved to
convergence (or the iteration cap); along the centre line we report the depth
ln(2^126 / |phi|) in nats that float64 reaches at the base, the depth at which float32 first
holds a subnormal or zero, and whether a steepest descent from the base reaches the goal.
Harmonic values decay like exp(-pi L / w), so the base sits about pi L / w nats deep.
"""

from __future__ import annotations

import argparse

import numpy as np
import warp as wp

from manip.field.potential import FieldSettings, descent_path, field_depth, solve_field
from manip.scene.arrays import SceneBatch
from manip.scene.files import parse_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines
TINY32 = np.finfo(np.float32).tiny


def corridor(ratio: float, width_cells: int = 10):
    h = 1.0
    width = (width_cells + 1) * h
    length = ratio * width
    grid = int(np.ceil(length / h))
    text = f"""name = "corridor_{ratio:g}"
[envelope]
size = [{length}, {width}]
[arm]
base = [{length - 2 * h}, {width / 2}]
links = [{length}]
[goal]
position = [{2 * h}, {width / 2}]
[field]
grid = {grid}
"""
    return parse_scene(text, f"<corridor L/w={ratio:g}>")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ratios", type=float, nargs="+", default=[10, 40, 55, 58, 60, 62, 80])
    ap.add_argument("--max-iterations", type=int, default=400_000)
    args = ap.parse_args(argv)
    wp.init()
    print(
        "| L / w | pi L / w | float64 depth at base [nats] | float32 first subnormal at depth [nats] "
        "| float32 converged | float32 descent reaches goal | float64 descent reaches goal |"
    )
    print("|---|---|---|---|---|---|---|")
    for ratio in args.ratios:
        scene = corridor(ratio)
        row = {}
        for dtype in ("float64", "float32"):
            settings = FieldSettings(dtype=dtype, converge=True, max_iterations=args.max_iterations)
            field = solve_field(SceneBatch([scene]), settings)
            phi, fixed = field.phi_scene(0), field.fixed_scene(0)
            jc = phi.shape[1] // 2
            goal = scene.goal_node
            path = descent_path(phi, fixed, scene.node(scene.base))
            row[dtype] = (phi, field.converged[0], path[-1] == goal)
        phi64, _, ok64 = row["float64"]
        phi32, conv32, ok32 = row["float32"]
        depth64 = field_depth(phi64[:, jc])
        base_i = scene.node(scene.base)[0]
        line32 = np.abs(phi32[1:-1, jc])
        bad = np.nonzero(line32 < TINY32)[0]
        first = f"{depth64[1 + bad[0]]:.0f}" if len(bad) else "none"
        print(
            f"| {ratio:g} | {np.pi * ratio:.0f} | {depth64[base_i]:.0f} | {first} "
            f"| {conv32} | {ok32} | {ok64} |"
        )


if __name__ == "__main__":
    main()
