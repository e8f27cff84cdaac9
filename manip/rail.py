"""A base on a rail: follow-the-leader insertion (the default method's `rail` stage; docs/rail.md).

A scene's `arm.rail` is a segment from its start to its end along which the base slides; the
base starts at `arm.base` (on the rail) with the first link along it, and may lie on the rail's
part behind the envelope (outside it: the feed). The part of the arm on that part of the rail
is the rail's; every other point of the arm must lie strictly inside the envelope.

The planner (`plan_rail`) moves the arm the way a snake-arm robot on an insertion axis moves:

- a tip path from the rail's start along the rail, past the tip's start, then on to the goal
  (`tip_paths`): the shortest grid path from the tip's start to the goal keeping a clearance
  (`route`), pushed toward the outside of its bends by a share of the room there (`offset`:
  0 is the route itself; a link is a chord of the path, and a chord of a path that hugs the
  inside of a bend cuts across what it bends round);
- follow-the-leader along it (`follow`): the tip advances along the path, every joint lies on
  the path at chord l_k behind the next, so the base (joint 0) advances along the rail; the
  base's distance from the rail's start is the insertion s (`RailResult.rail_s`);
- the states at tip advances fine enough that no link turns more than the scene's step between
  two (the controller's increment), up to the tip at the goal, or up to the base at the
  rail's end, where insertion stops;
- every state and `RailSettings.substeps - 1` states between (angles and base straight from
  the last state: the run record's motion model) checked by the exact verifier for a moving
  base (kernels/verify.py `verify_moving`: obstacles, walls, the envelope but for the rail,
  and self-contact as a collision); the first path of the family with none is taken.

`run_rail` makes the run: the insertion's states, then, where insertion stopped short of the
goal with the whole arm inside the envelope, the controller from its last state with the base
fixed where it stopped (a copy of the scene with that base and no rail), as manip/shape.py's
`finish` does. Where no path is clear, the run is the path that went furthest before its first
touch, up to its last clear state (and the controller from there where the arm is inside).
`manip.geometry.rail_state_problem` and `states_clear` are the same tests in NumPy, apart from
the kernel: the loader's check of a start, and the tests' independent check.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from collections.abc import Iterator

import numpy as np

from manip import fmath, geometry
from manip.control import RunResult
from manip.control import without_history as _without_controller_history
from manip.geometry import rail_tolerance
from manip.scene import Scene
from manip.shape import path_problems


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


# --- tip paths -----------------------------------------------------------------------------


def _clearance_at(scene: Scene, points: np.ndarray, ring: int = 256) -> np.ndarray:
    """Distance from points (m, 2) to the nearest wall, ellipse edge (`ring` edge points: the
    paths are built with it, the verifier decides) or the envelope's edge (negative outside
    the envelope, 0 inside an ellipse) [units]."""
    w, h = scene.envelope_size
    out = np.minimum.reduce([points[:, 0], w - points[:, 0], points[:, 1], h - points[:, 1]])
    for k in range(scene.nwall):
        out = np.minimum(out, geometry.point_segment_distance(points, scene.wall_start[k], scene.wall_end[k]))
    t = np.linspace(0.0, 2.0 * np.pi, ring, endpoint=False)
    for o in range(scene.nobstacle):
        (cx, cy), (u, v), a = scene.obstacle_center[o], scene.obstacle_radii[o], scene.obstacle_angle[o]
        x, y = u * np.cos(t), v * np.sin(t)
        edge = np.stack([cx + math.cos(a) * x - math.sin(a) * y, cy + math.sin(a) * x + math.cos(a) * y], -1)
        for chunk in np.array_split(np.arange(len(points)), max(1, len(points) // 512)):
            d = np.sqrt(((points[chunk, None] - edge[None]) ** 2).sum(-1)).min(-1)
            inside = geometry.point_in_ellipse(
                points[chunk], scene.obstacle_center[o], scene.obstacle_radii[o], a
            )
            out[chunk] = np.minimum(out[chunk], np.where(inside, 0.0, d))
    return out


def route(scene: Scene, start: np.ndarray, gap: float) -> np.ndarray | None:
    """The shortest path (m, 2) from `start` to the goal over the nodes of a grid of spacing
    min(W, H) / 100 whose clearance (`_clearance_at`) is at least `gap` (8 neighbours, the ends
    joined to their nearest such node), or None where none joins them."""
    w, h = scene.envelope_size
    g = float(min(w, h)) / 100.0
    nx, ny = int(w / g) + 1, int(h / g) + 1
    xs, ys = np.arange(nx) * g, np.arange(ny) * g
    pts = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    free = (_clearance_at(scene, pts) >= gap).reshape(nx, ny)

    def nearest(p):
        d = np.where(free.ravel(), ((pts - p) ** 2).sum(-1), np.inf)
        k = int(np.argmin(d))
        return None if not np.isfinite(d[k]) else divmod(k, ny)

    src, dst = nearest(np.asarray(start, float)), nearest(scene.goal)
    if src is None or dst is None:
        return None
    dist = np.full((nx, ny), np.inf)
    prev = -np.ones((nx, ny), np.int64)
    dist[src] = 0.0
    heap = [(0.0, src[0], src[1])]
    moves = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    while heap:
        d, i, j = heapq.heappop(heap)
        if d > dist[i, j]:
            continue
        if (i, j) == dst:
            break
        for di, dj, c in moves:
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and free[a, b] and d + c < dist[a, b]:
                dist[a, b] = d + c
                prev[a, b] = i * ny + j
                heapq.heappush(heap, (d + c, a, b))
    if not np.isfinite(dist[dst]):
        return None
    cells = [dst]
    while cells[-1] != src:
        cells.append(divmod(int(prev[cells[-1]]), ny))
    line = np.array([[xs[i], ys[j]] for i, j in reversed(cells)])
    return np.concatenate([[np.asarray(start, float)], line, [scene.goal]])


def resample(points: np.ndarray, spacing: float) -> np.ndarray:
    """A polyline's points every `spacing` along it (its ends kept)."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    keep = np.concatenate([[True], seg > 0])
    points = points[keep]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    if cum[-1] == 0:
        return points[:1]
    s = np.linspace(0.0, cum[-1], max(2, int(math.ceil(cum[-1] / spacing)) + 1))
    return np.stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])], -1)


