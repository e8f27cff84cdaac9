"""What an increment proposes before any contact is seen (paper §1.4, eq 6; docs/method.md, The controller).

- settling (eq 6): n_c control points along each link; tau = sum_i sin(beta_i) i / n_c with
  beta_i the angle from the link to the field's descent direction (`torque`);
- descent: minus the gradient of the control points' route distance -ln|phi| (tip weighted),
  and follow-the-leader, each joint pulled toward the tip's own past path (`follow_targets`);
- the final approach: the tip straight to the goal;
- the shake: random pushes in joint space out of a local minimum;
- the stride: a longer step where the arm is clear.

The field's samplers and the proposals that read the field are built per field dtype
(`field_funcs`, `proposal_funcs`).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools
from types import SimpleNamespace

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels import field as field_kernels
from manip.kernels.geometry import BIG
from manip.kernels.types import Model, OptionData, Proposal, Scratch, State

wp.set_module_options(MODULE_OPTIONS)

NPATH = 2048
"""Tip-path points kept per scene for the follow proposal (a ring; a point every half cell)."""


@wp.func
def follow_targets(model: Model, state: State, scratch: Scratch, sceneid: int, n: int):
    """Follow-the-leader targets: joint n (the tip) stays where it is; joint j's target is the
    point at chord l_j from joint j + 1's target toward the first point of the tip's past path
    (walking back from the newest) that lies at least l_j from it. Returns how many joints
    below the tip have a target (the path may be shorter than the arm)."""
    tip_path = state.tip_path
    tip_count = state.tip_count
    joint = scratch.joint
    link_length = model.link_length
    target_out = scratch.target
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


@wp.func
def shake_window(opt: OptionData, state: State, sceneid: int):
    """The shake (slide): after shake_after increments without progress, push for shake_len
    increments along one random direction in joint space (seeded by the scene and the
    window, so a run is the same in any batch), then descend again, alternating; with
    shake_grow > 1 each window (and the descent after it) that many times longer than the one
    before. Returns (1 while shaking else 0, the window)."""
    one = wp.float64(1.0)
    shake_len = opt.shake_len
    shake_after = opt.shake_after
    shake_grow = opt.shake_grow
    increments = state.increments
    best_at = state.best_at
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
    return shaking, window


@wp.func
def approach_step(
    model: Model,
    scratch: Scratch,
    sceneid: int,
    n: int,
    tip: wp.vec2d,
):
    """The final approach: the minimum-norm joint step moving the tip straight to the goal, its
    largest turn at most d_theta."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    g = model.goal[sceneid]
    dtheta = model.step[sceneid]
    link_length = model.link_length
    direction = scratch.direction
    delta = scratch.delta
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


@wp.func
def shake_step(
    model: Model,
    opt: OptionData,
    state: State,
    scratch: Scratch,
    sceneid: int,
    n: int,
    window: int,
):
    """The shake: every link turned by up to d_theta along a random direction in joint space,
    seeded by the scene itself (its base and goal) and the window, never by its place in a
    batch. Returns 1 (the arm is pulled)."""
    one = wp.float64(1.0)
    g = model.goal[sceneid]
    dtheta = model.step[sceneid]
    base = model.base
    best_at = state.best_at
    delta = scratch.delta
    shake_seed = opt.shake_seed
    pulled = int(0)
    # seeded by the scene itself (its base and goal), never by its place in a batch
    key = int(wp.floor(wp.abs(g[0]) * wp.float64(977.0) + wp.abs(base[sceneid][1]) * wp.float64(613.0)))
    rng = wp.rand_init(shake_seed, (key % 1000003) * 131 + best_at[sceneid] * 17 + window)
    for k in range(n):
        delta[sceneid, k] = dtheta * (wp.float64(2.0) * wp.float64(wp.randf(rng)) - one)
    pulled = 1
    return pulled


@wp.func
def stride_growth(
    model: Model,
    opt: OptionData,
    scratch: Scratch,
    sceneid: int,
    n: int,
    dprop: wp.float64,
    roomiest: wp.float64,
):
    """Stride: where every link's clearance, less m_min, is at least 4 times the most any point
    of the step moves (dprop), the step grows, to at most `stride` times. The clearances are
    exact within rch and rch beyond (a lower bound), so a step grows at most to
    (rch - m_min) / 4. Returns the growth (1: none)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    m_min = model.margin[sceneid][0]
    stride = opt.stride
    delta = scratch.delta
    grow = one
    if dprop > zero:
        grow = wp.clamp(wp.float64(0.25) * (roomiest - m_min) / dprop, one, stride)
        if grow > one:
            for k in range(n):
                delta[sceneid, k] = delta[sceneid, k] * grow
    return grow


@functools.cache
def field_funcs(scalar_name: str):
    """The field's samplers for one dtype: descent direction, log gradient, route depth, and
    eq 6's torque."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]

    bilinear = field_kernels.relax_kernels(scalar_name).bilinear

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
        return wp.float64(BIG)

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

    @wp.func
    def settle_turn(
        phi: wp.array4d(dtype=scalar),
        groupid: int,
        lane: int,
        h: wp.float64,
        shape: wp.vec2i,
        p: wp.vec2d,
        u: wp.vec2d,
        length: wp.float64,
        ncontrol: int,
        dk: wp.float64,
    ):
        """Settling one link (eq 6): its turn dk in the sense of tau (`torque` of the link from p
        along u), 0 where |tau| <= 1e-12. Returns (the turn, 1 where it turns else 0)."""
        tau = torque(phi, groupid, lane, h, shape, p, u, length, ncontrol)
        if tau > wp.float64(1e-12):
            return dk, int(1)
        if tau < wp.float64(-1e-12):
            return -dk, int(1)
        return wp.float64(0.0), int(0)

    return SimpleNamespace(
        descent=descent,
        log_gradient=log_gradient,
        route_depth=route_depth,
        torque=torque,
        settle_turn=settle_turn,
    )


