"""Scene files (docs/scene.md): load, validate, and hold one scene.

A scene is the paper's problem (docs/scene.md): a rectangular envelope [0, W] x [0, H], a planar
arm of n links on a fixed base, a goal point, ellipse obstacles (paper §2, Tables II-III)
and zero-thickness walls (the paper's "line-line" case). Every problem in a file is refused
with one `SceneError` naming the file, the key and what is wrong.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import tomllib
from pathlib import Path

import numpy as np

from manip.scene import geometry
from manip.scene.geometry import RAIL_TOL
from manip.scene.motion import TIME_STEP, Motion, parse_motion

GOAL_VALUE = -(2.0**126)
"""Dirichlet value held at the goal cell (paper §1.3)."""

DEFAULTS = {
    "field": {"grid": 100, "iterations": 7},
    "control": {"step": 0.006, "margin": [1.5, 4.4], "control_points": 14},
}
"""The paper's settings, used where a scene is silent (docs/method.md, Our reading of the paper)."""

_KEYS = {
    "": {"name", "note", "envelope", "arm", "goal", "obstacle", "wall", "field", "control", "time"},
    "envelope": {"size"},
    "arm": {"base", "links", "initial", "rail"},
    "goal": {"position", "tolerance"},
    "obstacle": {"center", "radii", "angle", "velocity", "spin", "pivot", "path"},
    "wall": {"points", "velocity", "spin", "pivot"},
    "field": {"grid", "iterations"},
    "control": {"step", "margin", "control_points"},
}
_REQUIRED = {
    "": {"envelope", "arm", "goal"},
    "envelope": {"size"},
    "arm": {"base", "links"},
    "goal": {"position"},
    "obstacle": {"center", "radii"},
    "wall": {"points"},
}
MAX_GRID = 4096
"""Largest grid side accepted: 4096^2 float64 cells is 128 MiB a scene."""


class SceneError(ValueError):
    """A scene that cannot be used. str() is the one-line message for the user."""

    def __init__(self, source: str, key: str, problem: str):
        self.source, self.key, self.problem = source, key, problem
        super().__init__(f"{source}: {key}: {problem}" if key else f"{source}: {problem}")


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """One scene, validated. Lengths in workspace units, angles in rad."""

    name: str
    note: str
    source: str
    """where the scene came from (a path, or a generator's description)"""
    text: str
    """the TOML text it was read from, so a record can stand alone"""
    envelope_size: np.ndarray
    """envelope width and height (2,) [units]"""
    base: np.ndarray
    """arm base (2,) [units]"""
    link_length: np.ndarray
    """link lengths (nlink,) [units]"""
    initial: np.ndarray | None
    """initial absolute link angles (nlink,) [rad], or None for the controller's default"""
    goal: np.ndarray
    """goal point (2,) [units]"""
    goal_tolerance: float
    """tip-to-goal distance that counts as reached [units]; default one grid cell"""
    obstacle_center: np.ndarray
    """ellipse centres (nobstacle, 2) [units]"""
    obstacle_radii: np.ndarray
    """ellipse semi-axes u, v before rotation (nobstacle, 2) [units]"""
    obstacle_angle: np.ndarray
    """ellipse rotations, counter-clockwise (nobstacle,) [rad]"""
    wall_start: np.ndarray
    """wall segment starts (nwall, 2) [units]; a polyline of k points gives k - 1 segments"""
    wall_end: np.ndarray
    """wall segment ends (nwall, 2) [units]"""
    grid: int
    """grid cells along the envelope's longer side (docs/method.md, The field)"""
    iterations: int
    """field sweeps in the fixed-count mode"""
    step: float
    """settling increment d_theta [rad]"""
    margin: tuple[float, float]
    """minimum and maximum margin-ellipse gap"""
    control_points: int
    """control points per link (eq 6)"""
    rail: np.ndarray | None = None
    """the base's rail (2, 2) [units]: its start and end (docs/rail.md), or None for a fixed base"""
    motion: Motion | None = None
    """how the obstacles and walls move (manip/scene/motion.py), or None where nothing moves; the
    arrays above are the world at t = 0"""

    @property
    def moving(self) -> bool:
        return self.motion is not None

    @property
    def time_step(self) -> float:
        """scene seconds per increment [s] (`[time] step`)"""
        return self.motion.time_step if self.motion is not None else TIME_STEP

    @property
    def nlink(self) -> int:
        return len(self.link_length)

    @property
    def nobstacle(self) -> int:
        return len(self.obstacle_center)

    @property
    def nwall(self) -> int:
        return len(self.wall_start)

    @property
    def grid_spacing(self) -> float:
        """distance between grid nodes [units]"""
        return float(max(self.envelope_size)) / self.grid

    @property
    def grid_shape(self) -> tuple[int, int]:
        """nodes along x and y; the last node on each axis lies on or past the envelope edge"""
        h = self.grid_spacing
        w, hh = self.envelope_size
        return int(math.ceil(w / h - 1e-9)) + 1, int(math.ceil(hh / h - 1e-9)) + 1

    def node(self, point) -> tuple[int, int]:
        """The grid node nearest a point (halves round up), kept off the outer ring."""
        nx, ny = self.grid_shape
        i, j = np.floor(np.asarray(point, float) / self.grid_spacing + 0.5).astype(int)
        return int(np.clip(i, 1, nx - 2)), int(np.clip(j, 1, ny - 2))

    @property
    def goal_node(self) -> tuple[int, int]:
        """The grid node held at GOAL_VALUE (kernels/field.py computes the same)."""
        return self.node(self.goal)

    def replace(self, **changes) -> Scene:
        """A copy with settings changed (validated like a file's)."""
        return dataclasses.replace(self, **check_settings(changes, self.source))


