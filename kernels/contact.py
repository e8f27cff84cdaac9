"""The contact layers after settling (paper §2.2, eqs 12-14; docs/method.md, The controller).

- Contact.NONE and Contact.PAPER (`settle_links`): settling link by link, proximal first (eq
  6); for the paper, the margin m_k of eq 13 (m_k = clamp(d_theta l_t, m_min, m_max), and
  where d_theta l_t exceeds m_max link k turns by m_max / l_t instead: "slows down as the
  device extends"), detection on the settled position against the margins (`margin_hit`),
  ELLIPSE (`ellipse_side`: toward the side of the chord with less ellipse, eq 12) and BACK
  (eq 14 as docs/method.md reads it), bounded by a counter (§4.1.2).
- Contact.SLIDE (`find_contacts`, `project`): each link whose true clearance to something is
  under the activation distance contributes a linear constraint "this clearance may shrink at
  most to m_min"; the proposal is projected onto those half-spaces (cyclic projections,
  clipped to a per-link cap), so a link meeting an obstacle slides along it and proximal links
  move too (the paper's moving pivot, §4.2).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools

import warp as wp
from manip.kernels import MODULE_OPTIONS, propose
from manip.kernels.chain import chain_clearance, pair_contacts, turn_link
from manip.kernels.geometry import (
    BIG,
    envelope_clearance,
    hits_unit_disk,
    rot,
    segment_ellipse_clearance_cs,
    segment_segment_clearance,
)
from manip.kernels.types import (
    CONTACT_FOLD,
    CONTACT_SCENE,
    Contact,
    DisableBit,
    EnableBit,
    MarginShape,
    Model,
    OptionData,
    Scratch,
    State,
    bit,
    link_bit,
)

wp.set_module_options(MODULE_OPTIONS)


@wp.func
def ellipse_side(p: wp.vec2d, q: wp.vec2d, center: wp.vec2d, radii: wp.vec2d, angle: wp.float64):
    """The paper's ELLIPSE rule (§2.2, Fig. 5) for a link pq whose line cuts the ellipse:
    from the chord's midpoint h (eq 12) the perpendicular meets the ellipse at m (left of the
    link) and n (right); +1 (turn counter-clockwise, toward m) when |hm| < |hn|, else -1."""
    c = wp.cos(angle)
    s = wp.sin(angle)
    a = rot(p - center, c, s)
    b = rot(q - center, c, s)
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
    left = rot(wp.vec2d(-dw[1], dw[0]), c, s)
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
def away(left: wp.vec2d, normal: wp.vec2d):
    """+1 (turn counter-clockwise) where the link's left side faces along the normal, else -1."""
    if wp.dot(left, normal) < wp.float64(0.0):
        return wp.float64(-1.0)
    return wp.float64(1.0)


@wp.func
def margin_hit(
    model: Model,
    sceneid: int,
    p: wp.vec2d,
    q: wp.vec2d,
    u: wp.vec2d,
    m: wp.float64,
    margin_shape: int,
    nobs: int,
    nw: int,
    size: wp.vec2d,
):
    """The paper's detection (§2.2) of link pq (direction u) against the margins: the first
    obstacle, wall or envelope edge within margin m, and ELLIPSE's turn away from it.
    Returns vec2d(1 on a hit else 0, +1 to turn counter-clockwise / -1 clockwise)."""
    obstacle_center = model.obstacle_center
    obstacle_radii = model.obstacle_radii
    obstacle_angle = model.obstacle_angle
    obstacle_rotation = model.obstacle_rotation
    wall_start = model.wall_start
    wall_end = model.wall_end
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    left = wp.vec2d(-u[1], u[0])
    for o in range(nobs):
        r = obstacle_radii[sceneid, o]
        c = obstacle_center[sceneid, o]
        ang = obstacle_angle[sceneid, o]
        cs = obstacle_rotation[sceneid, o][0]
        sn = obstacle_rotation[sceneid, o][1]
        if margin_shape == wp.static(int(MarginShape.GROWN)):
            # margin ellipse (u + m, v + m), the paper's; the chord rule decides the side
            rm = wp.vec2d(r[0] + m, r[1] + m)
            ua = rot(p - c, cs, sn)
            ub = rot(q - c, cs, sn)
            if hits_unit_disk(wp.vec2d(ua[0] / rm[0], ua[1] / rm[1]), wp.vec2d(ub[0] / rm[0], ub[1] / rm[1])):
                return wp.vec2d(one, wp.float64(ellipse_side(p, q, c, rm, ang)))
        else:
            # a true gap m: turn the way the nearest point's normal points
            cl = segment_ellipse_clearance_cs(p, q, c, r, cs, sn)
            if cl[0] < m:
                return wp.vec2d(one, away(left, wp.vec2d(cl[2], cl[3])))
    for wid in range(nw):
        cl = segment_segment_clearance(p, q, wall_start[sceneid, wid], wall_end[sceneid, wid])
        if cl[0] < m:
            return wp.vec2d(one, away(left, wp.vec2d(cl[2], cl[3])))
    ce = envelope_clearance(q, size)
    if ce[0] < m:
        return wp.vec2d(one, away(left, wp.vec2d(ce[1], ce[2])))
    return wp.vec2d(zero, zero)


