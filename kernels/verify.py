"""The exact collision verifier, batched over scenes: a code path apart from the controller.

A run's `collided` flag comes from here, never from the field or the margin logic. For every
increment of a launch (the increments one launch of the controller ran, `nstep` at most) it
tests the state and `nsub - 1` states in between (absolute angles interpolated linearly, the
motion model of a run record: each link's direction turned by equal steps from the last
state, the end state from its own angle) for: any link meeting a true
ellipse (segment against the unit disk in the ellipse's own frame: exact at every
orientation), any link meeting a wall segment (orientation tests, touching counts), any joint
on or outside the envelope (the envelope is convex, so joints inside keep links inside).
Self-contact, apart: two links of the arm that touch (`segment_distance`, exact, within
SELF_CONTACT_TOL of their summed lengths; manip/scene/geometry.py says why the tolerance), at the same
states, for every pair of non-neighbours whose boxes grown by their motion bound meet, and two
neighbours whose turn passes an odd multiple of pi (folded onto each other: a collinear overlap)
anywhere along the increment's straight motion, not only at its states. It is reported
(`self_collided_at`), never acted on, and changes no obstacle verdict; `check_start` tests a
run's start, which the launches' checks never see.
It shares no geometry with the controller (kernels/geometry.py) on purpose; its two exact tests are the field
rasterizer's (kernels/field.py), which the tests check against manip.scene.geometry in NumPy.
`check_scene` is the whole check of one scene's increments of a launch: the `_verify` kernel
runs it for a batch, and the increment kernel calls it (this code, unchanged) right after each scene's
increments, while their states are in cache. `Check` (kernels/check.py) holds what it reads
besides the motion; kernels/verify_path.py checks a whole path state by state.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MASK_ALL, MASK_BITS, MODULE_OPTIONS
from manip.kernels.check import BLOCK, Check
from manip.kernels.hits import segment_hits_ellipse, segment_hits_segment
from manip.kernels.segments import SELF_CONTACT_TOL, box_union, boxes_miss, links_touch, turn_folds
from manip.kernels.world import obstacle_pose, wall_pose

wp.set_module_options(MODULE_OPTIONS)

NEAR_ENVELOPE = wp.constant(1)
"""Check.near_edge: the link's motion may bring its far joint to the envelope"""
NEAR_WALL = wp.constant(2)
"""Check.near_edge: the link's motion may reach a wall"""


@wp.func
def _pairs_touch(sceneid: int, chk: Check, nself: int):
    """Whether two non-neighbouring links of the state in chk.joint touch: link i against links
    i + 2 .. pair_last[i], for i < nself (a pair whose boxes, grown by the tolerance, miss each
    other is skipped)."""
    joint = chk.joint
    link_length = chk.link_length
    for i in range(nself):
        last = chk.pair_last[sceneid, i]
        if last < i + 2:
            continue
        p = joint[sceneid, i]
        q = joint[sceneid, i + 1]
        li = link_length[sceneid, i]
        for j in range(i + 2, last + 1):
            a = joint[sceneid, j]
            b = joint[sceneid, j + 1]
            if links_touch(p, q, a, b, SELF_CONTACT_TOL * (li + link_length[sceneid, j])):
                return True
    return False


@wp.func
def _angle_from(
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    sceneid: int,
    t: int,
    k: int,
):
    """Link k's angle where increment t of the launch starts: the state before the launch, or
    increment t - 1's."""
    a0 = angle_before[sceneid, k]
    if t > 0:
        a0 = angle_steps[sceneid, t - 1, k]
    return a0


@wp.func
def _state_count(
    sceneid: int,
    chk: Check,
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    n: int,
):
    """States that increment t is checked at: nsub, or, with a turn unit, nsub for every unit
    (or part of one) of the increment's largest turn, so a longer step is checked as densely."""
    zero = wp.float64(0.0)
    nstate = chk.nsub
    unit = chk.turn_unit[sceneid]
    if unit > zero:
        most = zero
        for k in range(n):
            a0 = _angle_from(angle_before, angle_steps, sceneid, t, k)
            most = wp.max(most, wp.abs(angle_steps[sceneid, t, k] - a0))
        units = wp.min(wp.ceil(most / unit), wp.float64(1024.0))  # bounded
        if units > wp.float64(1.0):
            nstate = chk.nsub * int(units)
    return nstate