def check_settings(changes: dict, source: str) -> dict:
    """Scene settings (grid, iterations, step, control_points) validated as a file's keys are;
    other attributes pass unchecked. A bad value raises SceneError naming `source` and the
    file key (`field.grid`)."""
    checks = {
        "grid": lambda v: _check_int(source, "field.grid", v, 2, MAX_GRID),
        "iterations": lambda v: _check_int(source, "field.iterations", v, 0, 10**7),
        "step": lambda v: _check_step(source, "control.step", v),
        "control_points": lambda v: _check_int(source, "control.control_points", v, 1),
    }
    return {key: checks[key](value) if key in checks else value for key, value in changes.items()}


def load_scene(path: str | Path) -> Scene:
    """Read and validate one TOML scene file."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SceneError(source, "", "no such file" + _did_you_mean(path)) from None
    except IsADirectoryError:
        raise SceneError(source, "", "is a folder, not a scene file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise SceneError(source, "", f"cannot be read ({err})") from None
    return parse_scene(text, source, default_name=path.stem)


def _did_you_mean(path: Path) -> str:
    """'; did you mean example2?' where a missing file's name (no folder) is close to packaged
    scenes' names (difflib), the closest ones; else ''."""
    if len(path.parts) != 1:
        return ""
    import difflib

    name = path.stem if path.suffix == ".toml" else path.name
    scores = {n: difflib.SequenceMatcher(None, name, n).ratio() for n in packaged_names()}
    best = max(scores.values(), default=0.0)
    if best < 0.6:
        return ""
    close = [n for n, score in scores.items() if score == best]
    names = close[0] if len(close) == 1 else f"{', '.join(close[:-1])} or {close[-1]}"
    return f"; did you mean {names}?"


def packaged_scene_path(name: str) -> Path:
    """Path of a scene shipped with the package, e.g. 'example2'."""
    root = importlib.resources.files("manip.scenes")
    path = Path(str(root.joinpath(f"{name}.toml")))
    if not path.is_file():
        raise SceneError(f"{name}.toml", "", f"no packaged scene of that name ({packaged_names()})")
    return path


def scene_path(path_or_name: str | Path) -> Path:
    """A scene file's path: the path itself, or where no such file exists and a packaged scene
    has that name (`example2`, `hairpin`), the packaged one."""
    p = Path(path_or_name)
    if not p.exists() and str(path_or_name) in packaged_names():
        return packaged_scene_path(str(path_or_name))
    return p


def packaged_names() -> list[str]:
    root = Path(str(importlib.resources.files("manip.scenes")))
    return sorted(p.stem for p in root.glob("*.toml"))