@wp.func
def _contact_gain(
    model: Model,
    scratch: Scratch,
    sceneid: int,
    i: int,
    j: int,
    cg: wp.vec4d,
):
    """d(clearance of contact cg on link j) / d(theta_i), i <= j: the contact point's velocity
    along the contact normal per unit turn of link i (arm l_i, or the place along link j)."""
    ui = scratch.direction[sceneid, i]
    arm = model.link_length[sceneid, i]
    if i == j:
        arm = cg[0]
    return arm * (-ui[1] * cg[1] + ui[0] * cg[2])


@wp.func
def any_gain(
    model: Model,
    scratch: Scratch,
    sceneid: int,
    i: int,
    j: int,
    cg: wp.vec4d,
    kind: int,
    place: wp.float64,
):
    """d(contact's clearance) / d(theta_i), i <= j, for every kind of contact on link j:
    CONTACT_SCENE, an obstacle, wall or the envelope (`_contact_gain`); kind a >= 0, link a's
    point at `place` along it, so links before a move both points alike and only links a .. j
    count (link a with the arm l_a - place); CONTACT_FOLD, the fold between links j - 1 and j,
    cg[0] the sign of their turn (a clearance in radians)."""
    if kind == CONTACT_SCENE:
        return _contact_gain(model, scratch, sceneid, i, j, cg)
    if kind == CONTACT_FOLD:
        if i == j:
            return -cg[0]
        if i == j - 1:
            return cg[0]
        return wp.float64(0.0)
    if i < kind:
        return wp.float64(0.0)
    ui = scratch.direction[sceneid, i]
    arm = model.link_length[sceneid, i]
    if i == kind:
        arm = model.link_length[sceneid, i] - place
    if i == j:
        arm = cg[0]
    return arm * (-ui[1] * cg[1] + ui[0] * cg[2])


@wp.func
def find_contacts(
    model: Model,
    opt: OptionData,
    state: State,
    scratch: Scratch,
    sceneid: int,
    n: int,
    band: int,
):
    """Exact clearance of every link at the start of the increment within rch, a bound beyond
    (safe whatever rch is: it only decides how much conservative advancement must do), where
    rch covers what this increment's proposal could use and the contact band. With `band`
    (slide), the soft contacts within 2 m_max + 4 d_theta cap l_k of link k and, with
    self-contact, between links. Returns (rch, dprop: the most any point of the proposal
    moves, contacts found, the least clearance, the least clearance or pair distance)."""
    zero = wp.float64(0.0)
    m_max = model.margin[sceneid][1]
    capr = opt.cap * model.step[sceneid]
    link_length = model.link_length
    reach = model.reach
    angle = state.angle
    delta = scratch.delta
    link_clearance = scratch.link_clearance
    contact_other = scratch.contact_other
    self_contact = bit(opt.enable, wp.static(int(EnableBit.SELF_CONTACT)))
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
    # Soft contacts within 2 m_max + 4 d_theta cap l_k of link k (slide mode).
    cband0 = zero
    cband1 = zero
    if band == 1:
        cband0 = wp.float64(2.0) * m_max
        cband1 = wp.float64(4.0) * capr
    ncontact = chain_clearance(model, scratch, angle, sceneid, 1, zero, rch, cband0, cband1, 0, n, 0)
    worst = wp.float64(BIG)
    for k in range(n):
        worst = wp.min(worst, link_clearance[sceneid, k])
    roomiest = worst  # what the stride may use: obstacles and, with self-contact, links
    if self_contact == 1:
        # (dprop bounds how far any point moves relative to any other, too)
        for ci in range(ncontact):
            contact_other[sceneid, ci] = wp.vec2d(wp.float64(CONTACT_SCENE), zero)
        pc = pair_contacts(
            model, scratch, angle, sceneid, n, rch, cband0, cband1, wp.float64(2.0) * cband1, ncontact
        )
        ncontact = int(pc[0])
        roomiest = wp.min(worst, pc[1])
    return rch, dprop, ncontact, worst, roomiest


