"""The chain: joints, exact clearances and contacts of every link, and one link's turn (paper
§1.4, §2; docs/method.md, The controller).

`chain_clearance` gives each link's exact clearance to every obstacle, wall and the envelope
(kernels/geometry.py), bounded beyond a reach, and the soft contacts within a band;
`pair_contacts` the same between the arm's own links (self-contact) and its neighbours' folds;
`turn_link` turns one link and carries the distal links (translated: their absolute angles
stay).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.geometry import (
    BIG,
    envelope_clearance,
    hits_box,
    rot,
    segment_ellipse_clearance_cs,
    segment_segment_clearance,
    wrap_turn,
)
from manip.kernels.types import CONTACT_FOLD, Model, Scratch, State

wp.set_module_options(MODULE_OPTIONS)

NCONTACT_MAX = 256
"""Soft contacts kept per scene per increment in slide mode: the first found are kept (the
nearest are not preferred) and any past 256 are skipped without being counted; the safety net
and the exact verifier still see every link, so a skipped contact cannot hide a collision."""

FOLD_LIMIT = 0.05
"""Self-contact: the least angle [rad] two neighbouring links keep from folded onto each other
(a turn between them of pi less this at most)."""

FOLD_TURN = wp.constant(wp.float64(3.141592653589793 - FOLD_LIMIT))
"""the largest turn between neighbours under self-contact, pi - FOLD_LIMIT [rad]"""


@wp.func
def keep_contact(
    scratch: Scratch,
    sceneid: int,
    ncontact: int,
    k: int,
    place: wp.float64,
    normal_x: wp.float64,
    normal_y: wp.float64,
    clearance: wp.float64,
):
    """A soft contact on link k, kept as contact `ncontact`: its place along the link, normal
    and clearance. Returns the contacts now."""
    scratch.contact_link[sceneid, ncontact] = k
    scratch.contact_geom[sceneid, ncontact] = wp.vec4d(place, normal_x, normal_y, clearance)
    return ncontact + 1


@wp.func
def chain_clearance(
    model: Model,
    scratch: Scratch,
    angle: wp.array2d(dtype=wp.float64),
    sceneid: int,
    cached: int,
    t: wp.float64,
    rch: wp.float64,
    band0: wp.float64,
    band1: wp.float64,
    first: int,
    last: int,
    have: int,
):
    """Exact clearance of links first .. last - 1 at angles + t * delta; where band0 > 0, also
    the soft contacts (link, place along it, normal, clearance) closer than band0 + band1 * l_k.
    A moving obstacle's or wall's clearance is less its pad (kernels/world.py): what the link
    keeps from it holds wherever it moves within the increment. Obstacles farther than rch are
    bounded by rch, never computed (the ellipse's box grown by rch holds every point within rch
    of it). cached = 1: the state is `angle` itself and scratch.direction holds its links'
    (cos, sin). Joints 0 .. have already hold this state's; joints up to last are computed.
    Returns the number of contacts."""
    base = model.base
    link_length = model.link_length
    envelope_size = model.envelope_size
    obstacle_center = model.obstacle_center
    obstacle_radii = model.obstacle_radii
    obstacle_rotation = model.obstacle_rotation
    nobstacle = model.nobstacle
    wall_start = model.wall_start
    wall_end = model.wall_end
    nwall = model.nwall
    obstacle_pad = model.world.obstacle_pad
    wall_pad = model.world.wall_pad
    delta = scratch.delta
    direction = scratch.direction
    joint_out = scratch.joint
    link_clearance_out = scratch.link_clearance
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
        best = wp.float64(BIG)
        for o in range(nobs):
            r = obstacle_radii[sceneid, o]
            c = obstacle_center[sceneid, o]
            cs = obstacle_rotation[sceneid, o][0]
            sn = obstacle_rotation[sceneid, o][1]
            pad = obstacle_pad[sceneid, o]  # a moving obstacle: its reach this increment
            ua = rot(pk - c, cs, sn)
            ub = rot(qk - c, cs, sn)
            # Cheap bound: the box of half-sides (u + rch, v + rch) holds every point within rch.
            if not hits_box(ua, ub, r[0] + rch + pad, r[1] + rch + pad):
                best = wp.min(best, rch)
                continue
            cl = segment_ellipse_clearance_cs(pk, qk, c, r, cs, sn)
            cl0 = cl[0] - pad
            best = wp.min(best, cl0)
            if cl0 < band and ncontact < NCONTACT_MAX:
                ncontact = keep_contact(scratch, sceneid, ncontact, k, cl[1] * lk, cl[2], cl[3], cl0)
        for wid in range(nw):
            cl = segment_segment_clearance(pk, qk, wall_start[sceneid, wid], wall_end[sceneid, wid])
            cl0 = cl[0] - wall_pad[sceneid, wid]
            best = wp.min(best, cl0)
            if cl0 < band and ncontact < NCONTACT_MAX:
                ncontact = keep_contact(scratch, sceneid, ncontact, k, cl[1] * lk, cl[2], cl[3], cl0)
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
                ncontact = keep_contact(scratch, sceneid, ncontact, k, se, ce[1], ce[2], ce[0])
        link_clearance_out[sceneid, k] = best
    return ncontact


@wp.func
def pair_contacts(
    model: Model,
    scratch: Scratch,
    angle: wp.array2d(dtype=wp.float64),
    sceneid: int,
    n: int,
    rch: wp.float64,
    band0: wp.float64,
    band1: wp.float64,
    fold_band: wp.float64,
    ncontact: int,
):
    """Self-contact at the increment's start (scratch.joint and scratch.direction of `angle`): every pair of
    non-neighbouring links (a, b), b >= a + 2, gets its exact distance where a cheap bound (the
    midpoints' distance less the half lengths) is under rch, else rch (a lower bound), in
    pair_dist[a n + b] (exact at t = 0); a soft contact for each pair closer than band0 +
    band1 max(l_a, l_b) (on link b: place along b, normal from a to b, distance; the other:
    (a, place along a)); and one for each neighbour pair whose turn is within fold_band of
    pi - FOLD_LIMIT (on link j, the pair j - 1, j: (sign of the turn, 0, 0, room in radians),
    other (CONTACT_FOLD, 0)). A pair already touching (distance 0) is the verifier's to report: it
    makes no contact and takes no room. Returns (contacts so far, smallest pair distance)."""
    link_length = model.link_length
    joint = scratch.joint
    direction = scratch.direction
    pair_dist = scratch.pair_dist
    pair_t = scratch.pair_t
    contact_link_out = scratch.contact_link
    contact_geom_out = scratch.contact_geom
    contact_other_out = scratch.contact_other
    zero = wp.float64(0.0)
    nc = ncontact
    worst = wp.float64(BIG)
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
    lim = FOLD_TURN
    for j in range(1, n):
        phi = wrap_turn(angle[sceneid, j] - angle[sceneid, j - 1])
        room = lim - wp.abs(phi)
        if room < fold_band and nc < NCONTACT_MAX:
            sgn = wp.float64(1.0)
            if phi < zero:
                sgn = wp.float64(-1.0)
            contact_link_out[sceneid, nc] = j
            contact_geom_out[sceneid, nc] = wp.vec4d(sgn, zero, zero, room)
            contact_other_out[sceneid, nc] = wp.vec2d(wp.float64(CONTACT_FOLD), zero)
            nc += 1
    return wp.vec2d(wp.float64(nc), worst)


@wp.func
def turn_link(
    model: Model,
    scratch: Scratch,
    angle: wp.array2d(dtype=wp.float64),
    sceneid: int,
    n: int,
    k: int,
    amount: wp.float64,
):
    """Add `amount` to link k's turn this increment, then recompute joints k + 1 .. n (the
    distal links translate)."""
    delta = scratch.delta
    joint = scratch.joint
    link_length = model.link_length
    delta[sceneid, k] = delta[sceneid, k] + amount
    for j in range(k, n):
        a = angle[sceneid, j] + delta[sceneid, j]
        joint[sceneid, j + 1] = joint[sceneid, j] + link_length[sceneid, j] * wp.vec2d(wp.cos(a), wp.sin(a))


@wp.func
def start_joints(model: Model, state: State, scratch: Scratch, sceneid: int, n: int, it: int):
    """The joints of the state at an increment's start, and no turn yet. scratch.direction[k] =
    (cos, sin) of angle[k], computed on a launch's first increment (it 0) and kept from the
    previous increment's end after it, is read wherever the angles are."""
    zero = wp.float64(0.0)
    angle = state.angle
    joint = scratch.joint
    direction = scratch.direction
    delta = scratch.delta
    link_length = model.link_length
    joint[sceneid, 0] = model.base[sceneid]
    for k in range(n):
        if it == 0:
            a = angle[sceneid, k]
            direction[sceneid, k] = wp.vec2d(wp.cos(a), wp.sin(a))
        joint[sceneid, k + 1] = joint[sceneid, k] + link_length[sceneid, k] * direction[sceneid, k]
        delta[sceneid, k] = zero