@wp.func
def _start_motion(
    sceneid: int,
    chk: Check,
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    n: int,
    nstate: int,
):
    """Each link's direction at increment t's start (the last one's end state) and its turn per
    state (chk.direction, chk.turn): the states between are reached by rotating by it (no sine
    or cosine), the end state from its own angle."""
    for k in range(n):
        a0 = _angle_from(angle_before, angle_steps, sceneid, t, k)
        if t == 0:
            chk.direction[sceneid, k] = wp.vec2d(wp.cos(a0), wp.sin(a0))
        da = (angle_steps[sceneid, t, k] - a0) / wp.float64(nstate)
        chk.turn[sceneid, k] = wp.vec2d(wp.cos(da), wp.sin(da))


@wp.func
def _near_edge(sceneid: int, chk: Check, lo: wp.vec2d, hi: wp.vec2d, size: wp.vec2d):
    """What of the envelope and the walls the box lo .. hi may reach: NEAR_ENVELOPE where it
    is not strictly inside the envelope, NEAR_WALL where a wall's box meets it."""
    zero = wp.float64(0.0)
    wall_start = chk.wall_start
    wall_end = chk.wall_end
    edge = int(0)
    if lo[0] <= zero or hi[0] >= size[0] or lo[1] <= zero or hi[1] >= size[1]:
        edge = NEAR_ENVELOPE
    for w in range(chk.nwall[sceneid]):
        ws = wall_start[sceneid, w]
        we = wall_end[sceneid, w]
        if not (
            wp.min(ws[0], we[0]) > hi[0]
            or wp.max(ws[0], we[0]) < lo[0]
            or wp.min(ws[1], we[1]) > hi[1]
            or wp.max(ws[1], we[1]) < lo[1]
        ):
            edge = edge | NEAR_WALL
    return edge


@wp.func
def _near_obstacles(sceneid: int, chk: Check, lo: wp.vec2d, hi: wp.vec2d):
    """The obstacles whose bounding boxes meet the box lo .. hi, bit o for obstacle o
    (MASK_ALL in a scene of more than MASK_BITS obstacles)."""
    obstacle_center = chk.obstacle_center
    obstacle_frame = chk.frame
    nobs = chk.nobstacle[sceneid]
    mask = int(0)
    if nobs > MASK_BITS:
        mask = MASK_ALL
    else:
        for o in range(nobs):
            c = obstacle_center[sceneid, o]
            e = obstacle_frame[sceneid, o]
            if not (lo[0] > c[0] + e[2] or hi[0] < c[0] - e[2] or lo[1] > c[1] + e[3] or hi[1] < c[1] - e[3]):
                mask = mask | (1 << o)
    return mask


@wp.func
def _motion_reach(
    sceneid: int,
    chk: Check,
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    n: int,
    things: int,
):
    """What each link's motion over increment t may reach (chk.near_obstacle, chk.near_edge:
    with `things`, else nothing) and its grown box (chk.box): over the increment, joint k + 1
    moves at most R = sum_{i <= k} l_i |turn_i| from its start, so link k stays in its start's
    bounding box grown by R (and a slack far above the rounding of the states). An obstacle
    whose box misses that, a wall whose box misses it, an envelope it lies inside, a link
    whose grown box misses it: no state of the increment can touch them, and their tests are
    skipped (the verdicts are the tests' own). Returns the links up to the last one whose
    motion may reach something."""
    zero = wp.float64(0.0)
    link_length = chk.link_length
    size = chk.envelope_size[sceneid]
    slack = wp.float64(1e-9) * (size[0] + size[1])
    p = chk.base[sceneid]
    sweep = zero
    nnear = int(0)
    for k in range(n):
        a0 = _angle_from(angle_before, angle_steps, sceneid, t, k)
        lk = link_length[sceneid, k]
        sweep += lk * wp.abs(angle_steps[sceneid, t, k] - a0)
        slack += wp.float64(1e-9) * lk  # also >= the self-contact tolerance's share, 1e-9 l_k
        q = p + lk * chk.direction[sceneid, k]
        grow = sweep + slack
        lo = wp.vec2d(wp.min(p[0], q[0]) - grow, wp.min(p[1], q[1]) - grow)
        hi = wp.vec2d(wp.max(p[0], q[0]) + grow, wp.max(p[1], q[1]) + grow)
        edge = int(0)
        mask = int(0)
        if things != 0:
            edge = _near_edge(sceneid, chk, lo, hi, size)
            mask = _near_obstacles(sceneid, chk, lo, hi)
            if chk.world.moving[sceneid] != 0:  # boxes at t = 0 say nothing of later states
                mask = MASK_ALL
                if chk.nwall[sceneid] > 0:
                    edge = edge | NEAR_WALL
        chk.near_obstacle[sceneid, k] = mask
        chk.near_edge[sceneid, k] = edge
        if mask != 0 or edge != 0:
            nnear = k + 1
        chk.box[sceneid, k] = wp.vec4d(lo[0], lo[1], hi[0], hi[1])
        p = q
    return nnear


