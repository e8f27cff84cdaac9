"""The stages of a method (manip/method/methods.py) and what each runs: a controller in one or more
kinds of field (`ControlStage`: fast, persist, variants), the shape planner (`ShapeStage`,
manip/planners/shape.py), the planner (`PlanStage`, manip/planners/plan.py) and follow-the-leader
insertion on a rail (`RailStage`, manip/planners/rail.py). Every stage answers the same two calls:
`takes(result)`, whether it takes a scene whose run so far is `result`, and `run(open)`, the new run
of each scene it takes (None: the scene keeps its run) with its share of the stage's wall time."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from manip import interrupt
from manip.control.controller import Controller, ControlSettings
from manip.control.runs import RunResult, without_history
from manip.field.potential import FieldSettings, solve_field
from manip.kernels.stop import REACHED, RUNNING
from manip.planners.plan import PlanSettings, goal_configurations, infeasible_gap, route_field
from manip.planners.rail import RailSettings, run_rail
from manip.planners.shape import ShapeSettings, finish, plan_shape
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene
from manip.scene.motion import obstacle_pose


@dataclasses.dataclass(frozen=True)
class Variant:
    """One controller in one kind of field."""

    control: ControlSettings
    grow: float = 0.0
    """field only: every ellipse grown by this many times the scene's largest margin (an
    ellipse whose growth would cover the base or the goal is left as it is)"""
    grid: int = 1
    """field and controller: the scene's grid times this"""
    converge: bool = False
    """solve the field to convergence"""
    sweep: float = 0.0
    """field only, moving scenes: with each moving ellipse, SWEEP_COPIES copies of it where it
    will be up to `sweep` seconds later, moving with it (`_swept_for_field`): the field keeps
    the route off where the obstacles are going; the controller, the net and the verifier see
    the world as it is. 0: the scene's own field"""

    @property
    def label(self) -> str:
        parts = [f"grown {self.grow:g} m_max"] if self.grow else []
        parts += [f"grid x{self.grid}"] if self.grid != 1 else []
        parts += ["converged"] if self.converge else []
        parts += [f"swept {self.sweep:g} s"] if self.sweep else []
        return ", ".join(parts) or "scene's field"


@dataclasses.dataclass
class Open:
    """The scenes a stage is given, slot for slot: each scene, its start, its run so far (the
    earlier stages' result) and whether its history is kept."""

    scenes: list[Scene]
    starts: list[np.ndarray]
    results: list[RunResult]
    keep: list[bool]
    field_settings: FieldSettings
    device: str | None


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage of a method: which scenes it takes (`takes`) and how it runs them (`run`), the
    same two calls for every kind (ControlStage, ShapeStage, PlanStage, RailStage)."""

    name: str
    variants: tuple[Variant, ...] = ()
    plan: PlanSettings | None = None
    """the planner's settings (the plan stage); its controller is `variants[0].control`"""
    shape: ShapeSettings | None = None
    """the shape planner's settings (the shape stage); its finishing controller is
    `variants[0].control`"""
    rail: RailSettings | None = None
    """the rail planner's settings (the rail stage, scenes with `arm.rail` only); its finishing
    controller is `variants[0].control`"""

    def takes(self, result: RunResult) -> bool:
        """Whether this stage takes a scene whose run so far is `result`: a fixed-base stage
        takes the runs that ended without reaching (stalled, frozen, out of budget, struck by
        a moving obstacle)."""
        return not result.reached and result.status in ("stalled", "frozen", "budget", "struck")

    def run(self, open: Open) -> tuple[list[RunResult | None], list[float]]:
        """Each open scene's new run (None: it keeps the run it had) and its share of the
        stage's wall time [s]."""
        raise NotImplementedError


def _shared(runs: list, ts: float) -> tuple[list, list[float]]:
    """A batched stage's runs, each scene with an equal share of the wall time since ts."""
    wall = time.perf_counter() - ts
    return runs, [wall / len(runs)] * len(runs)


