"""Route planning for the scenes that the field's own run does not reach (mode `slide-route`,
the default method's `plan` stage).

The field knows where free space is, not whether an arm of these links fits along its route:
in Example 3 its route is a gap narrower than a grid cell, or a way round longer than the arm.
The planner asks the arm's own question first and lets the controller move the arm:

1. Goal configurations (`goal_configurations`, `laid_configurations`): arms laid link by link
   from the base in the scene with every ellipse grown by a gap g (u + g, v + g), the envelope
   shrunk by g and walls kept g away (kernels/lay.py: one exact state per joint index and grid
   cell, the smoothest chain into each cell), the last two links solved onto the goal, each
   candidate checked exactly and kept only with its non-neighbouring links g apart. Gaps from
   `PlanSettings.gaps` (multiples of the scene's largest margin), the roomiest first; `seeds`
   configurations a gap, the smoothest first. Where none is found at any gap,
   kernels/reach.py's sound sets of where each joint of a clear arm can be decide whether the
   goal is unreachable (`infeasible_gap`).
2. Route fields (`route_field`): the field solved to convergence with every grid node farther
   than w from a goal configuration's polyline held at 0, a tube round the configuration's
   shape, at the scene's grid and at `grids` multiples of it, w in `widths` grid cells. Its
   descent leads the tip along that shape; control points outside the tube feel no pull.
3. The controller (manip.method.stages.plan_scene; the mode's own settings, slide-persist-stride for
   slide-route) from the same start as the field's run, in every route field of a
   configuration, in one batch. The reached run with the fewest increments is the scene's
   result; the next configuration is searched only where none reached.

Every run of every variant is checked by the exact verifier like any other; the executed motion
is the chosen variant's, from the scene's start. Nothing here knows files, viewers or the
controller.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
import warp as wp

from manip import fmath
from manip.field.potential import Field, launch_pool, rasterize_field, relax_field
from manip.kernels.launch import launch_split
from manip.kernels.reach import goal_excluded, goal_gap, reachable_cells
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene


@dataclasses.dataclass(frozen=True)
class PlanSettings:
    """How the plan stage plans. Every default is stated here and recorded with a run."""

    gaps: tuple[float, ...] = (2.0, 1.5, 1.2, 1.0)
    """gaps kept by the goal configurations, in multiples of the scene's largest margin, tried
    in this order (the roomiest first)"""
    seeds: int = 4
    """goal configurations taken a gap, the smoothest first"""
    configurations: int = 2
    """goal configurations tried at most per scene"""
    cell: float = 2.0
    """reachable-set cell [units] (`infeasible_gap`, `guided`)"""
    angles: int = 400
    """reachable-set directions per link"""
    grids: tuple[int, ...] = (1, 2)
    """route-field grids, in multiples of the scene's own"""
    widths: tuple[float, ...] = (1.25, 2.5, 5.0)
    """tube half-widths round a configuration's polyline, in the scene's own grid cells"""
    lay_cell: float = 4.0
    """cell of the laid arms' grid (`laid_configurations`) [units]"""
    lay_angles: int = 180
    """headings a link in the laid arms"""
    fold_room: float = 0.2
    """the least room between neighbouring links of a goal configuration and folded [rad]"""

    def __post_init__(self):
        problems = []
        if not self.gaps or not all(isinstance(g, int | float) and 0 < g < 100 for g in self.gaps):
            problems.append(f"gaps must be numbers in (0, 100), got {self.gaps!r}")
        if not self.widths or not all(isinstance(w, int | float) and w > 0 for w in self.widths):
            problems.append(f"widths must be positive numbers, got {self.widths!r}")
        if not self.grids or not all(isinstance(g, int) and 1 <= g <= 8 for g in self.grids):
            problems.append(f"grids must be integers in [1, 8], got {self.grids!r}")
        for name in ("seeds", "configurations", "angles", "lay_angles"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                problems.append(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        for name in ("cell", "lay_cell"):
            if not (isinstance(getattr(self, name), int | float) and getattr(self, name) > 0):
                problems.append(f"{name} must be a positive number, got {getattr(self, name)!r}")
        if not (isinstance(self.fold_room, int | float) and 0 <= self.fold_room < math.pi):
            problems.append(f"fold_room must be a number in [0, pi), got {self.fold_room!r}")
        if problems:
            raise ValueError("; ".join(problems))


def grown(scene: Scene, gap: float) -> Scene:
    """The scene with every ellipse grown by gap and the envelope shrunk by gap (shifted so
    its corner stays at the origin: coordinates are the true ones less (gap, gap))."""
    shift = np.array([gap, gap])
    return dataclasses.replace(
        scene,
        obstacle_radii=scene.obstacle_radii + gap,
        obstacle_center=scene.obstacle_center - shift,
        envelope_size=scene.envelope_size - 2 * gap,
        base=scene.base - shift,
        goal=scene.goal - shift,
        wall_start=scene.wall_start - shift,
        wall_end=scene.wall_end - shift,
    )


def reach_sets(scene: Scene, cell: float, nangle: int) -> tuple[list, list]:
    """kernels/reach.py's sets for the scene's joints grown from the base (C_0 .. C_n) and,
    for the reversed arm, from the goal (D_0 .. D_n: where joint n - m can be with m links
    left to reach the goal)."""
    pool = launch_pool(None)
    rev = dataclasses.replace(scene, base=scene.goal.copy(), link_length=scene.link_length[::-1].copy())
    return reachable_cells(scene, cell, nangle, pool), reachable_cells(rev, cell, nangle, pool)


def guided(
    scene: Scene,
    cell: float,
    nangle: int,
    seed: int = 0,
    branch: int = 6,
    budget: int = 20000,
    sets=None,
    sets_shift: float = 0.0,
):
    """A goal configuration built link by link inside the reachable sets (`reach_sets`, or
    `sets` given, whose coordinates are this scene's plus `sets_shift` in x and y): joint k
    must lie in a cell reachable from the base by k links and from the goal by n - k links. A
    depth-first search over 7200 sampled directions per link, each link checked exactly as it
    is laid (geometry.chains_clear), the last aimed at the goal.
    Returns (angles, links laid), ("excluded", 0) where the tip's set misses the goal (a proof
    that no configuration exists), or (None, links laid) where the search gave up."""
    fwd, bwd = sets if sets is not None else reach_sets(scene, cell, nangle)
    if sets is None and goal_excluded(scene, fwd, cell):
        return "excluded", 0
    n = scene.nlink
    nx, ny = fwd[0].shape
    ok = [fwd[k] & bwd[n - k] for k in range(n + 1)]
    rng = np.random.default_rng(seed)
    th = np.linspace(-math.pi, math.pi, 7200, endpoint=False)
    u = np.stack([np.cos(th), np.sin(th)], axis=-1)
    laid = [0]

    def clear(k, p, angles):
        """Which directions of link k from p touch nothing (the link alone, exactly)."""
        link = dataclasses.replace(scene, base=p, link_length=scene.link_length[k : k + 1])
        return geometry.chains_clear(link, np.asarray(angles)[:, None])

    def dfs(k, p, angles):
        laid[0] += 1
        if laid[0] > budget:
            return None
        length = scene.link_length[k]
        if k == n - 1:
            d = scene.goal - p
            a = math.atan2(d[1], d[0])
            q = p + length * np.array([math.cos(a), math.sin(a)])
            if fmath.norm(q - scene.goal) <= scene.goal_tolerance and clear(k, p, [a])[0]:
                return angles + [a]
            return None
        q = p + length * u
        i = np.clip(((q[:, 0] + sets_shift) // cell).astype(int), 0, nx - 1)
        j = np.clip(((q[:, 1] + sets_shift) // cell).astype(int), 0, ny - 1)
        cand = np.flatnonzero(ok[k + 1][i, j])
        cand = cand[clear(k, p, th[cand])]
        for c in rng.choice(cand, size=min(branch, len(cand)), replace=False):
            got = dfs(k + 1, q[c], angles + [float(th[c])])
            if got is not None:
                return got
        return None

    angles = dfs(0, scene.base.astype(float), [])
    if angles is None:
        return None, laid[0]
    a = np.array(angles)
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    assert geometry.chain_collision(scene, a) is None
    assert fmath.norm(tip - scene.goal) <= scene.goal_tolerance
    return a, laid[0]


def laid_configurations(
    scene: Scene, gap: float, settings: PlanSettings, count: int, pool=None
) -> list[np.ndarray]:
    """Up to `count` goal configurations of `scene` (one grown by `gap`, `grown`: its walls
    are kept `gap` from, and non-neighbouring links `gap` from each other), each exactly clear,
    the smoothest first.

    kernels/lay.py lays links 0 .. n - 3 from the base, one state per joint index and cell
    (cells of `settings.lay_cell` units, `settings.lay_angles` headings a link), each state the end
    of an exactly clear chain of least summed squared turns into that cell; the last two links
    are solved onto the goal from every state of joint n - 2 (both elbows, the tip exactly at
    the goal), checked exactly, and the chains of least total cost are traced back. Neighbours
    keep `settings.fold_room` from folded onto each other."""
    from manip.kernels import lay as lay_kernels
    from manip.kernels.grid import scene_geometry

    n = scene.nlink
    lengths = scene.link_length
    w, hh = scene.envelope_size
    h = float(settings.lay_cell)
    nx, ny = max(1, int(math.ceil(w / h))), max(1, int(math.ceil(hh / h)))
    geo = scene_geometry(scene, "cpu")
    levels = [(np.array([scene.base], float), np.zeros(1), np.zeros(1), np.full(1, -1))]
    thetas = 2.0 * np.pi * np.arange(settings.lay_angles) / settings.lay_angles
    for k in range(max(n - 2, 0)):
        point, heading, cost, _ = levels[-1]
        if not len(point):
            return []
        best = wp.full((nx, ny), value=wp.int64(lay_kernels.NONE), dtype=wp.int64, device="cpu")
        src = (
            wp.array(point, dtype=wp.vec2d, device="cpu"),
            wp.array(heading, dtype=wp.float64, device="cpu"),
            wp.array(cost, dtype=wp.float64, device="cpu"),
        )

        launch_split(
            lay_kernels.lay_link,
            len(point),
            lambda row0, src=src, best=best, k=k: [
                *src, int(k == 0), row0, float(lengths[k]), settings.lay_angles, h, wp.vec2d(w, hh),
                float(math.pi - settings.fold_room), float(gap), *geo, best,
            ],
            pool,
            "cpu",
        )  # fmt: skip
        keys = best.numpy().ravel()
        keys = np.sort(keys[keys != lay_kernels.NONE])
        index = keys & 0xFFFFFFFF
        parent, a = index // settings.lay_angles, index % settings.lay_angles
        th = thetas[a]
        q = point[parent] + lengths[k] * np.stack([np.cos(th), np.sin(th)], axis=1)
        turn = np.abs(geometry.wrap_turn(th - heading[parent])) if k else np.zeros(len(th))
        levels.append((q, th, cost[parent] + turn * turn, parent))
    # the last two links onto the goal, from every state of joint n - 2 (the base where n = 2)
    point, heading, cost, _ = levels[-1]
    if n == 1:
        d = scene.goal - scene.base
        a = np.array([math.atan2(d[1], d[0])])
        return [a] if _clear_chain(scene, a, gap, settings) else []
    pairs, ok = elbows(point, float(lengths[-2]), float(lengths[-1]), scene.goal)
    cands = []
    for t1, t2 in pairs:
        turn1 = np.abs(geometry.wrap_turn(t1 - heading)) if n > 2 else np.zeros(len(t1))
        turn2 = np.abs(geometry.wrap_turn(t2 - t1))
        good = ok & (turn1 <= math.pi - settings.fold_room) & (turn2 <= math.pi - settings.fold_room)
        for idx in np.flatnonzero(good):
            cands.append((float(cost[idx] + turn1[idx] ** 2 + turn2[idx] ** 2), idx, t1[idx], t2[idx]))
    cands.sort(key=lambda c: c[0])
    out = []
    for _, idx, t1, t2 in cands:
        angles = [t2, t1]
        j = idx
        for lev in range(len(levels) - 1, 0, -1):
            angles.append(levels[lev][1][j])
            j = levels[lev][3][j]
        a = np.array(angles[::-1], float)
        if _clear_chain(scene, a, gap, settings):
            out.append(a)
            if len(out) >= count:
                break
    return out


def _clear_chain(scene: Scene, a: np.ndarray, gap: float, settings: PlanSettings) -> bool:
    if not geometry.chains_clear(scene, a[None])[0]:
        return False
    pair, room = geometry.chain_gaps(scene.base, scene.link_length, a[None])
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    near = fmath.norm(tip - scene.goal) <= scene.goal_tolerance
    return bool(near and pair[0] > gap and room[0] >= settings.fold_room)


def goal_configurations(scene: Scene, settings: PlanSettings):
    """Goal configurations of the true scene, the roomiest gaps first: yields (angles, gap
    [units], rank): at every gap the `seeds` smoothest laid arms (`laid_configurations`)."""
    pool = launch_pool(None)
    m = float(scene.margin[1])
    for g in settings.gaps:
        gap = g * m
        for rank, angles in enumerate(
            laid_configurations(grown(scene, gap), gap, settings, settings.seeds, pool)
        ):
            yield angles, gap, rank


def elbows(point: np.ndarray, la: float, lb: float, goal: np.ndarray):
    """Two links of lengths la, lb from each of many points (m, 2) with the second's end exactly
    at the goal: for each elbow (sign +1, then -1) the headings (t1, t2), each (m,), and where
    the goal is within their reach (m,) (t1, t2 are meaningless elsewhere)."""
    d = np.asarray(goal, float) - point
    dist = np.hypot(d[:, 0], d[:, 1])
    ok = (dist >= abs(la - lb)) & (dist <= la + lb) & (dist > 0)
    cos_alpha = np.clip((la * la + dist * dist - lb * lb) / (2 * la * np.maximum(dist, 1e-300)), -1.0, 1.0)
    out = []
    for sign in (1.0, -1.0):
        t1 = fmath.arctan2(d[:, 1], d[:, 0]) + sign * fmath.arccos(cos_alpha)
        e = goal - (point + la * np.stack([np.cos(t1), np.sin(t1)], axis=1))
        out.append((t1, fmath.arctan2(e[:, 1], e[:, 0])))
    return out, ok


def two_link_goals(scene: Scene, a: np.ndarray) -> list[np.ndarray]:
    """A random sampler of goal configurations (no reachable sets, nothing checked): keep a's
    angles for all links but the last two and solve those two onto the goal (`elbows`): both
    elbows, or none where the goal is out of their reach."""
    lengths, n = scene.link_length, scene.nlink
    p = scene.base + np.sum(lengths[: n - 2, None] * np.stack([np.cos(a[: n - 2]), np.sin(a[: n - 2])], 1), 0)
    pairs, ok = elbows(p[None], float(lengths[-2]), float(lengths[-1]), scene.goal)
    if not ok[0]:
        return []
    out = []
    for t1, t2 in pairs:
        a2 = a.copy()
        a2[n - 2], a2[n - 1] = t1[0], t2[0]
        out.append(a2)
    return out


def dls_goal(scene: Scene, a: np.ndarray, steps: int, close: float) -> np.ndarray | None:
    """A random sampler of goal configurations (nothing checked): damped least squares on all
    angles from a toward the goal; the result where its tip ends within the tolerance (stopping
    early within close x tolerance), else None."""
    lengths = scene.link_length
    lam = 0.1 * float(lengths.max())
    for _ in range(steps):
        cs, sn = np.cos(a), np.sin(a)
        err = scene.goal - (scene.base + np.array([fmath.dot(lengths, cs), fmath.dot(lengths, sn)]))
        if fmath.norm(err) < close * scene.goal_tolerance:
            break
        jx, jy = -lengths * sn, lengths * cs  # the tip's Jacobian, rows x and y
        # (J J^T + lam^2 I) w = err, the 2 x 2 system solved in closed form.
        m00, m01, m11 = fmath.dot(jx, jx) + lam * lam, fmath.dot(jx, jy), fmath.dot(jy, jy) + lam * lam
        det = m00 * m11 - m01 * m01
        wx, wy = (m11 * err[0] - m01 * err[1]) / det, (m00 * err[1] - m01 * err[0]) / det
        a = a + (jx * wx + jy * wy)
    tip = scene.base + np.array([fmath.dot(lengths, np.cos(a)), fmath.dot(lengths, np.sin(a))])
    return a if fmath.norm(scene.goal - tip) <= scene.goal_tolerance else None


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    dd = float(fmath.dot(d, d))
    t = np.clip(fmath.dot(points - a, d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def tube(scene: Scene, joints: np.ndarray, width: float) -> np.ndarray:
    """Grid nodes of the scene (nx, ny) farther than `width` from the polyline `joints`."""
    nx, ny = scene.grid_shape
    h = scene.grid_spacing
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    nodes = np.stack([ii.ravel() * h, jj.ravel() * h], axis=1)
    dist = np.min(
        [_segment_distance(nodes, joints[k], joints[k + 1]) for k in range(len(joints) - 1)], axis=0
    )
    return (dist > width).reshape(nx, ny)


def route_field(
    scenes: Sequence[Scene], shapes: Sequence[np.ndarray], widths: Sequence[float], settings, device=None
):
    """A batch of route fields: scene i's field, converged, with every node farther than
    widths[i] from the polyline shapes[i] held at 0. Returns (batch, field)."""
    batch = SceneBatch(scenes, device)
    field = Field(batch, dataclasses.replace(settings, converge=True))
    rasterize_field(field)
    for i, (sc, joints, w) in enumerate(zip(scenes, shapes, widths, strict=True)):
        out = tube(sc, joints, w)
        fixed = field.fixed_scene(i)
        field.set_scene(i, np.where(out & ~fixed, 0.0, field.phi_scene(i)), fixed | out)
    relax_field(field)
    return batch, field


def infeasible_gap(scene: Scene, settings: PlanSettings) -> float | None:
    """Where the true scene's reachable sets exclude the goal (a proof that no clear
    configuration puts the tip there): how far the tip's set stays from the goal tolerance
    [units]; None where they do not exclude it."""
    fwd = reachable_cells(scene, settings.cell, settings.angles, launch_pool(None))
    if goal_excluded(scene, fwd, settings.cell):
        return goal_gap(scene, fwd, settings.cell)
    return None
