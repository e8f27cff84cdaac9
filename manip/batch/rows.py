"""One chunk's run and its rows: the results table's columns (docs/csv.md), the environment
measure along each field's descent line (kernels/route.py), and `run_chunk`, which a local batch
(manip/batch/evaluation.py) and a Dask worker (manip/batch/distributed.py) both run."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import warp as wp

from manip.field.potential import FieldSettings, launch_pool
from manip.kernels import route as route_kernels
from manip.method.methods import STAGE_NAMES as STAGES
from manip.method.methods import Method, solve
from manip.scene.files import Scene
from manip.scene.generate import RandomFields

COLUMNS = [
    "scene", "links", "reached", "collided", "increments", "wall_s", "min_clearance", "tip_error",
    "status", "collided_at", "corrections", "net_scaled", "field_iterations",
    "route_arrived", "route_length", "route_clearance", "route_turning", "route_bend",
    "method", "source", "planned", "stage", "fast_s", "persist_s", "variants_s", "plan_s", "shape_s",
    "rail_s", "sweep_s",
    "infeasible_gap",
    "set",
    "self_collided", "self_collided_at",
    "insertion",
]  # fmt: skip
"""CSV columns (docs/csv.md): the contract's eight first, then the stop reason, the verifier's
first touching increment (empty: none), soft-contact corrections, safety-net activations, field
iterations, and the environment measure along the field's descent line: arrived (the line
reached the goal), length, narrowest clearance, total turning [rad], tightest bend radius; then
the method, the scene's source, the planned route or field variant the run followed (empty for
the scene's own field), the default method's stage whose run the row is, the scene's share of
each stage's wall time (empty where the scene did not enter the stage), for status
`infeasible` how far the tip's reachable set stays from the goal, the `--set` overrides as JSON
(with `method` they give every setting: manip.method.methods.method(method, overrides)), and
self-contact from the exact verifier: two links of the arm touched (1/0), and the first
increment they did (0: the start; empty: never); for a base on a rail, the insertion at the
end (the base's distance from the rail's start; empty without a rail)."""


RUNTIME = ("threads", "chunk")
"""settings that change how fast a run goes, never what it does: left out of the `set` column"""


def route_measures(run) -> np.ndarray:
    """(nscene, 5): arrived, length, narrowest clearance, total turning, tightest bend (the
    scenes split across the CPU threads, as the run's kernels are)."""
    batch, field = run.field.batch, run.field
    out = wp.zeros((batch.nscene, 5), dtype=wp.float64, device=batch.device)
    executor = launch_pool(run.control.threads)
    route_kernels.route_measure(field.dtype, batch, field.phi_lane, field.nlane, out, executor)
    return out.numpy()


def rows_for(run, wall_s: float, method: str) -> list[dict]:
    how = getattr(run, "method", None)
    given = how.to_json()["overrides"] if how is not None else {}
    # threads and chunk change no result (every run is the same on any thread count and chunk)
    overrides = json.dumps({k: v for k, v in given.items() if k not in RUNTIME}, sort_keys=True)
    measure = route_measures(run)
    rows = []
    for sceneid, r in enumerate(run.results):
        m = measure[sceneid]
        rows.append(
            {
                "scene": scene_key(r.scene),
                "links": r.scene.nlink,
                "reached": int(r.reached),
                "collided": int(r.collided),
                "increments": r.increments,
                "wall_s": f"{wall_s / len(run.results):.6g}",
                "min_clearance": _cell(r.min_clearance),
                "tip_error": _cell(r.tip_error),
                "status": r.status,
                "collided_at": r.collided_at if r.collided else "",
                "corrections": r.corrections,
                "net_scaled": r.net_scaled,
                "field_iterations": int(run.field.iterations[sceneid]),
                "route_arrived": int(m[0]),
                "route_length": f"{m[1]:.6g}",
                "route_clearance": f"{m[2]:.6g}",
                "route_turning": f"{m[3]:.6g}",
                "route_bend": f"{m[4]:.6g}" if m[4] < 1e299 else "inf",
                "method": method,
                "source": r.scene.source,
                "planned": r.planned,
                "stage": r.stage,
                **{f"{st}_s": (f"{r.stage_s[st]:.6g}" if st in r.stage_s else "") for st in STAGES},
                "infeasible_gap": "" if r.infeasible_gap is None else f"{r.infeasible_gap:.6g}",
                "set": overrides,
                "self_collided": int(r.self_collided),
                "self_collided_at": r.self_collided_at if r.self_collided else "",
                "insertion": f"{r.insertion:.6g}" if math.isfinite(getattr(r, "insertion", math.nan)) else "",
            }
        )
    return rows


def _cell(x: float) -> str:
    """A number's cell; empty where there is none (nan: a scene with no start had no run)."""
    return f"{x:.6g}" if math.isfinite(x) else ""


def make_scenes(items) -> list[Scene]:
    """A chunk's scenes: a RandomFields made together (`RandomFields.scenes`), else each callable
    called and each Scene as it is."""
    if isinstance(items, RandomFields):
        return items.scenes()
    return [s() if callable(s) else s for s in items]


def scene_key(scene: Scene) -> str:
    """A scene's name in a batch: the scene file's stem (`hairpin` for hairpin.toml, whatever its
    `name`), or a generated scene's name (`random_00042`). The CSV's `scene` column and the record
    file `<key>.npz` both use it."""
    src = Path(scene.source)
    if src.suffix == ".toml":
        return src.stem
    return scene.name


def run_chunk(
    scenes: Sequence[Scene | Callable[[], Scene]],
    how: Method,
    field_settings: FieldSettings,
    device: str | None = None,
    keep: bool = False,
):
    """One chunk in one batch a stage: (run, its rows). Callables among `scenes` are made first.
    The same function runs a chunk here and on a Dask worker (manip/batch/distributed.py)."""
    made = make_scenes(scenes)
    t0 = time.perf_counter()
    run = solve(made, how, field_settings, device=device, keep=keep)
    wall = time.perf_counter() - t0
    return run, rows_for(run, wall, how.name)
