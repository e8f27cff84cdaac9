"""The exact check of one whole path whose base may move (a rail, docs/rail.md) and whose world
may move: the same exact tests as kernels/verify.py, state by state, every state its own thread
(manip.check_path, the rail planner).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.hits import segment_hits_ellipse, segment_hits_segment
from manip.kernels.segments import SELF_CONTACT_TOL, links_touch, point_segment_distance2, turn_folds
from manip.kernels.world import World, obstacle_pose, static_world, wall_pose

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def _rail_off(c: wp.vec2d, rail_a: wp.vec2d, rail_b: wp.vec2d, tol: wp.float64, has_rail: int):
    """A point on or outside the envelope is allowed only on the rail (within tol of it)."""
    if has_rail == 0:
        return True
    return wp.sqrt(point_segment_distance2(c, rail_a, rail_b)) > tol


@wp.func
def _link_leaves(
    p: wp.vec2d,
    q: wp.vec2d,
    size: wp.vec2d,
    rail_a: wp.vec2d,
    rail_b: wp.vec2d,
    tol: wp.float64,
    has_rail: int,
):
    """Whether link pq has a point on or outside the envelope that is not on the rail: its ends
    not strictly inside, and where one is not, the points where it meets the envelope's edge
    (the closed box clipped, Liang-Barsky). The rail is a segment and the points within tol of
    it a convex set, so a part of the link whose ends lie on the rail lies on it."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    p_in = p[0] > zero and p[0] < size[0] and p[1] > zero and p[1] < size[1]
    q_in = q[0] > zero and q[0] < size[0] and q[1] > zero and q[1] < size[1]
    if p_in and q_in:
        return False
    if not p_in and _rail_off(p, rail_a, rail_b, tol, has_rail):
        return True
    if not q_in and _rail_off(q, rail_a, rail_b, tol, has_rail):
        return True
    d = q - p
    t0 = zero
    t1 = one
    empty = int(0)
    for axis in range(2):
        for side in range(2):
            # the half-plane x >= 0 (side 0) or x <= size (side 1) along this axis
            den = d[axis]
            num = p[axis]
            if side == 1:
                den = -d[axis]
                num = size[axis] - p[axis]
            if den == zero:
                if num < zero:
                    empty = 1
            else:
                t = -num / den
                if den > zero:
                    t0 = wp.max(t0, t)
                else:
                    t1 = wp.min(t1, t)
    if empty != 0 or t0 > t1:
        return False  # wholly outside: both ends were on the rail
    if t0 > zero and _rail_off(p + t0 * d, rail_a, rail_b, tol, has_rail):
        return True
    if t1 < one and _rail_off(p + t1 * d, rail_a, rail_b, tol, has_rail):
        return True
    return False


@wp.func
def _link_hits(
    p: wp.vec2d,
    q: wp.vec2d,
    obstacle_center: wp.array(dtype=wp.vec2d),
    obstacle_radii: wp.array(dtype=wp.vec2d),
    obstacle_rotation: wp.array(dtype=wp.vec2d),
    wall_start: wp.array(dtype=wp.vec2d),
    wall_end: wp.array(dtype=wp.vec2d),
    world: World,
    tau: wp.float64,
):
    """Whether link pq meets an ellipse or a wall segment where it is at time tau [s]."""
    moving = world.moving[0]
    bad = bool(False)
    for o in range(obstacle_center.shape[0]):
        c = obstacle_center[o]
        rotation = obstacle_rotation[o]
        if moving != 0:
            pose = obstacle_pose(world, 0, o, tau)
            c = wp.vec2d(pose[0], pose[1])
            rotation = wp.vec2d(wp.cos(pose[2]), wp.sin(pose[2]))
        if segment_hits_ellipse(p, q, c, obstacle_radii[o], rotation):
            bad = True
    for w in range(wall_start.shape[0]):
        ws = wall_start[w]
        we = wall_end[w]
        if moving != 0:
            ends = wall_pose(world, 0, w, tau)
            ws = wp.vec2d(ends[0], ends[1])
            we = wp.vec2d(ends[2], ends[3])
        if segment_hits_segment(p, q, ws, we):
            bad = True
    return bad