@wp.func
def _folds_along(
    sceneid: int,
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    n: int,
):
    """Whether two neighbours fold over each other somewhere along increment t's straight
    motion (`turn_folds`)."""
    folded = int(0)
    for k in range(n - 1):
        a0 = _angle_from(angle_before, angle_steps, sceneid, t, k)
        b0 = _angle_from(angle_before, angle_steps, sceneid, t, k + 1)
        if turn_folds(b0 - a0, angle_steps[sceneid, t, k + 1] - angle_steps[sceneid, t, k]):
            folded = 1
    return folded


@wp.func
def _pair_broad_phase(sceneid: int, chk: Check, n: int):
    """Self-contact's broad phase over the grown boxes (chk.box): links in blocks of BLOCK along
    the arm, each block's box the union of its links'; only the links of two blocks whose
    boxes meet are paired (a long arm has few such blocks once it is not folded up), into
    chk.pair_last (the last link j >= i + 2 whose box meets link i's, -1: none). Returns the
    links up to the last one in such a pair."""
    box = chk.box
    block_box = chk.block_box
    pair_last = chk.pair_last
    nself = int(0)
    nblock = (n + BLOCK - 1) // BLOCK
    for blockid in range(nblock):
        ubox = box[sceneid, blockid * BLOCK]
        for k in range(blockid * BLOCK + 1, wp.min(blockid * BLOCK + BLOCK, n)):
            ubox = box_union(ubox, box[sceneid, k])
        block_box[sceneid, blockid] = ubox
    for i in range(n):
        pair_last[sceneid, i] = -1
    for blockid in range(nblock):
        ub = block_box[sceneid, blockid]
        for otherid in range(blockid, nblock):
            if boxes_miss(ub, block_box[sceneid, otherid]):
                continue
            for i in range(blockid * BLOCK, wp.min(blockid * BLOCK + BLOCK, n)):
                bi = box[sceneid, i]
                last = pair_last[sceneid, i]
                for j in range(wp.max(i + 2, otherid * BLOCK), wp.min(otherid * BLOCK + BLOCK, n)):
                    if not boxes_miss(bi, box[sceneid, j]):
                        last = j
                pair_last[sceneid, i] = last
                if last >= nself:
                    nself = last + 1
    return nself


@wp.func
def _link_hits_obstacle(
    sceneid: int,
    chk: Check,
    p: wp.vec2d,
    q: wp.vec2d,
    mask: int,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_frame: wp.array2d(dtype=wp.vec4d),
):
    """Whether link pq meets a true ellipse among the obstacles of `mask` (`_near_obstacles`),
    the ellipses at obstacle_center with obstacle_frame (chk's, or a moving scene's now)."""
    lo = wp.vec2d(wp.min(p[0], q[0]), wp.min(p[1], q[1]))
    hi = wp.vec2d(wp.max(p[0], q[0]), wp.max(p[1], q[1]))
    bad = int(0)
    for o in range(chk.nobstacle[sceneid]):
        if mask != MASK_ALL and (mask & (1 << o)) == 0:
            continue
        c = obstacle_center[sceneid, o]
        e = obstacle_frame[sceneid, o]
        # A link whose bounding box misses the ellipse's misses the ellipse.
        if lo[0] > c[0] + e[2] or hi[0] < c[0] - e[2] or lo[1] > c[1] + e[3] or hi[1] < c[1] - e[3]:
            continue
        if segment_hits_ellipse(p, q, c, chk.obstacle_radii[sceneid, o], wp.vec2d(e[0], e[1])):
            bad = int(1)
    return bad


@wp.func
def _world_at(sceneid: int, chk: Check, tau: wp.float64):
    """A moving scene's obstacles (centre; cos, sin and bounding half-widths as in
    `obstacle_frames`) and wall segments where they are at time tau [s], into chk.now_*."""
    grow = wp.float64(1.000000001)
    for o in range(chk.nobstacle[sceneid]):
        pose = obstacle_pose(chk.world, sceneid, o, tau)
        r = chk.obstacle_radii[sceneid, o]
        c = wp.cos(pose[2])
        s = wp.sin(pose[2])
        wx = wp.sqrt(r[0] * r[0] * c * c + r[1] * r[1] * s * s) * grow
        wy = wp.sqrt(r[0] * r[0] * s * s + r[1] * r[1] * c * c) * grow
        chk.now_center[sceneid, o] = wp.vec2d(pose[0], pose[1])
        chk.now_frame[sceneid, o] = wp.vec4d(c, s, wx, wy)
    for w in range(chk.nwall[sceneid]):
        ends = wall_pose(chk.world, sceneid, w, tau)
        chk.now_wall_start[sceneid, w] = wp.vec2d(ends[0], ends[1])
        chk.now_wall_end[sceneid, w] = wp.vec2d(ends[2], ends[3])