def parse_scene(text: str, source: str, default_name: str = "scene") -> Scene:
    """Validate TOML text and build a Scene; `source` names it in messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise SceneError(source, "", f"not valid TOML ({err})") from None
    _check_keys(source, "", doc)

    name = doc.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise SceneError(source, "name", "must be a non-empty string")
    note = doc.get("note", "")
    if not isinstance(note, str):
        raise SceneError(source, "note", "must be a string")

    envelope = _table(source, doc, "envelope")
    size = _vector(source, "envelope.size", envelope["size"], 2, positive=True)

    arm = _table(source, doc, "arm")
    base = _vector(source, "arm.base", arm["base"], 2)
    links = arm["links"]
    if not isinstance(links, list) or not links:
        raise SceneError(source, "arm.links", "must be a non-empty list of link lengths")
    link_length = _vector(source, "arm.links", links, len(links), positive=True)

    goal_table = _table(source, doc, "goal")
    goal = _vector(source, "goal.position", goal_table["position"], 2)

    obstacles = _table_list(source, doc, "obstacle")
    center = np.zeros((len(obstacles), 2))
    radii = np.zeros((len(obstacles), 2))
    angle = np.zeros(len(obstacles))
    for k, ob in enumerate(obstacles):
        key = f"obstacle[{k}]"
        center[k] = _vector(source, f"{key}.center", ob["center"], 2)
        radii[k] = _vector(source, f"{key}.radii", ob["radii"], 2, positive=True)
        angle[k] = _number(source, f"{key}.angle", ob.get("angle", 0.0))

    starts, ends, wall_points = [], [], []
    for k, wall in enumerate(_table_list(source, doc, "wall")):
        key = f"wall[{k}].points"
        pts = wall["points"]
        if not isinstance(pts, list) or len(pts) < 2:
            raise SceneError(source, key, "a wall needs two or more points")
        pts = np.array([_vector(source, f"{key}[{i}]", p, 2) for i, p in enumerate(pts)])
        for i in range(len(pts) - 1):
            if np.array_equal(pts[i], pts[i + 1]):
                raise SceneError(source, key, f"points {i} and {i + 1} coincide (zero-length)")
        starts.extend(pts[:-1])
        ends.extend(pts[1:])
        wall_points.append((wall, pts))
    wall_start = np.array(starts, float).reshape(-1, 2)
    wall_end = np.array(ends, float).reshape(-1, 2)

    field = _table(source, doc, "field", required=False)
    control = _table(source, doc, "control", required=False)
    grid = _check_int(source, "field.grid", field.get("grid", DEFAULTS["field"]["grid"]), 2, MAX_GRID)
    iterations = _check_int(
        source, "field.iterations", field.get("iterations", DEFAULTS["field"]["iterations"]), 0, 10**7
    )
    step = _check_step(source, "control.step", control.get("step", DEFAULTS["control"]["step"]))
    margin = _vector(source, "control.margin", control.get("margin", DEFAULTS["control"]["margin"]), 2)
    if margin[0] < 0 or margin[1] < margin[0]:
        raise SceneError(source, "control.margin", f"needs 0 <= minimum <= maximum, got {margin.tolist()}")
    control_points = _check_int(
        source,
        "control.control_points",
        control.get("control_points", DEFAULTS["control"]["control_points"]),
        1,
        10**4,
    )

    spacing = float(max(size)) / grid
    tolerance = goal_table.get("tolerance", spacing)
    tolerance = _number(source, "goal.tolerance", tolerance)
    if tolerance <= 0:
        raise SceneError(source, "goal.tolerance", f"must be positive, got {tolerance}")

    initial = arm.get("initial")
    if initial is not None:
        if not isinstance(initial, list) or len(initial) != len(link_length):
            raise SceneError(source, "arm.initial", f"must list one angle per link ({len(link_length)})")
        initial = _vector(source, "arm.initial", initial, len(link_length))

    motion = parse_motion(
        source, doc, obstacles, wall_points, center, angle, radii, (_number, _vector, SceneError)
    )
    rail = None
    if "rail" in arm and motion is not None:
        raise SceneError(source, "arm.rail", "a base on a rail does not combine with moving obstacles")
    if "rail" in arm:
        rail = _rail(source, arm["rail"], base, size)
        heading = math.atan2(*(rail[1] - rail[0])[::-1])
        if initial is None:  # the arm's start on a rail: straight along it
            initial = np.full(len(link_length), heading)
        elif abs(math.remainder(float(initial[0]) - heading, 2.0 * math.pi)) > 1e-9:
            raise SceneError(
                source,
                "arm.initial",
                f"the first link ({float(initial[0]):.6g} rad) must lie along arm.rail "
                f"(heading {heading:.6g} rad) at the start",
            )

    scene = Scene(
        name=name,
        note=note,
        source=source,
        text=text,
        envelope_size=size,
        base=base,
        link_length=link_length,
        initial=initial,
        goal=goal,
        goal_tolerance=tolerance,
        obstacle_center=center,
        obstacle_radii=radii,
        obstacle_angle=angle,
        wall_start=wall_start,
        wall_end=wall_end,
        grid=grid,
        iterations=iterations,
        step=step,
        margin=(float(margin[0]), float(margin[1])),
        control_points=control_points,
        rail=rail,
        motion=motion,
    )
    check_placement(scene)
    check_start_crossing(scene)
    return scene


def check_placement(scene: Scene) -> None:
    """The checks a file's numbers alone cannot pass: base and goal strictly inside the
    envelope and in free space, and the initial configuration (if any) touching nothing.
    Raises SceneError naming the key. `parse_scene` runs them on every scene it builds. With a
    rail (docs/rail.md) the base may lie on the rail's part behind the envelope, the rail is
    checked free of every obstacle and wall, and the start's links on that part are the
    rail's (manip.scene.geometry.rail_state_problem)."""
    if scene.rail is None:
        _check_point_free(scene, "arm.base", scene.base)
    else:
        _check_rail_free(scene)
    _check_point_free(scene, "goal.position", scene.goal)
    if scene.initial is not None:
        if scene.rail is not None:
            why = geometry.rail_state_problem(scene, scene.base, scene.initial)
        else:
            why = geometry.chain_collision(scene, scene.initial)
        if why is not None:
            raise SceneError(scene.source, "arm.initial", f"the initial configuration collides: {why}")


