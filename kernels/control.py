"""Path following and soft contact, batched over scenes (paper §1.4, §2; SPEC §3-4, §8).

One Warp thread advances one scene by `nstep` increments; a host loop (manip/control.py)
launches chunks of increments and turns the history into frames. Per increment:

- settling (eq 6): n_c control points along each link; tau = sum_i sin(beta_i) i / n_c with
  beta_i the angle from the link to the field's descent direction; link k turns by d_theta in
  the sense of tau, proximal link first; distal links are carried (translated: their absolute
  angles stay) and then settle in turn.
- geometry 1, the paper as read: after link k moves, the link is tested against the margin
  around every obstacle, wall and the envelope edge; on a hit ELLIPSE turns it the other way
  (toward the side of the chord with less ellipse, eq 12 and §2.2), then BACK checks links
  n; n-1, n; ...; k+1..n and turns any that meet a margin by eq 14 as SPEC §4 reads it,
  bounded by a counter (§4.1.2). Dynamic margin (eq 13): m_k = clamp(d_theta l_t, m_min,
  m_max), and where d_theta l_t exceeds m_max link k turns by m_max / l_t instead ("slows
  down as the device extends").
- geometry 2, "slide" (our soft contact): settling proposes a turn for every link; each link whose
  true clearance to something is under the activation distance contributes a linear
  constraint "this clearance may shrink at most to m_min"; the proposal is projected onto
  those half-spaces (cyclic projections, clipped to a per-link cap), so a link meeting an
  obstacle slides along it and proximal links move too (the paper's moving pivot, §4.2).
- geometry 0: settling alone (paper Fig. 9d), no geometric layer, no net.

Safety net (geometry 1 and 2), conservative advancement: a whole increment moves every point
of link j by at most D_j = sum_{i<j} l_i |dtheta_i| + l_j |dtheta_j| along the straight
joint-space path. From t (start 0) the increment may advance to t + a with a D_j <=
net_room c_j(t) for every link (net_room 1/2 by default, at most 1), c_j(t) link j's exact
clearance at t less a floor of m_min / 2 (so the gap never shrinks to rounding: a Zeno
approach would); clearances are recomputed there, up to
`nadvance` times; the increment stops where t got to (1 when the way is clear). So no motion
between two states can reach a true obstacle (a proof, checked again by kernels/verify.py).

Clearances are exact Euclidean distances: segment to ellipse through the support point and
Eberly's robust point-ellipse distance, segment to segment, joints to the envelope edges.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools
from types import SimpleNamespace

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels import field as field_kernels
from manip.kernels.claim import take
from manip.kernels.verify import Check, check_scene

wp.set_module_options(MODULE_OPTIONS)

RUNNING, REACHED, STALLED, BUDGET, UNREACHABLE, NO_DIRECTION, FROZEN = 0, 1, 2, 3, 4, 5, 6
"""Scene status codes (manip/control.py names them)."""

NCONTACT_MAX = 256
"""Soft contacts kept per scene per increment in slide mode: the first found are kept (the
nearest are not preferred) and any past 256 are skipped without being counted; the safety net
and the exact verifier still see every link, so a skipped contact cannot hide a collision."""
NPATH = 2048
"""Tip-path points kept per scene for the follow proposal (a ring; a point every half cell)."""

_BIG = 1.0e300

FOLD_LIMIT = 0.05
"""Self-contact: the least angle [rad] two neighbouring links keep from folded onto each other
(a turn between them of pi less this at most)."""

_PI = wp.constant(wp.float64(3.141592653589793))
_TWO_PI = wp.constant(wp.float64(2.0 * 3.141592653589793))
_FOLD_TURN = wp.constant(wp.float64(3.141592653589793 - FOLD_LIMIT))
"""the largest turn between neighbours under self-contact, pi - FOLD_LIMIT [rad]"""


@wp.func
def _rot(p: wp.vec2d, c: wp.float64, s: wp.float64):
    """Rotate by -angle (c, s = cos, sin of angle): world to ellipse axes."""
    return wp.vec2d(c * p[0] + s * p[1], -s * p[0] + c * p[1])


@wp.func
def _unrot(p: wp.vec2d, c: wp.float64, s: wp.float64):
    return wp.vec2d(c * p[0] - s * p[1], s * p[0] + c * p[1])


@wp.func
def _hits_unit_disk(a: wp.vec2d, b: wp.vec2d):
    d = b - a
    dd = wp.dot(d, d)
    t = wp.float64(0.0)
    if dd > wp.float64(0.0):
        t = wp.clamp(-wp.dot(a, d) / dd, wp.float64(0.0), wp.float64(1.0))
    c = a + t * d
    return wp.dot(c, c) <= wp.float64(1.0)


@wp.func
def _hits_box(a: wp.vec2d, b: wp.vec2d, hx: wp.float64, hy: wp.float64):
    """Does segment ab meet the box [-hx, hx] x [-hy, hy]? (slabs)"""
    # Both ends beyond one side: no (what the slabs find, without their divisions).
    if (a[0] > hx and b[0] > hx) or (a[0] < -hx and b[0] < -hx):
        return False
    if (a[1] > hy and b[1] > hy) or (a[1] < -hy and b[1] < -hy):
        return False
    zero = wp.float64(0.0)
    t0 = zero
    t1 = wp.float64(1.0)
    d = b - a
    for axis in range(2):
        lo = -hx
        hi = hx
        if axis == 1:
            lo = -hy
            hi = hy
        if d[axis] == zero:
            if a[axis] < lo or a[axis] > hi:
                return False
        else:
            u0 = (lo - a[axis]) / d[axis]
            u1 = (hi - a[axis]) / d[axis]
            if u0 > u1:
                tmp = u0
                u0 = u1
                u1 = tmp
            t0 = wp.max(t0, u0)
            t1 = wp.min(t1, u1)
            if t0 > t1:
                return False
    return True


@wp.func
def _ellipse_root(r0: wp.float64, z0: wp.float64, z1: wp.float64, g: wp.float64):
    """Root of Eberly's F(s) = (r0 z0 / (s + r0))^2 + (z1 / (s + 1))^2 - 1 for the point-ellipse
    distance (z = y / e, r0 = (e0 / e1)^2), a point outside. F is convex and decreasing, so
    Newton's method from s0 = z1 - 1 (where F >= 0) rises monotonically to the root; a step
    past the bracket's right end s1 falls back to bisection."""
    one = wp.float64(1.0)
    n0 = r0 * z0
    s0 = z1 - one
    s1 = wp.sqrt(n0 * n0 + z1 * z1) - one
    s = s0
    for _ in range(60):
        a0 = n0 / (s + r0)
        a1 = z1 / (s + one)
        f = a0 * a0 + a1 * a1 - one
        if f <= wp.float64(0.0):
            break
        df = wp.float64(-2.0) * (a0 * a0 / (s + r0) + a1 * a1 / (s + one))
        step = -f / df
        nxt = s + step
        if not (nxt < s1):
            nxt = wp.float64(0.5) * (s + s1)
        if nxt - s <= wp.float64(1e-15) * (wp.abs(s) + one):
            s = nxt
            break
        s = nxt
    return s