def _smooth(points: np.ndarray, half: int, passes: int = 3) -> np.ndarray:
    """Moving averages of a polyline's points over 2 half + 1 neighbours, the ends held."""
    if half < 1 or len(points) < 3:
        return points
    out = points.copy()
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    for _ in range(passes):
        pad = np.concatenate([np.repeat(out[:1], half, 0), out, np.repeat(out[-1:], half, 0)])
        out = np.stack([np.convolve(pad[:, k], kernel, mode="valid") for k in range(2)], -1)
        out[0], out[-1] = points[0], points[-1]
    return out


def offset(
    scene: Scene, line: np.ndarray, share: float, gap: float, ramp: float, spacing: float
) -> np.ndarray:
    """The path `line` (m, 2, evenly spaced) pushed toward the outside of its turn: the side
    away from the net turning of the path within two of the arm's longest links either side,
    by `share` of the room there (how far the point can go along the normal keeping `gap` from
    everything), the push smoothed and ramped from 0 at both ends over `ramp` times its largest
    value. share 0: the line itself."""
    if share == 0:
        return line
    d = np.gradient(line, axis=0)
    heading = np.unwrap(fmath.arctan2(d[:, 1], d[:, 0]))
    normal = np.stack([-np.sin(heading), np.cos(heading)], -1)  # left of travel
    window = max(1, int(2.0 * float(scene.link_length.max()) / spacing))
    turn = np.gradient(heading)
    net = np.convolve(turn, np.ones(2 * window + 1), mode="same")
    # a right turn (net < 0) bends round its right: push left. A nearly straight stretch takes
    # the side of the nearest turned point along the path (the stretches that lead into and out
    # of a bend lie along its outside too); a path with no turn stays
    turned = np.abs(net) >= TURNED
    side = np.where(turned, -np.sign(net), 0.0)
    if turned.any() and not turned.all():
        at = np.flatnonzero(turned)
        k = np.clip(np.searchsorted(at, np.arange(len(line))), 1, len(at) - 1) if len(at) > 1 else None
        if k is None:
            side = np.full(len(line), side[at[0]])
        else:
            lo, hi = at[k - 1], at[k]
            rows = np.arange(len(line))
            side = np.where(turned, side, np.where(rows - lo <= hi - rows, side[lo], side[hi]))
    probe_step = 2.0 * spacing
    steps = np.arange(1, int(max(scene.envelope_size) / probe_step) + 1) * probe_step
    room = np.zeros(len(line))
    for sgn in (-1.0, 1.0):
        rows = np.flatnonzero(side == sgn)
        if not len(rows):
            continue
        probe = line[rows, None] + sgn * steps[None, :, None] * normal[rows, None]
        ok = (_clearance_at(scene, probe.reshape(-1, 2)) >= gap).reshape(len(rows), len(steps))
        # the room: up to the first probe short of the gap after the first that keeps it (a
        # point of the line itself may lie within the gap of what it bends round)
        first_ok = np.argmax(ok, axis=1)
        after = ok & (np.arange(len(steps))[None, :] >= first_ok[:, None])
        lost = ~after & (np.arange(len(steps))[None, :] > first_ok[:, None])
        first_bad = np.where(lost.any(axis=1), np.argmax(lost, axis=1), len(steps))
        room[rows] = np.where(ok.any(axis=1), steps[np.maximum(first_bad - 1, 0)], 0.0)
    # the side smoothed over a longest link either way (a push that starts or turns over does
    # so gradually), times the room at each point
    half = max(1, int(float(scene.link_length.max()) / spacing))
    side = np.convolve(np.pad(side, half, mode="edge"), np.ones(2 * half + 1) / (2 * half + 1), mode="valid")
    push = share * room * side
    cum = np.arange(len(line)) * spacing
    length = max(ramp * float(np.abs(push).max()), spacing)
    fade = np.clip(np.minimum(cum, cum[-1] - cum) / length, 0.0, 1.0)
    fade = fade * fade * (3.0 - 2.0 * fade)
    out = untangle(line + (push * fade)[:, None] * normal)
    return _smooth(resample(out, spacing), max(1, int(SMOOTH / spacing)))


