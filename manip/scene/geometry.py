"""Exact planar geometry on the host, in NumPy: the verifier's ground truth.

Links are segments (paper §2). Ellipses are tested in their own unit-disk frame, where a
segment against an ellipse becomes a segment against the unit circle: exact for every
orientation, vertical links included (the paper's eq 9 divides by x_p - x_e; this never does).
Walls are segments (the paper's "line-line" case). Everything here is vectorised over
leading axes and knows nothing of grids, fields or files.
"""

from __future__ import annotations

import numpy as np


def chain_joints(base: np.ndarray, link_length: np.ndarray, link_angle: np.ndarray) -> np.ndarray:
    """Joint positions of a planar chain, base first and tip last.

    base: (..., 2); link_length: (nlink,) or (..., nlink); link_angle: absolute angles
    (..., nlink) [rad]. Returns (..., nlink + 1, 2).
    """
    step = np.stack([np.cos(link_angle), np.sin(link_angle)], axis=-1) * link_length[..., None]
    joints = np.concatenate([np.zeros_like(step[..., :1, :]), np.cumsum(step, axis=-2)], axis=-2)
    return joints + np.asarray(base)[..., None, :]


def to_ellipse_frame(point, center, radii, angle):
    """Map points into the frame where the ellipse is the unit disk. Broadcasts."""
    d = np.asarray(point, float) - center
    c, s = np.cos(angle), np.sin(angle)
    x = (c * d[..., 0] + s * d[..., 1]) / radii[..., 0]
    y = (-s * d[..., 0] + c * d[..., 1]) / radii[..., 1]
    return np.stack([x, y], axis=-1)


def point_in_ellipse(point, center, radii, angle) -> np.ndarray:
    """True where a point lies inside or on the ellipse (closed set)."""
    with np.errstate(over="ignore"):  # a point 1e300 away squares to inf: outside, as it should
        q = to_ellipse_frame(point, center, radii, angle)
        return np.sum(q * q, axis=-1) <= 1.0


