"""Scene generators: random obstacle fields, mirror images, OMPL's horn (the hairpin benchmark:
manip/scene/hairpin.py).

Generators write TOML text and return the Scene that reading it back gives, so a generated
scene's record carries a file that reproduces it. The hairpin is read back through the scene
loader; random fields, made by the thousand, build their Scene from the numbers they write (every
one a float's repr, which reads back exactly) and pass the loader's placement checks
(`check_placement`); tests/test_generate.py compares both with the loader's parse.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import numpy as np

from manip import fmath, interrupt
from manip.control.start import default_starts, free_nodes, route_zigzags
from manip.kernels.grid import free_nodes_batch, grid_distances_batch, grid_steps
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import DEFAULTS, Scene, SceneError, check_placement, parse_scene


def toml_number(x: float) -> str:
    """A number as TOML text that reads back to the same float (its repr)."""
    return repr(float(x))


def toml_point(p) -> str:
    """A point [x, y] as TOML text (`toml_number` each)."""
    return f"[{toml_number(p[0])}, {toml_number(p[1])}]"


def grid_route_length(scene: Scene, free: np.ndarray | None = None) -> float | None:
    """Length of the shortest 4-connected path over the scene's grid nodes from the base's node
    to the goal's, through nodes outside every ellipse, off the envelope edge and more than
    half a cell from every wall; None where no such path exists. An upper bound on the route
    (up to sqrt(2) x a diagonal), by a breadth-first search (kernels/grid.py). `free`: the
    scene's free nodes (`free_nodes`) where already made."""
    free = free_nodes(scene) if free is None else free
    steps = grid_steps(free, scene.node(scene.base), scene.node(scene.goal))
    return None if steps is None else steps * scene.grid_spacing


def _route_from(steps: np.ndarray, node: tuple[int, int], h: float) -> float | None:
    """`grid_route_length` from the grid's steps to the goal (`grid_distances`): the steps at
    `node`, or where that node is not free (the search counts it free) one more than its
    nearest reached neighbour's; None where none is reached."""
    i, j = node
    if steps[i, j] >= 0:
        return int(steps[i, j]) * h
    near = [int(steps[a, b]) for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))]
    near = [x for x in near if x >= 0]
    return (1 + min(near)) * h if near else None


RANDOM_STARTS = ("route", "across")
"""the starts a random field may be written with (`random_scene`)"""


def random_scene_toml(
    seed: int,
    grid: int = 100,
    nobstacle_max: int = 10,
    size: tuple[float, float] | None = None,
    start: str = "route",
) -> str:
    """The TOML text of `random_scene` (see there)."""
    return _random_scene(seed, grid, nobstacle_max, size, start)[0]


def _random_scene(seed: int, grid: int, nobstacle_max: int, size, start: str = "route") -> tuple[str, Scene]:
    """A seeded random obstacle field.

    Envelope W, H ~ U[400, 1000] each (or `size`); k ~ U{0..nobstacle_max} ellipses with centres
    uniform in the envelope, semi-axes ~ U[0.02, 0.15] x max(W, H) each, angle ~ U[0, pi);
    base and goal uniform in the envelope, redrawn until both are free and at least
    0.3 x max(W, H) apart and the controller's "across" start fold (toward the goal, a zigzag
    that does not cross itself) touches nothing and a route joins them; 6-12 equal links whose
    total is the larger of 1.5 x the straight base-goal distance and 1.1 x the measured route
    (`grid_route_length`). The start is written into the file (`arm.initial`), so every method
    starts from the same place: with `start` "route" (the default) the route zigzag
    (`manip.control.start.route_zigzag`: the links laid along the route from the base in a zigzag that
    does not cross itself) or, where none is laid, that "across" fold; with "across" the fold.
    The start changes nothing else in the scene.
    The same seed gives the same scene everywhere (NumPy's PCG64).
    Made by `_random_batch` (this seed alone).
    """
    return _random_batch([seed], grid, nobstacle_max, size, start)[0]