def untangle(points: np.ndarray) -> np.ndarray:
    """A polyline with its loops cut out: where it crosses itself, the stretch between the two
    crossing segments is replaced by the crossing point (an offset pushed into a bend tighter
    than the push makes such loops)."""
    pts = np.asarray(points, float)
    i = 0
    out = [pts[0]]
    while i < len(pts) - 1:
        p, q = pts[i], pts[i + 1]
        a, b = pts[i + 2 : -1], pts[i + 3 :]
        hit = np.flatnonzero(geometry.segment_hits_segment(p, q, a, b)) if len(a) else []
        if len(hit):
            j = i + 2 + int(hit[-1])  # the last crossing: the widest loop
            d1, d2 = q - p, pts[j + 1] - pts[j]
            den = d1[0] * d2[1] - d1[1] * d2[0]
            t = 0.0 if den == 0 else ((pts[j] - p)[0] * d2[1] - (pts[j] - p)[1] * d2[0]) / den
            out.append(p + t * d1)
            i = j + 1
            out.append(pts[i])
            continue
        out.append(q)
        i += 1
    return np.array(out)


ROUTE_SMOOTH = 20.0
"""half-width of the moving averages that smooth the route before it is pushed [units] (the
route hugs what it bends round; smoothed, its bends are wide enough to push out of)"""
SMOOTH = 8.0
"""half-width of the moving averages that smooth a pushed path [units]"""
TURNED = 0.2
"""net turning [rad] within two longest links either side below which a path point is not pushed"""


@dataclasses.dataclass
class TipPath:
    """One tip path: points every `spacing`, from `behind` before the rail's start (straight
    back along it) through the rail to the goal."""

    points: np.ndarray
    spacing: float
    behind: float
    """path length before the rail's start [units]"""
    tip_start: float
    """path length at the tip's start [units]"""
    label: str


def tip_paths(scene: Scene, settings: RailSettings) -> tuple[Iterator[TipPath] | None, str]:
    """The family of tip paths (`plan_rail`), each made as it is asked for (None where there is
    none), and '' or why a clearance has none."""
    a, b = scene.rail
    u = (b - a) / np.hypot(*(b - a))
    rail_len = float(np.hypot(*(b - a)))
    s0 = float(fmath.dot(scene.base - a, u))
    total = float(scene.link_length.sum())
    # the straight part: the rail, the start's arm beyond it, and where the rail enters the
    # envelope from behind, the longest link past that (a link crosses the edge along the rail)
    reach = max(rail_len, s0 + total)
    enter = _entry(scene)
    if enter > 0:
        reach = max(reach, enter + float(scene.link_length.max()))
    start = a + reach * u
    spacing = float(min(scene.envelope_size)) / 400.0
    behind = total + 10.0 * spacing
    straight = resample(np.array([a - behind * u, start]), spacing)
    lines, why = [], []
    for name in settings.clearances:
        gap = float(scene.margin[1] if name == "max" else scene.margin[0])
        line = route(scene, start, gap)
        if line is None:
            why.append(f"no grid path from the tip's start to the goal keeps a clearance of {gap:g}")
            continue
        lines.append(
            (gap, resample(_smooth(resample(line, spacing), max(1, int(ROUTE_SMOOTH / spacing))), spacing))
        )
    if not lines:
        return None, "; ".join(why)

    def made():
        for share in settings.offsets:
            for gap, line in lines:
                bent = offset(scene, line, share, gap, settings.ramp, spacing)
                points = resample(np.concatenate([straight, bent[1:]]), spacing)
                mean = float(np.hypot(*np.diff(points, axis=0).T).mean())
                yield TipPath(
                    points, mean, behind, behind + s0 + total, f"clearance {gap:g}, offset {share:g}"
                )

    return made(), "; ".join(why)


