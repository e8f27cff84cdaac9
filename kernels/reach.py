"""Where can each joint of a collision-free arm be? A sound over-approximation, on a grid.

C_k is a set of grid cells that holds every position joint k takes in any configuration whose
links 0..k-1 touch nothing and whose joints lie strictly inside the envelope. C_0 is the base
itself. From every cell of C_k (its points within r, the half-diagonal, of its centre; the base
exactly for k = 0) and every sampled direction theta_j (spacing dtheta), the segment of link k
from the cell's centre is the model of every true link that starts in the cell and points
within dtheta / 2 of theta_j: each point of such a link lies within
    delta = r + l_k dtheta / 2
of the model's corresponding point. So
- if the model segment meets an ellipse shrunk about its centre by 1 - delta / b (b its
  smaller semi-axis; a convex set holding the disk of radius b holds the shrunk copy grown by
  delta), every such link touches the true ellipse: the direction is pruned;
- likewise if the model's far end lies delta or more outside the envelope;
- and if the model crosses a wall segment robustly (`_crosses_robustly`): every such link then
  crosses it too;
- otherwise every cell within delta of the model's far end joins C_{k+1}.
If no cell of C_n lies within the goal tolerance of the goal, no collision-free configuration
has its tip at the goal: the goal is unreachable, whatever the controller. Rounding is covered
by growing delta by a relative 1e-9 and 1e-9 units.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import math

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.grid import scene_geometry
from manip.kernels.hits import segment_hits_ellipse

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def _cross(u: wp.vec2d, v: wp.vec2d):
    return u[0] * v[1] - u[1] * v[0]


@wp.func
def _crosses_robustly(p: wp.vec2d, q: wp.vec2d, r: wp.float64, delta: wp.float64, a: wp.vec2d, b: wp.vec2d):
    """True only if every segment P'Q' with |P' - p| <= r and |Q' - q| <= delta properly
    crosses the wall ab. (i) p and q lie on opposite sides of line ab, farther than r and
    delta: so do P' and Q'. (ii) Two points a', b' of the wall, at most |pq| either side of
    where line pq meets it, lie on opposite sides of line pq with |cross(q - p, x - p)| >
    |pq| r + (r + delta) (|x - p| + r): the cross products with P'Q' keep their signs (expand
    cross(q - p + e2 - e1, x - p - e1) with |e1| <= r, |e2 - e1| <= r + delta). Thresholds
    carry a relative 1e-9 and 1e-9 units against rounding."""
    slack = wp.float64(1.000000001)
    tiny = wp.float64(1e-9)
    w = b - a
    lw = wp.length(w)
    d = q - p
    ld = wp.length(d)
    if not (lw > wp.float64(0.0)) or not (ld > wp.float64(0.0)):
        return False
    wu = w / lw
    sp = _cross(wu, p - a)
    sq = _cross(wu, q - a)
    if sp * sq >= wp.float64(0.0):
        return False
    if wp.abs(sp) <= r * slack + tiny or wp.abs(sq) <= delta * slack + tiny:
        return False
    x = p + (sp / (sp - sq)) * d  # where line pq meets line ab
    tau = wp.dot(x - a, wu)
    lo = wp.max(tau - ld, wp.float64(0.0))
    hi = wp.min(tau + ld, lw)
    if not (lo < hi):
        return False
    a2 = a + lo * wu
    b2 = a + hi * wu
    ca = _cross(d, a2 - p)
    cb = _cross(d, b2 - p)
    if ca * cb >= wp.float64(0.0):
        return False
    ta = (ld * r + (r + delta) * (wp.length(a2 - p) + r)) * slack + tiny
    tb = (ld * r + (r + delta) * (wp.length(b2 - p) + r)) * slack + tiny
    return wp.abs(ca) > ta and wp.abs(cb) > tb


@wp.kernel
def _advance(
    reach: wp.array2d(dtype=wp.uint8),  # C_k over (nx, ny) cells of side h
    first: int,  # 1: C_k is the base point itself (k = 0)
    base: wp.vec2d,
    h: wp.float64,
    size: wp.vec2d,
    length: wp.float64,
    nangle: int,
    obstacle_center: wp.array(dtype=wp.vec2d),
    obstacle_radii: wp.array(dtype=wp.vec2d),
    obstacle_rotation: wp.array(dtype=wp.vec2d),
    wall_start: wp.array(dtype=wp.vec2d),
    wall_end: wp.array(dtype=wp.vec2d),
    row0: int,  # thread t handles row i = row0 + t
    # Out:
    reach_out: wp.array2d(dtype=wp.uint8),  # C_{k+1} (zeroed by the caller)
):
    i = row0 + wp.tid()
    nx = reach.shape[0]
    ny = reach.shape[1]
    zero = wp.float64(0.0)
    half = wp.float64(0.5)
    dtheta = wp.float64(2.0 * 3.141592653589793) / wp.float64(nangle)
    r = half * wp.sqrt(wp.float64(2.0)) * h
    if first == 1:
        r = zero
    delta = (r + length * dtheta * half) * wp.float64(1.000000001) + wp.float64(1e-9)
    if i < nx:
        for j in range(ny):
            if first == 1:
                if i != 0 or j != 0:
                    continue
            elif reach[i, j] == wp.uint8(0):
                continue
            p = base
            if first == 0:
                p = wp.vec2d((wp.float64(i) + half) * h, (wp.float64(j) + half) * h)
            for a in range(nangle):
                th = wp.float64(a) * dtheta
                q = p + length * wp.vec2d(wp.cos(th), wp.sin(th))
                if q[0] <= -delta or q[1] <= -delta or q[0] >= size[0] + delta or q[1] >= size[1] + delta:
                    continue
                i0 = wp.max(int(wp.floor((q[0] - delta) / h)), 0)
                i1 = wp.min(int(wp.floor((q[0] + delta) / h)), nx - 1)
                j0 = wp.max(int(wp.floor((q[1] - delta) / h)), 0)
                j1 = wp.min(int(wp.floor((q[1] + delta) / h)), ny - 1)
                # every cell this direction would add is in already (cells are only ever set,
                # so a stale read costs only the test below): nothing to learn from it
                known = int(1)
                for ci in range(i0, i1 + 1):
                    for cj in range(j0, j1 + 1):
                        if reach_out[ci, cj] == wp.uint8(0):
                            dx = wp.max(
                                wp.max(wp.float64(ci) * h - q[0], q[0] - wp.float64(ci + 1) * h), zero
                            )
                            dy = wp.max(
                                wp.max(wp.float64(cj) * h - q[1], q[1] - wp.float64(cj + 1) * h), zero
                            )
                            if dx * dx + dy * dy <= delta * delta:
                                known = 0
                if known == 1:
                    continue
                pruned = int(0)
                for o in range(obstacle_center.shape[0]):
                    rad = obstacle_radii[o]
                    b = wp.min(rad[0], rad[1])
                    if delta < b:
                        shrunk = rad * (wp.float64(1.0) - delta / b)
                        if segment_hits_ellipse(p, q, obstacle_center[o], shrunk, obstacle_rotation[o]):
                            pruned = 1
                            break
                for wid in range(wall_start.shape[0]):
                    if _crosses_robustly(p, q, r, delta, wall_start[wid], wall_end[wid]):
                        pruned = 1
                        break
                if pruned == 1:
                    continue
                for ci in range(i0, i1 + 1):
                    for cj in range(j0, j1 + 1):
                        # distance from q to the cell's rectangle
                        dx = wp.max(wp.max(wp.float64(ci) * h - q[0], q[0] - wp.float64(ci + 1) * h), zero)
                        dy = wp.max(wp.max(wp.float64(cj) * h - q[1], q[1] - wp.float64(cj + 1) * h), zero)
                        if dx * dx + dy * dy <= delta * delta:
                            reach_out[ci, cj] = wp.uint8(1)


def reachable_cells(scene, h: float, nangle: int, executor=None) -> list:
    """C_0 .. C_n for the scene's arm as NumPy (nx, ny) booleans (C_0: the base's cell)."""
    w, hh = scene.envelope_size
    nx, ny = int(math.ceil(w / h)), int(math.ceil(hh / h))
    dev = "cpu"
    centers, radii, rot, wall_start, wall_end = scene_geometry(scene, dev)
    cur = wp.zeros((nx, ny), dtype=wp.uint8, device=dev)
    base_cell = np.zeros((nx, ny), bool)
    base_cell[min(int(scene.base[0] // h), nx - 1), min(int(scene.base[1] // h), ny - 1)] = True
    out = [base_cell]
    for k, length in enumerate(scene.link_length):
        nxt = wp.zeros((nx, ny), dtype=wp.uint8, device=dev)

        def launch(row0, count, cur=cur, nxt=nxt, k=k, length=length):
            wp.launch(
                _advance,
                dim=count,
                inputs=[
                    cur,
                    int(k == 0),
                    wp.vec2d(*scene.base),
                    float(h),
                    wp.vec2d(w, hh),
                    float(length),
                    nangle,
                    centers,
                    radii,
                    rot,
                    wall_start,
                    wall_end,
                    row0,
                ],
                outputs=[nxt],
                device=dev,
            )

        rows = 1 if k == 0 else nx
        if executor is None or rows == 1:
            launch(0, rows)
        else:
            half = rows // 2
            for f in [executor.submit(launch, 0, half), executor.submit(launch, half, rows - half)]:
                f.result()
        out.append(nxt.numpy().astype(bool))
        cur = nxt
    return out


def _goal_distance(scene, shape, h: float):
    """(nx, ny): the distance from the goal to each cell's square [units]."""
    nx, ny = shape
    lo_x, lo_y = np.arange(nx) * h, np.arange(ny) * h
    dx = np.maximum(np.maximum(lo_x - scene.goal[0], scene.goal[0] - (lo_x + h)), 0.0)
    dy = np.maximum(np.maximum(lo_y - scene.goal[1], scene.goal[1] - (lo_y + h)), 0.0)
    return np.sqrt(dx[:, None] ** 2 + dy[None, :] ** 2)


def goal_excluded(scene, cells, h: float) -> bool:
    """True where no cell of the tip's set C_n lies within the goal tolerance of the goal."""
    tip = cells[-1]
    near = _goal_distance(scene, tip.shape, h) ** 2 <= scene.goal_tolerance**2 * (1 + 1e-9) + 1e-9
    return not bool((tip & near).any())


def goal_gap(scene, cells, h: float) -> float:
    """How far the tip's set C_n stays from the goal: the least distance from the goal to a
    cell of C_n, less the goal tolerance [units] (inf where C_n is empty). Where
    `goal_excluded` holds it is positive; it is the proof's margin."""
    tip = cells[-1]
    if not tip.any():
        return float("inf")
    return float(_goal_distance(scene, tip.shape, h)[tip].min() - scene.goal_tolerance)