class _Draws:
    """One seed's stream of draws (`_random_scene`): the envelope, obstacles and arm first, then
    base and goal pairs, each redrawn until free and far enough apart (`next_probe`)."""

    def __init__(self, seed: int, grid: int, nobstacle_max: int, size):
        rng = np.random.default_rng(seed)
        w, h = rng.uniform(400.0, 1000.0, 2)
        if size is not None:
            w, h = (float(x) for x in size)
        self.seed, self.grid, self.rng, self.w, self.h = seed, grid, rng, w, h
        self.longest = max(w, h)
        k = int(rng.integers(0, nobstacle_max + 1))
        self.center = rng.uniform([0, 0], [w, h], (k, 2))
        self.radii = rng.uniform(0.02, 0.15, (k, 2)) * self.longest
        self.angle = rng.uniform(0, math.pi, k)
        self.nlink = int(rng.integers(6, 13))
        self.obstacles = _obstacles_text(self.center, self.radii, self.angle)
        self.draws = 0

    def next_probe(self) -> Scene:
        """The next base and goal that are free and at least 0.3 x max(W, H) apart, as the probe
        scene (links of 1, no start); RuntimeError after 10 000 draws in all."""
        w, h = self.w, self.h
        while self.draws < 10_000:
            self.draws += 1
            base, goal = self.rng.uniform([0.02 * w, 0.02 * h], [0.98 * w, 0.98 * h], (2, 2))
            clear = not any(
                geometry.point_in_ellipse(p, self.center, self.radii * 1.05, self.angle).any()
                for p in (base, goal)
            )
            if clear and fmath.norm(goal - base) >= 0.3 * self.longest:
                return _probe_scene(
                    self.seed, w, h, base, goal, self.nlink, self.center, self.radii, self.angle,
                    self.grid, self.obstacles,
                )  # fmt: skip
        raise RuntimeError(f"seed {self.seed}: no free base, goal and start found")

    def scene(self, probe: Scene, link: float, initial) -> tuple[str, Scene]:
        """The probe with its links and start: the file's text and the Scene it reads back as
        (every number in it is a float's repr; tests/test_generate.py compares it with the parse)."""
        text = _random_text(
            self.seed, self.w, self.h, probe.base, probe.goal, link, self.nlink, self.obstacles, self.grid,
            initial,
        )  # fmt: skip
        scene = dataclasses.replace(
            probe,
            link_length=np.full(self.nlink, float(link)),
            source=f"<random seed={self.seed}>",
            text=text,
            initial=np.array([float(a) for a in initial]),
        )
        return text, scene


def _random_batch(
    seeds: Sequence[int], grid: int, nobstacle_max: int, size, start: str
) -> list[tuple[str, Scene]]:
    """`_random_scene` of each seed, made together: every seed's stream is drawn on as alone,
    and the searches of a round of draws (free nodes, route, fold, zigzag) run in one launch
    each over all the seeds still drawing (kernels/grid.py, kernels/start.py)."""
    if start not in RANDOM_STARTS:
        raise ValueError(f"start must be one of {RANDOM_STARTS}, got {start!r}")
    draws = [_Draws(seed, grid, nobstacle_max, size) for seed in seeds]
    out: list = [None] * len(seeds)
    todo = list(range(len(seeds)))
    while todo:
        probes = [draws[k].next_probe() for k in todo]
        free = free_nodes_batch(SceneBatch(probes, "cpu"))  # the final scenes' too: only the links differ
        steps = grid_distances_batch(free, [p.node(p.goal) for p in probes])  # route length and zigzag
        routed = []
        for k, probe, st in zip(todo, probes, steps, strict=True):
            route = _route_from(st, probe.node(probe.base), probe.grid_spacing)
            if route is None:  # base and goal in different pockets: no route to measure
                continue
            d = draws[k]
            link = max(1.5 * float(fmath.norm(probe.goal - probe.base)), 1.1 * route) / d.nlink
            sized = dataclasses.replace(probe, link_length=np.full(d.nlink, float(link)))
            routed.append((k, sized, link, st))
        folds = default_starts(
            [s for _, s, _, _ in routed], [s.goal - s.base for _, s, _, _ in routed], "across"
        )
        fold_found = [(r, f) for r, f in zip(routed, folds, strict=True) if f is not None]  # none: draw again
        if start == "route":
            laid = route_zigzags([r[1] for r, _ in fold_found], [r[3] for r, _ in fold_found])
        else:
            laid = [None] * len(fold_found)
        for ((k, sized, link, _), fold), zigzag in zip(fold_found, laid, strict=True):
            text, scene = draws[k].scene(sized, link, fold if zigzag is None else zigzag)
            try:
                check_placement(scene)  # as the loader checks a file
            except SceneError:
                continue
            out[k] = (text, scene)
        todo = [k for k in todo if out[k] is None]
    return out