@dataclasses.dataclass(frozen=True)
class ControlStage(Stage):
    """A controller in one or more kinds of field (`variants`), all in one batch; a scene's run
    is `_pick`'s choice of its variants' runs (fast, persist, variants)."""

    def run(self, open: Open) -> tuple[list[RunResult | None], list[float]]:
        ts = time.perf_counter()
        runs = run_variants(
            open.scenes, self.variants, open.field_settings, open.device,
            {k for k, keep in enumerate(open.keep) if keep}, beaten=True,
        )  # fmt: skip
        picked = [
            _pick([runs[v][k] for v in range(len(self.variants))], self) for k in range(len(open.scenes))
        ]
        # no variant's field gave a start: the scene keeps the run it had
        return _shared([r if r.status != "no start" else None for r in picked], ts)


@dataclasses.dataclass(frozen=True)
class MovingStage(ControlStage):
    """A ControlStage for moving scenes only (static scenes never enter it)."""

    def takes(self, result: RunResult) -> bool:
        return result.scene.moving and super().takes(result)


@dataclasses.dataclass(frozen=True)
class ShapeStage(Stage):
    """The shape planner, one scene at a time (`_shape`)."""

    def takes(self, result: RunResult) -> bool:
        # keeps links apart: also the scenes reached only by crossing them; plans for a
        # static world only
        if result.scene.moving:
            return False
        return super().takes(result) or (result.reached and result.self_collided)

    def run(self, open: Open) -> tuple[list[RunResult | None], list[float]]:
        runs, seconds = [], []
        for result, start, keep in zip(open.results, open.starts, open.keep, strict=True):
            interrupt.check()
            tp = time.perf_counter()
            runs.append(_shape(result, start, self, open.field_settings, open.device, keep))
            seconds.append(time.perf_counter() - tp)
        return runs, seconds


@dataclasses.dataclass(frozen=True)
class PlanStage(Stage):
    """The planner (`plan_scenes`): every scene's route fields of one round in one batch; a
    static world's scenes only."""

    def takes(self, result: RunResult) -> bool:
        return not result.scene.moving and super().takes(result)

    def run(self, open: Open) -> tuple[list[RunResult | None], list[float]]:
        ts = time.perf_counter()
        planned = plan_scenes(
            [r.scene for r in open.results], open.starts, self.variants[0].control,
            open.field_settings, self.plan, open.device,
        )  # fmt: skip
        runs = [
            _planned(r, plan, self, keep)
            for r, plan, keep in zip(open.results, planned, open.keep, strict=True)
        ]
        return _shared(runs, ts)


@dataclasses.dataclass(frozen=True)
class RailStage(Stage):
    """Follow-the-leader insertion (manip/planners/rail.py), one scene at a time: the scenes whose base
    slides on a rail, and only those (`solve`)."""

    def takes(self, result: RunResult) -> bool:
        return result.scene.rail is not None

    def run(self, open: Open) -> tuple[list[RunResult | None], list[float]]:
        runs, seconds = [], []
        for scene, keep in zip(open.scenes, open.keep, strict=True):
            interrupt.check()
            tp = time.perf_counter()
            runs.append(
                run_rail(scene, self.variants[0].control, open.field_settings, self.rail, open.device, keep)
            )
            seconds.append(time.perf_counter() - tp)
        return runs, seconds


SWEEP_COPIES = 16
"""a swept variant's copies of each moving ellipse (`Variant.sweep`)"""