def check_start_crossing(scene: Scene) -> None:
    """The initial configuration (if any) must not cross itself: no two links touching
    (geometry.chain_self_contact: non-neighbours within a 1e-9 share of their lengths,
    neighbours folded onto each other). Raises SceneError naming arm.initial and the two links.
    `parse_scene` runs this on every scene it builds."""
    if scene.initial is None:
        return
    pair = geometry.chain_self_contact(scene.base, scene.link_length, scene.initial)
    if pair is None:
        return
    i, j = pair
    how = "fold onto each other" if j == i + 1 else "touch"
    raise SceneError(
        scene.source, "arm.initial", f"the initial configuration crosses itself: links {i} and {j} {how}"
    )


def _check_point_free(scene: Scene, key: str, point: np.ndarray) -> None:
    w, h = scene.envelope_size
    if not (0 < point[0] < w and 0 < point[1] < h):
        raise SceneError(
            scene.source, key, f"{point.tolist()} is not strictly inside the envelope [0, {w}] x [0, {h}]"
        )
    inside = geometry.point_in_ellipse(
        point, scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle
    )
    if inside.any():
        raise SceneError(scene.source, key, f"{point.tolist()} is inside obstacle {int(np.argmax(inside))}")
    if scene.nwall:
        dist = geometry.point_segment_distance(point, scene.wall_start, scene.wall_end)
        if (dist == 0).any():
            raise SceneError(
                scene.source, key, f"{point.tolist()} lies on wall segment {int(np.argmax(dist == 0))}"
            )


