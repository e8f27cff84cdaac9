"""A base on a rail: follow-the-leader insertion (the default method's `rail` stage; docs/rail.md).

A scene's `arm.rail` is a segment from its start to its end along which the base slides; the
base starts at `arm.base` (on the rail) with the first link along it, and may lie on the rail's
part behind the envelope (outside it: the feed). The part of the arm on that part of the rail
is the rail's; every other point of the arm must lie strictly inside the envelope.

The planner (`plan_rail`) moves the arm the way a snake-arm robot on an insertion axis moves:

- a tip path from the rail's start along the rail, past the tip's start, then on to the goal
  (manip/planners/tip_path.py): the shortest grid path from the tip's start to the goal keeping a
  clearance (`route`), pushed toward the outside of its bends by a share of the room there
  (`offset`: 0 is the route itself; a link is a chord of the path, and a chord of a path that
  hugs the inside of a bend cuts across what it bends round);
- follow-the-leader along it (manip/planners/insertion.py): the tip advances along the path, every joint
  lies on the path at chord l_k behind the next, so the base (joint 0) advances along the rail;
  the base's distance from the rail's start is the insertion s (`RailResult.rail_s`);
- the states at tip advances fine enough that no link turns more than the scene's step between
  two (the controller's increment; `insertion`), up to the tip at the goal, or up to the base
  at the rail's end, where insertion stops;
- every state and `RailSettings.substeps - 1` states between (angles and base straight from
  the last state: the run record's motion model) checked by the exact verifier for a moving
  base (kernels/verify_path.py `verify_moving`: obstacles, walls, the envelope but for the rail,
  and self-contact as a collision); the first path of the family with none is taken.

`run_rail` makes the run: the insertion's states, then, where insertion stopped short of the
goal with the whole arm inside the envelope, the controller from its last state with the base
fixed where it stopped (a copy of the scene with that base and no rail), as manip/planners/shape.py's
`finish` does. Where no path is clear, the run is the path that went furthest before its first
touch, up to its last clear state (and the controller from there where the arm is inside).
`manip.scene.geometry.rail_state_problem` and `states_clear` are the same tests in NumPy, apart from
the kernel: the loader's check of a start, and the tests' independent check.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from manip import fmath
from manip.control.controller import Controller
from manip.control.runs import RunResult, frames_of
from manip.control.runs import without_history as _without_controller_history
from manip.field.potential import solve_field
from manip.kernels.verify_path import verify_moving
from manip.planners.insertion import insertion
from manip.planners.shape import path_problems
from manip.planners.tip_path import TipPath, tip_paths
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene
from manip.scene.geometry import rail_tolerance


@dataclasses.dataclass(frozen=True)
class RailSettings:
    """How the rail planner searches. Every default is stated here and recorded with a run."""

    offsets: tuple[float, ...] = (1.0, 0.9, 0.75, 0.5, 0.0)
    """the tip paths tried, in this order: the route pushed toward the outside of its bends by
    these shares of the room there (1: as far as the clearance lets it; 0: the route itself)"""
    clearances: tuple[str, ...] = ("max", "min")
    """the route's and the pushed path's clearance from every obstacle, wall and the envelope's
    edge: the scene's largest margin, then its smallest (each share at both before the next).
    A smaller clearance lets a path along two facing walls lie further apart: a link longer
    than the distance between two stretches of the path cannot follow it from one to the other"""
    ramp: float = 3.0
    """the push grows from 0 at the tip's start and falls to 0 at the goal over this many times
    its largest value along the path"""
    substeps: int = 4
    """verifier states per increment (the end state and substeps - 1 between), as the controller's"""
    step: float = 0.0
    """largest turn of any link between two states [rad]; 0: the scene's own step"""
    max_states: int = 200_000
    """states per path at most; a longer path is not tried"""

    def __post_init__(self):
        problems = []
        if not self.offsets or not all(isinstance(s, int | float) and 0 <= s <= 1 for s in self.offsets):
            problems.append(f"offsets must be numbers in [0, 1], got {self.offsets!r}")
        if not self.clearances or not all(c in ("max", "min") for c in self.clearances):
            problems.append(
                f"clearances must name the scene's margins, 'max' or 'min', got {self.clearances!r}"
            )
        if not (isinstance(self.ramp, int | float) and self.ramp > 0):
            problems.append(f"ramp must be a positive number, got {self.ramp!r}")
        problems += path_problems(self.substeps, self.step, self.max_states)
        if problems:
            raise ValueError("; ".join(problems))