def _swept_for_field(scene: Scene, sweep: float) -> Scene:
    """The scene whose field a swept variant solves: each moving ellipse and SWEEP_COPIES
    copies of it, copy k at every time t where the ellipse will be at t + k sweep /
    SWEEP_COPIES (its velocity and spin, its pivot moved on by its velocity times that, its
    keyframes that much earlier). The copies move with the world, so the field re-solved as it
    moves (manip/world.py) keeps the region each ellipse passes through over the next `sweep`
    seconds; walls are not copied."""
    if not sweep or not scene.moving:
        return scene
    m = scene.motion
    idx = np.flatnonzero(m.obstacle_moves)
    centers, radii, angles = [scene.obstacle_center], [scene.obstacle_radii], [scene.obstacle_angle]
    velocity, spin, pivot = [m.obstacle_velocity], [m.obstacle_spin], [m.obstacle_pivot]
    paths = list(m.obstacle_path)
    for k in range(1, SWEEP_COPIES + 1):
        tau = sweep * k / SWEEP_COPIES
        c, a = obstacle_pose(scene, tau)
        centers.append(c[idx])
        radii.append(scene.obstacle_radii[idx])
        angles.append(a[idx])
        velocity.append(m.obstacle_velocity[idx])
        spin.append(m.obstacle_spin[idx])
        pivot.append(m.obstacle_pivot[idx] + m.obstacle_velocity[idx] * tau)
        for o in idx:
            path = m.obstacle_path[o]
            paths.append(None if path is None else path - np.array([tau, 0.0, 0.0, 0.0]))
    motion = dataclasses.replace(
        m,
        obstacle_velocity=np.concatenate(velocity),
        obstacle_spin=np.concatenate(spin),
        obstacle_pivot=np.concatenate(pivot),
        obstacle_path=tuple(paths),
    )
    return dataclasses.replace(
        scene,
        obstacle_center=np.concatenate(centers),
        obstacle_radii=np.concatenate(radii),
        obstacle_angle=np.concatenate(angles),
        motion=motion,
    )


def _grown_for_field(scene: Scene, grow: float) -> Scene:
    """The scene whose field a grown variant solves: each ellipse grown by grow x m_max, except
    one that would then cover the base or the goal."""
    if not grow or not scene.nobstacle:
        return scene
    g = grow * float(scene.margin[1])
    radii = scene.obstacle_radii + g
    covers = geometry.point_in_ellipse(
        scene.base, scene.obstacle_center, radii, scene.obstacle_angle
    ) | geometry.point_in_ellipse(scene.goal, scene.obstacle_center, radii, scene.obstacle_angle)
    radii = np.where(covers[:, None], scene.obstacle_radii, radii)
    return dataclasses.replace(scene, obstacle_radii=radii)


def run_variants(
    scenes: Sequence[Scene],
    variants: Sequence[Variant],
    field_settings: FieldSettings,
    device,
    keep: set,
    beaten: bool = False,
) -> list[list[RunResult]]:
    """Every variant on every scene; out[v][i] is variant v's run of scene i (with scene i as
    given). Variants that share a controller and a field mode run in one batch: the controller's
    batch holds the true scenes (on the variant's grid), its field is solved on the variant's
    field scenes, slot for slot. With `beaten`, a run ends (status 'budget') once it can no
    longer be `_pick`'s choice: another run of its scene has reached with no collision, in its
    batch, or in an earlier batch in no more increments than it has run."""
    groups: dict = {}
    best = np.full(len(scenes), np.iinfo(np.int64).max)  # fewest increments of a clean reach
    for v_id, v in enumerate(variants):
        groups.setdefault((v.control, v.converge), []).append(v_id)
    results: dict = {}
    for (control, converge), v_ids in groups.items():
        items = [(v_id, i) for v_id in v_ids for i in range(len(scenes))]
        true = [scenes[i].replace(grid=scenes[i].grid * variants[v].grid) for v, i in items]
        grown = [
            _swept_for_field(_grown_for_field(s, variants[v].grow), variants[v].sweep)
            for s, (v, _) in zip(true, items, strict=True)
        ]
        batch = SceneBatch(true, device)
        fs = dataclasses.replace(field_settings, converge=field_settings.converge or converge)
        field = solve_field(SceneBatch(grown, device), fs)
        # the scene's own start where it gives one, else the default start in this variant's field
        ctl = Controller(batch, field, control)
        owner = [i for _, i in items]
        stop = _beaten(owner, best[owner], control.self_collision) if beaten else None
        for _ in ctl.run(keep=[k for k, (_, i) in enumerate(items) if i in keep], stop=stop):
            pass
        for k, r in enumerate(ctl.results()):
            results[items[k]] = dataclasses.replace(r, scene=scenes[items[k][1]])
            if r.reached and not r.collided and not (r.self_collided and control.self_collision):
                best[items[k][1]] = min(best[items[k][1]], r.increments)
    return [[results[(v_id, i)] for i in range(len(scenes))] for v_id in range(len(variants))]


