"""Exact distances and hit tests in the plane, for the controller (paper §2; docs/method.md, The controller).

Segment to ellipse through the support point and Eberly's robust point-ellipse distance,
segment to segment, a joint to the envelope's edges; the unit-disk and box hit tests the
margins and the clearances' cheap bounds use. One copy of each, for every pass of the
increment. The verifier (kernels/verify.py) and the field's rasterizer (kernels/hits.py) keep
their own tests on purpose: the check of a run shares no geometry with the run.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)

BIG = 1.0e300
"""no distance: larger than any"""
_PI = wp.constant(wp.float64(3.141592653589793))
_TWO_PI = wp.constant(wp.float64(2.0 * 3.141592653589793))


@wp.func
def rot(p: wp.vec2d, c: wp.float64, s: wp.float64):
    """Rotate by -angle (c, s = cos, sin of angle): world to ellipse axes."""
    return wp.vec2d(c * p[0] + s * p[1], -s * p[0] + c * p[1])


@wp.func
def unrot(p: wp.vec2d, c: wp.float64, s: wp.float64):
    return wp.vec2d(c * p[0] - s * p[1], s * p[0] + c * p[1])


@wp.func
def hits_unit_disk(a: wp.vec2d, b: wp.vec2d):
    d = b - a
    dd = wp.dot(d, d)
    t = wp.float64(0.0)
    if dd > wp.float64(0.0):
        t = wp.clamp(-wp.dot(a, d) / dd, wp.float64(0.0), wp.float64(1.0))
    c = a + t * d
    return wp.dot(c, c) <= wp.float64(1.0)


@wp.func
def hits_box(a: wp.vec2d, b: wp.vec2d, hx: wp.float64, hy: wp.float64):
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
    a = rot(p - center, c, s)
    b = rot(q - center, c, s)
    ua = wp.vec2d(a[0] / radii[0], a[1] / radii[1])
    ub = wp.vec2d(b[0] / radii[0], b[1] / radii[1])
    d = b - a
    dd = wp.dot(d, d)
    if hits_unit_disk(ua, ub):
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
        w = unrot(nrm, c, s)
        return wp.vec4d(zero, tm, w[0], w[1])
    best = wp.float64(BIG)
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
    if best == wp.float64(BIG):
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
    w = unrot(bn, c, s)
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
    best = wp.float64(BIG)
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
def wrap_turn(phi: wp.float64):
    """phi wrapped into [-pi, pi)."""
    return phi - _TWO_PI * wp.floor((phi + _PI) / _TWO_PI)