@dataclasses.dataclass
class RailResult(RunResult):
    """A RunResult whose base moved: the base and the insertion at every state."""

    base: np.ndarray | None = None
    """(T + 1, 2) the base at every state [units] (history: None without it)"""
    rail_s: np.ndarray | None = None
    """(T + 1,) the insertion at every state: the base's distance from the rail's start [units]"""
    insertion: float = math.nan
    """the insertion at the end of the run [units]"""


# --- the tests in NumPy -------------------------------------------------------------------


def states_clear(scene: Scene, bases: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For many states (bases (m, 2), angles (m, nlink)): (clear of obstacles, walls and the
    envelope but for the rail (m,), free of self-contact (m,)), exactly, in NumPy."""
    joints = geometry.chain_joints(bases, scene.link_length, angles)
    p, q = joints[:, :-1], joints[:, 1:]
    bad = geometry.envelope_leaves(scene, p, q).any(axis=-1)
    for o in range(scene.nobstacle):
        bad |= geometry.segment_hits_ellipse(
            p, q, scene.obstacle_center[o], scene.obstacle_radii[o], scene.obstacle_angle[o]
        ).any(axis=-1)
    for w in range(scene.nwall):
        bad |= geometry.segment_hits_segment(p, q, scene.wall_start[w], scene.wall_end[w]).any(axis=-1)
    touch = np.array(
        [
            geometry.self_contact_pairs(b, scene.link_length, a).any()
            for b, a in zip(bases, angles, strict=True)
        ]
    )
    return ~bad, ~touch


def clearances(scene: Scene, bases: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Each state's smallest link clearance (m,) [units]: the exact distance to every wall
    segment, to every ellipse from 2048 points of its edge (at most r (pi / 2048)^2 / 2 more
    than the exact, r its larger semi-axis), and to the envelope's edge for the links strictly
    inside it, from its ends off the rail (a link that crosses the edge along the rail is left
    out of that term, and a joint on the rail is the rail's: the arm is fed through the edge
    there)."""
    joints = geometry.chain_joints(bases, scene.link_length, angles)
    p, q = joints[:, :-1], joints[:, 1:]
    w, h = scene.envelope_size
    size = np.array([w, h])
    inside = ((joints > 0) & (joints < size)).all(axis=-1)
    edge = np.minimum(joints, size - joints).min(axis=-1)  # (m, n + 1)
    if scene.rail is not None:
        on = geometry.point_segment_distance(joints, scene.rail[0], scene.rail[1]) <= rail_tolerance(scene)
        edge = np.where(on, np.inf, edge)
    link_in = inside[:, :-1] & inside[:, 1:]
    best = np.where(link_in, np.minimum(edge[:, :-1], edge[:, 1:]), np.inf).min(axis=-1)
    for k in range(scene.nwall):
        best = np.minimum(
            best, geometry.segment_distance(p, q, scene.wall_start[k], scene.wall_end[k]).min(axis=-1)
        )
    t = np.linspace(0.0, 2.0 * np.pi, 2048, endpoint=False)
    for o in range(scene.nobstacle):
        (cx, cy), (u, v), a = scene.obstacle_center[o], scene.obstacle_radii[o], scene.obstacle_angle[o]
        x, y = u * np.cos(t), v * np.sin(t)
        ring = np.stack([cx + math.cos(a) * x - math.sin(a) * y, cy + math.sin(a) * x + math.cos(a) * y], -1)
        for chunk in np.array_split(np.arange(len(p)), max(1, len(p) // 64)):
            dist = geometry.point_segment_distance(ring[None, None], p[chunk, :, None], q[chunk, :, None])
            hit = geometry.segment_hits_ellipse(
                p[chunk], q[chunk], scene.obstacle_center[o], scene.obstacle_radii[o], a
            )
            best[chunk] = np.minimum(best[chunk], np.where(hit, 0.0, dist.min(axis=-1)).min(axis=-1))
    return best


@dataclasses.dataclass
class RailPlan:
    """What the rail planner found for one scene."""

    angles: np.ndarray | None
    """(T + 1, nlink) absolute link angles from the start; None where no path was made"""
    bases: np.ndarray | None
    """(T + 1, 2) the base at each state"""
    rail_s: np.ndarray | None
    """(T + 1,) the insertion at each state [units]"""
    clear: bool
    """every state and every motion between them clear and free of self-contact"""
    label: str
    """the tip path, e.g. 'offset 0.9'"""
    reached_goal: bool
    """the tip's last state is at the path's end (the goal); else insertion stopped at the
    rail's end or, where not clear, at the last clear state"""
    tried: int
    seconds: float
    reason: str = ""
    """where no path was clear: where each candidate first touched"""
    touched_at: int = -1
    """where not clear: the first touching increment of the chosen (furthest) path, -1 if none"""
    path: TipPath | None = None


def plan_rail(scene: Scene, settings: RailSettings | None = None, device=None) -> RailPlan:
    """Try the tip paths (`tip_paths`) in order; the first whose insertion is clear, or the one
    that went furthest up to its last clear state, with the reasons."""
    settings = settings or RailSettings()
    t0 = time.perf_counter()
    step = settings.step or float(scene.step)
    paths, why = tip_paths(scene, settings.offsets, settings.clearances, settings.ramp)
    if paths is None:
        return RailPlan(None, None, None, False, "", False, 0, time.perf_counter() - t0, why)
    reasons, best, tried = [], None, 0
    for path in paths:
        tried += 1
        made = insertion(scene, path, step, settings.max_states)
        if made is None or isinstance(made, str):
            reasons.append(f"{path.label}: {made or f'over {settings.max_states} states'}")
            continue
        ang, bases, s, at_goal = made
        hit, self_hit = verify_moving(
            scene, bases, ang, settings.substeps, device, rail_tol=rail_tolerance(scene)
        )
        first = min([h for h in (hit, self_hit) if h >= 0], default=-1)
        if first < 0:
            return RailPlan(
                ang, bases, s, True, path.label, at_goal, tried, time.perf_counter() - t0, path=path
            )
        what = "self-contact" if first == self_hit else "a touch"
        reasons.append(f"{path.label}: {what} at increment {first} of {len(ang) - 1}")
        keep = max(first - 1, 0)
        if best is None or keep > best[0]:
            best = (keep, ang[: keep + 1], bases[: keep + 1], s[: keep + 1], path.label, first, path)
    if best is None:
        return RailPlan(
            None, None, None, False, "", False, tried, time.perf_counter() - t0, "; ".join(reasons)
        )
    keep, ang, bases, s, label, first, path = best
    return RailPlan(
        ang, bases, s, False, label, False, tried, time.perf_counter() - t0, "; ".join(reasons), first, path
    )


_SET_BY_RUN = ("collided_at", "self_collided", "self_collided_at", "collided", "corrections", "net_scaled")
"""the result fields the controller's run sets after insertion"""


def run_rail(
    scene: Scene, control, field_settings, settings: RailSettings | None = None, device=None, history=True
):
    """The run of a rail scene (the module docstring): a RailResult from the scene's start."""
    settings = settings or RailSettings()
    plan = plan_rail(scene, settings, device)
    if plan.angles is None:  # nothing to move along: the start, stalled
        ang, bases, s = (
            scene.initial[None],
            scene.base[None],
            np.array([float(fmath.dot(scene.base - scene.rail[0], _unit(scene)))]),
        )
    else:
        ang, bases, s = plan.angles, plan.bases, plan.rail_s
    t = len(ang) - 1
    clear = clearances(scene, bases, ang)
    joints = geometry.chain_joints(bases[-1], scene.link_length, ang[-1])
    tip_error = float(np.hypot(*(joints[-1] - scene.goal)))
    w, h = scene.envelope_size
    inside = bool(((joints > 0) & (joints < np.array([w, h]))).all())
    collided = (not plan.clear) and plan.touched_at == 0
    base = dict(
        scene=scene,
        collided=False,
        collided_at=-1,
        self_collided=False,
        self_collided_at=-1,
        corrections=0,
        net_scaled=0,
        initial=np.asarray(scene.initial, float),
        planned=plan.label,
        stage="rail",
    )
    zeros = np.zeros(t, np.int32)
    if tip_error <= scene.goal_tolerance or not inside or collided:
        status = "reached" if tip_error <= scene.goal_tolerance else "stalled"
        r = RailResult(
            status=status, reached=status == "reached", increments=t, tip_error=tip_error,
            min_clearance=float(clear.min()), angles=ang, clearance=clear[1:],
            corrections_per_increment=zeros, moved_links=zeros, margin=np.zeros(t),
            base=bases, rail_s=s, insertion=float(s[-1]), **base,
        )  # fmt: skip
        return r if history else without_history(r)
    # insertion stopped with the arm inside the envelope: the controller, the base fixed there
    fixed = dataclasses.replace(scene, base=np.array(bases[-1]), rail=None, initial=np.array(ang[-1]))
    batch = SceneBatch([fixed], device)
    field = solve_field(batch, field_settings)
    ctl = Controller(batch, field, control, initial=[ang[-1]])
    for _ in ctl.run(keep=history):
        pass
    r = ctl.results()[0]

    def shifted(at):
        return at + t if at >= 0 else -1

    m = len(r.angles) - 1 if r.angles is not None else r.increments
    out = RailResult(
        status=r.status, reached=r.reached, increments=r.increments + t, tip_error=r.tip_error,
        min_clearance=0.0 if r.collided else float(min(r.min_clearance, clear.min())),
        collided_at=shifted(r.collided_at), self_collided=r.self_collided,
        self_collided_at=shifted(r.self_collided_at),
        **{k: v for k, v in base.items() if k not in _SET_BY_RUN},
        collided=r.collided, corrections=r.corrections, net_scaled=r.net_scaled,
        insertion=float(s[-1]),
    )  # fmt: skip
    if not history:
        return out
    return dataclasses.replace(
        out,
        angles=np.concatenate([ang, r.angles[1:]]),
        clearance=np.concatenate([clear[1:], r.clearance]),
        corrections_per_increment=np.concatenate([zeros, r.corrections_per_increment]),
        moved_links=np.concatenate([zeros, r.moved_links]),
        margin=np.concatenate([np.zeros(t), r.margin]),
        base=np.concatenate([bases, np.repeat(bases[-1:], m, 0)]),
        rail_s=np.concatenate([s, np.full(m, s[-1])]),
    )


def _unit(scene: Scene) -> np.ndarray:
    a, b = scene.rail
    return (b - a) / np.hypot(*(b - a))


def without_history(r: RailResult) -> RailResult:
    """A RailResult without its per-state arrays (manip.control.runs.without_history, and the base
    and insertion)."""
    return dataclasses.replace(_without_controller_history(r), base=None, rail_s=None)


def frames(result: RailResult, sceneid: int):
    """The Frames of a rail run (manip.control.runs.frames_of with the base of each state)."""
    for t, frame in enumerate(frames_of(result, sceneid)):
        base = result.base[t]
        yield dataclasses.replace(
            frame, joint=geometry.chain_joints(base, result.scene.link_length, np.asarray(frame.angle))
        )
