"""Measure the converge mode's stages: SOR alone, Gauss-Seidel alone, and SOR then Gauss-Seidel.

    python tools/converge_stages.py

Fourteen scenes (the packaged four, a hairpin at width 80, a straight corridor of L / w = 30
on a 301-node grid, 8 random fields), each solved to the --converge tolerance with at most
20,000 iterations. `sor_iterations` caps SOR; in every row a scene also leaves SOR for
Gauss-Seidel once its residual stops halving between checks, except where SOR is capped at 0.
"""

from __future__ import annotations

import warp as wp

from manip.field.potential import FieldSettings, solve_field
from manip.scene.arrays import SceneBatch
from manip.scene.files import load_scene, packaged_names, packaged_scene_path, parse_scene
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

CORRIDOR = """name = "corridor"
[envelope]
size = [600.0, 20.0]
[arm]
base = [595.0, 10.0]
links = [600.0]
[goal]
position = [5.0, 10.0]
[field]
grid = 300
"""


def scenes():
    out = [load_scene(packaged_scene_path(n)) for n in packaged_names()]
    out += [hairpin(80, 50), parse_scene(CORRIDOR, "<corridor>")]
    return out + [random_scene(seed) for seed in range(8)]


def main() -> None:
    wp.init()
    batch = SceneBatch(scenes())
    names = [s.name for s in batch.scenes]
    print("| stages | iterations per scene (" + ", ".join(names) + ") | total | all converged |")
    print("|---|---|---|---|")
    rows = (
        ("SOR, then Gauss-Seidel on stall (default)", None),
        ("SOR capped at 200, then Gauss-Seidel", 200),
        ("Gauss-Seidel only", 0),
    )
    for label, nsor in rows:
        field = solve_field(batch, FieldSettings(converge=True, sor_iterations=nsor, max_iterations=20_000))
        its = field.iterations.tolist()
        print(f"| {label} | {', '.join(map(str, its))} | {sum(its)} | {bool(field.converged.all())} |")
    # SOR with no switch at all: the noise floor. Stall detection off = a check only at the end.
    only = FieldSettings(converge=True, sor_iterations=20_000, max_iterations=20_000, check_every=20_000)
    field = solve_field(batch, only)
    bad = [n for n, c in zip(names, field.converged, strict=True) if not c]
    print(f"| SOR only, 20,000 iterations | - | - | {not bad} (not converged: {', '.join(bad) or 'none'}) |")


if __name__ == "__main__":
    main()