def _rail(source: str, value, base: np.ndarray, size: np.ndarray) -> np.ndarray:
    """`arm.rail`, checked on its own numbers: two distinct points, the end strictly inside the
    envelope, the base on the segment. (2, 2)."""
    key = "arm.rail"
    if not isinstance(value, list) or len(value) != 2:
        raise SceneError(source, key, f"must be two points [[x0, y0], [x1, y1]] (start, end), got {value!r}")
    rail = np.array([_vector(source, f"{key}[{i}]", p, 2) for i, p in enumerate(value)])
    length = float(np.hypot(*(rail[1] - rail[0])))
    if length == 0.0:
        raise SceneError(source, key, "its start and end coincide (a rail needs a length)")
    w, h = size
    if not (0 < rail[1, 0] < w and 0 < rail[1, 1] < h):
        raise SceneError(
            source, key, f"its end {rail[1].tolist()} is not strictly inside the envelope [0, {w}] x [0, {h}]"
        )
    off = float(geometry.point_segment_distance(base, rail[0], rail[1]))
    if off > RAIL_TOL * length:
        raise SceneError(
            source, key, f"arm.base {base.tolist()} is not on the rail (it lies {off:.6g} from it)"
        )
    return rail


def _check_rail_free(scene: Scene) -> None:
    a, b = scene.rail
    hit = geometry.segment_hits_ellipse(
        a, b, scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle
    )
    if hit.any():
        raise SceneError(scene.source, "arm.rail", f"the rail touches obstacle {int(np.argmax(hit))}")
    if scene.nwall:
        hit = geometry.segment_hits_segment(a, b, scene.wall_start, scene.wall_end)
        if hit.any():
            raise SceneError(scene.source, "arm.rail", f"the rail touches wall segment {int(np.argmax(hit))}")
    _check_point_free(scene, "arm.rail", b)


def _check_keys(source: str, where: str, table: dict) -> None:
    allowed = _KEYS[where]
    for key in table:
        if key not in allowed:
            full = f"{where}.{key}" if where else key
            raise SceneError(source, full, f"unknown key (allowed: {', '.join(sorted(allowed))})")
    for key in sorted(_REQUIRED.get(where, ())):
        if key not in table:
            full = f"{where}.{key}" if where else key
            raise SceneError(source, full, "missing")


def _table(source: str, doc: dict, key: str, required: bool = True) -> dict:
    if key not in doc:
        if required:
            raise SceneError(source, key, "missing")
        return {}
    table = doc[key]
    if not isinstance(table, dict):
        raise SceneError(source, key, f"must be a table [{key}], got {type(table).__name__}")
    _check_keys(source, key, table)
    return table


def _table_list(source: str, doc: dict, key: str) -> list[dict]:
    tables = doc.get(key, [])
    if not isinstance(tables, list) or not all(isinstance(t, dict) for t in tables):
        raise SceneError(source, key, f"must be an array of tables [[{key}]]")
    for k, table in enumerate(tables):
        allowed = _KEYS[key]
        for name in table:
            if name not in allowed:
                raise SceneError(
                    source, f"{key}[{k}].{name}", f"unknown key (allowed: {', '.join(sorted(allowed))})"
                )
        for name in sorted(_REQUIRED[key]):
            if name not in table:
                raise SceneError(source, f"{key}[{k}].{name}", "missing")
    return tables


def _number(source: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SceneError(source, key, f"must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise SceneError(source, key, f"must be finite, got {value}")
    if abs(value) > 1e12:
        raise SceneError(source, key, f"{value} is out of range (|x| <= 1e12)")
    return value


def _vector(source: str, key: str, value, n: int, positive: bool = False) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise SceneError(source, key, f"must be a list of {n} numbers, got {value!r}")
    out = np.array([_number(source, f"{key}[{i}]", v) for i, v in enumerate(value)])
    if positive and (out <= 0).any():
        raise SceneError(source, key, f"must be positive, got {value!r}")
    return out


def _check_int(source: str, key: str, value, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SceneError(source, key, f"must be an integer, got {type(value).__name__} {value!r}")
    if value < low or (high is not None and value > high):
        bound = f"{low} <= {key.split('.')[-1]}" + (f" <= {high}" if high is not None else "")
        raise SceneError(source, key, f"must satisfy {bound}, got {value}")
    return value


def _check_step(source: str, key: str, value) -> float:
    value = _number(source, key, value)
    if not 0 < value <= 0.5:
        raise SceneError(source, key, f"must lie in (0, 0.5] rad, got {value}")
    return value