# --- follow the leader ---------------------------------------------------------------------


def follow(path: TipPath, link_length: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`_follow` in pieces of a bounded size."""
    tip = np.asarray(tip, float)
    span = 2.5 * float(np.max(link_length)) / max(path.spacing, 1e-12) + 2
    rows = max(1, int(4e6 / span))
    parts = [_follow(path, link_length, tip[i : i + rows]) for i in range(0, len(tip), rows)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _follow(path: TipPath, link_length: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Follow-the-leader: for tip positions `tip` (m,) along the path [units], each joint on the
    path at chord l_k behind the next (the nearest such point behind it). Returns joints (m,
    nlink + 1, 2), base first, and the base's path positions (m,)."""
    pts = path.points
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    m, n = len(tip), len(link_length)
    joints = np.empty((m, n + 1, 2))
    at = np.asarray(tip, float)
    joints[:, n] = np.stack([np.interp(at, cum, pts[:, 0]), np.interp(at, cum, pts[:, 1])], -1)
    rows = np.arange(m)
    for k in range(n - 1, -1, -1):
        length = float(link_length[k])
        nxt = joints[:, k + 1]
        top = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(cum) - 2)  # vertex at or below
        span = int(math.ceil(2.5 * length / max(path.spacing, 1e-12))) + 2
        j = np.full(m, -1)
        todo = rows
        while len(todo):  # walking back from the next joint, a longer stretch where it curls
            idx = top[todo, None] - np.arange(span)[None, :]
            valid = idx >= 0
            far = (((pts[np.maximum(idx, 0)] - nxt[todo, None]) ** 2).sum(-1) >= length * length) & valid
            found = far.any(axis=1)
            j[todo[found]] = np.argmax(far[found], axis=1)
            if span > len(pts) and not found.all():
                raise ValueError("the path behind a joint is too short for its link")
            todo, span = todo[~found], span * 4
        i0 = top - j  # the first vertex walking back at least a link away
        p0 = pts[i0]
        # the segment from vertex i0 toward the next joint's side: to vertex i0 + 1, or to the
        # next joint itself where i0 is the vertex just below it
        p1 = np.where((j == 0)[:, None], nxt, pts[np.minimum(i0 + 1, len(pts) - 1)])
        s1 = np.where(j == 0, at, cum[np.minimum(i0 + 1, len(cum) - 1)])
        d = p1 - p0
        e = p0 - nxt
        qa = (d * d).sum(-1)
        qb = 2.0 * (d * e).sum(-1)
        qc = (e * e).sum(-1) - length * length
        disc = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
        # |p0 - nxt| >= l and |p1 - nxt| < l: the quadratic is >= 0 at t = 0 and < 0 at t = 1,
        # so the circle meets the segment at its smaller root (the larger lies beyond p1)
        t = np.clip(np.where(qa > 0, (-qb - disc) / (2.0 * np.where(qa > 0, qa, 1.0)), 0.0), 0.0, 1.0)
        point = p0 + t[:, None] * d
        # exactly a link from the next joint (the root's rounding put back on the circle)
        diff = point - nxt
        joints[:, k] = nxt + diff * (length / np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-300))[:, None]
        at = cum[i0] + t * (s1 - cum[i0])
    return joints, at


def _angles(joints: np.ndarray) -> np.ndarray:
    d = np.diff(joints, axis=1)
    return fmath.arctan2(d[..., 1], d[..., 0])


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