@wp.func
def _links_touch_at(
    angle: wp.array2d(dtype=wp.float64),
    link_length: wp.array(dtype=wp.float64),
    joint: wp.array2d(dtype=wp.vec2d),
    tid: int,
    t: int,
    g: int,
    last: int,
):
    """1 where two links of the state in joint[tid] touch, or (its increment's end state, or
    the start) two neighbours fold onto each other along the straight motion from state t."""
    n = link_length.shape[0]
    touch = int(0)
    if last != 0:
        for k in range(n - 1):
            r1 = angle[t, k + 1] - angle[t, k]
            r0 = r1
            if g > 0:
                r1 = angle[t + 1, k + 1] - angle[t + 1, k]
            if turn_folds(r0, r1):
                touch = 1
    for i in range(n):
        if touch != 0:
            break
        p = joint[tid, i]
        q = joint[tid, i + 1]
        for j in range(i + 2, n):
            c = joint[tid, j]
            dd = joint[tid, j + 1]
            if links_touch(p, q, c, dd, SELF_CONTACT_TOL * (link_length[i] + link_length[j])):
                touch = 1
                break
    return touch


@wp.kernel
def _verify_moving(
    base: wp.array(dtype=wp.vec2d),  # (T + 1,) the base at each state
    angle: wp.array2d(dtype=wp.float64),  # (T + 1, nlink)
    link_length: wp.array(dtype=wp.float64),
    size: wp.vec2d,
    obstacle_center: wp.array(dtype=wp.vec2d),
    obstacle_radii: wp.array(dtype=wp.vec2d),
    obstacle_rotation: wp.array(dtype=wp.vec2d),
    wall_start: wp.array(dtype=wp.vec2d),
    wall_end: wp.array(dtype=wp.vec2d),
    rail_a: wp.vec2d,
    rail_b: wp.vec2d,
    rail_tol: wp.float64,
    has_rail: int,
    nsub: int,
    world: World,  # one scene's: a moving scene's obstacles and walls where they are at each state
    first: int,  # thread 0 checks state index first * nsub (a launch's offset)
    joint: wp.array2d(dtype=wp.vec2d),  # scratch (threads, nlink + 1)
    touched_out: wp.array(dtype=wp.int32),  # (threads,) 1: obstacle, wall or envelope
    self_out: wp.array(dtype=wp.int32),  # (threads,) 1: two links touch
):
    tid = wp.tid()
    g = first * nsub + tid  # 0: the start; else increment (g - 1) // nsub + 1, sub-state
    n = link_length.shape[0]
    t = int(0)
    f = wp.float64(0.0)
    last = int(1)
    if g > 0:
        t = (g - 1) // nsub
        sub = (g - 1) % nsub + 1
        f = wp.float64(sub) / wp.float64(nsub)
        if sub < nsub:
            last = 0
    # the state: angles and base straight between state t and t + 1 (the end state exactly)
    p = base[t]
    if g > 0:
        if last != 0:
            p = base[t + 1]
        else:
            p = base[t] + f * (base[t + 1] - base[t])
    joint[tid, 0] = p
    for k in range(n):
        a = angle[t, k]
        if g > 0:
            if last != 0:
                a = angle[t + 1, k]
            else:
                a = angle[t, k] + f * (angle[t + 1, k] - angle[t, k])
        p = p + link_length[k] * wp.vec2d(wp.cos(a), wp.sin(a))
        joint[tid, k + 1] = p
    bad = int(0)
    tau = wp.float64(0.0)  # the state's time [s]
    if g > 0:
        tau = (wp.float64(t) + f) * world.time_step[0]
        if last != 0:
            tau = wp.float64(t + 1) * world.time_step[0]
    for k in range(n):
        p = joint[tid, k]
        q = joint[tid, k + 1]
        if _link_leaves(p, q, size, rail_a, rail_b, rail_tol, has_rail):
            bad = 1
        if _link_hits(
            p, q, obstacle_center, obstacle_radii, obstacle_rotation, wall_start, wall_end, world, tau
        ):
            bad = 1
    touched_out[tid] = bad
    self_out[tid] = _links_touch_at(angle, link_length, joint, tid, t, g, last)