@wp.func
def _nearest_on_axis_ellipse(y: wp.vec2d, e0: wp.float64, e1: wp.float64):
    """Nearest point of the axis-aligned ellipse (semi-axes e0 >= e1) to y, first quadrant."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    y0 = y[0]
    y1 = y[1]
    x0 = zero
    x1 = zero
    if y1 > zero:
        if y0 > zero:
            z0 = y0 / e0
            z1 = y1 / e1
            g = z0 * z0 + z1 * z1 - one
            if g != zero:
                r0 = (e0 / e1) * (e0 / e1)
                sbar = _ellipse_root(r0, z0, z1, g)
                x0 = r0 * y0 / (sbar + r0)
                x1 = y1 / (sbar + one)
            else:
                x0 = y0
                x1 = y1
        else:
            x0 = zero
            x1 = e1
    else:
        numer0 = e0 * y0
        denom0 = e0 * e0 - e1 * e1
        if numer0 < denom0:
            xde0 = numer0 / denom0
            x0 = e0 * xde0
            x1 = e1 * wp.sqrt(wp.max(one - xde0 * xde0, zero))
        else:
            x0 = e0
            x1 = zero
    return wp.vec2d(x0, x1)


@wp.func
def _nearest_on_ellipse(y: wp.vec2d, radii: wp.vec2d):
    """Nearest point of the centred axis-aligned ellipse to y (any quadrant, any axis order)."""
    ay = wp.vec2d(wp.abs(y[0]), wp.abs(y[1]))
    x = wp.vec2d(wp.float64(0.0), wp.float64(0.0))
    if radii[0] >= radii[1]:
        x = _nearest_on_axis_ellipse(ay, radii[0], radii[1])
    else:
        xs = _nearest_on_axis_ellipse(wp.vec2d(ay[1], ay[0]), radii[1], radii[0])
        x = wp.vec2d(xs[1], xs[0])
    if y[0] < wp.float64(0.0):
        x = wp.vec2d(-x[0], x[1])
    if y[1] < wp.float64(0.0):
        x = wp.vec2d(x[0], -x[1])
    return x


@wp.func
def segment_ellipse_clearance_cs(
    p: wp.vec2d, q: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, c: wp.float64, s: wp.float64
):
    """`segment_ellipse_clearance` with the ellipse's rotation given as its cosine and sine."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    a = _rot(p - center, c, s)
    b = _rot(q - center, c, s)
    ua = wp.vec2d(a[0] / radii[0], a[1] / radii[1])
    ub = wp.vec2d(b[0] / radii[0], b[1] / radii[1])
    d = b - a
    dd = wp.dot(d, d)
    if _hits_unit_disk(ua, ub):
        # Chord midpoint on the segment, and the side of the line away from the centre.
        du = ub - ua
        duu = wp.dot(du, du)
        tm = wp.float64(0.0)
        if duu > zero:
            tm = wp.clamp(-wp.dot(ua, du) / duu, zero, one)
        perp = wp.vec2d(-d[1], d[0])
        side = wp.dot(a + tm * d, perp)
        nrm = perp
        if side < zero:
            nrm = -perp
        ln = wp.length(nrm)
        if ln > zero:
            nrm = nrm / ln
        else:
            nrm = wp.vec2d(one, zero)
        w = _unrot(nrm, c, s)
        return wp.vec4d(zero, tm, w[0], w[1])
    best = wp.float64(_BIG)
    bt = wp.float64(0.0)
    bn = wp.vec2d(one, zero)
    # Interior minimum: the support point whose tangent is parallel to the segment. Only
    # where the whole line misses the ellipse; else the nearest point is an endpoint.
    du = ub - ua
    duu = wp.dot(du, du)
    line_cuts = False
    # The distance along the line is convex, least at the interior minimum (or zero along the
    # chord where the line cuts the ellipse): where that lies before the segment's start the
    # start is the nearer endpoint, past its end the end; only the nearer one is computed.
    first = int(0)
    last = int(2)
    if duu > zero:
        cr = ua[0] * du[1] - ua[1] * du[0]
        line_cuts = cr * cr < duu
        if line_cuts:
            tm = -wp.dot(ua, du) / duu  # the chord's middle
            if tm < zero:
                last = 1
            elif tm > one:
                first = 1
    if dd > zero and not line_cuts:
        # tangent (-e0 sin t, e1 cos t) parallel to d: tan t = -e1 dx / (e0 dy)
        th = wp.atan2(-radii[1] * d[0], radii[0] * d[1])
        x1 = wp.vec2d(radii[0] * wp.cos(th), radii[1] * wp.sin(th))
        x2 = -x1
        # The nearer of the two to the line is the support point on the line's side.
        perp = wp.vec2d(-d[1], d[0]) / wp.sqrt(dd)
        s1 = wp.dot(x1 - a, perp)
        s2 = wp.dot(x2 - a, perp)
        x = x1
        if wp.abs(s2) < wp.abs(s1):
            x = x2
        t = wp.dot(x - a, d) / dd
        if t <= zero:
            last = 1
        elif t >= one:
            first = 1
        if t > zero and t < one:
            foot = a + t * d
            gap = foot - x
            dist = wp.length(gap)
            best = dist
            bt = t
            if dist > zero:
                bn = gap / dist
    if best == wp.float64(_BIG):
        for e in range(first, last):
            y = a
            te = zero
            if e == 1:
                y = b
                te = one
            x = _nearest_on_ellipse(y, radii)
            gap = y - x
            dist = wp.length(gap)
            if dist < best:
                best = dist
                bt = te
                if dist > zero:
                    bn = gap / dist
    w = _unrot(bn, c, s)
    return wp.vec4d(best, bt, w[0], w[1])


@wp.func
def segment_ellipse_clearance(p: wp.vec2d, q: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, angle: wp.float64):
    """Exact distance from segment pq to the ellipse, with where it is attained.

    Returns vec4d(distance, t, nx, ny): t in [0, 1] the closest point's place along pq, n the
    unit normal from the ellipse toward it. distance 0 where the segment meets the ellipse
    (then t and n describe the chord's midpoint and the way out toward the thinner side).
    """
    return segment_ellipse_clearance_cs(p, q, center, radii, wp.cos(angle), wp.sin(angle))