def insertion(scene: Scene, path: TipPath, step: float, limit: int):
    """The states of follow-the-leader along `path` from the start to the tip at the goal or
    the base at the rail's end, no link turning more than `step` between two: (angles (T + 1,
    nlink), bases (T + 1, 2), insertion (T + 1,), tip at the goal); None beyond `limit`; a
    message where a joint jumps (the chord behind the next joint leaps along the path)."""
    a, b = scene.rail
    rail_len = float(np.hypot(*(b - a)))
    u = (b - a) / rail_len
    cum_end = float(np.hypot(*np.diff(path.points, axis=0).T).sum())
    lengths = scene.link_length
    tip = np.arange(path.tip_start, cum_end, path.spacing)
    tip = np.append(tip, cum_end)
    joints, base_at = follow(path, lengths, tip)
    s = base_at - path.behind
    stop = np.flatnonzero(s >= rail_len)
    at_goal = not len(stop)
    if len(stop):  # the base reaches the rail's end: the tip position where it does, by bisection
        k = int(stop[0])
        lo, hi = tip[max(k - 1, 0)], tip[k]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (
                (mid, hi)
                if follow(path, lengths, np.array([mid]))[1][0] - path.behind < rail_len
                else (lo, mid)
            )
        tip = np.append(tip[:k], lo)
        joints, base_at = follow(path, lengths, tip)
        s = base_at - path.behind
    for _ in range(40):  # refine where a link turns more than the step between two states
        ang = np.unwrap(_angles(joints), axis=0)
        turn = np.abs(np.diff(ang, axis=0)).max(axis=1)
        if (turn <= step).all():
            break
        split = np.maximum(1, np.ceil(turn / step * 1.02).astype(int))
        gap = np.diff(tip)
        jump = (turn > step) & (gap < 1e-6 * path.spacing)
        if jump.any():  # a joint jumps along the path: these links cannot follow it
            return (
                f"a joint jumps at tip position {tip[int(np.argmax(jump))] - path.behind:.1f} along the path"
            )
        if split.sum() + 1 > limit:
            return None
        tip = np.concatenate(
            [np.linspace(tip[i], tip[i + 1], split[i], endpoint=False) for i in range(len(tip) - 1)]
            + [tip[-1:]]
        )
        joints, base_at = follow(path, lengths, tip)
        s = base_at - path.behind
    else:
        where = tip[int(np.argmax(turn > step))] - path.behind
        return f"a joint jumps near tip position {where:.1f} along the path"
    if len(tip) > limit:
        return None
    ang = _angles(joints)
    ang[0] = scene.initial
    for i in range(1, len(ang)):  # each state unwrapped from the last (the straight motion between)
        ang[i] = ang[i] + 2.0 * np.pi * np.round((ang[i - 1] - ang[i]) / (2.0 * np.pi))
    s = np.clip(s, 0.0, rail_len)
    s[0] = float(fmath.dot(scene.base - a, u))
    bases = a + s[:, None] * u
    bases[0] = scene.base
    return ang, bases, s, at_goal


def plan_rail(scene: Scene, settings: RailSettings | None = None, device=None) -> RailPlan:
    """Try the tip paths (`tip_paths`) in order; the first whose insertion is clear, or the one
    that went furthest up to its last clear state, with the reasons."""
    from manip.kernels.verify import verify_moving

    settings = settings or RailSettings()
    t0 = time.perf_counter()
    step = settings.step or float(scene.step)
    paths, why = tip_paths(scene, settings)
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
    from manip.batch import SceneBatch
    from manip.control import Controller
    from manip.field import solve_field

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


def _entry(scene: Scene) -> float:
    """How far along the rail from its start it enters the envelope [units]; 0 where its start
    is inside."""
    a, b = scene.rail
    u = (b - a) / np.hypot(*(b - a))
    size = np.asarray(scene.envelope_size, float)
    t0 = 0.0
    for axis in range(2):
        if u[axis] > 0:
            t0 = max(t0, -a[axis] / u[axis])
        elif u[axis] < 0:
            t0 = max(t0, (size[axis] - a[axis]) / u[axis] * -1.0 if a[axis] > size[axis] else 0.0)
    return t0


def _unit(scene: Scene) -> np.ndarray:
    a, b = scene.rail
    return (b - a) / np.hypot(*(b - a))


def without_history(r: RailResult) -> RailResult:
    """A RailResult without its per-state arrays (manip.control.without_history, and the base
    and insertion)."""
    return dataclasses.replace(_without_controller_history(r), base=None, rail_s=None)


def frames(result: RailResult, sceneid: int):
    """The Frames of a rail run (manip.control.frames_of with the base of each state)."""
    from manip.control import frames_of

    for t, frame in enumerate(frames_of(result, sceneid)):
        base = result.base[t]
        yield dataclasses.replace(
            frame, joint=geometry.chain_joints(base, result.scene.link_length, np.asarray(frame.angle))
        )