@wp.func
def _state_touches(
    sceneid: int,
    chk: Check,
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    sub: int,
    nstate: int,
    nmove: int,
    tau: wp.float64,
):
    """State `sub` (1 .. nstate) of increment t for links 0 .. nmove - 1: each link's direction
    turned on by one state (the end state's from its own angle) into chk.direction, its joints
    into chk.joint, and each link tested against what its motion may reach (the envelope,
    obstacles, walls; in a moving scene every obstacle and wall where it is at the state's time
    tau [s]). Returns 1 where one touches."""
    moving = chk.world.moving[sceneid]
    obstacle_center = chk.obstacle_center
    obstacle_frame = chk.frame
    wall_start = chk.wall_start
    wall_end = chk.wall_end
    if moving != 0:
        _world_at(sceneid, chk, tau)
        obstacle_center = chk.now_center
        obstacle_frame = chk.now_frame
        wall_start = chk.now_wall_start
        wall_end = chk.now_wall_end
    zero = wp.float64(0.0)
    link_length = chk.link_length
    direction = chk.direction
    size = chk.envelope_size[sceneid]
    p = chk.base[sceneid]
    bad = int(0)
    for k in range(nmove):
        u = direction[sceneid, k]
        if sub == nstate:
            a = angle_steps[sceneid, t, k]
            u = wp.vec2d(wp.cos(a), wp.sin(a))
        else:
            r = chk.turn[sceneid, k]
            u = wp.vec2d(u[0] * r[0] - u[1] * r[1], u[0] * r[1] + u[1] * r[0])
        direction[sceneid, k] = u
        q = p + link_length[sceneid, k] * u
        chk.joint[sceneid, k + 1] = q
        edge = chk.near_edge[sceneid, k]
        mask = chk.near_obstacle[sceneid, k]
        if (edge & NEAR_ENVELOPE) != 0:
            if q[0] <= zero or q[0] >= size[0] or q[1] <= zero or q[1] >= size[1]:
                bad = int(1)
        if mask != 0:
            if _link_hits_obstacle(sceneid, chk, p, q, mask, obstacle_center, obstacle_frame) != 0:
                bad = int(1)
        if (edge & NEAR_WALL) != 0:
            for w in range(chk.nwall[sceneid]):
                if segment_hits_segment(p, q, wall_start[sceneid, w], wall_end[sceneid, w]):
                    bad = int(1)
        p = q
    return bad


