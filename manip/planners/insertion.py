"""Follow-the-leader along a tip path (manip/planners/tip_path.py) for a base on a rail
(manip/planners/rail.py; docs/rail.md): the tip advances along the path and every joint lies on the
path at chord l_k behind the next, so the base (joint 0) advances along the rail. `insertion` makes
the states at tip advances fine enough that no link turns more than a step between two."""

from __future__ import annotations

import math

import numpy as np

from manip import fmath
from manip.planners.tip_path import TipPath
from manip.scene.files import Scene


def follow(path: TipPath, link_length: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`_follow` in pieces of a bounded size."""
    tip = np.asarray(tip, float)
    span = 2.5 * float(np.max(link_length)) / max(path.spacing, 1e-12) + 2
    rows = max(1, int(4e6 / span))
    parts = [_follow(path, link_length, tip[i : i + rows]) for i in range(0, len(tip), rows)]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _follow(path: TipPath, link_length: np.ndarray, tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Follow-the-leader: for tip positions `tip` (m,) along the path [units], each joint on the
    path at chord l_k behind the next (the nearest such point behind it). Returns joints (m,
    nlink + 1, 2), base first, and the base's path positions (m,)."""
    pts = path.points
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    m, n = len(tip), len(link_length)
    joints = np.empty((m, n + 1, 2))
    at = np.asarray(tip, float)
    joints[:, n] = np.stack([np.interp(at, cum, pts[:, 0]), np.interp(at, cum, pts[:, 1])], -1)
    rows = np.arange(m)
    for k in range(n - 1, -1, -1):
        length = float(link_length[k])
        nxt = joints[:, k + 1]
        top = np.clip(np.searchsorted(cum, at, side="right") - 1, 0, len(cum) - 2)  # vertex at or below
        span = int(math.ceil(2.5 * length / max(path.spacing, 1e-12))) + 2
        j = np.full(m, -1)
        todo = rows
        while len(todo):  # walking back from the next joint, a longer stretch where it curls
            idx = top[todo, None] - np.arange(span)[None, :]
            valid = idx >= 0
            far = (((pts[np.maximum(idx, 0)] - nxt[todo, None]) ** 2).sum(-1) >= length * length) & valid
            found = far.any(axis=1)
            j[todo[found]] = np.argmax(far[found], axis=1)
            if span > len(pts) and not found.all():
                raise ValueError("the path behind a joint is too short for its link")
            todo, span = todo[~found], span * 4
        i0 = top - j  # the first vertex walking back at least a link away
        p0 = pts[i0]
        # the segment from vertex i0 toward the next joint's side: to vertex i0 + 1, or to the
        # next joint itself where i0 is the vertex just below it
        p1 = np.where((j == 0)[:, None], nxt, pts[np.minimum(i0 + 1, len(pts) - 1)])
        s1 = np.where(j == 0, at, cum[np.minimum(i0 + 1, len(cum) - 1)])
        d = p1 - p0
        e = p0 - nxt
        qa = (d * d).sum(-1)
        qb = 2.0 * (d * e).sum(-1)
        qc = (e * e).sum(-1) - length * length
        disc = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
        # |p0 - nxt| >= l and |p1 - nxt| < l: the quadratic is >= 0 at t = 0 and < 0 at t = 1,
        # so the circle meets the segment at its smaller root (the larger lies beyond p1)
        t = np.clip(np.where(qa > 0, (-qb - disc) / (2.0 * np.where(qa > 0, qa, 1.0)), 0.0), 0.0, 1.0)
        point = p0 + t[:, None] * d
        # exactly a link from the next joint (the root's rounding put back on the circle)
        diff = point - nxt
        joints[:, k] = nxt + diff * (length / np.maximum(np.hypot(diff[:, 0], diff[:, 1]), 1e-300))[:, None]
        at = cum[i0] + t * (s1 - cum[i0])
    return joints, at


def _angles(joints: np.ndarray) -> np.ndarray:
    d = np.diff(joints, axis=1)
    return fmath.arctan2(d[..., 1], d[..., 0])


def insertion(scene: Scene, path: TipPath, step: float, limit: int):
    """The states of follow-the-leader along `path` from the start to the tip at the goal or
    the base at the rail's end, no link turning more than `step` between two: (angles (T + 1,
    nlink), bases (T + 1, 2), insertion (T + 1,), tip at the goal); None beyond `limit`; a
    message where a joint jumps (the chord behind the next joint leaps along the path)."""
    a, b = scene.rail
    rail_len = float(np.hypot(*(b - a)))
    u = (b - a) / rail_len
    cum_end = float(np.hypot(*np.diff(path.points, axis=0).T).sum())
    lengths = scene.link_length
    tip = np.arange(path.tip_start, cum_end, path.spacing)
    tip = np.append(tip, cum_end)
    joints, base_at = follow(path, lengths, tip)
    s = base_at - path.behind
    stop = np.flatnonzero(s >= rail_len)
    at_goal = not len(stop)
    if len(stop):  # the base reaches the rail's end: the tip position where it does, by bisection
        k = int(stop[0])
        lo, hi = tip[max(k - 1, 0)], tip[k]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (
                (mid, hi)
                if follow(path, lengths, np.array([mid]))[1][0] - path.behind < rail_len
                else (lo, mid)
            )
        tip = np.append(tip[:k], lo)
        joints, base_at = follow(path, lengths, tip)
        s = base_at - path.behind
    for _ in range(40):  # refine where a link turns more than the step between two states
        ang = np.unwrap(_angles(joints), axis=0)
        turn = np.abs(np.diff(ang, axis=0)).max(axis=1)
        if (turn <= step).all():
            break
        split = np.maximum(1, np.ceil(turn / step * 1.02).astype(int))
        gap = np.diff(tip)
        jump = (turn > step) & (gap < 1e-6 * path.spacing)
        if jump.any():  # a joint jumps along the path: these links cannot follow it
            return (
                f"a joint jumps at tip position {tip[int(np.argmax(jump))] - path.behind:.1f} along the path"
            )
        if split.sum() + 1 > limit:
            return None
        tip = np.concatenate(
            [np.linspace(tip[i], tip[i + 1], split[i], endpoint=False) for i in range(len(tip) - 1)]
            + [tip[-1:]]
        )
        joints, base_at = follow(path, lengths, tip)
        s = base_at - path.behind
    else:
        where = tip[int(np.argmax(turn > step))] - path.behind
        return f"a joint jumps near tip position {where:.1f} along the path"
    if len(tip) > limit:
        return None
    ang = _angles(joints)
    ang[0] = scene.initial
    for i in range(1, len(ang)):  # each state unwrapped from the last (the straight motion between)
        ang[i] = ang[i] + 2.0 * np.pi * np.round((ang[i - 1] - ang[i]) / (2.0 * np.pi))
    s = np.clip(s, 0.0, rail_len)
    s[0] = float(fmath.dot(scene.base - a, u))
    bases = a + s[:, None] * u
    bases[0] = scene.base
    return ang, bases, s, at_goal