@wp.func
def _point_segment(pt: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    """Closest point of segment ab to pt."""
    d = b - a
    dd = wp.dot(d, d)
    t = wp.float64(0.0)
    if dd > wp.float64(0.0):
        t = wp.clamp(wp.dot(pt - a, d) / dd, wp.float64(0.0), wp.float64(1.0))
    return a + t * d


@wp.func
def _orient(a: wp.vec2d, b: wp.vec2d, c: wp.vec2d):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


@wp.func
def segment_segment_clearance(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    """Exact distance from link pq to wall ab: vec4d(distance, t along pq, normal wall->link)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    d1 = _orient(a, b, p)
    d2 = _orient(a, b, q)
    d3 = _orient(p, q, a)
    d4 = _orient(p, q, b)
    if (d1 * d2 < zero) and (d3 * d4 < zero):
        # Crossing: leave toward the side of the wall that the link's start is on.
        w = b - a
        nrm = wp.vec2d(-w[1], w[0])
        if d1 < zero:
            nrm = -nrm
        ln = wp.length(nrm)
        if ln > zero:
            nrm = nrm / ln
        t = d1 / (d1 - d2)
        return wp.vec4d(zero, t, nrm[0], nrm[1])
    best = wp.float64(_BIG)
    bt = wp.float64(0.0)
    bn = wp.vec2d(one, zero)
    pq = q - p
    lpq = wp.dot(pq, pq)
    for e in range(4):
        on_link = wp.vec2d(zero, zero)
        on_wall = wp.vec2d(zero, zero)
        if e == 0:
            on_link = p
            on_wall = _point_segment(p, a, b)
        elif e == 1:
            on_link = q
            on_wall = _point_segment(q, a, b)
        elif e == 2:
            on_wall = a
            on_link = _point_segment(a, p, q)
        else:
            on_wall = b
            on_link = _point_segment(b, p, q)
        gap = on_link - on_wall
        dist = wp.length(gap)
        if dist < best:
            best = dist
            bt = wp.float64(0.0)
            if lpq > zero:
                bt = wp.clamp(wp.dot(on_link - p, pq) / lpq, zero, one)
            if dist > zero:
                bn = gap / dist
    return wp.vec4d(best, bt, bn[0], bn[1])


@wp.func
def envelope_clearance(pt: wp.vec2d, size: wp.vec2d):
    """Signed distance from a joint to the nearest envelope edge (negative outside), and the
    inward normal of that edge: vec3d(distance, nx, ny)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    best = pt[0]
    n = wp.vec2d(one, zero)
    if size[0] - pt[0] < best:
        best = size[0] - pt[0]
        n = wp.vec2d(-one, zero)
    if pt[1] < best:
        best = pt[1]
        n = wp.vec2d(zero, one)
    if size[1] - pt[1] < best:
        best = size[1] - pt[1]
        n = wp.vec2d(zero, -one)
    return wp.vec3d(best, n[0], n[1])


@wp.func
def _ellipse_side(p: wp.vec2d, q: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, angle: wp.float64):
    """The paper's ELLIPSE rule (§2.2, Fig. 5) for a link pq whose line cuts the ellipse:
    from the chord's midpoint h (eq 12) the perpendicular meets the ellipse at m (left of the
    link) and n (right); +1 (turn counter-clockwise, toward m) when |hm| < |hn|, else -1."""
    c = wp.cos(angle)
    s = wp.sin(angle)
    a = _rot(p - center, c, s)
    b = _rot(q - center, c, s)
    a = wp.vec2d(a[0] / radii[0], a[1] / radii[1])
    b = wp.vec2d(b[0] / radii[0], b[1] / radii[1])
    d = b - a
    # Chord of the line with the unit circle: a + t d, |.| = 1.
    dd = wp.dot(d, d)
    tmid = wp.float64(0.0)
    if dd > wp.float64(0.0):
        tmid = -wp.dot(a, d) / dd
    h = a + tmid * d
    # Perpendicular of the link in world space, mapped into the unit-disk frame.
    dw = q - p
    left = _rot(wp.vec2d(-dw[1], dw[0]), c, s)
    left = wp.vec2d(left[0] / radii[0], left[1] / radii[1])
    # h + tau left on the unit circle: tau^2 |left|^2 + 2 tau h.left + |h|^2 - 1 = 0
    aa = wp.dot(left, left)
    bb = wp.dot(h, left)
    cc = wp.dot(h, h) - wp.float64(1.0)
    disc = wp.max(bb * bb - aa * cc, wp.float64(0.0))
    tau_m = (-bb + wp.sqrt(disc)) / aa  # toward the left: |hm| in world units * const
    tau_n = (bb + wp.sqrt(disc)) / aa  # toward the right
    if tau_m < tau_n:
        return 1.0
    return -1.0


@wp.func
def chain_clearance(
    base: wp.array(dtype=wp.vec2d),
    link_length: wp.array2d(dtype=wp.float64),
    envelope_size: wp.array(dtype=wp.vec2d),
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),
    nobstacle: wp.array(dtype=wp.int32),
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    sceneid: int,
    n: int,
    angle: wp.array2d(dtype=wp.float64),
    delta: wp.array2d(dtype=wp.float64),
    direction: wp.array2d(dtype=wp.vec2d),
    cached: int,
    t: wp.float64,
    rch: wp.float64,
    band0: wp.float64,
    band1: wp.float64,
    first: int,
    last: int,
    have: int,
    # Out:
    joint_out: wp.array2d(dtype=wp.vec2d),
    link_clearance_out: wp.array2d(dtype=wp.float64),
    contact_link_out: wp.array2d(dtype=wp.int32),
    contact_geom_out: wp.array2d(dtype=wp.vec4d),
):
    """Exact clearance of links first .. last - 1 at angles + t * delta; where band0 > 0, also
    the soft contacts (link, place along it, normal, clearance) closer than band0 + band1 * l_k.
    Obstacles farther than rch are bounded by rch, never computed: the ellipse's bounding
    box grown by rch holds every point within rch of it. cached = 1: the state is `angle`
    itself (t is not read) and `direction` holds (cos, sin) of its angles, so no sine or
    cosine is computed. Joints 0 .. have already hold this state's (an earlier call at the same
    t); joints up to last are computed. Returns the number of contacts."""
    zero = wp.float64(0.0)
    size = envelope_size[sceneid]
    nobs = int(nobstacle[sceneid])
    nw = int(nwall[sceneid])
    if have == 0:
        joint_out[sceneid, 0] = base[sceneid]
    for k in range(have, last):
        u = wp.vec2d(zero, zero)
        if cached == 1:
            u = direction[sceneid, k]
        else:
            a = angle[sceneid, k] + t * delta[sceneid, k]
            u = wp.vec2d(wp.cos(a), wp.sin(a))
        joint_out[sceneid, k + 1] = joint_out[sceneid, k] + link_length[sceneid, k] * u
    ncontact = int(0)
    for k in range(first, last):
        pk = joint_out[sceneid, k]
        qk = joint_out[sceneid, k + 1]
        lk = link_length[sceneid, k]
        band = wp.float64(-1.0)
        if band0 > zero:
            band = wp.min(band0 + band1 * lk, rch)
        best = wp.float64(_BIG)
        for o in range(nobs):
            r = obstacle_radii[sceneid, o]
            c = obstacle_center[sceneid, o]
            cs = obstacle_rotation[sceneid, o][0]
            sn = obstacle_rotation[sceneid, o][1]
            ua = _rot(pk - c, cs, sn)
            ub = _rot(qk - c, cs, sn)
            # Cheap bound: the box of half-sides (u + rch, v + rch) holds every point within rch.
            if not _hits_box(ua, ub, r[0] + rch, r[1] + rch):
                best = wp.min(best, rch)
                continue
            cl = segment_ellipse_clearance_cs(pk, qk, c, r, cs, sn)
            best = wp.min(best, cl[0])
            if cl[0] < band and ncontact < NCONTACT_MAX:
                contact_link_out[sceneid, ncontact] = k
                contact_geom_out[sceneid, ncontact] = wp.vec4d(cl[1] * lk, cl[2], cl[3], cl[0])
                ncontact += 1
        for wid in range(nw):
            cl = segment_segment_clearance(pk, qk, wall_start[sceneid, wid], wall_end[sceneid, wid])
            best = wp.min(best, cl[0])
            if cl[0] < band and ncontact < NCONTACT_MAX:
                contact_link_out[sceneid, ncontact] = k
                contact_geom_out[sceneid, ncontact] = wp.vec4d(cl[1] * lk, cl[2], cl[3], cl[0])
                ncontact += 1
        for e in range(2):
            if k == 0 and e == 0:
                # The base never moves, and the envelope is a convex set: link 0 stays inside
                # while its far joint does, however near the edge the base sits.
                continue
            pe = pk
            se = zero
            if e == 1:
                pe = qk
                se = lk
            ce = envelope_clearance(pe, size)
            best = wp.min(best, ce[0])
            if e == 1 and ce[0] < band and ncontact < NCONTACT_MAX:
                contact_link_out[sceneid, ncontact] = k
                contact_geom_out[sceneid, ncontact] = wp.vec4d(se, ce[1], ce[2], ce[0])
                ncontact += 1
        link_clearance_out[sceneid, k] = best
    return ncontact


@wp.func
def _contact_gain(
    direction: wp.array2d(dtype=wp.vec2d),
    link_length: wp.array2d(dtype=wp.float64),
    sceneid: int,
    i: int,
    j: int,
    cg: wp.vec4d,
):
    """d(clearance of contact cg on link j) / d(theta_i), i <= j: the contact point's velocity
    along the contact normal per unit turn of link i (arm l_i, or the place along link j)."""
    ui = direction[sceneid, i]
    arm = link_length[sceneid, i]
    if i == j:
        arm = cg[0]
    return arm * (-ui[1] * cg[1] + ui[0] * cg[2])


@wp.func
def _any_gain(
    direction: wp.array2d(dtype=wp.vec2d),
    link_length: wp.array2d(dtype=wp.float64),
    sceneid: int,
    i: int,
    j: int,
    cg: wp.vec4d,
    kind: int,
    place: wp.float64,
):
    """d(contact's clearance) / d(theta_i), i <= j, for every kind of contact on link j:
    kind -1, an obstacle, wall or the envelope (`_contact_gain`); kind a >= 0, link a's point at
    `place` along it, so links before a move both points alike and only links a .. j count
    (link a with the arm l_a - place); kind -2, the fold between links j - 1 and j, cg[0] the
    sign of their turn (a clearance in radians)."""
    if kind == -1:
        return _contact_gain(direction, link_length, sceneid, i, j, cg)
    if kind == -2:
        if i == j:
            return -cg[0]
        if i == j - 1:
            return cg[0]
        return wp.float64(0.0)
    if i < kind:
        return wp.float64(0.0)
    ui = direction[sceneid, i]
    arm = link_length[sceneid, i]
    if i == kind:
        arm = link_length[sceneid, i] - place
    if i == j:
        arm = cg[0]
    return arm * (-ui[1] * cg[1] + ui[0] * cg[2])


@wp.func
def wrap_turn(phi: wp.float64):
    """phi wrapped into [-pi, pi)."""
    return phi - _TWO_PI * wp.floor((phi + _PI) / _TWO_PI)


@wp.func
def pair_contacts(
    link_length: wp.array2d(dtype=wp.float64),
    angle: wp.array2d(dtype=wp.float64),
    sceneid: int,
    n: int,
    joint: wp.array2d(dtype=wp.vec2d),
    direction: wp.array2d(dtype=wp.vec2d),
    rch: wp.float64,
    band0: wp.float64,
    band1: wp.float64,
    fold_band: wp.float64,
    ncontact: int,
    # Out:
    pair_dist: wp.array2d(dtype=wp.float64),
    pair_t: wp.array2d(dtype=wp.float64),
    contact_link_out: wp.array2d(dtype=wp.int32),
    contact_geom_out: wp.array2d(dtype=wp.vec4d),
    contact_other_out: wp.array2d(dtype=wp.vec2d),
):
    """Self-contact at the increment's start (joints and directions of `angle`): every pair of
    non-neighbouring links (a, b), b >= a + 2, gets its exact distance where a cheap bound (the
    midpoints' distance less the half lengths) is under rch, else rch (a lower bound), in
    pair_dist[a n + b] (exact at t = 0); a soft contact for each pair closer than band0 +
    band1 max(l_a, l_b) (on link b: place along b, normal from a to b, distance; the other:
    (a, place along a)); and one for each neighbour pair whose turn is within fold_band of
    pi - FOLD_LIMIT (on link j, the pair j - 1, j: (sign of the turn, 0, 0, room in radians),
    other (-2, 0)). A pair already touching (distance 0) is the verifier's to report: it
    makes no contact and takes no room. Returns (contacts so far, smallest pair distance)."""
    zero = wp.float64(0.0)
    nc = ncontact
    worst = wp.float64(_BIG)
    for b in range(2, n):
        pb = joint[sceneid, b]
        qb = joint[sceneid, b + 1]
        lb = link_length[sceneid, b]
        mb = wp.float64(0.5) * (pb + qb)
        for a in range(b - 1):
            pa = joint[sceneid, a]
            qa = joint[sceneid, a + 1]
            la = link_length[sceneid, a]
            bound = wp.length(wp.float64(0.5) * (pa + qa) - mb) - wp.float64(0.5) * (la + lb)
            d = rch
            if bound < rch:
                cl = segment_segment_clearance(pb, qb, pa, qa)
                d = cl[0]
                band = wp.min(band0 + band1 * wp.max(la, lb), rch)
                if d > zero and d < band and nc < NCONTACT_MAX:
                    nrm = wp.vec2d(cl[2], cl[3])
                    cb = pb + cl[1] * (qb - pb)
                    sa = wp.clamp(wp.dot(cb - d * nrm - pa, direction[sceneid, a]), zero, la)
                    contact_link_out[sceneid, nc] = b
                    contact_geom_out[sceneid, nc] = wp.vec4d(cl[1] * lb, cl[2], cl[3], d)
                    contact_other_out[sceneid, nc] = wp.vec2d(wp.float64(a), sa)
                    nc += 1
            pair_dist[sceneid, a * n + b] = d
            pair_t[sceneid, a * n + b] = zero
            if d > zero:
                worst = wp.min(worst, d)
    lim = _FOLD_TURN
    for j in range(1, n):
        phi = wrap_turn(angle[sceneid, j] - angle[sceneid, j - 1])
        room = lim - wp.abs(phi)
        if room < fold_band and nc < NCONTACT_MAX:
            sgn = wp.float64(1.0)
            if phi < zero:
                sgn = wp.float64(-1.0)
            contact_link_out[sceneid, nc] = j
            contact_geom_out[sceneid, nc] = wp.vec4d(sgn, zero, zero, room)
            contact_other_out[sceneid, nc] = wp.vec2d(wp.float64(-2.0), zero)
            nc += 1
    return wp.vec2d(wp.float64(nc), worst)


@wp.func
def _away(left: wp.vec2d, normal: wp.vec2d):
    """+1 (turn counter-clockwise) where the link's left side faces along the normal, else -1."""
    if wp.dot(left, normal) < wp.float64(0.0):
        return wp.float64(-1.0)
    return wp.float64(1.0)


@wp.func
def margin_hit(
    p: wp.vec2d,
    q: wp.vec2d,
    u: wp.vec2d,
    m: wp.float64,
    margin_shape: int,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_angle: wp.array2d(dtype=wp.float64),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of obstacle_angle
    nobs: int,
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nw: int,
    size: wp.vec2d,
    sceneid: int,
):
    """The paper's detection (§2.2) of link pq (direction u) against the margins: the first
    obstacle, wall or envelope edge within margin m, and ELLIPSE's turn away from it.
    Returns vec2d(1 on a hit else 0, +1 to turn counter-clockwise / -1 clockwise)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    left = wp.vec2d(-u[1], u[0])
    for o in range(nobs):
        r = obstacle_radii[sceneid, o]
        c = obstacle_center[sceneid, o]
        ang = obstacle_angle[sceneid, o]
        cs = obstacle_rotation[sceneid, o][0]
        sn = obstacle_rotation[sceneid, o][1]
        if margin_shape == 0:
            # margin ellipse (u + m, v + m), the paper's; the chord rule decides the side
            rm = wp.vec2d(r[0] + m, r[1] + m)
            ua = _rot(p - c, cs, sn)
            ub = _rot(q - c, cs, sn)
            if _hits_unit_disk(
                wp.vec2d(ua[0] / rm[0], ua[1] / rm[1]), wp.vec2d(ub[0] / rm[0], ub[1] / rm[1])
            ):
                return wp.vec2d(one, wp.float64(_ellipse_side(p, q, c, rm, ang)))
        else:
            # a true gap m: turn the way the nearest point's normal points
            cl = segment_ellipse_clearance_cs(p, q, c, r, cs, sn)
            if cl[0] < m:
                return wp.vec2d(one, _away(left, wp.vec2d(cl[2], cl[3])))
    for wid in range(nw):
        cl = segment_segment_clearance(p, q, wall_start[sceneid, wid], wall_end[sceneid, wid])
        if cl[0] < m:
            return wp.vec2d(one, _away(left, wp.vec2d(cl[2], cl[3])))
    ce = envelope_clearance(q, size)
    if ce[0] < m:
        return wp.vec2d(one, _away(left, wp.vec2d(ce[1], ce[2])))
    return wp.vec2d(zero, zero)


@wp.func
def turn_link(
    angle: wp.array2d(dtype=wp.float64),
    delta: wp.array2d(dtype=wp.float64),
    joint: wp.array2d(dtype=wp.vec2d),
    link_length: wp.array2d(dtype=wp.float64),
    sceneid: int,
    n: int,
    k: int,
    amount: wp.float64,
):
    """Add `amount` to link k's turn this increment, then recompute joints k + 1 .. n (the
    distal links translate)."""
    delta[sceneid, k] = delta[sceneid, k] + amount
    for j in range(k, n):
        a = angle[sceneid, j] + delta[sceneid, j]
        joint[sceneid, j + 1] = joint[sceneid, j] + link_length[sceneid, j] * wp.vec2d(wp.cos(a), wp.sin(a))


@wp.func
def follow_targets(
    tip_path: wp.array2d(dtype=wp.vec2d),
    tip_count: wp.array(dtype=wp.int32),
    sceneid: int,
    n: int,
    joint: wp.array2d(dtype=wp.vec2d),
    link_length: wp.array2d(dtype=wp.float64),
    target_out: wp.array2d(dtype=wp.vec2d),
):
    """Follow-the-leader targets: joint n (the tip) stays where it is; joint j's target is the
    point at chord l_j from joint j + 1's target toward the first point of the tip's past path
    (walking back from the newest) that lies at least l_j from it. Returns how many joints
    below the tip have a target (the path may be shorter than the arm)."""
    cnt = int(tip_count[sceneid])
    oldest = wp.max(cnt - NPATH, 0)
    idx = cnt - 1
    q = joint[sceneid, n]
    target_out[sceneid, n] = q
    ntarget = int(0)
    for jj in range(n - 1):
        j = n - 1 - jj
        lj = link_length[sceneid, j]
        while idx >= oldest and wp.length(tip_path[sceneid, idx % NPATH] - q) < lj:
            idx -= 1
        if idx < oldest:
            break
        d = tip_path[sceneid, idx % NPATH] - q
        q = q + lj * d / wp.length(d)
        target_out[sceneid, j] = q
        ntarget += 1
    return ntarget


@functools.cache
def control_kernels(scalar_name: str):
    """The increment kernel for one field dtype."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]

    bilinear = field_kernels._relax_kernels(scalar_name).bilinear

    @wp.func
    def descent(
        phi: wp.array4d(dtype=scalar),
        groupid: int,
        lane: int,
        h: wp.float64,
        shape: wp.vec2i,
        p: wp.vec2d,
    ):
        """Unit descent direction -grad(phi) of the bilinear interpolant at p (0 where flat).
        Scaled before normalising: deep-tail gradients are far below 1e-300."""
        zero = wp.float64(0.0)
        b = bilinear(phi, groupid, lane, h, shape, p)
        gx = b[1]
        gy = b[2]
        m = wp.max(wp.abs(gx), wp.abs(gy))
        if not (m > zero) or not wp.isfinite(m):
            return wp.vec2d(zero, zero)
        gx = gx / m
        gy = gy / m
        n = wp.sqrt(gx * gx + gy * gy)
        return wp.vec2d(-gx / n, -gy / n)

    @wp.func
    def log_gradient(
        phi: wp.array4d(dtype=scalar),
        groupid: int,
        lane: int,
        h: wp.float64,
        shape: wp.vec2i,
        p: wp.vec2d,
    ):
        """Gradient of U = -ln(-phi) of the bilinear interpolant at p: grad(phi) / |phi|,
        pointing away from the goal; 0 where phi is 0 (held cells, undeveloped field)."""
        zero = wp.float64(0.0)
        b = bilinear(phi, groupid, lane, h, shape, p)
        v = b[0]
        if not (v < zero):
            return wp.vec2d(zero, zero)
        return wp.vec2d(b[1] / h / -v, b[2] / h / -v)

    @wp.func
    def route_depth(
        phi: wp.array4d(dtype=scalar),
        groupid: int,
        lane: int,
        h: wp.float64,
        shape: wp.vec2i,
        p: wp.vec2d,
    ):
        """-ln(-phi) of the bilinear interpolant at p (nats; large where phi is 0)."""
        v = bilinear(phi, groupid, lane, h, shape, p)[0]
        if v < wp.float64(0.0):
            return -wp.log(-v)
        return wp.float64(_BIG)

    @wp.func
    def torque(
        phi: wp.array4d(dtype=scalar),
        groupid: int,
        lane: int,
        h: wp.float64,
        shape: wp.vec2i,
        p: wp.vec2d,
        u: wp.vec2d,
        length: wp.float64,
        ncontrol: int,
    ):
        """Eq 6: tau = sum_i sin(beta_i) i / n_c over the link's control points i = 1..n_c."""
        tau = wp.float64(0.0)
        nc = wp.float64(ncontrol)
        for i in range(1, ncontrol + 1):
            f = wp.float64(i) / nc
            g = descent(phi, groupid, lane, h, shape, p + (f * length) * u)
            tau += (u[0] * g[1] - u[1] * g[0]) * f
        return tau

    @wp.kernel(module="unique")
    def increment(
        # Scene:
        base: wp.array(dtype=wp.vec2d),
        link_length: wp.array2d(dtype=wp.float64),
        nlink: wp.array(dtype=wp.int32),
        envelope_size: wp.array(dtype=wp.vec2d),
        goal: wp.array(dtype=wp.vec2d),
        goal_tolerance: wp.array(dtype=wp.float64),
        obstacle_center: wp.array2d(dtype=wp.vec2d),
        obstacle_radii: wp.array2d(dtype=wp.vec2d),
        obstacle_angle: wp.array2d(dtype=wp.float64),
        obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of obstacle_angle
        nobstacle: wp.array(dtype=wp.int32),
        wall_start: wp.array2d(dtype=wp.vec2d),
        wall_end: wp.array2d(dtype=wp.vec2d),
        nwall: wp.array(dtype=wp.int32),
        grid_spacing: wp.array(dtype=wp.float64),
        grid_shape: wp.array(dtype=wp.vec2i),
        # Field, lane view (ngroup, nx_max, ny_max, nlane):
        phi: wp.array4d(dtype=scalar),
        nlane: int,
        # Control, per scene:
        step: wp.array(dtype=wp.float64),
        margin: wp.array(dtype=wp.vec2d),
        control_points: wp.array(dtype=wp.int32),
        approach_radius: wp.array(dtype=wp.float64),
        reach: wp.array(dtype=wp.float64),
        net_floor: wp.array(dtype=wp.float64),  # the safety net's floor [units]
        # Control, per batch:
        geometry: int,
        margin_shape: int,
        net: int,
        cap: wp.float64,  # per-link turn cap, in steps
        back: int,
        back_limit: int,
        proposal: int,
        tip_weight: wp.float64,
        follow_weight: wp.float64,
        nsweep: int,
        nadvance: int,
        shake_after: int,
        shake_len: int,
        shake_grow: wp.float64,
        shake_near: int,
        shake_seed: int,  # slide: seeds the shake's random directions with the scene's own key
        stall_window: int,
        budget: int,
        nstep: int,
        renorm: int,  # slide: after projecting, scale the step back to full size and project again
        stride: wp.float64,  # slide: largest step, in d_theta, where the arm is clear (1 = off)
        net_room: wp.float64,  # the net: share of a link's room (clearance less floor) one step may use
        freeze: int,  # stop as frozen after this many increments within d_theta of an anchor (0 = off)
        shortcuts: int,  # 1: the lazy net, the settled contacts skipped; 0: the long way (the reference)
        self_contact: int,  # slide with the uniform net: links keep off each other as off obstacles
        scene_offset: int,
        order: wp.array(dtype=wp.int32),  # thread t runs scene order[scene_offset + t]
        claims: wp.array(dtype=wp.int32),  # nclaim > 0: thread t takes order[take(...)] instead
        nclaim: int,
        # State in / out (nscene, ...):
        angle: wp.array2d(dtype=wp.float64),
        status: wp.array(dtype=wp.int32),
        increments: wp.array(dtype=wp.int32),
        best_distance: wp.array(dtype=wp.float64),
        best_depth: wp.array(dtype=wp.float64),
        best_at: wp.array(dtype=wp.int32),
        anchor: wp.array2d(dtype=wp.float64),  # freeze: the angles the arm has stayed near
        anchor_at: wp.array(dtype=wp.int32),  # freeze: the increment `anchor` was set
        least_clearance: wp.array(dtype=wp.float64),  # the run's smallest clearance so far
        total_corrections: wp.array(dtype=wp.int64),  # the run's soft-contact corrections so far
        total_scaled: wp.array(dtype=wp.int32),  # the run's increments the net scaled down so far
        # Scratch (nscene, ...):
        joint: wp.array2d(dtype=wp.vec2d),
        direction: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of each link's angle
        delta: wp.array2d(dtype=wp.float64),
        link_clearance: wp.array2d(dtype=wp.float64),
        clearance_t: wp.array2d(dtype=wp.float64),  # the net: the t each link_clearance is exact at
        contact_link: wp.array2d(dtype=wp.int32),
        contact_geom: wp.array2d(dtype=wp.vec4d),
        contact_other: wp.array2d(dtype=wp.vec2d),  # self-contact: (other link or -2 fold, place)
        pair_dist: wp.array2d(dtype=wp.float64),  # self-contact: pair (a, b) at [a n + b]
        pair_t: wp.array2d(dtype=wp.float64),  # self-contact: the t each pair_dist is exact at
        target: wp.array2d(dtype=wp.vec2d),
        tip_path: wp.array2d(dtype=wp.vec2d),
        tip_count: wp.array(dtype=wp.int32),
        # The exact check of the scene's chunk, right after it (kernels/verify.py check_scene):
        check_state: Check,
        angle_before: wp.array2d(dtype=wp.float64),
        first_increment: wp.array(dtype=wp.int32),
        collided_at: wp.array(dtype=wp.int32),  # in / out: the first touching increment, -1
        # Out, per increment of this chunk, each scene's contiguous (nscene, nstep, ...):
        angle_out: wp.array3d(dtype=wp.float64),
        clearance_out: wp.array2d(dtype=wp.float64),
        corrections_out: wp.array2d(dtype=wp.int32),
        scale_out: wp.array2d(dtype=wp.float64),
        moved_out: wp.array2d(dtype=wp.int32),
        margin_out: wp.array2d(dtype=wp.float64),
        done_out: wp.array(dtype=wp.int32),
    ):
        slot = take(wp.tid() + scene_offset, claims, nclaim)
        if slot < 0:
            return
        sceneid = int(order[slot])
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        half = wp.float64(0.5)
        n = int(nlink[sceneid])
        groupid = sceneid // nlane
        lane = sceneid % nlane
        h = grid_spacing[sceneid]
        shape = grid_shape[sceneid]
        size = envelope_size[sceneid]
        g = goal[sceneid]
        dtheta = step[sceneid]
        m_min = margin[sceneid][0]
        m_max = margin[sceneid][1]
        ncontrol = int(control_points[sceneid])
        capr = cap * dtheta
        nobs = int(nobstacle[sceneid])
        nw = int(nwall[sceneid])
        done = int(0)
        for it in range(nstep):
            if status[sceneid] != RUNNING:
                break  # the host reads only the first done_out increments of a chunk
            # Joints and the start of the increment.
            # direction[k] = (cos, sin) of angle[k], computed once per increment (kept from the
            # previous increment's end within a chunk) and read wherever the angles are.
            joint[sceneid, 0] = base[sceneid]
            for k in range(n):
                if it == 0:
                    a = angle[sceneid, k]
                    direction[sceneid, k] = wp.vec2d(wp.cos(a), wp.sin(a))
                joint[sceneid, k + 1] = joint[sceneid, k] + link_length[sceneid, k] * direction[sceneid, k]
                delta[sceneid, k] = zero
            corrections = int(0)
            pulled = int(0)
            moved_links = int(0)
            margin_used = m_min
            tip = joint[sceneid, n]
            approach = wp.length(tip - g) < approach_radius[sceneid]

            # Shake (slide mode): after shake_after increments without progress, push for
            # shake_len increments along one random direction in joint space (seeded by the scene
            # and the window, so a run is the same in any batch), then descend again.
            shaking = int(0)
            window = int(0)
            since = increments[sceneid] - best_at[sceneid]
            if shake_len > 0 and since >= shake_after:
                if shake_grow > one:
                    # escalating: shake window w // 2 (and the descent after it) lasts
                    # shake_len * shake_grow^(w // 2) increments
                    rest = since - shake_after
                    wlen = wp.float64(shake_len)
                    while rest >= int(wlen):
                        rest -= int(wlen)
                        window += 1
                        if window % 2 == 0:
                            wlen = wlen * shake_grow
                else:
                    window = (since - shake_after) // shake_len
                if window % 2 == 0:
                    shaking = 1
                    if shake_near == 1:
                        approach = False  # shake within the final approach too
            if geometry == 2:
                # ---- slide: proposal for every link, projected onto the contact half-spaces.
                if approach:
                    # Final approach: minimum-norm joint step moving the tip straight to the goal.
                    v = g - tip
                    jj00 = zero
                    jj01 = zero
                    jj11 = zero
                    for k in range(n):
                        lk = link_length[sceneid, k]
                        uk = direction[sceneid, k]
                        col = wp.vec2d(-lk * uk[1], lk * uk[0])
                        jj00 += col[0] * col[0]
                        jj01 += col[0] * col[1]
                        jj11 += col[1] * col[1]
                    det = jj00 * jj11 - jj01 * jj01
                    if det > wp.float64(1e-12) * (jj00 * jj11 + one):
                        w0 = (jj11 * v[0] - jj01 * v[1]) / det
                        w1 = (-jj01 * v[0] + jj00 * v[1]) / det
                        big = zero
                        for k in range(n):
                            lk = link_length[sceneid, k]
                            uk = direction[sceneid, k]
                            dk = -lk * uk[1] * w0 + lk * uk[0] * w1
                            delta[sceneid, k] = dk
                            big = wp.max(big, wp.abs(dk))
                        if big > dtheta:
                            for k in range(n):
                                delta[sceneid, k] = delta[sceneid, k] * dtheta / big
                elif shaking == 1:
                    # seeded by the scene itself (its base and goal), never by its place in a batch
                    key = int(
                        wp.floor(
                            wp.abs(g[0]) * wp.float64(977.0) + wp.abs(base[sceneid][1]) * wp.float64(613.0)
                        )
                    )
                    rng = wp.rand_init(shake_seed, (key % 1000003) * 131 + best_at[sceneid] * 17 + window)
                    for k in range(n):
                        delta[sceneid, k] = dtheta * (wp.float64(2.0) * wp.float64(wp.randf(rng)) - one)
                    pulled = 1
                elif proposal >= 1:
                    # Descent: the gradient of E = sum over control points of U = -ln|phi| (a
                    # route distance in nats) plus tip_weight U(tip), over every absolute angle,
                    # scaled so the largest turn is d_theta.
                    # dE/dtheta_j = l_j u_j^perp . (sum of forces on links after j) + torque on j
                    # Follow (proposal 2) adds follow_weight sum_j |p_j - q_j|^2 / (2 l_j^2): each
                    # joint pulled toward the tip's own past path, at chord l_j behind the next
                    # joint's place on it (follow-the-leader, as snake-arm controllers do).
                    ntarget = int(0)
                    if proposal == 2:
                        ntarget = follow_targets(tip_path, tip_count, sceneid, n, joint, link_length, target)
                    fsum = wp.vec2d(zero, zero)
                    ffol = wp.vec2d(zero, zero)
                    big = zero
                    for kk in range(n):
                        k = n - 1 - kk
                        lk = link_length[sceneid, k]
                        u = direction[sceneid, k]
                        up = wp.vec2d(-u[1], u[0])
                        pk = joint[sceneid, k]
                        force = wp.vec2d(zero, zero)
                        tq = zero
                        nc = wp.float64(ncontrol)
                        for i in range(1, ncontrol + 1):
                            sdist = lk * wp.float64(i) / nc
                            gu = log_gradient(phi, groupid, lane, h, shape, pk + sdist * u)
                            wgt = one / nc
                            if k == n - 1 and i == ncontrol:
                                wgt = wgt + tip_weight
                            force += wgt * gu
                            tq += wgt * sdist * wp.dot(gu, up)
                        # joint k + 1 (link k's far end) has a target when k + 1 >= n - ntarget
                        if k + 1 < n and k + 1 >= n - ntarget:
                            ffol += (joint[sceneid, k + 1] - target[sceneid, k + 1]) / (lk * lk)
                        dE = tq + lk * wp.dot(up, fsum) + follow_weight * lk * wp.dot(up, ffol)
                        fsum += force
                        delta[sceneid, k] = -dE
                        big = wp.max(big, wp.abs(dE))
                    if big > zero:
                        pulled = 1
                        for k in range(n):
                            delta[sceneid, k] = delta[sceneid, k] * dtheta / big
                else:
                    # Settling, proximal first, each link from where the ones before put it.
                    pk = base[sceneid]
                    for k in range(n):
                        a = angle[sceneid, k]
                        lk = link_length[sceneid, k]
                        u = direction[sceneid, k]
                        tau = torque(phi, groupid, lane, h, shape, pk, u, lk, ncontrol)
                        dk = zero
                        if tau > wp.float64(1e-12):
                            dk = dtheta
                            pulled = 1
                        elif tau < wp.float64(-1e-12):
                            dk = -dtheta
                            pulled = 1
                        delta[sceneid, k] = dk
                        a2 = a + dk
                        pk = pk + lk * wp.vec2d(wp.cos(a2), wp.sin(a2))
            else:
                # ---- settling (and, for geometry 1, the paper's ELLIPSE and BACK), link by link.
                for k in range(n):
                    pk = joint[sceneid, k]
                    a = angle[sceneid, k] + delta[sceneid, k]
                    lk = link_length[sceneid, k]
                    u = wp.vec2d(wp.cos(a), wp.sin(a))
                    tau = torque(phi, groupid, lane, h, shape, pk, u, lk, ncontrol)
                    lt = wp.length(joint[sceneid, n] - pk)
                    dk = dtheta
                    m = m_min
                    if geometry == 1:
                        # Eq 13: margin from the largest displacement this link's turn can cause.
                        if lt * dtheta > m_max:
                            dk = m_max / lt
                        m = wp.clamp(lt * dtheta, m_min, m_max)
                        margin_used = wp.max(margin_used, m)
                    sgn = zero
                    if tau > wp.float64(1e-12):
                        sgn = one
                        pulled = 1
                    elif tau < wp.float64(-1e-12):
                        sgn = -one
                        pulled = 1
                    turn = sgn * dk
                    if geometry == 1:
                        # Detect on the settled position; ELLIPSE turns the link the other way.
                        a2 = a + turn
                        q = pk + lk * wp.vec2d(wp.cos(a2), wp.sin(a2))
                        found = margin_hit(
                            pk,
                            q,
                            u,
                            m,
                            margin_shape,
                            obstacle_center,
                            obstacle_radii,
                            obstacle_angle,
                            obstacle_rotation,
                            nobs,
                            wall_start,
                            wall_end,
                            nw,
                            size,
                            sceneid,
                        )
                        hit = int(found[0])
                        side = found[1]
                        if hit == 1:
                            repulse = side * dk
                            corrections += 1
                            moved_links = moved_links | (1 << wp.min(k, 30))
                            # BACK (eq 14 as SPEC §4 reads it): the tip moved by the
                            # correction (repulse - turn) about the link's own length.
                            lever = lk
                            corr = repulse - turn
                            turn = repulse
                            turn_link(angle, delta, joint, link_length, sceneid, n, k, turn)
                            if back != 0 and k + 1 < n:
                                # The most distal link turns back so the tip moves back by the
                                # displacement the correction gave it: eq 14's dtheta_k l_t / l_n
                                # where link n is parallel to that displacement's normal, and in
                                # general its projection (least tip error with link n alone).
                                ln = link_length[sceneid, n - 1]
                                lever_dir = u
                                shift = (corr * lever) * wp.vec2d(-lever_dir[1], lever_dir[0])
                                an = angle[sceneid, n - 1] + delta[sceneid, n - 1]
                                dn = -wp.dot(shift, wp.vec2d(-wp.sin(an), wp.cos(an))) / ln
                                dn = wp.clamp(dn, -capr, capr)
                                delta[sceneid, n - 1] = delta[sceneid, n - 1] + dn
                            count = int(0)
                            if back == 0:
                                count = back_limit
                            for start in range(n - 1, k, -1):
                                for j in range(start, n):
                                    if count >= back_limit:
                                        continue
                                    pj = joint[sceneid, j]
                                    aj = angle[sceneid, j] + delta[sceneid, j]
                                    lj = link_length[sceneid, j]
                                    uj = wp.vec2d(wp.cos(aj), wp.sin(aj))
                                    qj = pj + lj * uj
                                    jfound = margin_hit(
                                        pj,
                                        qj,
                                        uj,
                                        m,
                                        margin_shape,
                                        obstacle_center,
                                        obstacle_radii,
                                        obstacle_angle,
                                        obstacle_rotation,
                                        nobs,
                                        wall_start,
                                        wall_end,
                                        nw,
                                        size,
                                        sceneid,
                                    )
                                    jhit = int(jfound[0])
                                    jside = jfound[1]
                                    if jhit == 1:
                                        count += 1
                                        corrections += 1
                                        moved_links = moved_links | (1 << wp.min(j, 30))
                                        dj = wp.min(dk * lever / lj, capr)
                                        turn_link(angle, delta, joint, link_length, sceneid, n, j, jside * dj)
                            continue
                    turn_link(angle, delta, joint, link_length, sceneid, n, k, turn)

            # ---- exact clearance of every link at the start of the increment (and contacts).
            # Exact clearances within rch: what this increment's proposal could use, plus the
            # contact band; beyond it a bound (safe whatever rch is: it only decides how much
            # conservative advancement must do).
            dprop = zero
            lmax = zero
            for k in range(n):
                lk = link_length[sceneid, k]
                dprop += lk * wp.abs(delta[sceneid, k])
                lmax = wp.max(lmax, lk)
            rch = wp.min(
                reach[sceneid],
                wp.float64(2.0) * m_max + wp.float64(4.0) * capr * lmax + wp.float64(2.5) * dprop,
            )
            # Stride (slide): where every link's clearance, less m_min, is at least 4 times the
            # most any point of the step moves (dprop), the step grows, to at most `stride`
            # times. The clearances are the ones below (exact within rch, rch beyond: a lower
            # bound), so a step grows at most to (rch - m_min) / 4.
            strided = geometry == 2 and stride > one and pulled == 1 and not approach and shaking == 0
            # Soft contacts within 2 m_max + 4 d_theta cap l_k of link k (slide mode).
            cband0 = zero
            cband1 = zero
            if geometry == 2:
                cband0 = wp.float64(2.0) * m_max
                cband1 = wp.float64(4.0) * capr
            ncontact = chain_clearance(
                base,
                link_length,
                envelope_size,
                obstacle_center,
                obstacle_radii,
                obstacle_rotation,
                nobstacle,
                wall_start,
                wall_end,
                nwall,
                sceneid,
                n,
                angle,
                delta,
                direction,
                1,
                zero,
                rch,
                cband0,
                cband1,
                0,
                n,
                0,
                joint,
                link_clearance,
                contact_link,
                contact_geom,
            )
            worst = wp.float64(_BIG)
            for k in range(n):
                worst = wp.min(worst, link_clearance[sceneid, k])
            roomiest = worst  # what the stride may use: obstacles and, with self-contact, links
            if self_contact == 1:
                # (dprop bounds how far any point moves relative to any other, too)
                for ci in range(ncontact):
                    contact_other[sceneid, ci] = wp.vec2d(wp.float64(-1.0), zero)
                pc = pair_contacts(
                    link_length,
                    angle,
                    sceneid,
                    n,
                    joint,
                    direction,
                    rch,
                    cband0,
                    cband1,
                    wp.float64(2.0) * cband1,
                    ncontact,
                    pair_dist,
                    pair_t,
                    contact_link,
                    contact_geom,
                    contact_other,
                )
                ncontact = int(pc[0])
                roomiest = wp.min(worst, pc[1])
            grow = one
            if strided and dprop > zero:
                grow = wp.clamp(wp.float64(0.25) * (roomiest - m_min) / dprop, one, stride)
                if grow > one:
                    for k in range(n):
                        delta[sceneid, k] = delta[sceneid, k] * grow
            capg = capr * grow

            if geometry == 2:
                # ---- project the proposal onto {g . delta >= -(c - m_min)} for every contact.
                # With renorm, the projected step is scaled back so its largest turn is d_theta
                # (times the stride's growth) and projected again: full speed along the contacts.
                for rpass in range(1 + renorm):
                    if rpass > 0:
                        if approach:
                            break  # the final approach's step is sized to the goal, not d_theta
                        full = dtheta * grow
                        bigd = zero
                        for i in range(n):
                            bigd = wp.max(bigd, wp.abs(delta[sceneid, i]))
                        if not (bigd > zero and bigd < wp.float64(0.99) * full):
                            break
                        for i in range(n):
                            delta[sceneid, i] = delta[sceneid, i] * full / bigd
                    settled = int(-1)
                    for _sweep in range(nsweep):
                        changed = int(0)
                        last = int(-1)
                        for ci in range(ncontact):
                            if shortcuts == 1 and last < 0 and settled >= 0 and ci > settled:
                                # Nothing has moved since the last sweep checked these contacts
                                # (after its last correction, its clamp changing nothing): each
                                # would find what it found then, satisfied.
                                break
                            j = contact_link[sceneid, ci]
                            cg = contact_geom[sceneid, ci]
                            bound = -(cg[3] - m_min)
                            kind = int(-1)
                            place = zero
                            if self_contact == 1:
                                other = contact_other[sceneid, ci]
                                kind = int(other[0])
                                place = other[1]
                                if kind == -2:
                                    bound = -cg[3]  # a fold's room may all be used
                            dot = zero
                            gg = zero
                            for i in range(j + 1):
                                gi = _any_gain(direction, link_length, sceneid, i, j, cg, kind, place)
                                dot += gi * delta[sceneid, i]
                                gg += gi * gi
                            if dot < bound and gg > zero:
                                f = (bound - dot) / gg
                                corrections += 1
                                changed = 1
                                last = ci
                                moved_links = moved_links | (1 << wp.min(j, 30))
                                for i in range(j + 1):
                                    gi = _any_gain(direction, link_length, sceneid, i, j, cg, kind, place)
                                    delta[sceneid, i] = delta[sceneid, i] + f * gi
                        settled = last
                        for i in range(n):
                            di = delta[sceneid, i]
                            dc = wp.clamp(di, -capg, capg)
                            if dc != di:
                                changed = 1
                                settled = -1
                            delta[sceneid, i] = dc
                        if changed == 0:
                            break  # a fixed point: every later sweep would change nothing

            # ---- safety net, by conservative advancement along the increment's straight path:
            # from t, advance to t + a with a * D_j <= net_room * (c_j(t) - floor) for every
            # link j (net_room 1/2 by default), where D_j
            # bounds how far the whole increment moves any point of link j; recompute the exact
            # clearances at the new t; stop at t = 1 or after nadvance steps.
            scale = one
            if net == 1 and geometry != 0:
                # Lazily: a link's clearance at t is at least its exact clearance at the t' it was
                # last computed (capped at rch, as the bound beyond rch is), less (t - t') D_k, for
                # D_k bounds its points' motion per unit t. Each step takes the least room over
                # these bounds, and where the link that limits it is only bounded, computes that
                # link exactly at t and takes the least again, until the limiting link's value is
                # exact: the step of computing every link at t, for one or two links' work.
                t = wp.float64(0.0)
                floor = net_floor[sceneid]
                for k in range(n):
                    clearance_t[sceneid, k] = zero
                nprobe = n + 1
                if self_contact == 1:
                    nprobe += (n - 1) * (n - 2) // 2
                for _adv in range(nadvance):
                    step_t = one - t
                    joints_at_t = int(0)  # joints 0 .. joints_at_t at this t are computed
                    for _probe in range(nprobe):
                        step_t = one - t
                        limit = int(-1)
                        reachd = zero
                        for k in range(n):
                            lk = link_length[sceneid, k]
                            dj = reachd + lk * wp.abs(delta[sceneid, k])
                            reachd += lk * wp.abs(delta[sceneid, k])
                            if dj > zero:
                                ck = link_clearance[sceneid, k]
                                tk = clearance_t[sceneid, k]
                                if tk != t:
                                    ck = wp.min(ck, rch) - (t - tk) * dj
                                room = wp.max(ck - floor, zero)
                                sk = net_room * room / dj
                                if sk < step_t:
                                    step_t = sk
                                    limit = k
                        limit_pair = int(-1)
                        if self_contact == 1:
                            # Links ia and ib (ib >= ia + 2) move apart or together by at most
                            # sum_{i=ia..ib} l_i |dtheta_i| per unit t (the links before ia move
                            # both alike), against their distance less the same floor.
                            for ib in range(2, n):
                                rel = link_length[sceneid, ib] * wp.abs(delta[sceneid, ib])
                                rel += link_length[sceneid, ib - 1] * wp.abs(delta[sceneid, ib - 1])
                                for aa in range(ib - 1):
                                    ia = ib - 2 - aa
                                    rel += link_length[sceneid, ia] * wp.abs(delta[sceneid, ia])
                                    pd = pair_dist[sceneid, ia * n + ib]
                                    if pd > zero and rel > zero:
                                        tp = pair_t[sceneid, ia * n + ib]
                                        if tp != t:
                                            pd = wp.min(pd, rch) - (t - tp) * rel
                                        sk = net_room * wp.max(pd - floor, zero) / rel
                                        if sk < step_t:
                                            step_t = sk
                                            limit = -1
                                            limit_pair = ia * n + ib
                        if limit_pair >= 0:
                            if pair_t[sceneid, limit_pair] == t:
                                break
                            # the limiting pair's distance, exact at t
                            ia = limit_pair // n
                            ib = limit_pair % n
                            if joints_at_t == 0:
                                joint[sceneid, 0] = base[sceneid]
                            for k in range(joints_at_t, ib + 1):
                                ak = angle[sceneid, k] + t * delta[sceneid, k]
                                joint[sceneid, k + 1] = joint[sceneid, k] + link_length[
                                    sceneid, k
                                ] * wp.vec2d(wp.cos(ak), wp.sin(ak))
                            joints_at_t = wp.max(joints_at_t, ib + 1)
                            pcl = segment_segment_clearance(
                                joint[sceneid, ib],
                                joint[sceneid, ib + 1],
                                joint[sceneid, ia],
                                joint[sceneid, ia + 1],
                            )
                            pair_dist[sceneid, limit_pair] = pcl[0]
                            pair_t[sceneid, limit_pair] = t
                            continue
                        if limit < 0 or clearance_t[sceneid, limit] == t:
                            break
                        first = limit
                        last = limit + 1
                        have = joints_at_t
                        if shortcuts == 0:  # the long way, the tests' reference: every link at t
                            first = 0
                            last = n
                            have = 0
                        chain_clearance(
                            base,
                            link_length,
                            envelope_size,
                            obstacle_center,
                            obstacle_radii,
                            obstacle_rotation,
                            nobstacle,
                            wall_start,
                            wall_end,
                            nwall,
                            sceneid,
                            n,
                            angle,
                            delta,
                            direction,
                            0,
                            t,
                            rch,
                            zero,
                            zero,
                            first,
                            last,
                            have,
                            joint,
                            link_clearance,
                            contact_link,
                            contact_geom,
                        )
                        joints_at_t = wp.max(joints_at_t, last)
                        for k in range(first, last):
                            clearance_t[sceneid, k] = t
                    t = t + step_t
                    if t >= one:
                        t = one
                        break
                scale = t
                if self_contact == 1:
                    # Neighbours' turns are linear in t: stop where one reaches pi - FOLD_LIMIT.
                    fold_lim = _FOLD_TURN
                    for j in range(1, n):
                        turn_j = wrap_turn(angle[sceneid, j] - angle[sceneid, j - 1])
                        dturn_j = delta[sceneid, j] - delta[sceneid, j - 1]
                        if (turn_j >= zero and dturn_j > zero) or (turn_j < zero and dturn_j < zero):
                            scale = wp.min(scale, wp.max((fold_lim - wp.abs(turn_j)) / wp.abs(dturn_j), zero))
            for k in range(n):
                dk = scale * delta[sceneid, k]
                if not wp.isfinite(dk):  # guard: a non-finite turn never reaches the state
                    dk = zero
                angle[sceneid, k] = angle[sceneid, k] + dk
                angle_out[sceneid, it, k] = angle[sceneid, k]
            clearance_out[sceneid, it] = worst
            corrections_out[sceneid, it] = corrections
            moved_out[sceneid, it] = moved_links
            margin_out[sceneid, it] = margin_used
            scale_out[sceneid, it] = scale
            least_clearance[sceneid] = wp.min(least_clearance[sceneid], worst)
            total_corrections[sceneid] = total_corrections[sceneid] + wp.int64(corrections)
            if scale < one:
                total_scaled[sceneid] = total_scaled[sceneid] + 1

            # ---- stop conditions.
            tcount = increments[sceneid] + 1
            increments[sceneid] = tcount
            tip = base[sceneid]
            for k in range(n):
                a = angle[sceneid, k]
                uk = wp.vec2d(wp.cos(a), wp.sin(a))
                direction[sceneid, k] = uk
                tip = tip + link_length[sceneid, k] * uk
            dist = wp.length(tip - g)
            if proposal == 2:
                # the tip's path, one point every half cell (a ring of NPATH points)
                cnt = tip_count[sceneid]
                if cnt == 0 or wp.length(tip - tip_path[sceneid, (cnt - 1) % NPATH]) >= half * h:
                    tip_path[sceneid, cnt % NPATH] = tip
                    tip_count[sceneid] = cnt + 1
            if dist <= goal_tolerance[sceneid]:
                status[sceneid] = REACHED
            elif pulled == 0 and not approach:
                status[sceneid] = NO_DIRECTION
            elif tcount >= budget:
                status[sceneid] = BUDGET
            else:
                # Progress: the tip a quarter cell nearer the goal than ever, or 0.02 nats deeper
                # in the field (a route distance: in a hairpin the tip must first move away).
                depth = route_depth(phi, groupid, lane, h, shape, tip)
                better = int(0)
                if dist < best_distance[sceneid] - wp.float64(0.25) * h:
                    best_distance[sceneid] = dist
                    better = 1
                if depth < best_depth[sceneid] - wp.float64(0.02):
                    best_depth[sceneid] = depth
                    better = 1
                if better == 1:
                    best_at[sceneid] = tcount
                elif tcount - best_at[sceneid] >= stall_window:
                    status[sceneid] = STALLED
                if freeze > 0 and status[sceneid] == RUNNING:
                    # Frozen: for `freeze` increments without progress no angle has left d_theta
                    # (one step's largest turn: a descent at rest zig-zags by up to that) of the
                    # anchor, the angles when the arm last made progress or moved that far.
                    far = zero
                    for k in range(n):
                        far = wp.max(far, wp.abs(angle[sceneid, k] - anchor[sceneid, k]))
                    if better == 1 or far > dtheta:
                        for k in range(n):
                            anchor[sceneid, k] = angle[sceneid, k]
                        anchor_at[sceneid] = tcount
                    elif tcount - anchor_at[sceneid] >= freeze:
                        status[sceneid] = FROZEN
            done += 1
        done_out[sceneid] = done
        check_scene(sceneid, check_state, angle_before, angle_out, done, first_increment, collided_at)

    @wp.kernel(module="unique")
    def clearance(
        # Scene:
        base: wp.array(dtype=wp.vec2d),
        link_length: wp.array2d(dtype=wp.float64),
        nlink: wp.array(dtype=wp.int32),
        envelope_size: wp.array(dtype=wp.vec2d),
        obstacle_center: wp.array2d(dtype=wp.vec2d),
        obstacle_radii: wp.array2d(dtype=wp.vec2d),
        obstacle_angle: wp.array2d(dtype=wp.float64),
        obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of obstacle_angle
        nobstacle: wp.array(dtype=wp.int32),
        wall_start: wp.array2d(dtype=wp.vec2d),
        wall_end: wp.array2d(dtype=wp.vec2d),
        nwall: wp.array(dtype=wp.int32),
        reach: wp.array(dtype=wp.float64),
        # State in:
        angle: wp.array2d(dtype=wp.float64),
        # Scratch:
        delta: wp.array2d(dtype=wp.float64),
        direction: wp.array2d(dtype=wp.vec2d),
        joint: wp.array2d(dtype=wp.vec2d),
        link_clearance: wp.array2d(dtype=wp.float64),
        contact_link: wp.array2d(dtype=wp.int32),
        contact_geom: wp.array2d(dtype=wp.vec4d),
        # Out:
        clearance_out: wp.array(dtype=wp.float64),
    ):
        """The smallest exact link clearance of each scene's current state."""
        sceneid = wp.tid()
        n = int(nlink[sceneid])
        chain_clearance(
            base,
            link_length,
            envelope_size,
            obstacle_center,
            obstacle_radii,
            obstacle_rotation,
            nobstacle,
            wall_start,
            wall_end,
            nwall,
            sceneid,
            n,
            angle,
            delta,
            direction,
            0,
            wp.float64(0.0),
            reach[sceneid],
            wp.float64(0.0),
            wp.float64(0.0),
            0,
            n,
            0,
            joint,
            link_clearance,
            contact_link,
            contact_geom,
        )
        worst = wp.float64(_BIG)
        for k in range(n):
            worst = wp.min(worst, link_clearance[sceneid, k])
        clearance_out[sceneid] = worst

    return SimpleNamespace(increment=increment, clearance=clearance, descent=descent, torque=torque)