@wp.func
def project(
    model: Model,
    opt: OptionData,
    scratch: Scratch,
    sceneid: int,
    n: int,
    ncontact: int,
    approach: bool,
    grow: wp.float64,
):
    """The slide projection: the proposal projected onto {g . delta >= -(c - m_min)} for every
    contact (cyclic projections, each link's turn clipped to cap d_theta times the stride's
    growth). With renorm, the projected step is scaled back so its largest turn is d_theta
    (times the growth) and projected again: full speed along the contacts. Returns
    (corrections, links moved as a bit mask)."""
    zero = wp.float64(0.0)
    dtheta = model.step[sceneid]
    m_min = model.margin[sceneid][0]
    delta = scratch.delta
    contact_link = scratch.contact_link
    contact_geom = scratch.contact_geom
    contact_other = scratch.contact_other
    nsweep = opt.nsweep
    renorm = bit(opt.enable, wp.static(int(EnableBit.RENORM)))
    self_contact = bit(opt.enable, wp.static(int(EnableBit.SELF_CONTACT)))
    shortcuts = 1 - bit(opt.disable, wp.static(int(DisableBit.LAZY)))
    capg = opt.cap * model.step[sceneid] * grow
    corrections = int(0)
    moved_links = int(0)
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
                kind = int(CONTACT_SCENE)
                place = zero
                if self_contact == 1:
                    other = contact_other[sceneid, ci]
                    kind = int(other[0])
                    place = other[1]
                    if kind == CONTACT_FOLD:
                        bound = -cg[3]  # a fold's room may all be used
                dot = zero
                gg = zero
                for i in range(j + 1):
                    gi = any_gain(model, scratch, sceneid, i, j, cg, kind, place)
                    dot += gi * delta[sceneid, i]
                    gg += gi * gi
                if dot < bound and gg > zero:
                    f = (bound - dot) / gg
                    corrections += 1
                    changed = 1
                    last = ci
                    moved_links = moved_links | link_bit(j)
                    for i in range(j + 1):
                        gi = any_gain(model, scratch, sceneid, i, j, cg, kind, place)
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
    return corrections, moved_links


@wp.func
def back_off(
    model: Model,
    opt: OptionData,
    scratch: Scratch,
    angle: wp.array2d(dtype=wp.float64),
    sceneid: int,
    n: int,
    k: int,
    u: wp.vec2d,
    corr: wp.float64,
    dk: wp.float64,
    m: wp.float64,
):
    """BACK (eq 14 as docs/method.md reads it), after ELLIPSE turned link k (direction u before
    it) by the correction corr: the tip moved by corr about the link's own length. The most
    distal link turns back so the tip moves back by that displacement (at most cap d_theta),
    then the distal links, from the most distal start on, each within margin m of something
    turned away from it by dk l_k / l_j (at most cap d_theta), back_limit turns at most.
    Returns (corrections, links moved as a bit mask)."""
    size = model.envelope_size[sceneid]
    capr = opt.cap * model.step[sceneid]
    nobs = int(model.nobstacle[sceneid])
    nw = int(model.nwall[sceneid])
    margin_shape = opt.margin_shape
    back_limit = opt.back_limit
    link_length = model.link_length
    joint = scratch.joint
    delta = scratch.delta
    corrections = int(0)
    moved_links = int(0)
    lever = link_length[sceneid, k]
    if k + 1 < n:
        # The most distal link turns back so the tip moves back by the displacement the
        # correction gave it: eq 14's dtheta_k l_t / l_n where link n is parallel to that
        # displacement's normal, and in general its projection (least tip error with link n
        # alone).
        ln = link_length[sceneid, n - 1]
        lever_dir = u
        shift = (corr * lever) * wp.vec2d(-lever_dir[1], lever_dir[0])
        an = angle[sceneid, n - 1] + delta[sceneid, n - 1]
        dn = -wp.dot(shift, wp.vec2d(-wp.sin(an), wp.cos(an))) / ln
        dn = wp.clamp(dn, -capr, capr)
        delta[sceneid, n - 1] = delta[sceneid, n - 1] + dn
    count = int(0)
    for start in range(n - 1, k, -1):
        for j in range(start, n):
            if count >= back_limit:
                continue
            pj = joint[sceneid, j]
            aj = angle[sceneid, j] + delta[sceneid, j]
            lj = link_length[sceneid, j]
            uj = wp.vec2d(wp.cos(aj), wp.sin(aj))
            qj = pj + lj * uj
            jfound = margin_hit(model, sceneid, pj, qj, uj, m, margin_shape, nobs, nw, size)
            jhit = int(jfound[0])
            jside = jfound[1]
            if jhit == 1:
                count += 1
                corrections += 1
                moved_links = moved_links | link_bit(j)
                dj = wp.min(dk * lever / lj, capr)
                turn_link(model, scratch, angle, sceneid, n, j, jside * dj)
    return corrections, moved_links