def random_scenes_made(
    seeds: Sequence[int],
    grid: int = 100,
    nobstacle_max: int = 10,
    size: tuple[float, float] | None = None,
    start: str = "route",
) -> list[Scene]:
    """`random_scene` of each seed, the same scenes, made together (`_random_batch`): about
    four times the scenes a second of one at a time. Made `GENERATE_BLOCK` seeds at a time (each
    seed's scene is the same in any block), the interrupt flag looked at before each block."""
    seeds = list(seeds)
    out = []
    for b in range(0, len(seeds), GENERATE_BLOCK):
        interrupt.check()
        out += [s for _, s in _random_batch(seeds[b : b + GENERATE_BLOCK], grid, nobstacle_max, size, start)]
    return out


GENERATE_BLOCK = 250
"""seeds `random_scenes_made` makes in one `_random_batch`: a few seconds' work at most, so an
interrupt is seen within that however many scenes a chunk holds"""


def _obstacles_text(center, radii, angle) -> str:
    return "".join(
        f"\n[[obstacle]]\ncenter = {toml_point(c)}\nradii = {toml_point(r)}\nangle = {toml_number(a)}\n"
        for c, r, a in zip(center, radii, angle, strict=True)
    )


_RANDOM_ITERATIONS = 7
"""field sweeps a random scene's file asks for"""


def _probe_scene(seed, w, h, base, goal, nlink, center, radii, angle, grid, obstacles) -> Scene:
    """The Scene that parsing the probe's text (links of 1, no start) gives, built without the
    parse: every number in that text is a float's repr, which reads back as the same float,
    and the rest are the loader's defaults (tests/test_generate.py compares the two)."""
    text = _random_text(seed, w, h, base, goal, 1.0, nlink, obstacles, grid, None)
    size = np.array([float(w), float(h)])
    control = DEFAULTS["control"]
    return Scene(
        name=f"random_{seed:05d}",
        note=f"random obstacle field, seed {seed} (manip.scene.generate.random_scene_toml)",
        source="<probe>",
        text=text,
        envelope_size=size,
        base=np.array([float(base[0]), float(base[1])]),
        link_length=np.full(nlink, 1.0),
        initial=None,
        goal=np.array([float(goal[0]), float(goal[1])]),
        goal_tolerance=float(max(size)) / grid,
        obstacle_center=np.array(center, float).reshape(-1, 2),
        obstacle_radii=np.array(radii, float).reshape(-1, 2),
        obstacle_angle=np.array(angle, float).reshape(-1),
        wall_start=np.zeros((0, 2)),
        wall_end=np.zeros((0, 2)),
        grid=grid,
        iterations=_RANDOM_ITERATIONS,
        step=float(control["step"]),
        margin=(float(control["margin"][0]), float(control["margin"][1])),
        control_points=control["control_points"],
    )


def _random_text(seed, w, h, base, goal, link, nlink, obstacles, grid, initial) -> str:
    start = "" if initial is None else f"initial = [{', '.join(toml_number(a) for a in initial)}]\n"
    return f"""name = "random_{seed:05d}"
note = "random obstacle field, seed {seed} (manip.scene.generate.random_scene_toml)"

[envelope]
size = {toml_point((w, h))}

[arm]
base = {toml_point(base)}
links = [{", ".join([toml_number(link)] * nlink)}]
{start}
[goal]
position = {toml_point(goal)}
{obstacles}
[field]
grid = {grid}
iterations = {_RANDOM_ITERATIONS}
"""


def random_scene(
    seed: int,
    grid: int = 100,
    nobstacle_max: int = 10,
    size: tuple[float, float] | None = None,
    start: str = "route",
) -> Scene:
    """A seeded random obstacle field as a validated Scene, the one its TOML text reads back
    as (`_random_scene` documents the distribution and `start`)."""
    return _random_scene(seed, grid, nobstacle_max, size, start)[1]