def verify_moving(
    scene, bases, angles, nsub: int, device=None, per_launch: int = 8192, rail_tol=None, world=None
):
    """The exact check of one scene's path whose base moves (a rail): states (T + 1, nlink)
        [rad] with the base at each (T + 1, 2), every increment checked at its end state and nsub -
        1 states between (angles and base straight from the last state), the start too. The tests
        are this module's: every link against every true ellipse and wall segment, no point of the
        arm on or outside the envelope but on the rail (scene.rail, within rail_tol [units] of it:
        the caller's, manip/planners/rail.py `rail_tolerance`; required where the scene has a rail), and
        self-contact (non-neighbours by exact segment distance, neighbours folding anywhere along
        the straight motion). The states are checked `per_launch` at a time. `world`: the scene's
    `World` where its obstacles or walls move (a one-scene batch's, manip/scene/arrays.py): state t is
    at time t [time] step and the states between at times between, each obstacle and wall tested
    where it is then; None: nothing moves. Returns (collided_at,
        self_collided_at): the first state index (0: the start, t: increment t) whose check
        touched, -1 where none did."""
    if scene.rail is not None and rail_tol is None:
        raise ValueError("verify_moving: a scene with a rail needs rail_tol")
    d = wp.get_device(device)
    if world is None:
        world = static_world(1, scene.nobstacle, scene.nwall, d)
    bases = np.ascontiguousarray(bases, dtype=np.float64)
    angles = np.ascontiguousarray(angles, dtype=np.float64)
    n = angles.shape[1]
    count = (len(angles) - 1) * int(nsub) + 1  # the start and every sub-state
    rail = scene.rail if scene.rail is not None else np.zeros((2, 2))
    tol = 0.0 if rail_tol is None else float(rail_tol)
    ang = scene.obstacle_angle
    rot = np.stack([np.cos(ang), np.sin(ang)], axis=-1).reshape(-1, 2)

    def arr(a, dtype=wp.vec2d):
        return wp.array(np.ascontiguousarray(a, dtype=np.float64), dtype=dtype, device=d)

    common = dict(
        base=arr(bases),
        angle=wp.array(angles, dtype=wp.float64, device=d),
        link_length=arr(scene.link_length, wp.float64),
        size=wp.vec2d(*map(float, scene.envelope_size)),
        obstacle_center=arr(scene.obstacle_center.reshape(-1, 2)),
        obstacle_radii=arr(scene.obstacle_radii.reshape(-1, 2)),
        obstacle_rotation=arr(rot),
        wall_start=arr(scene.wall_start.reshape(-1, 2)),
        wall_end=arr(scene.wall_end.reshape(-1, 2)),
        rail_a=wp.vec2d(*map(float, rail[0])),
        rail_b=wp.vec2d(*map(float, rail[1])),
        rail_tol=wp.float64(tol),
        has_rail=int(scene.rail is not None),
        nsub=int(nsub),
        world=world,
    )
    size = max(int(nsub), per_launch - per_launch % int(nsub))
    joint = wp.zeros((size, n + 1), dtype=wp.vec2d, device=d)
    touched = wp.zeros(size, dtype=wp.int32, device=d)
    selfs = wp.zeros(size, dtype=wp.int32, device=d)
    collided_at = self_at = -1
    start = 0
    while start < count and (collided_at < 0 or self_at < 0):
        m = min(size, count - start)
        wp.launch(
            _verify_moving,
            dim=m,
            inputs=[*common.values(), start // int(nsub), joint],
            outputs=[touched, selfs],
            device=d,
        )
        for flags, which in ((touched.numpy()[:m], 0), (selfs.numpy()[:m], 1)):
            hit = np.flatnonzero(flags)
            if len(hit):
                g = start + int(hit[0])
                at = 0 if g == 0 else (g - 1) // int(nsub) + 1
                if which == 0 and collided_at < 0:
                    collided_at = at
                if which == 1 and self_at < 0:
                    self_at = at
        start += m
    return collided_at, self_at
