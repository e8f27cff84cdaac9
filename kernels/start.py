"""Start configurations (manip/control/start.py) in one thread a scene: the route zigzag and the folds.

`lay_route`, the route zigzag (manip/control/start.py `lay_zigzag` along a grid route):
Link by link from the base: of the sampled headings, the one whose far joint stays farthest
from the goal (grid route distance) while coming at least `advance` nearer, its turn from the
link before less than `room`, keeping more than `gap` from the envelope, from every ellipse
grown by `gap`, from every wall and from every earlier link but its neighbour; ties to the
first heading. The gaps are tried roomiest first until one lays every link.

`first_fold`, the fold search of `manip.control.start.default_start`: of candidate configurations in
order, the first that keeps a gap from everything (and, where asked, whose links keep it from
each other and whose turns keep room from folded), else the first that touches nothing.

Every test here is `manip.scene.geometry`'s, operation for operation (the segment tests are
kernels/hits.py's, the rasterizer's, compiled here), in float64 with no fused multiply-adds
(`fuse_fp` off), on the host's own cos/sin tables: the angles laid are those of
`manip.control.start.lay_zigzag` bit for bit (tests/test_start.py compares them). Nothing here knows
files, viewers or the controller.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import math

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.grid import batch_geometry
from manip.kernels.hits import segment_hits_ellipse, segment_hits_segment

wp.set_module_options({**MODULE_OPTIONS, "fuse_fp": False})

_TWO_PI = wp.constant(wp.float64(6.283185307179586))
_PI = wp.constant(wp.float64(3.141592653589793))
_FAR_NONE = wp.constant(wp.float64(1.0e308))


@wp.func
def _wrap_turn(phi: wp.float64):
    """`manip.scene.geometry.wrap_turn`."""
    return phi - _TWO_PI * wp.floor((phi + _PI) / _TWO_PI)


@wp.func
def _steps_at(point: wp.vec2d, steps: wp.array3d(dtype=wp.int32), sid: int, shape: wp.vec2i, h: wp.float64):
    """Route steps at the grid node nearest `point`, clamped to the interior nodes (-1: none)."""
    i = int(wp.floor(point[0] / h + wp.float64(0.5)))
    j = int(wp.floor(point[1] / h + wp.float64(0.5)))
    return steps[sid, wp.clamp(i, 1, shape[0] - 2), wp.clamp(j, 1, shape[1] - 2)]


@wp.func
def _point_segment(pt: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    """`manip.scene.geometry.point_segment_distance`."""
    d0 = b[0] - a[0]
    d1 = b[1] - a[1]
    dd = d0 * d0 + d1 * d1
    t = wp.float64(0.0)
    if dd > wp.float64(0.0):
        t = ((pt[0] - a[0]) * d0 + (pt[1] - a[1]) * d1) / dd
    t = wp.clamp(t, wp.float64(0.0), wp.float64(1.0))
    x = pt[0] - (a[0] + t * d0)
    y = pt[1] - (a[1] + t * d1)
    return wp.sqrt(x * x + y * y)


@wp.func
def _ends_distance(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    return wp.min(
        wp.min(_point_segment(p, a, b), _point_segment(q, a, b)),
        wp.min(_point_segment(a, p, q), _point_segment(b, p, q)),
    )


@wp.func
def _clear(
    joints: wp.array2d(dtype=wp.vec2d),
    sid: int,
    n: int,
    size: wp.vec2d,
    gap: wp.float64,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),
    nobstacle: int,
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: int,
):
    """`manip.scene.geometry.chains_clear` of one chain (joints[sid, 0..n])."""
    for k in range(n + 1):
        x = joints[sid, k]
        if not (x[0] > gap and x[0] < size[0] - gap and x[1] > gap and x[1] < size[1] - gap):
            return False
    for k in range(n):
        p = joints[sid, k]
        q = joints[sid, k + 1]
        for o in range(nobstacle):
            r = obstacle_radii[sid, o]
            rot = obstacle_rotation[sid, o]
            if segment_hits_ellipse(p, q, obstacle_center[sid, o], wp.vec2d(r[0] + gap, r[1] + gap), rot):
                return False
        for m in range(nwall):
            a = wall_start[sid, m]
            b = wall_end[sid, m]
            if segment_hits_segment(p, q, a, b):
                return False
            if gap > wp.float64(0.0) and _ends_distance(p, q, a, b) < gap:
                return False
    return True


@wp.kernel
def first_fold(
    base: wp.array(dtype=wp.vec2d),  # (nscene,)
    link_length: wp.array2d(dtype=wp.float64),  # (nscene, nlink_max)
    nlink: wp.array(dtype=wp.int32),
    ncandidate: wp.array(dtype=wp.int32),
    size: wp.array(dtype=wp.vec2d),
    gap: wp.array(dtype=wp.float64),  # the roomy candidates' gap
    fold_room: wp.float64,  # the least room a turn keeps from folded, where links keep apart
    cos_angle: wp.array3d(dtype=wp.float64),  # (nscene, ncandidate, nlink_max): the host's cos
    sin_angle: wp.array3d(dtype=wp.float64),
    apart: wp.array2d(dtype=wp.int32),  # (nscene, ncandidate): links must keep apart too
    turn_room: wp.array2d(dtype=wp.float64),  # (nscene, ncandidate): pi - the largest |turn|
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),
    nobstacle: wp.array(dtype=wp.int32),
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    # Scratch (nscene, nlink_max + 1):
    joints: wp.array2d(dtype=wp.vec2d),
    # Out:
    roomy_out: wp.array(dtype=wp.int32),  # the first roomy candidate, -1 where none
    clear_out: wp.array(dtype=wp.int32),  # the first clear candidate, -1 where none
):
    sid = wp.tid()
    n = nlink[sid]
    zero = wp.float64(0.0)
    roomy_out[sid] = -1
    clear_out[sid] = -1
    for c in range(ncandidate[sid]):
        # `manip.scene.geometry.chain_joints`: the steps summed from the base's origin, then the base
        sx = zero
        sy = zero
        joints[sid, 0] = base[sid]
        for k in range(n):
            sx = sx + cos_angle[sid, c, k] * link_length[sid, k]
            sy = sy + sin_angle[sid, c, k] * link_length[sid, k]
            joints[sid, k + 1] = wp.vec2d(sx + base[sid][0], sy + base[sid][1])
        no = nobstacle[sid]
        nw = nwall[sid]
        args_size = size[sid]
        clear = _clear(
            joints, sid, n, args_size, zero, obstacle_center, obstacle_radii, obstacle_rotation, no,
            wall_start, wall_end, nw,
        )  # fmt: skip
        if not clear:
            continue
        m = gap[sid]
        roomy = _clear(
            joints, sid, n, args_size, m, obstacle_center, obstacle_radii, obstacle_rotation, no,
            wall_start, wall_end, nw,
        )  # fmt: skip
        if apart[sid, c] != 0:
            least = wp.float64(1.0e308)  # `manip.scene.geometry.chain_gaps`: non-neighbours' least distance
            for i in range(n):
                for j in range(i + 2, n):
                    p = joints[sid, i]
                    q = joints[sid, i + 1]
                    a = joints[sid, j]
                    b = joints[sid, j + 1]
                    d = zero
                    if not segment_hits_segment(p, q, a, b):
                        d = _ends_distance(p, q, a, b)
                    least = wp.min(least, d)
            folds_ok = turn_room[sid, c] > fold_room
            clear = least > zero and folds_ok
            roomy = roomy and least > m and folds_ok
        if roomy:
            roomy_out[sid] = c
            if clear_out[sid] < 0:
                clear_out[sid] = c
            return
        if clear and clear_out[sid] < 0:
            clear_out[sid] = c


@wp.func
def _route_link_clear(
    p: wp.vec2d,
    q: wp.vec2d,
    gap: wp.float64,
    size: wp.vec2d,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),
    nobstacle: wp.array(dtype=wp.int32),
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    joints: wp.array2d(dtype=wp.vec2d),
    sid: int,
    k: int,
):
    """Whether link k laid as pq keeps more than `gap` from the envelope, from every ellipse
    grown by `gap`, from every wall and from every earlier link but its neighbour (joints
    0 .. k); each test only while the ones before pass."""
    zero = wp.float64(0.0)
    w = size[0]
    ht = size[1]
    clear = (
        p[0] > gap
        and p[0] < w - gap
        and p[1] > gap
        and p[1] < ht - gap
        and q[0] > gap
        and q[0] < w - gap
        and q[1] > gap
        and q[1] < ht - gap
    )
    o = int(0)
    while clear and o < nobstacle[sid]:
        r = obstacle_radii[sid, o]
        rot = obstacle_rotation[sid, o]
        grown = wp.vec2d(r[0] + gap, r[1] + gap)
        if segment_hits_ellipse(p, q, obstacle_center[sid, o], grown, rot):
            clear = False
        o += 1
    m = int(0)
    while clear and m < nwall[sid]:
        a0 = wall_start[sid, m]
        b0 = wall_end[sid, m]
        if segment_hits_segment(p, q, a0, b0):
            clear = False
        elif gap > zero and _ends_distance(p, q, a0, b0) < gap:
            clear = False
        m += 1
    e = int(0)
    while clear and e + 1 < k:  # every earlier link but the neighbour
        a1 = joints[sid, e]
        b1 = joints[sid, e + 1]
        dist = zero
        if not segment_hits_segment(p, q, a1, b1):
            dist = _ends_distance(p, q, a1, b1)
        if not (dist > gap):
            clear = False
        e += 1
    return clear


@wp.kernel
def lay_route(
    base: wp.array(dtype=wp.vec2d),  # (nscene,)
    link_length: wp.array2d(dtype=wp.float64),  # (nscene, nlink_max)
    advance: wp.array2d(dtype=wp.float64),  # (nscene, nlink_max): each link's least progress
    nlink: wp.array(dtype=wp.int32),
    steps: wp.array3d(dtype=wp.int32),  # (nscene, nx_max, ny_max): route steps to the goal, -1 none
    grid_shape: wp.array(dtype=wp.vec2i),
    h: wp.array(dtype=wp.float64),
    size: wp.array(dtype=wp.vec2d),
    gaps: wp.array2d(dtype=wp.float64),  # (nscene, ngap), roomiest first
    heading: wp.array(dtype=wp.vec2d),  # (nangle,): the host's (cos, sin) of each sampled angle
    theta: wp.array(dtype=wp.float64),  # (nangle,)
    room: wp.float64,
    obstacle_center: wp.array2d(dtype=wp.vec2d),  # (nscene, nobstacle_max)
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # the host's (cos, sin) of each angle
    nobstacle: wp.array(dtype=wp.int32),
    wall_start: wp.array2d(dtype=wp.vec2d),  # (nscene, nwall_max)
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    # Scratch (nscene, nlink_max + 1):
    joints: wp.array2d(dtype=wp.vec2d),
    # Out:
    angle_out: wp.array2d(dtype=wp.int32),  # (nscene, nlink_max): heading index of each link
    laid_out: wp.array(dtype=wp.int32),  # 1 where every link was laid
):
    sid = wp.tid()
    n = nlink[sid]
    hh = h[sid]
    shape = grid_shape[sid]
    nangle = heading.shape[0]
    laid_out[sid] = 0
    for g in range(gaps.shape[1]):
        gap = gaps[sid, g]
        joints[sid, 0] = base[sid]
        k = int(0)
        while k < n:
            length = link_length[sid, k]
            p = joints[sid, k]
            least = -_FAR_NONE  # no route at p: every route node is further along (the host's -inf)
            sp = _steps_at(p, steps, sid, shape, hh)
            if sp >= 0:
                least = -(wp.float64(sp) * hh) + advance[sid, k]
            # candidates in order of (how far along, index); `last_*` is the one tried before
            last_far = -_FAR_NONE
            last_a = int(-1)
            best = int(-1)
            while best < 0:
                pick = int(-1)
                pick_far = _FAR_NONE
                for a in range(nangle):
                    q = p + heading[a] * length
                    sq = _steps_at(q, steps, sid, shape, hh)
                    if sq < 0:
                        continue
                    far = -(wp.float64(sq) * hh)  # how far along: minus the route distance
                    if not (far >= least):
                        continue
                    if k > 0:
                        if not (wp.abs(_wrap_turn(theta[a] - theta[angle_out[sid, k - 1]])) < room):
                            continue
                    after = far > last_far or (far == last_far and a > last_a)
                    if after and (far < pick_far or (far == pick_far and a < pick)):
                        pick = a
                        pick_far = far
                if pick < 0:
                    break
                last_far = pick_far
                last_a = pick
                q = p + heading[pick] * length
                if _route_link_clear(
                    p, q, gap, size[sid], obstacle_center, obstacle_radii, obstacle_rotation, nobstacle,
                    wall_start, wall_end, nwall, joints, sid, k,
                ):  # fmt: skip
                    best = pick
            if best < 0:
                break
            angle_out[sid, k] = best
            joints[sid, k + 1] = p + heading[best] * length
            k += 1
        if k == n:
            laid_out[sid] = 1
            return


def _arr(x, dtype):
    kind = np.int32 if dtype in (wp.int32, wp.vec2i) else np.float64
    return wp.array(np.asarray(x, kind), dtype=dtype, device="cpu")


def search_folds_batch(batch, angles, apart, turn_room, gaps, fold_room: float) -> list[tuple[int, int]]:
    """`first_fold` for a CPU SceneBatch in one launch: scene s's candidates angles[s] (absolute
    angles (ncandidate, nlink)), whether each must keep its links apart (apart[s]), pi less each
    one's largest |turn| (turn_room[s]), its roomy gap gaps[s]. Returns (first roomy, first
    clear) candidate of each scene, -1 where none."""
    n, nlink = batch.nscene, batch.nlink_max
    nc = max(len(a) for a in angles)
    # padding beyond a scene's own candidates and links is never read (their counts bound the loops)
    cos = np.zeros((n, nc, nlink))
    sin = np.zeros((n, nc, nlink))
    keep = np.zeros((n, nc), np.int32)
    room = np.zeros((n, nc))
    for k, a in enumerate(angles):
        a = np.asarray(a, float)
        cos[k, : len(a), : a.shape[1]], sin[k, : len(a), : a.shape[1]] = np.cos(a), np.sin(a)
        keep[k, : len(a)], room[k, : len(a)] = apart[k], turn_room[k]
    roomy = wp.zeros(n, dtype=wp.int32, device="cpu")
    clear = wp.zeros(n, dtype=wp.int32, device="cpu")
    wp.launch(
        first_fold,
        dim=n,
        inputs=[
            batch.base, batch.link_length, batch.nlink, _arr([len(a) for a in angles], wp.int32),
            batch.envelope_size, _arr(gaps, wp.float64), float(fold_room), _arr(cos, wp.float64),
            _arr(sin, wp.float64), _arr(keep, wp.int32), _arr(room, wp.float64), *batch_geometry(batch),
            wp.zeros((n, nlink + 1), dtype=wp.vec2d, device="cpu"),
        ],
        outputs=[roomy, clear],
        device="cpu",
    )  # fmt: skip
    return list(zip(roomy.numpy().tolist(), clear.numpy().tolist(), strict=True))


_TABLES: dict = {}


def _heading_table(nangle: int):
    """(cos, sin) and the angle of each of `nangle` equal steps of the circle, as the host
    computes them (made once)."""
    if nangle not in _TABLES:
        theta = np.arange(nangle) * (2.0 * math.pi / nangle)
        heading = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        _TABLES[nangle] = (_arr(heading, wp.vec2d), _arr(theta, wp.float64))
    return _TABLES[nangle]


def lay_route_zigzag_batch(batch, steps, gaps, advance_angle: float, room: float, nangle: int) -> list:
    """`lay_route` for a CPU SceneBatch in one launch: each scene's heading indices (nlink,) into
    `nangle` equal steps of the circle, or None where no gap lays every link. steps[s]: scene
    s's grid steps to the goal (nx, ny), -1 where none; gaps[s] [units], roomiest first; each
    link comes at least sin(`advance_angle`) of its length nearer; turns stay under `room` [rad]."""
    n = batch.nscene
    shapes = np.array([np.shape(x) for x in steps], np.int32)
    grid = np.full((n, *shapes.max(axis=0)), -1, np.int32)
    for k, x in enumerate(steps):
        grid[k, : x.shape[0], : x.shape[1]] = x
    advance = batch.link_length.numpy() * math.sin(advance_angle)
    heading, theta = _heading_table(nangle)
    angle = wp.zeros((n, batch.nlink_max), dtype=wp.int32, device="cpu")
    laid = wp.zeros(n, dtype=wp.int32, device="cpu")
    wp.launch(
        lay_route,
        dim=n,
        inputs=[
            batch.base, batch.link_length, _arr(advance, wp.float64), batch.nlink,
            wp.array(grid, dtype=wp.int32, device="cpu"), _arr(shapes, wp.vec2i), batch.grid_spacing,
            batch.envelope_size, _arr(np.asarray(gaps, float).reshape(n, -1), wp.float64), heading, theta,
            float(room), *batch_geometry(batch),
            wp.zeros((n, batch.nlink_max + 1), dtype=wp.vec2d, device="cpu"),
        ],
        outputs=[angle, laid],
        device="cpu",
    )  # fmt: skip
    out, ok = angle.numpy(), laid.numpy()
    return [out[k, : sc.nlink].copy() if ok[k] else None for k, sc in enumerate(batch.scenes)]