def scene_toml(scene: Scene, name: str | None = None, note: str | None = None) -> str:
    """A scene file that reads back as `scene` (every number a float's repr; each wall segment
    written as a two-point wall)."""
    start = (
        "" if scene.initial is None else f"initial = [{', '.join(toml_number(a) for a in scene.initial)}]\n"
    )
    walls = "".join(
        f"\n[[wall]]\npoints = [{toml_point(a)}, {toml_point(b)}]\n"
        for a, b in zip(scene.wall_start, scene.wall_end, strict=True)
    )
    lo, hi = scene.margin
    return f"""name = "{name or scene.name}"
note = "{note if note is not None else scene.note}"

[envelope]
size = {toml_point(scene.envelope_size)}

[arm]
base = {toml_point(scene.base)}
links = [{", ".join(toml_number(x) for x in scene.link_length)}]
{start}
[goal]
position = {toml_point(scene.goal)}
tolerance = {toml_number(scene.goal_tolerance)}
{_obstacles_text(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle)}{walls}
[field]
grid = {scene.grid}
iterations = {scene.iterations}

[control]
step = {toml_number(scene.step)}
margin = [{toml_number(lo)}, {toml_number(hi)}]
control_points = {scene.control_points}
"""


def mirror(scene: Scene) -> Scene:
    """The scene's mirror image in the envelope's vertical centre line (x -> W - x): the same
    problem drawn the other way round, read back through the loader."""
    w = float(scene.envelope_size[0])

    def flip(p):
        p = np.array(p, float).reshape(-1, 2)
        return np.stack([w - p[:, 0], p[:, 1]], axis=1)

    image = dataclasses.replace(
        scene,
        base=flip(scene.base)[0],
        goal=flip(scene.goal)[0],
        obstacle_center=flip(scene.obstacle_center),
        obstacle_angle=-scene.obstacle_angle,
        wall_start=flip(scene.wall_start),
        wall_end=flip(scene.wall_end),
        initial=None if scene.initial is None else math.pi - scene.initial,
    )
    text = scene_toml(
        image, f"{scene.name}_mirror", f"mirror image (x -> W - x) of {scene.name}: {scene.note}"
    )
    return parse_scene(text, f"mirror of {scene.source}")


def horn_toml(n: int) -> str:
    """OMPL's horn (ompl demos/KinematicChainBenchmark.cpp `createHornEnvironment`) for n links,
    shifted so the base sits at the centre of a 2.2 x 2.2 envelope (the arm is 1 long).

    n links of 1/n from the base at (0, 0) (before the shift); two wall polylines of n - 1
    segments with headings k pi / n (k = 1 .. n - 1), from (1/n, -e) with segments
    (1 + pi e) / n and from (1/n, +e) with segments (1 - pi e) / n, e = ln n / n: a half-turn
    channel of width 2e, open at both ends. The start lies along the channel (relative joint
    angles 0, pi/n, ..., pi/n); the goal is the tip of the arm laid straight out to the left of
    the base (OMPL's goal state, first joint pi - 0.001), a point here with a tolerance of a
    tenth of the channel's width. Margins [e / 20, e / 8]; the grid puts six cells across the
    channel (at least 100)."""
    e = math.log(n) / n
    w = 1.0 / n
    shift = 1.1
    walls = []
    for sign, scale in ((-1.0, 1.0 + math.pi * e), (1.0, 1.0 - math.pi * e)):
        x, y, theta = w, sign * e, 0.0
        points = [(x, y)]
        for _ in range(n - 1):
            theta += math.pi / n
            x, y = x + math.cos(theta) * w * scale, y + math.sin(theta) * w * scale
            points.append((x, y))
        walls.append(points)
    initial = [k * math.pi / n for k in range(n)]  # absolute angles: link k turned k pi / n
    goal_angle = math.pi - 0.001
    goal = (shift + math.cos(goal_angle), shift + math.sin(goal_angle))
    grid = max(100, math.ceil(2.2 / (e / 3.0)))
    wall_text = "".join(
        f"\n[[wall]]\npoints = [{', '.join(toml_point((px + shift, py + shift)) for px, py in pts)}]\n"
        for pts in walls
    )
    return f"""name = "horn_{n}"
note = "OMPL's horn (KinematicChainBenchmark) for {n} links of 1/{n}, shifted by (1.1, 1.1)"

[envelope]
size = [2.2, 2.2]

[arm]
base = {toml_point((shift, shift))}
links = [{", ".join([toml_number(w)] * n)}]
initial = [{", ".join(toml_number(a) for a in initial)}]

[goal]
position = {toml_point(goal)}
tolerance = {toml_number(0.2 * e)}
{wall_text}
[field]
grid = {grid}
iterations = 7

[control]
margin = [{toml_number(e / 20)}, {toml_number(e / 8)}]
"""


