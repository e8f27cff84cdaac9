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
SELF_CONTACT_TOL of their summed lengths; manip/geometry.py says why the tolerance), at the same
states, for every pair of non-neighbours whose boxes grown by their motion bound meet, and two
neighbours whose turn passes an odd multiple of pi (folded onto each other: a collinear overlap)
anywhere along the increment's straight motion, not only at its states. It is reported
(`self_collided_at`), never acted on, and changes no obstacle verdict; `check_start` tests a
run's start, which the launches' checks never see.
It shares no geometry with the controller (kernels/geometry.py) on purpose; its two exact tests are the field
rasterizer's (kernels/field.py), which the tests check against manip.geometry in NumPy.
`check_scene` is the whole check of one scene's increments of a launch: the `_verify` kernel
runs it for a batch, and the increment kernel calls it (this code, unchanged) right after each scene's
increments, while their states are in cache. `Check` holds what it reads besides the motion.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MASK_ALL, MASK_BITS, MODULE_OPTIONS
from manip.kernels.field import segment_hits_ellipse, segment_hits_segment

wp.set_module_options(MODULE_OPTIONS)

SELF_CONTACT_TOL = wp.constant(wp.float64(1e-9))
"""manip.geometry.SELF_CONTACT_TOL: links within this share of their summed lengths touch;
neighbours within this many radians of folded onto each other"""
PI = wp.constant(wp.float64(np.pi))
BLOCK = wp.constant(8)
"""links a block in self-contact's broad phase"""
NEAR_ENVELOPE = wp.constant(1)
"""Check.near_edge: the link's motion may bring its far joint to the envelope"""
NEAR_WALL = wp.constant(2)
"""Check.near_edge: the link's motion may reach a wall"""


@wp.struct
class Check:
    """What the check of a batch reads besides the motion, and its scratch: made once a batch
    (`check_state`), for the verifier's kernel and for the increment's launch alike."""

    base: wp.array(dtype=wp.vec2d)
    link_length: wp.array2d(dtype=wp.float64)
    nlink: wp.array(dtype=wp.int32)
    envelope_size: wp.array(dtype=wp.vec2d)
    obstacle_center: wp.array2d(dtype=wp.vec2d)
    obstacle_radii: wp.array2d(dtype=wp.vec2d)
    frame: wp.array2d(dtype=wp.vec4d)  # each obstacle's (cos, sin, bounding half-widths)
    nobstacle: wp.array(dtype=wp.int32)
    wall_start: wp.array2d(dtype=wp.vec2d)
    wall_end: wp.array2d(dtype=wp.vec2d)
    nwall: wp.array(dtype=wp.int32)
    nsub: int  # states an increment (per turn unit, where one is given)
    turn_unit: wp.array(dtype=wp.float64)  # per scene; > 0: nsub states per turn_unit of turn
    # Scratch (nscene, nlink_max): each link's direction at the state being checked, its turn
    # per state as (cos, sin); the obstacles its motion may reach (bit o for obstacle o,
    # MASK_ALL: every one), whether it may reach a wall (NEAR_WALL) or its far joint the
    # envelope (NEAR_ENVELOPE)
    direction: wp.array2d(dtype=wp.vec2d)
    turn: wp.array2d(dtype=wp.vec2d)
    near_obstacle: wp.array2d(dtype=wp.int32)
    near_edge: wp.array2d(dtype=wp.int32)
    # Self-contact. Out (nscene,): the first increment whose motion had two links touching (0:
    # the start, `check_start`), -1 while none. Scratch: each link's box over the increment
    # grown by its motion bound (lo x, lo y, hi x, hi y) (nscene, nlink_max); the last link j
    # >= i + 2 whose box meets link i's (-1: none) (nscene, nlink_max); the union of each
    # block of BLOCK links' boxes (nscene, ceil(nlink_max / BLOCK)); the joints of the state
    # being checked (nscene, nlink_max + 1)
    self_collided_at: wp.array(dtype=wp.int32)
    self_all: int  # 1: keep testing after the first self-contact (benchmarks: a clear run's cost)
    box: wp.array2d(dtype=wp.vec4d)
    pair_last: wp.array2d(dtype=wp.int32)
    block_box: wp.array2d(dtype=wp.vec4d)
    joint: wp.array2d(dtype=wp.vec2d)


