"""Field pre-computation time for each packaged example, beside the paper's (§3).

    python tools/field_times.py

Each scene is solved alone (batch of 1), best of 5 after a warm-up, on this machine's CPU
cores; the paper's figures are for C on a 100 MHz Pentium, 7 iterations.
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from manip.field.potential import FieldSettings, solve_field
from manip.scene.arrays import SceneBatch
from manip.scene.files import load_scene, packaged_scene_path

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines
PAPER_FIELD_S = {"example1": 0.54, "example2": 0.27, "example3": 0.83}


def best_time(scene, settings, repeat=5):
    batch = SceneBatch([scene])
    field = solve_field(batch, settings)
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        field = solve_field(batch, settings)
        wp.synchronize()
        best = min(best, time.perf_counter() - t)
    return best, field


def main() -> None:
    wp.init()
    print("| scene | grid | paper: 7 it [s] | ours: 7 sweeps [ms] | ours: converged [ms] (iterations) |")
    print("|---|---|---|---|---|")
    for name in ("example1", "example2", "example3", "hairpin"):
        scene = load_scene(packaged_scene_path(name))
        t7, _ = best_time(scene, FieldSettings())
        tc, fc = best_time(scene, FieldSettings(converge=True))
        label = name + (" (reconstruction)" if name == "example1" else "")
        paper = PAPER_FIELD_S.get(name, "-")
        nx, ny = scene.grid_shape
        print(f"| {label} | {nx} x {ny} | {paper} | {t7 * 1e3:.1f} | {tc * 1e3:.1f} ({fc.iterations[0]}) |")


if __name__ == "__main__":
    main()
