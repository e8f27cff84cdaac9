"""The Python API (README "Python API"): load scenes, run a method, evaluate a batch, save and
watch records. The command line is a thin layer over the same functions.

    import manip
    scene = manip.load_scene("example2")            # a TOML path or a packaged name
    result = manip.run(scene)                        # the default method; a RunResult
    manip.save_record(result, "run.npz")             # the run record (docs/csv.md)
    rows = manip.evaluate(manip.random_scenes(100))  # one dict a scene, the CSV's columns
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from manip.quiet import init_warp

init_warp()  # before the first kernel loads: as quiet as the command line without --verbose

from manip.batch.evaluation import evaluate as _evaluate  # noqa: E402
from manip.batch.rows import COLUMNS  # noqa: E402
from manip.control.runs import RunResult  # noqa: E402
from manip.control.settings import ControlSettings  # noqa: E402
from manip.control.start import no_start  # noqa: E402
from manip.field.potential import FieldSettings  # noqa: E402
from manip.io.record import record_arrays, save_npz_atomic  # noqa: E402
from manip.kernels.verify_path import verify_moving  # noqa: E402
from manip.method.methods import Method, parse_set, solve  # noqa: E402
from manip.method.methods import method as _method  # noqa: E402
from manip.method.stages import Variant, run_variants  # noqa: E402
from manip.scene.arrays import SceneBatch  # noqa: E402
from manip.scene.files import Scene, scene_path  # noqa: E402
from manip.scene.files import load_scene as _load_scene  # noqa: E402
from manip.scene.generate import random_scenes_made  # noqa: E402
from manip.scene.geometry import rail_tolerance  # noqa: E402


def load_scene(path_or_name: str | Path) -> Scene:
    """A scene from a TOML file, or a packaged scene by name (`example1`, `example2`,
    `example3`, `hairpin`). A bad file raises manip.scene.files.SceneError naming the key."""
    return _load_scene(scene_path(path_or_name))


def random_scenes(n: int, seed: int = 0) -> list[Scene]:
    """n seeded random obstacle fields, seeds seed .. seed + n - 1 (manip.scene.generate.random_scene),
    made together (manip.scene.generate.random_scenes_made)."""
    return random_scenes_made(range(seed, seed + n))


def _how(how: str | Method, settings: Mapping | Sequence[str] | None) -> Method:
    if isinstance(how, Method):
        if settings:
            raise ValueError("give settings with a method name, not with a built Method")
        return how
    if settings is None:
        changes = {}
    elif isinstance(settings, Mapping):
        changes = dict(settings)
    else:
        changes = parse_set(list(settings))
    return _method(how, changes)


def run(
    scene: Scene,
    method: str | Method = "default",
    settings: Mapping | Sequence[str] | None = None,
    field: FieldSettings | None = None,
    device: str | None = None,
) -> RunResult:
    """Run one scene with `method` ('default', 'paper' or 'settle'); `settings` overrides control
    settings as a dict ({'stall': 1000}) or as `--set` items (['stall=1000']). The result holds
    the record's fields, its history included (`angles`), and saves with `save_record`. Where no
    collision-free default start can be laid (the scene gives none), raises
    manip.control.start.StartError; `evaluate` gives such a scene a row with status 'no start'."""
    run_ = solve([scene], _how(method, settings), field, device=device, keep=True)
    if run_.results[0].status == "no start":
        raise no_start(scene)
    return run_.results[0]


def check_path(scene: Scene, angles, bases=None, substeps: int = 4) -> tuple[int, int]:
    """The exact verifier on any path: absolute link angles (T + 1, nlink) [rad], and for a
    base on a rail its place at each state (T + 1, 2) (default: the scene's base throughout).
    Every motion between two states is checked at its end and `substeps` - 1 states between
    (angles and base straight between them), the start too: every link against every ellipse
    and wall, the envelope, and two links touching; in a moving scene state t is at time t
    [time] step, and each obstacle and wall is tested where it is at each state's time.
    Returns (collided_at, self_collided_at), the first state that touched (0: the start, t:
    the motion into state t) or -1. Dense
    enough substeps are the caller's to choose for a path whose states lie far apart."""
    import numpy as np

    angles = np.asarray(angles, float)
    bases = np.broadcast_to(scene.base, (len(angles), 2)) if bases is None else np.asarray(bases, float)
    tol = rail_tolerance(scene) if scene.rail is not None else None
    world = SceneBatch([scene]).world if scene.moving else None
    return verify_moving(scene, bases, angles, substeps, rail_tol=tol, world=world)


def run_variant(
    scenes: Sequence[Scene],
    control: ControlSettings,
    grow: float = 0.0,
    grid: int = 1,
    converge: bool = False,
    field: FieldSettings | None = None,
    device: str | None = None,
) -> list[RunResult]:
    """One controller (manip.method.methods.preset_control, varied with dataclasses.replace) on every
    scene in one kind of field, as the default method's variants stage runs it: the field's
    ellipses grown by `grow` times the scene's largest margin, the grid `grid` times the
    scene's, the field solved to convergence with `converge`. The exact verifier and the safety
    net as in every run; no history kept. One result per scene."""
    variant = Variant(control, grow, grid, converge)
    return run_variants(scenes, [variant], field or FieldSettings(), device, set())[0]


def save_record(result: RunResult, path: str | Path) -> None:
    """Write a result's run record (docs/csv.md, Run record), atomically."""
    arrays = record_arrays(
        result, result.settings_json, result.field_iterations, result.field_s, result.run_s
    )
    save_npz_atomic(Path(path), **arrays)


class Rows(list):
    """Rows of `evaluate`: one dict a scene with the CSV's columns; numbers as int or float,
    empty cells as None, the rest as str."""

    def to_arrow(self):
        """The rows as a pyarrow Table (needs pyarrow)."""
        import pyarrow as pa

        return pa.Table.from_pylist(list(self)).select(COLUMNS)


def _typed(cell):
    if isinstance(cell, int | float) or cell is None:
        return cell
    if cell == "":
        return None
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return cell


def evaluate(
    scenes: Iterable[Scene],
    method: str | Method = "default",
    settings: Mapping | Sequence[str] | None = None,
    field: FieldSettings | None = None,
    chunk: int = 250,
    out: str | Path | None = None,
    device: str | None = None,
) -> Rows:
    """Run many scenes, `chunk` a batch, and return one row per scene (the CSV's columns);
    with `out`, also write the CSV."""
    rows = Rows()
    _evaluate(
        scenes, Path(out) if out else None, _how(method, settings), field, chunk=chunk, device=device,
        on_rows=lambda chunk: rows.extend({k: _typed(v) for k, v in r.items()} for r in chunk),
    )  # fmt: skip
    return rows