def segment_hits_ellipse(p, q, center, radii, angle) -> np.ndarray:
    """True where the closed segment pq meets the closed ellipse (touching counts)."""
    a = to_ellipse_frame(p, center, radii, angle)
    b = to_ellipse_frame(q, center, radii, angle)
    d = b - a
    dd = np.sum(d * d, axis=-1)
    t = np.where(dd > 0.0, -np.sum(a * d, axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * d
    return np.sum(closest * closest, axis=-1) <= 1.0


def _orient(a, b, c):
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (
        c[..., 0] - a[..., 0]
    )


def _on_segment(a, b, c):
    """c, known collinear with ab, lies within ab's bounding box."""
    return (
        (np.minimum(a[..., 0], b[..., 0]) <= c[..., 0])
        & (c[..., 0] <= np.maximum(a[..., 0], b[..., 0]))
        & (np.minimum(a[..., 1], b[..., 1]) <= c[..., 1])
        & (c[..., 1] <= np.maximum(a[..., 1], b[..., 1]))
    )


def segment_hits_segment(p, q, a, b) -> np.ndarray:
    """True where closed segments pq and ab share a point (touching and collinear overlap)."""
    p, q, a, b = (np.asarray(x, float) for x in (p, q, a, b))
    d1, d2 = _orient(a, b, p), _orient(a, b, q)
    d3, d4 = _orient(p, q, a), _orient(p, q, b)
    proper = (((d1 > 0) & (d2 < 0)) | ((d1 < 0) & (d2 > 0))) & (((d3 > 0) & (d4 < 0)) | ((d3 < 0) & (d4 > 0)))
    touch = (
        ((d1 == 0) & _on_segment(a, b, p))
        | ((d2 == 0) & _on_segment(a, b, q))
        | ((d3 == 0) & _on_segment(p, q, a))
        | ((d4 == 0) & _on_segment(p, q, b))
    )
    return proper | touch


def point_segment_distance(point, a, b) -> np.ndarray:
    """Euclidean distance from points to closed segments ab. Broadcasts."""
    point, a, b = (np.asarray(x, float) for x in (point, a, b))
    d = b - a
    dd = np.sum(d * d, axis=-1)
    t = np.where(dd > 0.0, np.sum((point - a) * d, axis=-1) / np.where(dd > 0.0, dd, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(point - (a + t[..., None] * d), axis=-1)


def chain_collision(scene, link_angle: np.ndarray) -> str | None:
    """Why a configuration of the scene's arm touches something, or None if it is clear.

    Exact: every link against every true ellipse and wall segment, every joint against the
    envelope (the envelope is convex, so joints inside it keep whole links inside).
    """
    joints = chain_joints(scene.base, scene.link_length, np.asarray(link_angle, float))
    p, q = joints[:-1], joints[1:]
    w, h = scene.envelope_size
    outside = (joints[:, 0] <= 0) | (joints[:, 0] >= w) | (joints[:, 1] <= 0) | (joints[:, 1] >= h)
    if outside.any():
        return f"joint {int(np.argmax(outside))} is on or outside the envelope"
    for obstacleid in range(len(scene.obstacle_center)):
        hit = segment_hits_ellipse(
            p,
            q,
            scene.obstacle_center[obstacleid],
            scene.obstacle_radii[obstacleid],
            scene.obstacle_angle[obstacleid],
        )
        if hit.any():
            return f"link {int(np.argmax(hit))} touches obstacle {obstacleid}"
    for wallid in range(len(scene.wall_start)):
        hit = segment_hits_segment(p, q, scene.wall_start[wallid], scene.wall_end[wallid])
        if hit.any():
            return f"link {int(np.argmax(hit))} touches wall segment {wallid}"
    return None


def chains_clear(scene, link_angle: np.ndarray, gap: float = 0.0) -> np.ndarray:
    """Which of many configurations (..., nlink) of the scene's arm touch nothing: True where
    every joint lies more than `gap` inside the envelope (strictly inside at gap 0) and no
    link meets an ellipse grown by `gap` in both semi-axes, or comes within `gap` of a wall
    segment (or touches it). At gap 0 exactly `chain_collision(...) is None`, vectorised."""
    joints = chain_joints(scene.base, scene.link_length, np.asarray(link_angle, float))
    p, q = joints[..., :-1, :], joints[..., 1:, :]
    w, h = scene.envelope_size
    x, y = joints[..., 0], joints[..., 1]
    ok = ((x > gap) & (x < w - gap) & (y > gap) & (y < h - gap)).all(axis=-1)
    if len(scene.obstacle_center):
        pe, qe = p[..., None, :], q[..., None, :]  # (..., nlink, 1, 2) against (nobstacle,)
        hit = segment_hits_ellipse(
            pe, qe, scene.obstacle_center, scene.obstacle_radii + gap, scene.obstacle_angle
        )
        ok &= ~hit.any(axis=(-1, -2))
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        bad = segment_hits_segment(p, q, a, b)
        if gap > 0:
            near = np.minimum(
                np.minimum(point_segment_distance(p, a, b), point_segment_distance(q, a, b)),
                np.minimum(point_segment_distance(a, p, q), point_segment_distance(b, p, q)),
            )
            bad |= near < gap
        ok &= ~bad.any(axis=-1)
    return ok


SELF_CONTACT_TOL = 1e-9
"""Two links of one arm touch where they come within this share of their summed lengths of
each other; two neighbours, which always share their joint, where the turn between them is
within this many radians of an odd multiple of pi (folded onto each other, a collinear
overlap). Angles, not joint positions, are an arm's state: a chain built to touch exactly
(a triangle closing on its base) lands a few rounding errors of its length off, and 1e-9 of
a length is far above those (about 1e-16 a link) and far below any gap that matters."""


def segment_distance(p, q, a, b) -> np.ndarray:
    """Euclidean distance between closed segments pq and ab, 0 where they share a point.
    Broadcasts."""
    p, q, a, b = (np.asarray(x, float) for x in (p, q, a, b))
    ends = np.minimum(
        np.minimum(point_segment_distance(p, a, b), point_segment_distance(q, a, b)),
        np.minimum(point_segment_distance(a, p, q), point_segment_distance(b, p, q)),
    )
    return np.where(segment_hits_segment(p, q, a, b), 0.0, ends)


def turn_folds(turn_from, turn_to, tol: float = SELF_CONTACT_TOL) -> np.ndarray:
    """Where a turn between neighbouring links, moving straight from `turn_from` to `turn_to`
    [rad], comes within `tol` of an odd multiple of pi (the links folded onto each other).
    Broadcasts."""
    lo = np.minimum(turn_from, turn_to) - tol
    hi = np.maximum(turn_from, turn_to) + tol
    fold = np.pi + 2.0 * np.pi * np.ceil((lo - np.pi) / (2.0 * np.pi))
    return fold <= hi


def self_contact_pairs(base, link_length, link_angle, tol: float = SELF_CONTACT_TOL) -> np.ndarray:
    """Which pairs of an arm's links touch, for configurations (..., nlink): (..., nlink,
    nlink) bool, [i, j] set for i < j only. Non-neighbours (j >= i + 2) by exact segment
    distance (`segment_distance` <= tol (l_i + l_j)); neighbours (j = i + 1) where folded
    onto each other (`turn_folds` of their turn)."""
    link_angle = np.asarray(link_angle, float)
    link_length = np.asarray(link_length, float)
    joints = chain_joints(base, link_length, link_angle)
    p, q = joints[..., :-1, :], joints[..., 1:, :]
    n = link_angle.shape[-1]
    dist = segment_distance(p[..., :, None, :], q[..., :, None, :], p[..., None, :, :], q[..., None, :, :])
    scale = link_length[..., :, None] + link_length[..., None, :]
    i, j = np.indices((n, n))
    out = (dist <= tol * scale) & (j >= i + 2)
    turn = link_angle[..., 1:] - link_angle[..., :-1]
    k = np.arange(n - 1)
    out[..., k, k + 1] = turn_folds(turn, turn, tol)
    return out


def wrap_turn(phi) -> np.ndarray:
    """Angles wrapped into [-pi, pi) (kernels/geometry.py's `wrap_turn`)."""
    return phi - 2.0 * np.pi * np.floor((phi + np.pi) / (2.0 * np.pi))


def chain_gaps(base, link_length, link_angle) -> tuple[np.ndarray, np.ndarray]:
    """For configurations (..., nlink): the smallest exact segment distance between two
    non-neighbouring links (inf for fewer than 3 links), and the smallest room [rad] between a
    neighbours' turn and folded onto each other (pi less the largest |turn|), each (...,)."""
    link_angle = np.asarray(link_angle, float)
    link_length = np.asarray(link_length, float)
    joints = chain_joints(base, link_length, link_angle)
    p, q = joints[..., :-1, :], joints[..., 1:, :]
    i, j = np.triu_indices(link_angle.shape[-1], 2)
    gap = np.full(link_angle.shape[:-1], np.inf)
    if len(i):
        gap = segment_distance(p[..., i, :], q[..., i, :], p[..., j, :], q[..., j, :]).min(axis=-1)
    turn = wrap_turn(link_angle[..., 1:] - link_angle[..., :-1])
    room = np.pi - np.abs(turn).max(axis=-1, initial=0.0)
    return gap, room


def chain_self_contact(base, link_length, link_angle) -> tuple[int, int] | None:
    """The first pair of links (i, j), i < j, of one configuration (nlink,) that touch
    (`self_contact_pairs`), in order of i then j; None if no two do."""
    pairs = self_contact_pairs(base, link_length, link_angle)
    if not pairs.any():
        return None
    i, j = np.argwhere(pairs)[0]
    return int(i), int(j)


# --- a base on a rail (docs/rail.md) ----------------------------------------------------------

RAIL_TOL = 1e-9
"""a point within this share of the rail's length of the rail lies on it (docs/rail.md)"""


def rail_tolerance(scene) -> float:
    """How near the rail a point on or outside the envelope must lie [units]."""
    a, b = scene.rail
    return RAIL_TOL * (float(np.hypot(*(b - a))) + float(scene.link_length.sum()))


def envelope_leaves(scene, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Where links pq (..., 2) have a point on or outside the envelope off the rail: their ends
    not strictly inside, and where one is not, the points where they meet the envelope's edge
    (the closed box clipped)."""
    w, h = scene.envelope_size
    size = np.array([w, h])

    def inside(x):
        return (x > 0).all(axis=-1) & (x < size).all(axis=-1)

    if scene.rail is None:
        return ~(inside(p) & inside(q))
    a, b = scene.rail
    tol = rail_tolerance(scene)

    def off(x):
        return point_segment_distance(x, a, b) > tol

    pin, qin = inside(p), inside(q)
    bad = (~pin & off(p)) | (~qin & off(q))
    d = q - p
    t0 = np.zeros(p.shape[:-1])
    t1 = np.ones(p.shape[:-1])
    empty = np.zeros(p.shape[:-1], bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(2):
            for den, num in ((d[..., axis], p[..., axis]), (-d[..., axis], size[axis] - p[..., axis])):
                t = -num / den
                empty |= (den == 0) & (num < 0)
                t0 = np.where(den > 0, np.maximum(t0, t), t0)
                t1 = np.where(den < 0, np.minimum(t1, t), t1)
    meets = ~(pin & qin) & ~empty & (t0 <= t1)
    bad |= meets & (t0 > 0) & off(p + t0[..., None] * d)
    bad |= meets & (t1 < 1) & off(p + t1[..., None] * d)
    return bad


def rail_state_problem(scene, base, angles) -> str | None:
    """Why one state (the base (2,), absolute link angles (nlink,)) touches something, or None:
    every link against every ellipse and wall, no point of the arm on or outside the envelope
    but on the rail. Self-contact apart (`states_clear`, manip.chain_self_contact)."""
    joints = chain_joints(np.asarray(base, float), scene.link_length, np.asarray(angles, float))
    p, q = joints[:-1], joints[1:]
    out = envelope_leaves(scene, p, q)
    if out.any():
        return f"link {int(np.argmax(out))} leaves the envelope off the rail"
    for o in range(scene.nobstacle):
        hit = segment_hits_ellipse(
            p, q, scene.obstacle_center[o], scene.obstacle_radii[o], scene.obstacle_angle[o]
        )
        if hit.any():
            return f"link {int(np.argmax(hit))} touches obstacle {o}"
    for w in range(scene.nwall):
        hit = segment_hits_segment(p, q, scene.wall_start[w], scene.wall_end[w])
        if hit.any():
            return f"link {int(np.argmax(hit))} touches wall segment {w}"
    return None