@functools.cache
def settle_links_func(scalar_name: str, contact: Contact):
    """`settle_links` for one field dtype and contact layer (NONE or PAPER)."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]
    settle_turn = propose.field_funcs(scalar_name).settle_turn

    @wp.func
    def settle_links(
        model: Model,
        opt: OptionData,
        state: State,
        scratch: Scratch,
        sceneid: int,
        n: int,
        phi: wp.array4d(dtype=scalar),
        nlane: int,
    ):
        """Settling link by link, proximal first (eq 6, `settle_turn`), each link d_theta in the
        sense of tau; with the paper's layer (Contact.PAPER) the margin m_k of eq 13, detection
        on the settled position, ELLIPSE's turn the other way on a hit and BACK over the distal
        links (`back_off`). Returns (pulled, corrections, links moved as a bit mask, the largest
        margin used)."""
        groupid = sceneid // nlane
        lane = sceneid % nlane
        h = model.grid_spacing[sceneid]
        shape = model.grid_shape[sceneid]
        size = model.envelope_size[sceneid]
        dtheta = model.step[sceneid]
        m_min = model.margin[sceneid][0]
        m_max = model.margin[sceneid][1]
        ncontrol = int(model.control_points[sceneid])
        nobs = int(model.nobstacle[sceneid])
        nw = int(model.nwall[sceneid])
        link_length = model.link_length
        angle = state.angle
        joint = scratch.joint
        delta = scratch.delta
        margin_shape = opt.margin_shape
        back = 1 - bit(opt.disable, wp.static(int(DisableBit.BACK)))
        pulled = int(0)
        corrections = int(0)
        moved_links = int(0)
        margin_used = model.margin[sceneid][0]
        for k in range(n):
            pk = joint[sceneid, k]
            a = angle[sceneid, k] + delta[sceneid, k]
            lk = link_length[sceneid, k]
            u = wp.vec2d(wp.cos(a), wp.sin(a))
            lt = wp.length(joint[sceneid, n] - pk)
            dk = dtheta
            m = m_min
            if wp.static(contact == Contact.PAPER):
                # Eq 13: margin from the largest displacement this link's turn can cause.
                if lt * dtheta > m_max:
                    dk = m_max / lt
                m = wp.clamp(lt * dtheta, m_min, m_max)
                margin_used = wp.max(margin_used, m)
            turn, turned = settle_turn(phi, groupid, lane, h, shape, pk, u, lk, ncontrol, dk)
            if turned == 1:
                pulled = 1
            if wp.static(contact == Contact.PAPER):
                # Detect on the settled position; ELLIPSE turns the link the other way.
                a2 = a + turn
                q = pk + lk * wp.vec2d(wp.cos(a2), wp.sin(a2))
                found = margin_hit(model, sceneid, pk, q, u, m, margin_shape, nobs, nw, size)
                hit = int(found[0])
                side = found[1]
                if hit == 1:
                    repulse = side * dk
                    corrections += 1
                    moved_links = moved_links | link_bit(k)
                    corr = repulse - turn
                    turn = repulse
                    turn_link(model, scratch, angle, sceneid, n, k, turn)
                    if back != 0:
                        nback, back_moved = back_off(
                            model, opt, scratch, angle, sceneid, n, k, u, corr, dk, m
                        )
                        corrections += nback
                        moved_links = moved_links | back_moved
                    continue
            turn_link(model, scratch, angle, sceneid, n, k, turn)
        return pulled, corrections, moved_links, margin_used

    return settle_links
