"""Self-contact's exact tests, on two segments of one arm (kernels/verify.py, kernels/verify_path.py):
segment distance, neighbours folded onto each other, boxes. manip/scene/geometry.py holds the same
tests in NumPy, which the tests hold these to.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.hits import segment_hits_segment

wp.set_module_options(MODULE_OPTIONS)

SELF_CONTACT_TOL = wp.constant(wp.float64(1e-9))
"""manip.scene.geometry.SELF_CONTACT_TOL: links within this share of their summed lengths touch;
neighbours within this many radians of folded onto each other"""
PI = wp.constant(wp.float64(np.pi))


@wp.func
def point_segment_distance2(c: wp.vec2d, a: wp.vec2d, b: wp.vec2d):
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
    (manip.scene.geometry.segment_distance)."""
    if segment_hits_segment(p, q, a, b):
        return wp.float64(0.0)
    d = wp.min(
        wp.min(point_segment_distance2(p, a, b), point_segment_distance2(q, a, b)),
        wp.min(point_segment_distance2(a, p, q), point_segment_distance2(b, p, q)),
    )
    return wp.sqrt(d)


@wp.func
def turn_folds(turn_from: wp.float64, turn_to: wp.float64):
    """The turn between neighbouring links, moving straight from turn_from to turn_to [rad],
    comes within SELF_CONTACT_TOL of an odd multiple of pi (manip.scene.geometry.turn_folds)."""
    lo = wp.min(turn_from, turn_to) - SELF_CONTACT_TOL
    hi = wp.max(turn_from, turn_to) + SELF_CONTACT_TOL
    two_pi = wp.float64(2.0) * PI
    return PI + two_pi * wp.ceil((lo - PI) / two_pi) <= hi


@wp.func
def links_touch(p: wp.vec2d, q: wp.vec2d, a: wp.vec2d, b: wp.vec2d, e: wp.float64):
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
def box_union(a: wp.vec4d, b: wp.vec4d):
    """The bounding box of two boxes (lo x, lo y, hi x, hi y)."""
    return wp.vec4d(wp.min(a[0], b[0]), wp.min(a[1], b[1]), wp.max(a[2], b[2]), wp.max(a[3], b[3]))


@wp.func
def boxes_miss(a: wp.vec4d, b: wp.vec4d):
    """Whether two boxes (lo x, lo y, hi x, hi y) share no point."""
    return a[0] > b[2] or b[0] > a[2] or a[1] > b[3] or b[1] > a[3]