@wp.func
def _point_segment_distance2(c: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    zero = wp.float64(0.0)
    d = b - a
    dd = wp.dot(d, d)
    t = zero
    if dd > zero:
        t = wp.clamp(wp.dot(c - a, d) / dd, zero, wp.float64(1.0))
    e = c - (a + t * d)
    return wp.dot(e, e)


@wp.func
def segment_distance(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    """Euclidean distance between the closed segments pq and ab, 0 where they share a point
    (manip.geometry.segment_distance)."""
    if segment_hits_segment(p, q, a, b):
        return wp.float64(0.0)
    d = wp.min(
        wp.min(_point_segment_distance2(p, a, b), _point_segment_distance2(q, a, b)),
        wp.min(_point_segment_distance2(a, p, q), _point_segment_distance2(b, p, q)),
    )
    return wp.sqrt(d)


@wp.func
def turn_folds(turn_from: wp.float64, turn_to: wp.float64):
    """The turn between neighbouring links, moving straight from turn_from to turn_to [rad],
    comes within SELF_CONTACT_TOL of an odd multiple of pi (manip.geometry.turn_folds)."""
    lo = wp.min(turn_from, turn_to) - SELF_CONTACT_TOL
    hi = wp.max(turn_from, turn_to) + SELF_CONTACT_TOL
    two_pi = wp.float64(2.0) * PI
    return PI + two_pi * wp.ceil((lo - PI) / two_pi) <= hi


@wp.func
def _links_touch(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d, e: wp.float64):
    """Whether links pq and ab come within e of each other (exact segment distance; boxes grown
    by e that miss each other are ruled out first)."""
    if (
        wp.min(p[0], q[0]) > wp.max(a[0], b[0]) + e
        or wp.min(a[0], b[0]) > wp.max(p[0], q[0]) + e
        or wp.min(p[1], q[1]) > wp.max(a[1], b[1]) + e
        or wp.min(a[1], b[1]) > wp.max(p[1], q[1]) + e
    ):
        return False
    return segment_distance(p, q, a, b) <= e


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
            if _links_touch(p, q, a, b, SELF_CONTACT_TOL * (li + link_length[sceneid, j])):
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
def _box_union(a: wp.vec4d, b: wp.vec4d):
    """The bounding box of two boxes (lo x, lo y, hi x, hi y)."""
    return wp.vec4d(wp.min(a[0], b[0]), wp.min(a[1], b[1]), wp.max(a[2], b[2]), wp.max(a[3], b[3]))


@wp.func
def _boxes_miss(a: wp.vec4d, b: wp.vec4d):
    """Whether two boxes (lo x, lo y, hi x, hi y) share no point."""
    return a[0] > b[2] or b[0] > a[2] or a[1] > b[3] or b[1] > a[3]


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
            ubox = _box_union(ubox, box[sceneid, k])
        block_box[sceneid, blockid] = ubox
    for i in range(n):
        pair_last[sceneid, i] = -1
    for blockid in range(nblock):
        ub = block_box[sceneid, blockid]
        for otherid in range(blockid, nblock):
            if _boxes_miss(ub, block_box[sceneid, otherid]):
                continue
            for i in range(blockid * BLOCK, wp.min(blockid * BLOCK + BLOCK, n)):
                bi = box[sceneid, i]
                last = pair_last[sceneid, i]
                for j in range(wp.max(i + 2, otherid * BLOCK), wp.min(otherid * BLOCK + BLOCK, n)):
                    if not _boxes_miss(bi, box[sceneid, j]):
                        last = j
                pair_last[sceneid, i] = last
                if last >= nself:
                    nself = last + 1
    return nself


@wp.func
def _link_hits_obstacle(sceneid: int, chk: Check, p: wp.vec2d, q: wp.vec2d, mask: int):
    """Whether link pq meets a true ellipse among the obstacles of `mask` (`_near_obstacles`)."""
    obstacle_center = chk.obstacle_center
    obstacle_frame = chk.frame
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
def _state_touches(
    sceneid: int,
    chk: Check,
    angle_steps: wp.array3d(dtype=wp.float64),
    t: int,
    sub: int,
    nstate: int,
    nmove: int,
):
    """State `sub` (1 .. nstate) of increment t for links 0 .. nmove - 1: each link's direction
    turned on by one state (the end state's from its own angle) into chk.direction, its joints
    into chk.joint, and each link tested against what its motion may reach (the envelope,
    obstacles, walls). Returns 1 where one touches."""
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
            if _link_hits_obstacle(sceneid, chk, p, q, mask) != 0:
                bad = int(1)
        if (edge & NEAR_WALL) != 0:
            for w in range(chk.nwall[sceneid]):
                if segment_hits_segment(p, q, chk.wall_start[sceneid, w], chk.wall_end[sceneid, w]):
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
            bad = _state_touches(sceneid, chk, angle_steps, t, sub, nstate, nmove)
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


@wp.kernel
def _obstacle_frames(
    obstacle_angle: wp.array2d(dtype=wp.float64),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_frame_out: wp.array2d(dtype=wp.vec4d),
):
    sceneid, obstacleid = wp.tid()
    a = obstacle_angle[sceneid, obstacleid]
    r = obstacle_radii[sceneid, obstacleid]
    c = wp.cos(a)
    s = wp.sin(a)
    # Half-widths of the rotated ellipse's bounding box, grown by a relative 1e-9 against rounding.
    grow = wp.float64(1.000000001)
    wx = wp.sqrt(r[0] * r[0] * c * c + r[1] * r[1] * s * s) * grow
    wy = wp.sqrt(r[0] * r[0] * s * s + r[1] * r[1] * c * c) * grow
    obstacle_frame_out[sceneid, obstacleid] = wp.vec4d(c, s, wx, wy)


def obstacle_frames(batch) -> wp.array:
    """(cos, sin, bounding half-width x, y) of every obstacle (nscene, nobstacle_max): once per
    batch (the verifier's; the rasterizer and the controller take kernels/field.py
    `obstacle_rotations`, (cos, sin) alone)."""
    out = wp.zeros(batch.obstacle_angle.shape, dtype=wp.vec4d, device=batch.device)
    wp.launch(
        _obstacle_frames,
        dim=out.shape,
        inputs=[batch.obstacle_angle, batch.obstacle_radii],
        outputs=[out],
        device=batch.device,
    )
    return out


def check_state(batch, nsub: int, frame=None, turn_unit=None) -> Check:
    """The check's inputs and scratch for a batch (`Check`), made once by a caller that checks
    launch after launch. frame: `obstacle_frames(batch)` (None: computed here). turn_unit (nscene,)
    [rad] or None: where given, an increment whose largest turn is u units is checked at
    nsub * ceil(u) states (stride mode's longer steps as densely as the others)."""
    d = batch.device
    shape = (batch.nscene, batch.nlink_max)
    chk = Check()
    chk.base, chk.link_length, chk.nlink = batch.base, batch.link_length, batch.nlink
    chk.envelope_size = batch.envelope_size
    chk.obstacle_center, chk.obstacle_radii = batch.obstacle_center, batch.obstacle_radii
    chk.frame = obstacle_frames(batch) if frame is None else frame
    chk.nobstacle, chk.wall_start, chk.wall_end, chk.nwall = (
        batch.nobstacle,
        batch.wall_start,
        batch.wall_end,
        batch.nwall,
    )
    chk.nsub = int(nsub)
    chk.turn_unit = wp.zeros(batch.nscene, dtype=wp.float64, device=d) if turn_unit is None else turn_unit
    chk.direction = wp.zeros(shape, dtype=wp.vec2d, device=d)
    chk.turn = wp.zeros(shape, dtype=wp.vec2d, device=d)
    chk.near_obstacle = wp.zeros(shape, dtype=wp.int32, device=d)
    chk.near_edge = wp.zeros(shape, dtype=wp.int32, device=d)
    chk.self_collided_at = wp.full(batch.nscene, -1, dtype=wp.int32, device=d)
    chk.self_all = 0
    chk.box = wp.zeros(shape, dtype=wp.vec4d, device=d)
    chk.pair_last = wp.zeros(shape, dtype=wp.int32, device=d)
    nblock = max(1, -(-batch.nlink_max // BLOCK))
    chk.block_box = wp.zeros((batch.nscene, nblock), dtype=wp.vec4d, device=d)
    chk.joint = wp.zeros((batch.nscene, batch.nlink_max + 1), dtype=wp.vec2d, device=d)
    return chk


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


# A moving base (a rail, docs/rail.md): the same exact tests on a path whose base moves too.


@wp.func
def _rail_off(c: wp.vec2d, rail_a: wp.vec2d, rail_b: wp.vec2d, tol: wp.float64, has_rail: int):
    """A point on or outside the envelope is allowed only on the rail (within tol of it)."""
    if has_rail == 0:
        return True
    return wp.sqrt(_point_segment_distance2(c, rail_a, rail_b)) > tol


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
    for k in range(n):
        p = joint[tid, k]
        q = joint[tid, k + 1]
        if _link_leaves(p, q, size, rail_a, rail_b, rail_tol, has_rail):
            bad = 1
        for o in range(obstacle_center.shape[0]):
            if segment_hits_ellipse(p, q, obstacle_center[o], obstacle_radii[o], obstacle_rotation[o]):
                bad = 1
        for w in range(wall_start.shape[0]):
            if segment_hits_segment(p, q, wall_start[w], wall_end[w]):
                bad = 1
    touched_out[tid] = bad
    touch = int(0)
    # neighbours folded onto each other: along the increment's straight motion (its end state's
    # thread), or at the start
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
            if _links_touch(p, q, c, dd, SELF_CONTACT_TOL * (link_length[i] + link_length[j])):
                touch = 1
                break
    self_out[tid] = touch


def verify_moving(scene, bases, angles, nsub: int, device=None, per_launch: int = 8192, rail_tol=None):
    """The exact check of one scene's path whose base moves (a rail): states (T + 1, nlink)
    [rad] with the base at each (T + 1, 2), every increment checked at its end state and nsub -
    1 states between (angles and base straight from the last state), the start too. The tests
    are this module's: every link against every true ellipse and wall segment, no point of the
    arm on or outside the envelope but on the rail (scene.rail, within rail_tol [units] of it:
    the caller's, manip/rail.py `rail_tolerance`; required where the scene has a rail), and
    self-contact (non-neighbours by exact segment distance, neighbours folding anywhere along
    the straight motion). The states are checked `per_launch` at a time. Returns (collided_at,
    self_collided_at): the first state index (0: the start, t: increment t) whose check
    touched, -1 where none did."""
    if scene.rail is not None and rail_tol is None:
        raise ValueError("verify_moving: a scene with a rail needs rail_tol")
    d = wp.get_device(device)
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