@wp.func
def check_scene(
    sceneid: int,
    chk: Check,
    # Motion in: the state before the launch, the states after each of its increments (nscene,
    # nstep, nlink_max), how many are real:
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    count: int,
    first_increment: wp.array(dtype=wp.int32),
    # Out (nscene,): the first increment whose motion touched, -1 while none
    collided_at_out: wp.array(dtype=wp.int32),
):
    """One scene's `count` increments of a launch (the kernel below, or the increment kernel
    right after the scene's increments, its states still in cache): obstacles, walls and the
    envelope into collided_at_out, self-contact into chk.self_collided_at, each until found.
    Each increment: its states (`_state_count`, `_start_motion`), what its motion may reach
    (`_motion_reach`), self-contact's folds and broad phase (`_folds_along`,
    `_pair_broad_phase`), then every state between and the end state (`_state_touches`,
    `_pairs_touch`)."""
    self_collided_at = chk.self_collided_at
    # what is still looked for: obstacle contact (things), self-contact (links)
    things = int(0)
    if collided_at_out[sceneid] < 0:
        things = 1
    links = int(0)
    if self_collided_at[sceneid] < 0 or chk.self_all != 0:
        links = 1
    if things == 0 and links == 0:
        return
    n = int(chk.nlink[sceneid])
    chk.joint[sceneid, 0] = chk.base[sceneid]
    for t in range(count):
        nstate = _state_count(sceneid, chk, angle_before, angle_steps, t, n)
        _start_motion(sceneid, chk, angle_before, angle_steps, t, n, nstate)
        nnear = _motion_reach(sceneid, chk, angle_before, angle_steps, t, n, things)
        # Self-contact's broad phase: neighbours fold over each other somewhere along the
        # straight motion (decided here, for the whole increment), or the pairs of
        # non-neighbours whose grown boxes meet, tested at the states below.
        nself = int(0)  # links up to the last one in such a pair
        if links != 0:
            if _folds_along(sceneid, angle_before, angle_steps, t, n) != 0:
                if self_collided_at[sceneid] < 0:
                    self_collided_at[sceneid] = first_increment[sceneid] + t + 1
                if chk.self_all == 0:
                    links = 0
            if links != 0:
                nself = _pair_broad_phase(sceneid, chk, n)
        nmove = wp.max(nnear, nself)  # links whose states between are stepped
        # The links beyond the last that may reach something need no state between: the next
        # increment starts from their end state (every link's where nothing is within reach).
        for k in range(nmove, n):
            a = angle_steps[sceneid, t, k]
            chk.direction[sceneid, k] = wp.vec2d(wp.cos(a), wp.sin(a))
        for sub in range(1, nstate + 1):
            if nmove == 0:
                break
            # the state's time [s]: angles and time straight between the increment's ends
            tau = (
                wp.float64(first_increment[sceneid] + t) + wp.float64(sub) / wp.float64(nstate)
            ) * chk.world.time_step[sceneid]
            bad = _state_touches(sceneid, chk, angle_steps, t, sub, nstate, nmove, tau)
            if bad != 0 and things != 0:
                collided_at_out[sceneid] = first_increment[sceneid] + t + 1
                things = 0
            if links != 0 and nself > 0:
                if _pairs_touch(sceneid, chk, nself):
                    if self_collided_at[sceneid] < 0:
                        self_collided_at[sceneid] = first_increment[sceneid] + t + 1
                    if chk.self_all == 0:
                        links = 0
            if things == 0 and links == 0:
                return
        if things == 0 and links == 0:
            return


@wp.kernel
def _verify(
    chk: Check,
    angle_before: wp.array2d(dtype=wp.float64),
    angle_steps: wp.array3d(dtype=wp.float64),
    count: wp.array(dtype=wp.int32),
    first_increment: wp.array(dtype=wp.int32),
    scene_offset: int,
    order: wp.array(dtype=wp.int32),  # thread t checks scene order[scene_offset + t]
    collided_at_out: wp.array(dtype=wp.int32),
):
    sceneid = int(order[wp.tid() + scene_offset])
    check_scene(sceneid, chk, angle_before, angle_steps, count[sceneid], first_increment, collided_at_out)


@wp.kernel
def _check_start(chk: Check, angle: wp.array2d(dtype=wp.float64)):
    sceneid = wp.tid()
    n = int(chk.nlink[sceneid])
    p = chk.base[sceneid]
    chk.joint[sceneid, 0] = p
    folded = int(0)
    for k in range(n):
        a = angle[sceneid, k]
        p = p + chk.link_length[sceneid, k] * wp.vec2d(wp.cos(a), wp.sin(a))
        chk.joint[sceneid, k + 1] = p
        chk.pair_last[sceneid, k] = n - 1  # every pair
        if k > 0:
            r = a - angle[sceneid, k - 1]
            if turn_folds(r, r):
                folded = 1
    if folded != 0 or _pairs_touch(sceneid, chk, n):
        chk.self_collided_at[sceneid] = 0


def check_start(chk: Check, angle: wp.array) -> None:
    """Self-contact of each scene's state `angle` (nscene, nlink_max) [rad], a run's start:
    chk.self_collided_at is set to 0 where two of its links touch (the launches' checks test the
    states after a launch's first)."""
    wp.launch(_check_start, dim=angle.shape[0], inputs=[chk, angle], device=chk.base.device)


def verify(
    chk: Check,
    angle_before,
    angle_steps,
    count,
    first_increment,
    collided_at_out,
    start,
    nscene,
    order=None,
):
    """Check the scenes order[start : start + nscene] (order None: scenes start .. start +
    nscene - 1) of the batch `chk` was made for (`check_state`); updates collided_at_out in
    place, and chk.self_collided_at. angle_steps: (nscene, nstep, nlink_max), each scene's
    states contiguous, as the increment writes them."""
    device = chk.base.device
    if order is None:
        order = wp.array(np.arange(chk.base.shape[0], dtype=np.int32), dtype=wp.int32, device=device)
    wp.launch(
        _verify,
        dim=nscene,
        inputs=[
            chk,
            angle_before,
            angle_steps,
            count,
            first_increment,
            start,
            order,
        ],
        outputs=[collided_at_out],
        device=device,
    )
