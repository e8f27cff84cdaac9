"""The environment measure (paper §4.2; docs/csv.md) along the field's descent line, batched.

From the base, follow the field's unit descent direction in steps of h / 4 (h the grid
spacing) until within the goal tolerance, the field gives no direction, or 40 x (nx + ny)
steps. Along the way: the narrowest exact clearance of the route to any obstacle, wall or the
envelope edge (the corridor's half-width there), and, over the route resampled every h, the
total turning (sum of |angle change|) and the tightest bend radius (h / angle change). A
route that does not arrive is reported as such.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels import geometry as geometry_kernels
from manip.kernels.launch import launch_split
from manip.kernels.propose import field_funcs

wp.set_module_options(MODULE_OPTIONS)

_BIG = 1.0e300


@wp.func
def _point_clearance(
    p: wp.vec2d,
    size: wp.vec2d,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_angle: wp.array2d(dtype=wp.float64),
    nobs: int,
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nw: int,
    sceneid: int,
):
    best = wp.min(wp.min(p[0], size[0] - p[0]), wp.min(p[1], size[1] - p[1]))
    for o in range(nobs):
        cl = geometry_kernels.segment_ellipse_clearance(
            p, p, obstacle_center[sceneid, o], obstacle_radii[sceneid, o], obstacle_angle[sceneid, o]
        )
        best = wp.min(best, cl[0])
    for w in range(nw):
        cl = geometry_kernels.segment_segment_clearance(p, p, wall_start[sceneid, w], wall_end[sceneid, w])
        best = wp.min(best, cl[0])
    return best


@functools.cache
def route_kernel(dtype: str):
    """The environment measure's kernel for this dtype (a module of its own: manip/warmup.py
    loads it)."""
    descent = field_funcs(dtype).descent
    scalar = {"float64": wp.float64, "float32": wp.float32}[dtype]

    @wp.kernel(module="unique")
    def route(
        # Scene:
        base: wp.array(dtype=wp.vec2d),
        goal: wp.array(dtype=wp.vec2d),
        goal_tolerance: wp.array(dtype=wp.float64),
        envelope_size: wp.array(dtype=wp.vec2d),
        obstacle_center: wp.array2d(dtype=wp.vec2d),
        obstacle_radii: wp.array2d(dtype=wp.vec2d),
        obstacle_angle: wp.array2d(dtype=wp.float64),
        nobstacle: wp.array(dtype=wp.int32),
        wall_start: wp.array2d(dtype=wp.vec2d),
        wall_end: wp.array2d(dtype=wp.vec2d),
        nwall: wp.array(dtype=wp.int32),
        grid_spacing: wp.array(dtype=wp.float64),
        grid_shape: wp.array(dtype=wp.vec2i),
        # Field, lane view:
        phi: wp.array4d(dtype=scalar),
        nlane: int,
        scene_offset: int,
        # Out (nscene, 5): arrived (0/1), length, narrowest clearance, total turning, tightest bend
        measure_out: wp.array2d(dtype=wp.float64),
    ):
        sceneid = wp.tid() + scene_offset
        zero = wp.float64(0.0)
        h = grid_spacing[sceneid]
        shape = grid_shape[sceneid]
        size = envelope_size[sceneid]
        g = goal[sceneid]
        tol = wp.max(goal_tolerance[sceneid], h)
        ds = wp.float64(0.25) * h
        nmax = 40 * (shape[0] + shape[1])
        p = base[sceneid]
        anchor = p
        last_dir = wp.vec2d(zero, zero)
        have_dir = int(0)
        length = zero
        turning = zero
        bend = wp.float64(_BIG)
        arrived = zero
        narrow = _point_clearance(
            p,
            size,
            obstacle_center,
            obstacle_radii,
            obstacle_angle,
            int(nobstacle[sceneid]),
            wall_start,
            wall_end,
            int(nwall[sceneid]),
            sceneid,
        )
        for _ in range(nmax):
            if wp.length(p - g) <= tol:
                arrived = wp.float64(1.0)
                break
            d = descent(phi, sceneid // nlane, sceneid % nlane, h, shape, p)
            if wp.length(d) == zero:
                break
            p = p + ds * d
            length += ds
            narrow = wp.min(
                narrow,
                _point_clearance(
                    p,
                    size,
                    obstacle_center,
                    obstacle_radii,
                    obstacle_angle,
                    int(nobstacle[sceneid]),
                    wall_start,
                    wall_end,
                    int(nwall[sceneid]),
                    sceneid,
                ),
            )
            seg = p - anchor
            if wp.length(seg) >= h:
                u = seg / wp.length(seg)
                if have_dir == 1:
                    c = wp.clamp(wp.dot(u, last_dir), wp.float64(-1.0), wp.float64(1.0))
                    turn = wp.acos(c)
                    turning += turn
                    if turn > wp.float64(1e-9):
                        bend = wp.min(bend, wp.length(seg) / turn)
                last_dir = u
                have_dir = 1
                anchor = p
        measure_out[sceneid, 0] = arrived
        measure_out[sceneid, 1] = length
        measure_out[sceneid, 2] = narrow
        measure_out[sceneid, 3] = turning
        measure_out[sceneid, 4] = bend

    return route


def route_measure(dtype, batch, phi_lane, nlane, measure_out, executor=None) -> None:
    """The environment measure of every scene into measure_out (nscene, 5), the scenes split
    across the executor's CPU threads (kernels/launch.py)."""
    launch_split(
        route_kernel(dtype),
        batch.nscene,
        lambda start: [
            batch.base,
            batch.goal,
            batch.goal_tolerance,
            batch.envelope_size,
            batch.obstacle_center,
            batch.obstacle_radii,
            batch.obstacle_angle,
            batch.nobstacle,
            batch.wall_start,
            batch.wall_end,
            batch.nwall,
            batch.grid_spacing,
            batch.grid_shape,
            phi_lane,
            nlane,
            start,
            measure_out,
        ],
        executor,
        batch.device,
    )
