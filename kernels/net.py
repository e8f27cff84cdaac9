"""The safety net: conservative advancement along the increment's straight path
(docs/method.md, The controller).

A whole increment moves every point of link j by at most D_j = sum_{i<j} l_i |dtheta_i| +
l_j |dtheta_j| along the straight joint-space path. From t (start 0) the increment may advance
to t + a with a D_j <= net_room c_j(t) for every link (net_room 1/2 by default, at most 1),
c_j(t) link j's exact clearance at t less a floor of m_min / 2 (so the gap never shrinks to
rounding: a Zeno approach would); clearances are recomputed there, up to `nadvance` times; the
increment stops where t got to (1 when the way is clear). So no motion between two states can
reach a true obstacle (a proof, checked again by kernels/verify.py). With self-contact the
same holds between every two non-neighbouring links on their relative motion, and
neighbours stop FOLD_LIMIT short of folded onto each other.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.chain import FOLD_TURN, chain_clearance
from manip.kernels.geometry import segment_segment_clearance, wrap_turn
from manip.kernels.types import DisableBit, EnableBit, Model, OptionData, Scratch, State, bit

wp.set_module_options(MODULE_OPTIONS)

MOVING_FLOOR_SHARE = wp.constant(wp.float64(1e-3))
"""The least share of its floor the net keeps in a moving scene: the floor falls to half the worst
clearance, so that a link an obstacle came near may still move, but never below this share of
the static floor, so that no link creeps toward a wall or the envelope by halves until a
rounding makes it touch."""
MOVING_ADVANCE = wp.constant(16)
"""Advancement steps an increment at least in a moving scene: a link an obstacle came near
starts with little room, and each step away from it doubles the room about (the step from t is
bounded by the clearance at t), so a retreat needs more steps than an approach allows."""


@wp.func
def pair_candidates(
    model: Model,
    opt: OptionData,
    scratch: Scratch,
    sceneid: int,
    n: int,
    rch: wp.float64,
    floor: wp.float64,
):
    """Self-contact: the pairs that may limit a step, into scratch.pair_cand as (pair, rel).
    Links ia and ib (ib >= ia + 2) move apart or together by at most rel = sum_{i=ia..ib} l_i
    |dtheta_i| per unit t (the links before ia move both alike), so at any t <= 1 a pair's
    step may use at least net_room (d - rel - floor) / rel of its distance d less the floor;
    where that is 1 or more it never limits. Returns how many."""
    zero = wp.float64(0.0)
    link_length = model.link_length
    delta = scratch.delta
    pair_dist = scratch.pair_dist
    pair_cand = scratch.pair_cand
    net_room = opt.net_room
    npc = int(0)
    for ib in range(2, n):
        rel = link_length[sceneid, ib] * wp.abs(delta[sceneid, ib])
        rel += link_length[sceneid, ib - 1] * wp.abs(delta[sceneid, ib - 1])
        for aa in range(ib - 1):
            ia = ib - 2 - aa
            rel += link_length[sceneid, ia] * wp.abs(delta[sceneid, ia])
            pd = pair_dist[sceneid, ia * n + ib]
            if pd > zero and rel > zero:
                if net_room * (wp.min(pd, rch) - rel - floor) < rel:
                    pair_cand[sceneid, npc] = wp.vec2d(wp.float64(ia * n + ib), rel)
                    npc += 1
    return npc


@wp.func
def pair_distance_at(
    model: Model,
    state: State,
    scratch: Scratch,
    sceneid: int,
    n: int,
    t: wp.float64,
    pair: int,
    joints_at_t: int,
):
    """The distance of pair (ia, ib) = (pair // n, pair % n), exact at t, into scratch.pair_dist
    and pair_t; the joints up to ib + 1 at t computed where not yet (joints 0 .. joints_at_t
    are). Returns the joints computed at t now."""
    base = model.base
    link_length = model.link_length
    angle = state.angle
    joint = scratch.joint
    delta = scratch.delta
    ia = pair // n
    ib = pair % n
    if joints_at_t == 0:
        joint[sceneid, 0] = base[sceneid]
    for k in range(joints_at_t, ib + 1):
        ak = angle[sceneid, k] + t * delta[sceneid, k]
        joint[sceneid, k + 1] = joint[sceneid, k] + link_length[sceneid, k] * wp.vec2d(wp.cos(ak), wp.sin(ak))
    pcl = segment_segment_clearance(
        joint[sceneid, ib],
        joint[sceneid, ib + 1],
        joint[sceneid, ia],
        joint[sceneid, ia + 1],
    )
    scratch.pair_dist[sceneid, pair] = pcl[0]
    scratch.pair_t[sceneid, pair] = t
    return wp.max(joints_at_t, ib + 1)


@wp.func
def fold_scale(state: State, scratch: Scratch, sceneid: int, n: int, scale: wp.float64):
    """Self-contact: neighbours' turns are linear in t: the scale, cut where one reaches
    pi - FOLD_LIMIT."""
    zero = wp.float64(0.0)
    angle = state.angle
    delta = scratch.delta
    fold_lim = FOLD_TURN
    for j in range(1, n):
        turn_j = wrap_turn(angle[sceneid, j] - angle[sceneid, j - 1])
        dturn_j = delta[sceneid, j] - delta[sceneid, j - 1]
        if (turn_j >= zero and dturn_j > zero) or (turn_j < zero and dturn_j < zero):
            scale = wp.min(scale, wp.max((fold_lim - wp.abs(turn_j)) / wp.abs(dturn_j), zero))
    return scale


@wp.func
def link_step(
    model: Model,
    opt: OptionData,
    scratch: Scratch,
    sceneid: int,
    n: int,
    t: wp.float64,
    rch: wp.float64,
    floor: wp.float64,
):
    """The longest step from t (at most to 1) that the links' room allows: link k's points move
    at most D_k = sum_{i<k} l_i |dtheta_i| + l_k |dtheta_k| per unit t, and may use net_room of
    its clearance at t (exact where computed at t, else the bound from where it was) less
    the floor. Returns (the step, the link that limits it, -1: none)."""
    zero = wp.float64(0.0)
    link_length = model.link_length
    delta = scratch.delta
    link_clearance = scratch.link_clearance
    clearance_t = scratch.clearance_t
    net_room = opt.net_room
    step_t = wp.float64(1.0) - t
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
    return step_t, limit


@wp.func
def advance(
    model: Model,
    opt: OptionData,
    state: State,
    scratch: Scratch,
    sceneid: int,
    n: int,
    rch: wp.float64,
    worst: wp.float64,
):
    """The safety net: how far along the increment's straight path (0 .. 1) the arm may go.
    `worst`: the least link clearance at the increment's start; in a moving scene (clearances
    less the pads, kernels/chain.py) the floor is at most half of it (and at least
    MOVING_FLOOR_SHARE of the static floor), so a link an obstacle came near may still move
    (away, as the contacts push it). Returns the scale."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    net_floor = model.net_floor
    angle = state.angle
    clearance_t = scratch.clearance_t
    pair_dist = scratch.pair_dist
    pair_t = scratch.pair_t
    nadvance = opt.nadvance
    net_room = opt.net_room
    self_contact = bit(opt.enable, wp.static(int(EnableBit.SELF_CONTACT)))
    shortcuts = 1 - bit(opt.disable, wp.static(int(DisableBit.LAZY)))
    # Lazily: a link's clearance at t is at least its exact clearance at the t' it was
    # last computed (capped at rch, as the bound beyond rch is), less (t - t') D_k, for
    # D_k bounds its points' motion per unit t. Each step takes the least room over
    # these bounds, and where the link that limits it is only bounded, computes that
    # link exactly at t and takes the least again, until the limiting link's value is
    # exact: the step of computing every link at t, for one or two links' work.
    t = wp.float64(0.0)
    floor = net_floor[sceneid]
    if model.world.moving[sceneid] != 0:
        floor = wp.max(wp.min(floor, wp.float64(0.5) * worst), MOVING_FLOOR_SHARE * floor)
        nadvance = wp.max(nadvance, MOVING_ADVANCE)
    for k in range(n):
        clearance_t[sceneid, k] = zero
    pair_cand = scratch.pair_cand
    nprobe = n + 1
    npc = int(0)
    if self_contact == 1:
        nprobe += (n - 1) * (n - 2) // 2
        npc = pair_candidates(model, opt, scratch, sceneid, n, rch, floor)
    for _adv in range(nadvance):
        step_t = one - t
        joints_at_t = int(0)  # joints 0 .. joints_at_t at this t are computed
        for _probe in range(nprobe):
            step_t, limit = link_step(model, opt, scratch, sceneid, n, t, rch, floor)
            limit_pair = int(-1)
            for pci in range(npc):  # each candidate pair's room: its distance less the floor
                cand = pair_cand[sceneid, pci]
                pidx = int(cand[0])
                rel = cand[1]
                pd = pair_dist[sceneid, pidx]
                tp = pair_t[sceneid, pidx]
                if tp != t:
                    pd = wp.min(pd, rch) - (t - tp) * rel
                sk = net_room * wp.max(pd - floor, zero) / rel
                if sk < step_t:
                    step_t = sk
                    limit = -1
                    limit_pair = pidx
            if limit_pair >= 0:
                if pair_t[sceneid, limit_pair] == t:
                    break
                # the limiting pair's distance, exact at t
                joints_at_t = pair_distance_at(model, state, scratch, sceneid, n, t, limit_pair, joints_at_t)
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
            chain_clearance(model, scratch, angle, sceneid, 0, t, rch, zero, zero, first, last, have)
            joints_at_t = wp.max(joints_at_t, last)
            for k in range(first, last):
                clearance_t[sceneid, k] = t
        t = t + step_t
        if t >= one:
            t = one
            break
    scale = t
    if self_contact == 1:
        scale = fold_scale(state, scratch, sceneid, n, scale)
    return scale
