"""Run records (docs/csv.md, Run record): one scene's run, standing alone.

Contract keys: angles (T+1, n), joints (T+1, n+1, 2), reached, collided, scene (TOML text),
settings (JSON). Extra keys: status, increments, tip_error, min_clearance, collided_at,
clearance (T,), corrections (T,), moved_links (T,) bit masks and margin (T,) per increment,
corrections_total, net_scaled, field_iterations, field_s, run_s, planned (the planned route or
field variant the run followed, '' for the scene's own field), method, stage (the default
method's stage whose run this is), stage_s (JSON: the scene's share of each stage's wall time
[s]), infeasible_gap (status infeasible: how far the tip's reachable set stays from the goal;
NaN otherwise), self_collided and self_collided_at (two links of the arm touched, from the
exact verifier, and the first increment they did: 0 the start, -1 never); with a base on a rail
(docs/rail.md) `base` (T+1, 2), the base at every state, and `insertion` (T+1,), its insertion;
in a moving scene (docs/scene.md, Moving scenes) `time` (T+1,) [s], each state's time.
Motion between two recorded states is the straight line in absolute link angles (and the base
along its rail, and time); that is what the verifier checked.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from manip.scene import geometry

if TYPE_CHECKING:
    from manip.control.runs import RunResult


def record_arrays(
    result: RunResult, settings_json: str, field_iterations: int, field_s: float, run_s: float
) -> dict:
    """The arrays of a run record. The result must have kept its history."""
    if result.angles is None:
        raise ValueError("the run kept no history; run with keep=True")
    sc = result.scene
    base = getattr(result, "base", None)  # a base on a rail (manip.planners.rail.RailResult): per state
    base = np.broadcast_to(sc.base, (len(result.angles), 2)) if base is None else np.asarray(base, np.float64)
    rail = {} if sc.rail is None else {"base": base, "insertion": np.asarray(result.rail_s, np.float64)}
    moving = {} if not sc.moving else {"time": np.arange(len(result.angles)) * sc.time_step}
    return {
        "angles": np.asarray(result.angles, np.float64),
        "joints": geometry.chain_joints(base, sc.link_length, result.angles),
        **rail,
        **moving,
        "reached": np.bool_(result.reached),
        "collided": np.bool_(result.collided),
        "scene": np.str_(sc.text),
        "settings": np.str_(settings_json),
        "status": np.str_(result.status),
        "increments": np.int64(result.increments),
        "tip_error": np.float64(result.tip_error),
        "min_clearance": np.float64(result.min_clearance),
        "collided_at": np.int64(result.collided_at),
        "clearance": np.asarray(result.clearance, np.float64),
        "corrections": np.asarray(result.corrections_per_increment, np.int32),
        "moved_links": np.asarray(result.moved_links, np.int32),
        "margin": np.asarray(result.margin, np.float64),
        "corrections_total": np.int64(result.corrections),
        "net_scaled": np.int64(result.net_scaled),
        "field_iterations": np.int64(field_iterations),
        "field_s": np.float64(field_s),
        "run_s": np.float64(run_s),
        "planned": np.str_(result.planned),
        "method": np.str_(json.loads(settings_json).get("method", "")),
        "stage": np.str_(result.stage),
        "stage_s": np.str_(json.dumps(result.stage_s, sort_keys=True)),
        "infeasible_gap": np.float64(np.nan if result.infeasible_gap is None else result.infeasible_gap),
        "self_collided": np.bool_(result.self_collided),
        "self_collided_at": np.int64(result.self_collided_at),
    }


@contextlib.contextmanager
def atomic_file(path: Path, mode: str = "wb", **open_args):
    """Write to a temporary file beside `path`, then rename it into place (with the
    permissions a plain open would give): readers never see a half-written file. On an
    exception the temporary file is removed and `path` is left as it was."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, mode, **open_args) as fh:
            yield fh
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_npz_atomic(path: Path, **arrays) -> None:
    """Write an .npz next to its destination, then rename: never a half-written file."""
    with atomic_file(path) as fh:
        np.savez(fh, **arrays)


def load_record(path) -> dict:
    """A run record as a dict of arrays (strings as str, scalars as Python values)."""
    with np.load(path, allow_pickle=False) as z:
        out = {}
        for k in z.files:
            v = z[k]
            out[k] = v.item() if v.shape == () else v
        return out