def _pick(runs: Sequence[RunResult], stage: Stage) -> RunResult:
    """A scene's result from its runs in a stage's variants: the reached run with no collision
    and the fewest increments, or where none reached the run that ended nearest the goal."""
    good = [
        v
        for v, r in enumerate(runs)
        if r.reached and not r.collided and not (r.self_collided and stage.variants[v].control.self_collision)
    ]
    if good:
        v = min(good, key=lambda v: runs[v].increments)
    else:  # a run that had a start before one that had none (its tip error nan)
        v = min(range(len(runs)), key=lambda v: (runs[v].status == "no start", runs[v].tip_error))
    label = stage.variants[v].label if len(stage.variants) > 1 else ""
    return dataclasses.replace(runs[v], stage=stage.name, planned=label)


def _planned(result: RunResult, plan: Plan, stage: Stage, keep: bool) -> RunResult | None:
    """The plan stage's result for one scene: the planned run where one reached; an
    `infeasible` result where the reachable sets exclude the goal; None where the planner found
    nothing."""
    if plan.reached:
        r = dataclasses.replace(plan.result, initial=result.initial, planned=plan.route, stage=stage.name)
        return r if keep else without_history(r)
    if plan.infeasible_gap is not None:
        return dataclasses.replace(
            result, status="infeasible", infeasible_gap=plan.infeasible_gap, stage=stage.name
        )
    return None


def _shape(result: RunResult, start, stage: Stage, field_settings, device, keep: bool) -> RunResult | None:
    """The shape stage for one scene: the shape planner's run where it reaches with no
    collision and no self-contact; None otherwise."""
    plan = plan_shape(result.scene, start, stage.shape, device)
    if plan.path is None:
        return None
    r = finish(result.scene, plan, start, stage.variants[0].control, field_settings, device, history=keep)
    if not (r.reached and not r.collided and not r.self_collided):
        return None
    return dataclasses.replace(r, stage=stage.name)


@dataclasses.dataclass
class Plan:
    """What the planner did for one scene."""

    reached: bool
    result: RunResult | None
    """the chosen variant's RunResult (history kept), None where none reached"""
    route: str
    """how the chosen variant was made, e.g. 'gap 3, seed 2, grid 100, tube 40'; '' if none"""
    configurations: int
    """goal configurations found and tried"""
    variants: int
    """controller runs made"""
    seconds: float
    configuration: np.ndarray | None = None
    """the chosen variant's goal configuration (absolute link angles), None if none reached"""
    infeasible_gap: float | None = None
    """where the true scene's reachable sets exclude the goal (a proof that no clear
    configuration puts the tip there): how far the tip's set stays from the goal tolerance [units]"""


def plan_scene(
    scene: Scene,
    start: np.ndarray,
    control: ControlSettings,
    field_settings: FieldSettings,
    settings: PlanSettings,
    device=None,
) -> Plan:
    """Plan for one scene (manip/planners/plan.py's docstring): goal configurations, route fields, the
    controller from `start` in each, until one reaches (`plan_scenes` of the one scene)."""
    return plan_scenes([scene], [start], control, field_settings, settings, device)[0]