@functools.cache
def proposal_funcs(scalar_name: str):
    """The proposals that read the field, for one dtype: descent (and follow) and settling."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]
    f = field_funcs(scalar_name)
    log_gradient = f.log_gradient
    settle_turn = f.settle_turn

    @wp.func
    def descent_step(
        model: Model,
        opt: OptionData,
        state: State,
        scratch: Scratch,
        sceneid: int,
        n: int,
        phi: wp.array4d(dtype=scalar),
        nlane: int,
    ):
        """Descent (Proposal.DESCENT, FOLLOW): minus the gradient of E, the control points' route
        distance U = -ln|phi| (nats) plus tip_weight U(tip), over every absolute angle, the
        largest turn d_theta; FOLLOW adds follow_weight sum_j |p_j - q_j|^2 / (2 l_j^2), each
        joint pulled toward its target on the tip's past path. Returns 1 where anything pulls."""
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        groupid = sceneid // nlane
        lane = sceneid % nlane
        h = model.grid_spacing[sceneid]
        shape = model.grid_shape[sceneid]
        dtheta = model.step[sceneid]
        ncontrol = int(model.control_points[sceneid])
        link_length = model.link_length
        joint = scratch.joint
        direction = scratch.direction
        delta = scratch.delta
        target = scratch.target
        tip_weight = opt.tip_weight
        follow_weight = opt.follow_weight
        proposal = opt.proposal
        pulled = int(0)
        # Descent: the gradient of E = sum over control points of U = -ln|phi| (a
        # route distance in nats) plus tip_weight U(tip), over every absolute angle,
        # scaled so the largest turn is d_theta.
        # dE/dtheta_j = l_j u_j^perp . (sum of forces on links after j) + torque on j
        # Follow (Proposal.FOLLOW) adds follow_weight sum_j |p_j - q_j|^2 / (2 l_j^2): each
        # joint pulled toward the tip's own past path, at chord l_j behind the next
        # joint's place on it (follow-the-leader, as snake-arm controllers do).
        ntarget = int(0)
        if proposal == wp.static(int(Proposal.FOLLOW)):
            ntarget = follow_targets(model, state, scratch, sceneid, n)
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
        return pulled

    @wp.func
    def settle_step(
        model: Model,
        opt: OptionData,
        state: State,
        scratch: Scratch,
        sceneid: int,
        n: int,
        phi: wp.array4d(dtype=scalar),
        nlane: int,
    ):
        """Settling as a slide proposal (Proposal.SETTLE, eq 6): each link d_theta in the sense of
        tau (`settle_turn`), proximal first, each from where the ones before put it. Returns 1
        where any turns."""
        groupid = sceneid // nlane
        lane = sceneid % nlane
        h = model.grid_spacing[sceneid]
        shape = model.grid_shape[sceneid]
        dtheta = model.step[sceneid]
        ncontrol = int(model.control_points[sceneid])
        base = model.base
        link_length = model.link_length
        angle = state.angle
        direction = scratch.direction
        delta = scratch.delta
        pulled = int(0)
        # Settling, proximal first, each link from where the ones before put it.
        pk = base[sceneid]
        for k in range(n):
            a = angle[sceneid, k]
            lk = link_length[sceneid, k]
            u = direction[sceneid, k]
            dk, turned = settle_turn(phi, groupid, lane, h, shape, pk, u, lk, ncontrol, dtheta)
            if turned == 1:
                pulled = 1
            delta[sceneid, k] = dk
            a2 = a + dk
            pk = pk + lk * wp.vec2d(wp.cos(a2), wp.sin(a2))
        return pulled

    @wp.func
    def slide_step(
        model: Model,
        opt: OptionData,
        state: State,
        scratch: Scratch,
        sceneid: int,
        n: int,
        phi: wp.array4d(dtype=scalar),
        nlane: int,
        tip: wp.vec2d,
        approach: bool,
        shaking: int,
        window: int,
    ):
        """A slide increment's proposal: the final approach within its radius, the shake while
        shaking, else descent (Proposal.DESCENT, FOLLOW) or settling (Proposal.SETTLE). Returns
        1 where the arm is pulled (the final approach: 0)."""
        pulled = int(0)
        if approach:
            approach_step(model, scratch, sceneid, n, tip)
        elif shaking == 1:
            pulled = shake_step(model, opt, state, scratch, sceneid, n, window)
        elif opt.proposal >= wp.static(int(Proposal.DESCENT)):
            pulled = descent_step(model, opt, state, scratch, sceneid, n, phi, nlane)
        else:
            pulled = settle_step(model, opt, state, scratch, sceneid, n, phi, nlane)
        return pulled

    return SimpleNamespace(descent_step=descent_step, settle_step=settle_step, slide_step=slide_step)