def horn(n: int) -> Scene:
    """OMPL's horn for n links as a validated Scene (`horn_toml`)."""
    return parse_scene(horn_toml(n), f"<horn n={n}>")


DRIFT_SPEED = 0.02
"""`drifting`'s speed bound: this share of the envelope's longer side a second"""


def drifting(scene: Scene, speed: float | None = None) -> Scene:
    """A random field whose obstacles drift: each a constant velocity, direction uniform, speed
    ~ U[0, speed] (default DRIFT_SPEED x max(W, H) a second), drawn from its own stream (seed
    and 1, so the static field is the same). An obstacle whose straight drift would ever cover
    the base or the goal (its strip, grown by 5 %, meets them) is drawn again, up to 10 times,
    then kept still. The scene's text gets each velocity and reads back as the Scene returned."""
    seed = int(scene.name.rsplit("_", 1)[-1])
    rng = np.random.default_rng([seed, 1])
    bound = DRIFT_SPEED * float(max(scene.envelope_size)) if speed is None else float(speed)
    far = 1e4 * float(max(scene.envelope_size)) / max(bound, 1e-9)  # a time past every meeting [s]
    velocities = []
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        v = np.zeros(2)
        for _ in range(10):
            heading, size = rng.uniform(0.0, 2.0 * math.pi), rng.uniform(0.0, bound)
            trial = size * np.array([math.cos(heading), math.sin(heading)])
            ends = (scene.base, scene.goal)
            covers = any(geometry.segment_hits_ellipse(p, p - far * trial, c, 1.05 * r, a) for p in ends)
            if not covers:
                v = trial
                break
        velocities.append(v)
    head, *tables = scene.text.split("[[obstacle]]\n")
    text = head
    for table, v in zip(tables, velocities, strict=True):
        lines = table.split("\n")
        at = next(k for k, line in enumerate(lines) if line.startswith("angle = "))
        lines.insert(at + 1, f"velocity = {toml_point(v)}")
        text += "[[obstacle]]\n" + "\n".join(lines)
    text = text.replace('note = "random obstacle field', 'note = "random obstacle field, drifting', 1)
    moved = parse_scene(text, scene.source)
    return dataclasses.replace(moved, source=scene.source)


class RandomFields(Sequence):
    """`count` random fields, seeds `seed`.., written with `start` (`RANDOM_STARTS`), drifting
    where `moving` (`drifting`), each with
    the scene settings `changes` applied: a sequence of callables that make the scene
    (`random_scene(seed + i, start=start).replace(**changes)`). A slice is another RandomFields,
    a few numbers however many scenes it names, so a batch's share can be sent to another
    process and made there."""

    def __init__(
        self, seed: int, count: int, changes: dict | None = None, start: str = "route", moving: bool = False
    ):
        if start not in RANDOM_STARTS:
            raise ValueError(f"start must be one of {RANDOM_STARTS}, got {start!r}")
        self.seed, self.count, self.changes = int(seed), int(count), dict(changes or {})
        self.start, self.moving = start, bool(moving)

    def __len__(self) -> int:
        return self.count

    def __getitem__(self, index):
        if isinstance(index, slice):
            start, stop, step = index.indices(self.count)
            if step != 1:
                raise ValueError("RandomFields slices take step 1")
            count = max(0, stop - start)
            return RandomFields(self.seed + start, count, self.changes, self.start, self.moving)
        if index < 0:
            index += self.count
        if not 0 <= index < self.count:
            raise IndexError(index)
        return functools.partial(_random_with, self.seed + index, self.changes, self.start, self.moving)

    def scenes(self) -> list[Scene]:
        """Every scene, made together (`random_scenes_made`): the same scenes as calling each item."""
        made = random_scenes_made(range(self.seed, self.seed + self.count), start=self.start)
        if self.moving:
            made = [drifting(scene) for scene in made]
        return [scene.replace(**self.changes) if self.changes else scene for scene in made]

    def __repr__(self) -> str:
        return (
            f"RandomFields(seed={self.seed}, count={self.count}, changes={self.changes},"
            f" start={self.start!r}, moving={self.moving})"
        )


def _random_with(seed: int, changes: dict, start: str = "route", moving: bool = False) -> Scene:
    scene = random_scene(seed, start=start)
    if moving:
        scene = drifting(scene)
    return scene.replace(**changes) if changes else scene