def plan_scenes(
    scenes: Sequence[Scene],
    starts: Sequence[np.ndarray],
    control: ControlSettings,
    field_settings: FieldSettings,
    settings: PlanSettings,
    device=None,
    chunk: int = 16,
) -> list[Plan]:
    """Plan for many scenes, each as alone (manip/planners/plan.py's docstring), `chunk` scenes at a time
    in rounds: a round takes the next goal configuration of every scene not yet reached and
    runs all their route fields as one controller batch (histories kept, so a chunk bounds the
    memory); the reached run with no collision and the fewest increments is a scene's result,
    and its next configuration is tried only where none reached."""
    if len(scenes) > chunk:
        return [
            p
            for c in range(0, len(scenes), chunk)
            for p in plan_scenes(
                scenes[c : c + chunk], starts[c : c + chunk], control, field_settings, settings, device, chunk
            )
        ]
    t0 = time.perf_counter()
    n = len(scenes)
    configs = [goal_configurations(sc, settings) for sc in scenes]
    found, variants = [0] * n, [0] * n
    plans: list[Plan | None] = [None] * n
    for _ in range(settings.configurations):
        interrupt.check()
        items, batch_scenes, shapes, widths, names = [], [], [], [], []
        for i in range(n):
            if plans[i] is not None:
                continue
            got = next(configs[i], None)
            if got is None:
                gap = infeasible_gap(scenes[i], settings) if not found[i] else None
                plans[i] = Plan(
                    False, None, "", found[i], variants[i], time.perf_counter() - t0, infeasible_gap=gap
                )
                continue
            angles, gap, seed = got
            found[i] += 1
            joints = geometry.chain_joints(scenes[i].base, scenes[i].link_length, angles)
            for mult in settings.grids:
                sc = scenes[i].replace(grid=scenes[i].grid * mult)
                for w in settings.widths:
                    items.append((i, angles))
                    batch_scenes.append(sc)
                    shapes.append(joints)
                    widths.append(w * scenes[i].grid_spacing)
                    names.append(
                        f"gap {gap:g}, seed {seed}, grid {sc.grid}, tube {w * scenes[i].grid_spacing:g}"
                    )
        if not items:
            break
        route, field = route_field(batch_scenes, shapes, widths, field_settings, device)
        ctl = Controller(route, field, control, initial=[starts[i] for i, _ in items])
        for _ in ctl.run(keep=True, stop=_beaten([i for i, _ in items])):
            pass
        runs = ctl.results()
        for i in sorted({i for i, _ in items}):
            mine = [k for k, (j, _) in enumerate(items) if j == i]
            variants[i] += len(mine)
            good = [k for k in mine if runs[k].reached and not runs[k].collided]
            if good:
                best = min(good, key=lambda k: runs[k].increments)
                r = dataclasses.replace(runs[best], scene=scenes[i])
                plans[i] = Plan(
                    True, r, names[best], found[i], variants[i], time.perf_counter() - t0, items[best][1]
                )
    return [
        p if p is not None else Plan(False, None, "", found[i], variants[i], time.perf_counter() - t0)
        for i, p in enumerate(plans)
    ]


def _beaten(owner: Sequence[int], before: np.ndarray | None = None, self_collision: bool = False):
    """A `Controller.run` stop for runs of which each scene keeps the reached run with no
    collision (and, with `self_collision`, no self-contact) and the fewest increments (owner[k]:
    the scene of run k): once one of a scene's runs has so reached, its runs still going can
    only reach later, and end; so do runs that have gone `before[k]` increments (a clean reach of
    run k's scene in an earlier batch) without reaching."""
    owner = np.asarray(owner)

    def stop(ctl) -> np.ndarray:
        status = ctl.status.numpy()
        won = (status == REACHED) & (ctl.collided_at.numpy() < 0)
        if self_collision:
            won &= ctl.check.self_collided_at.numpy() < 0
        ended = np.isin(owner, np.unique(owner[won]))
        if before is not None:
            ended |= ctl.increments.numpy() >= before
        return np.flatnonzero(ended & (status == RUNNING))

    return stop
