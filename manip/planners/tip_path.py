"""Tip paths for a base on a rail (manip/planners/rail.py; docs/rail.md): the paths the tip leads the arm
along, from behind the rail's start, straight along the rail past the tip's start, then on to
the goal.

`route` is the shortest grid path from the tip's start to the goal keeping a clearance;
`offset` pushes it toward the outside of its bends by a share of the room there (0 is the route
itself; a link is a chord of the path, and a chord of a path that hugs the inside of a bend cuts
across what it bends round); `tip_paths` makes the family of such paths, one for each share and
clearance, in the order the planner tries them.
"""

from __future__ import annotations

import dataclasses
import heapq
import math
from collections.abc import Iterator

import numpy as np

from manip import fmath
from manip.scene import geometry
from manip.scene.files import Scene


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


def tip_paths(
    scene: Scene, offsets: tuple[float, ...], clearances: tuple[str, ...], ramp: float
) -> tuple[Iterator[TipPath] | None, str]:
    """The family of tip paths (manip.planners.rail.RailSettings `offsets`, `clearances`, `ramp`), each
    made as it is asked for (None where there is none), and '' or why a clearance has none."""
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
    for name in clearances:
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
        for share in offsets:
            for gap, line in lines:
                bent = offset(scene, line, share, gap, ramp, spacing)
                points = resample(np.concatenate([straight, bent[1:]]), spacing)
                mean = float(np.hypot(*np.diff(points, axis=0).T).mean())
                yield TipPath(
                    points, mean, behind, behind + s0 + total, f"clearance {gap:g}, offset {share:g}"
                )

    return made(), "; ".join(why)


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
