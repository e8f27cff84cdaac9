"""Exact hit tests in the plane: a point in an ellipse, a segment against an ellipse, two
segments, exact at every orientation. The field's rasterizer (kernels/field.py), the verifier
and the grid, start, reach and lay kernels share them; manip.scene.geometry holds the same tests in
NumPy."""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def to_unit_disk(p: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, rotation: wp.vec2d):
    """p in the ellipse's own frame, scaled to the unit disk; rotation = (cos, sin) of its angle."""
    d = p - center
    c = rotation[0]
    s = rotation[1]
    return wp.vec2d((c * d[0] + s * d[1]) / radii[0], (-s * d[0] + c * d[1]) / radii[1])


@wp.func
def point_in_ellipse(p: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, rotation: wp.vec2d):
    """p lies in the closed ellipse (rotation = (cos, sin) of its angle); the rasterizer's test,
    shared with kernels/grid.py (manip.scene.geometry.point_in_ellipse in NumPy)."""
    q = to_unit_disk(p, center, radii, rotation)
    return wp.dot(q, q) <= wp.float64(1.0)


@wp.func
def segment_hits_ellipse(p: wp.vec2d, e: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, rotation: wp.vec2d):
    """Segment pe meets the closed ellipse (rotation = (cos, sin) of its angle): exact at every
    orientation (the segment against the unit disk in the ellipse's own frame). The
    rasterizer's test, shared with the verifier and the start and reach kernels
    (manip.scene.geometry.segment_hits_ellipse in NumPy)."""
    a = to_unit_disk(p, center, radii, rotation)
    d = to_unit_disk(e, center, radii, rotation) - a
    dd = wp.dot(d, d)
    t = wp.float64(0.0)
    if dd > wp.float64(0.0):
        t = wp.clamp(-wp.dot(a, d) / dd, wp.float64(0.0), wp.float64(1.0))
    c = a + t * d
    return wp.dot(c, c) <= wp.float64(1.0)


@wp.func
def _orient(a: wp.vec2d, b: wp.vec2d, c: wp.vec2d):
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


@wp.func
def _in_box(a: wp.vec2d, b: wp.vec2d, c: wp.vec2d):
    return (
        wp.min(a[0], b[0]) <= c[0]
        and c[0] <= wp.max(a[0], b[0])
        and wp.min(a[1], b[1]) <= c[1]
        and c[1] <= wp.max(a[1], b[1])
    )


@wp.func
def segment_hits_segment(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
    """The closed segments pq and ab share a point (orientation tests; touching counts). The
    rasterizer's test, shared with the verifier and the start kernels
    (manip.scene.geometry.segment_hits_segment in NumPy)."""
    zero = wp.float64(0.0)
    d1 = _orient(a, b, p)
    d2 = _orient(a, b, q)
    d3 = _orient(p, q, a)
    d4 = _orient(p, q, b)
    if ((d1 > zero and d2 < zero) or (d1 < zero and d2 > zero)) and (
        (d3 > zero and d4 < zero) or (d3 < zero and d4 > zero)
    ):
        return True
    if d1 == zero and _in_box(a, b, p):
        return True
    if d2 == zero and _in_box(a, b, q):
        return True
    if d3 == zero and _in_box(p, q, a):
        return True
    if d4 == zero and _in_box(p, q, b):
        return True
    return False
