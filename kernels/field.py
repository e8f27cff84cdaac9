"""Laplacian potential field (paper §1.3, eqs 4-5; docs/method.md, The field), batched over scenes.

Layout: scenes are packed in groups of `nlane` lanes (8 for float64, 16 for float32), and a
field cell holds one small vector with the value of that cell in each lane's scene:
`phi[groupid, i, j][lane]`. One Warp thread relaxes one group, so the compiler turns every
stencil update into SIMD work across scenes; on these CPUs this ran about 5x faster than one
scalar thread per scene (tools/bench_field.py). Lanes never mix: lane k of a group does the
same arithmetic whatever the other lanes hold, so a scene's field is bit-identical whatever
batch it is solved in.

Stages, each a public host function:
- `rasterize`: Dirichlet cells (envelope edge, inside ellipses, walls and sub-cell-thin
  ellipses that a grid edge would otherwise cross) held at 0, the goal cell at the caller's
  value (manip.scene.files.GOAL_VALUE, -2^126).
- `relax_fixed`: the paper's fixed sweep count, as in-place Gauss-Seidel sweeps that
  alternate +x+y, -x-y, +x-y, -x+y (docs/method.md, The field: a value crosses the grid within one sweep).
- `relax_converge`: red-black SOR for the bulk until a lane's worst residual stops halving
  between checks, then alternating Gauss-Seidel sweeps, which clear the sign-flipping noise
  floor that SOR leaves deep in corridors, each lane until the --converge criterion holds
  (docs/method.md, The field).
- `sample`: bilinear value and the gradient of the same interpolant at arbitrary points.

The rasterizer's hit tests are kernels/hits.py's; the launches split across CPU threads are
kernels/launch.py's.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools
from types import SimpleNamespace

import warp as wp
from manip.kernels import MASK_ALL, MASK_BITS, MODULE_OPTIONS
from manip.kernels.hits import point_in_ellipse, segment_hits_ellipse, segment_hits_segment, to_unit_disk
from manip.kernels.launch import launch_split

wp.set_module_options(MODULE_OPTIONS)

NLANE = {"float64": 8, "float32": 16}
"""Scenes per group (SIMD lanes) for each field dtype."""

SCALAR = {"float64": wp.float64, "float32": wp.float32}


@wp.func
def _grid_edge(k: int, h: wp.float64):
    """The k-th of a node's four grid edges, as an offset."""
    if k == 0:
        return wp.vec2d(h, wp.float64(0.0))
    if k == 1:
        return wp.vec2d(-h, wp.float64(0.0))
    if k == 2:
        return wp.vec2d(wp.float64(0.0), h)
    return wp.vec2d(wp.float64(0.0), -h)


@wp.func
def _node_held(
    p: wp.vec2d,
    h: wp.float64,
    size: wp.vec2d,
    obstacle_center: wp.array2d(dtype=wp.vec2d),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of each obstacle's angle
    nobstacle: int,
    wall_start: wp.array2d(dtype=wp.vec2d),
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: int,
    sceneid: int,
    row: int,  # the obstacles whose x test below passes for this node's column x (bit o; MASK_ALL: all)
):
    zero = wp.float64(0.0)
    if p[0] <= zero or p[0] >= size[0] or p[1] <= zero or p[1] >= size[1]:
        return True
    for obstacleid in range(nobstacle):
        if row != MASK_ALL and (row & (1 << obstacleid)) == 0:
            continue
        c = obstacle_center[sceneid, obstacleid]
        r = obstacle_radii[sceneid, obstacleid]
        reach = wp.max(r[0], r[1]) + h
        if wp.abs(p[0] - c[0]) > reach or wp.abs(p[1] - c[1]) > reach:
            continue
        rot = obstacle_rotation[sceneid, obstacleid]
        q = to_unit_disk(p, c, r, rot)
        qq = wp.dot(q, q)
        if qq <= wp.float64(1.0):
            return True
        # An ellipse thinner than a cell: a grid edge with both ends outside still crosses it.
        # In the unit-disk frame every point of an edge from p lies within h / (smaller
        # semi-axis) of q; farther than that (with a relative 1e-9 against rounding) from the
        # disk, no edge from p meets it.
        far = wp.float64(1.0) + h / wp.min(r[0], r[1]) * wp.float64(1.000000001)
        if qq > far * far:
            continue
        for k in range(4):
            e = p + _grid_edge(k, h)
            if not point_in_ellipse(e, c, r, rot):
                if segment_hits_ellipse(p, e, c, r, rot):
                    return True
    # A zero-thickness wall blocks the stencil by holding both ends of every grid edge it cuts.
    for wallid in range(nwall):
        a = wall_start[sceneid, wallid]
        b = wall_end[sceneid, wallid]
        for k in range(4):
            if segment_hits_segment(p, p + _grid_edge(k, h), a, b):
                return True
    return False


def _lane_vector(scalar, nlane):
    return wp.types.vector(length=nlane, dtype=scalar)


@functools.cache
def relax_kernels(dtype: str):
    """Relaxation and sampling kernels for one field dtype (Warp instantiates per closure)."""
    scalar = SCALAR[dtype]
    nlane = NLANE[dtype]
    vec = _lane_vector(scalar, nlane)

    @wp.kernel(module="unique")
    def rasterize(
        # Scene:
        nscene: int,
        nlane: int,
        envelope_size: wp.array(dtype=wp.vec2d),
        goal: wp.array(dtype=wp.vec2d),
        grid_spacing: wp.array(dtype=wp.float64),
        grid_shape: wp.array(dtype=wp.vec2i),
        obstacle_center: wp.array2d(dtype=wp.vec2d),
        obstacle_radii: wp.array2d(dtype=wp.vec2d),
        obstacle_rotation: wp.array2d(dtype=wp.vec2d),
        nobstacle: wp.array(dtype=wp.int32),
        wall_start: wp.array2d(dtype=wp.vec2d),
        wall_end: wp.array2d(dtype=wp.vec2d),
        nwall: wp.array(dtype=wp.int32),
        goal_value: wp.float64,
        # Which scenes (nscene,): 0 leaves a scene's cells as they are; keep = 1: a free cell
        # that was free keeps its value (a warm start), else every free cell starts at 0
        active: wp.array(dtype=wp.int32),
        keep: int,
        groupid_start: int,
        # Field out, lane view (ngroup, nx_max, ny_max, nlane):
        phi_out: wp.array4d(dtype=scalar),
        free_out: wp.array4d(dtype=scalar),
    ):
        # lane fastest: the 8 lanes of a row's cells share cache lines, written together
        groupid, i, lane = wp.tid()
        groupid += groupid_start
        sceneid = groupid * nlane + lane
        ny_max = phi_out.shape[2]
        if sceneid >= nscene:
            for j in range(ny_max):
                phi_out[groupid, i, j, lane] = scalar(0.0)
                free_out[groupid, i, j, lane] = scalar(0.0)
            return
        if active[sceneid] == 0:
            return
        h = grid_spacing[sceneid]
        shape = grid_shape[sceneid]
        g = goal[sceneid]
        gi = wp.clamp(int(wp.floor(g[0] / h + wp.float64(0.5))), 1, shape[0] - 2)
        gj = wp.clamp(int(wp.floor(g[1] / h + wp.float64(0.5))), 1, shape[1] - 2)
        # The obstacles near this x (the node test's own first check, which depends on x alone)
        nobs = nobstacle[sceneid]
        row = int(MASK_ALL)
        if nobs <= MASK_BITS:
            row = int(0)
            x = wp.float64(i) * h
            for o in range(nobs):
                r = obstacle_radii[sceneid, o]
                if not (wp.abs(x - obstacle_center[sceneid, o][0]) > wp.max(r[0], r[1]) + h):
                    row = row | (1 << o)
        for j in range(ny_max):
            value = wp.float64(0.0)
            free = wp.float64(0.0)
            if i < shape[0] and j < shape[1]:
                p = wp.vec2d(wp.float64(i) * h, wp.float64(j) * h)
                held = _node_held(
                    p,
                    h,
                    envelope_size[sceneid],
                    obstacle_center,
                    obstacle_radii,
                    obstacle_rotation,
                    nobstacle[sceneid],
                    wall_start,
                    wall_end,
                    nwall[sceneid],
                    sceneid,
                    row,
                )
                # The outer ring always: its last node can lie within rounding of the
                # envelope edge, inside it, and relaxation never updates the ring anyway.
                ring = i == 0 or j == 0 or i == shape[0] - 1 or j == shape[1] - 1
                if not held and not ring:
                    free = wp.float64(1.0)
            if i == gi and j == gj:
                value = goal_value
                free = wp.float64(0.0)
            if keep != 0 and free != wp.float64(0.0) and free_out[groupid, i, j, lane] != scalar(0.0):
                value = wp.float64(phi_out[groupid, i, j, lane])
            phi_out[groupid, i, j, lane] = scalar(value)
            free_out[groupid, i, j, lane] = scalar(free)

    @wp.func
    def stencil(phi: wp.array3d(dtype=vec), groupid: int, i: int, j: int):
        return scalar(0.25) * (
            phi[groupid, i + 1, j] + phi[groupid, i - 1, j] + phi[groupid, i, j + 1] + phi[groupid, i, j - 1]
        )

    @wp.func
    def gauss_seidel(
        phi: wp.array3d(dtype=vec),
        free: wp.array3d(dtype=vec),
        groupid: int,
        nx: int,
        ny: int,
        direction: int,
        weight: vec,
    ):
        # direction 0..3: +x+y, -x-y, +x-y, -x+y
        for ii in range(1, nx - 1):
            i = ii
            if direction == 1 or direction == 3:
                i = nx - 1 - ii
            for jj in range(1, ny - 1):
                j = jj
                if direction == 1 or direction == 2:
                    j = ny - 1 - jj
                p = phi[groupid, i, j]
                phi[groupid, i, j] = p + wp.cw_mul(
                    weight, wp.cw_mul(free[groupid, i, j], stencil(phi, groupid, i, j) - p)
                )

    @wp.func
    def red_black(
        phi: wp.array3d(dtype=vec),
        free: wp.array3d(dtype=vec),
        groupid: int,
        nx: int,
        ny: int,
        weight: vec,
    ):
        for color in range(2):
            for i in range(1, nx - 1):
                for j in range(1 + (i + 1 + color) % 2, ny - 1, 2):
                    p = phi[groupid, i, j]
                    phi[groupid, i, j] = p + wp.cw_mul(
                        weight, wp.cw_mul(free[groupid, i, j], stencil(phi, groupid, i, j) - p)
                    )

    @wp.func
    def violation(
        phi: wp.array3d(dtype=vec),
        free: wp.array3d(dtype=vec),
        groupid: int,
        nx: int,
        ny: int,
        tolerance: scalar,
    ):
        # Per lane, > 0 means not converged: the largest |residual| - tolerance |phi| over
        # free cells (docs/method.md, The field). Stricter than the contract in two ways: a cell at exactly
        # 0 beside a non-zero one counts (a field still spreading is never "converged"), and
        # so does a free non-zero cell with no strictly lower neighbour (a flat or a false
        # minimum), so steepest descent from any reached cell ends at the goal.
        worst = vec(scalar(-1.0))
        for i in range(1, nx - 1):
            for j in range(1, ny - 1):
                p = phi[groupid, i, j]
                f = free[groupid, i, j]
                r = wp.abs(stencil(phi, groupid, i, j) - p) - tolerance * wp.abs(p)
                worst = wp.max(worst, wp.cw_mul(f, r))
                lowest = wp.min(
                    wp.min(phi[groupid, i + 1, j], phi[groupid, i - 1, j]),
                    wp.min(phi[groupid, i, j + 1], phi[groupid, i, j - 1]),
                )
                for lane in range(nlane):
                    if f[lane] > scalar(0.0) and p[lane] < scalar(0.0) and lowest[lane] >= p[lane]:
                        worst[lane] = wp.max(worst[lane], scalar(1.0))
        return worst

    @wp.kernel(module="unique")
    def relax_fixed(
        # Field:
        phi: wp.array3d(dtype=vec),
        free: wp.array3d(dtype=vec),
        group_shape: wp.array(dtype=wp.vec2i),
        # Settings:
        lane_sweeps: wp.array2d(dtype=wp.int32),
        groupid_start: int,
    ):
        groupid = wp.tid() + groupid_start
        shape = group_shape[groupid]
        nsweep = int(0)
        for lane in range(nlane):
            nsweep = wp.max(nsweep, lane_sweeps[groupid, lane])
        for sweep in range(nsweep):
            weight = vec(scalar(0.0))
            for lane in range(nlane):
                if sweep < lane_sweeps[groupid, lane]:
                    weight[lane] = scalar(1.0)
            gauss_seidel(phi, free, groupid, shape[0], shape[1], sweep % 4, weight)

    @wp.kernel(module="unique")
    def relax_converge(
        # Field:
        phi: wp.array3d(dtype=vec),
        free: wp.array3d(dtype=vec),
        group_shape: wp.array(dtype=wp.vec2i),
        lane_used: wp.array(dtype=vec),
        # Settings:
        lane_nsor: wp.array2d(dtype=wp.int32),
        omega: scalar,
        tolerance: scalar,
        nmax: int,
        ncheck: int,
        groupid_start: int,
        # Out:
        iterations_out: wp.array2d(dtype=wp.int32),
        converged_out: wp.array2d(dtype=wp.int32),
    ):
        groupid = wp.tid() + groupid_start
        shape = group_shape[groupid]
        active = lane_used[groupid]
        nactive = int(0)
        for lane in range(nlane):
            iterations_out[groupid, lane] = 0
            converged_out[groupid, lane] = 0
            if active[lane] > scalar(0.0):
                nactive += 1
        it = int(0)
        stalled = vec(scalar(0.0))  # 1 once a lane's SOR stops gaining (its noise floor)
        previous = vec(scalar(-1.0))
        while nactive > 0 and it < nmax:
            # Each lane is in its own stage (SOR before its lane_nsor, Gauss-Seidel after); a
            # pass weighted 0 leaves a lane's values exactly as they are.
            sor = vec(scalar(0.0))
            gs = vec(scalar(0.0))
            nsor_lanes = int(0)
            ngs_lanes = int(0)
            for lane in range(nlane):
                if active[lane] > scalar(0.0):
                    if it < lane_nsor[groupid, lane] and stalled[lane] == scalar(0.0):
                        sor[lane] = omega
                        nsor_lanes += 1
                    else:
                        gs[lane] = scalar(1.0)
                        ngs_lanes += 1
            if nsor_lanes > 0:
                red_black(phi, free, groupid, shape[0], shape[1], sor)
            if ngs_lanes > 0:
                gauss_seidel(phi, free, groupid, shape[0], shape[1], it % 4, gs)
            it += 1
            if it % ncheck == 0 or it == nmax:
                worst = violation(phi, free, groupid, shape[0], shape[1], tolerance)
                for lane in range(nlane):
                    if worst[lane] > scalar(0.5) * previous[lane] and previous[lane] > scalar(0.0):
                        stalled[lane] = scalar(1.0)
                    previous[lane] = worst[lane]
                    if active[lane] > scalar(0.0):
                        iterations_out[groupid, lane] = it
                        if worst[lane] <= scalar(0.0):
                            active[lane] = scalar(0.0)
                            converged_out[groupid, lane] = 1
                            nactive -= 1

    @wp.func
    def bilinear(
        phi: wp.array4d(dtype=scalar), groupid: int, lane: int, h: wp.float64, shape: wp.vec2i, p: wp.vec2d
    ):
        """The bilinear interpolant of one lane's field at p (clamped to its grid): vec3d(value,
        d/dx, d/dy), the derivatives per cell (divide by h for per unit)."""
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        x = wp.clamp(p[0] / h, zero, wp.float64(shape[0] - 1))
        y = wp.clamp(p[1] / h, zero, wp.float64(shape[1] - 1))
        i = wp.min(int(wp.floor(x)), shape[0] - 2)
        j = wp.min(int(wp.floor(y)), shape[1] - 2)
        fx = x - wp.float64(i)
        fy = y - wp.float64(j)
        p00 = wp.float64(phi[groupid, i, j, lane])
        p10 = wp.float64(phi[groupid, i + 1, j, lane])
        p01 = wp.float64(phi[groupid, i, j + 1, lane])
        p11 = wp.float64(phi[groupid, i + 1, j + 1, lane])
        return wp.vec3d(
            (one - fx) * (one - fy) * p00 + fx * (one - fy) * p10 + (one - fx) * fy * p01 + fx * fy * p11,
            (one - fy) * (p10 - p00) + fy * (p11 - p01),
            (one - fx) * (p01 - p00) + fx * (p11 - p10),
        )

    @wp.kernel(module="unique")
    def sample(
        # Field, lane view (ngroup, nx_max, ny_max, nlane):
        phi: wp.array4d(dtype=scalar),
        nlane_: int,
        grid_spacing: wp.array(dtype=wp.float64),
        grid_shape: wp.array(dtype=wp.vec2i),
        # Points in:
        point: wp.array2d(dtype=wp.vec2d),
        # Out:
        value_out: wp.array2d(dtype=wp.float64),
        gradient_out: wp.array2d(dtype=wp.vec2d),
    ):
        sceneid, pointid = wp.tid()
        h = grid_spacing[sceneid]
        p = point[sceneid, pointid]
        zero = wp.float64(0.0)
        if not (wp.isfinite(p[0]) and wp.isfinite(p[1])):
            value_out[sceneid, pointid] = zero
            gradient_out[sceneid, pointid] = wp.vec2d(zero, zero)
            return
        b = bilinear(phi, sceneid // nlane_, sceneid % nlane_, h, grid_shape[sceneid], p)
        value_out[sceneid, pointid] = b[0]
        gradient_out[sceneid, pointid] = wp.vec2d(b[1] / h, b[2] / h)

    @wp.kernel(module="unique")
    def to_scene_major(
        phi_lane: wp.array4d(dtype=scalar),  # (ngroup, nx_max, ny_max, nlane)
        groupid_start: int,
        # Out (nscene, nx_max, ny_max, 1):
        phi_out: wp.array4d(dtype=scalar),
    ):
        groupid, i, lane = wp.tid()
        groupid += groupid_start
        sceneid = groupid * phi_lane.shape[3] + lane
        if sceneid >= phi_out.shape[0]:
            return
        for j in range(phi_lane.shape[2]):
            phi_out[sceneid, i, j, 0] = phi_lane[groupid, i, j, lane]

    return SimpleNamespace(
        vec=vec,
        scalar=scalar,
        nlane=nlane,
        to_scene_major=to_scene_major,
        rasterize=rasterize,
        relax_fixed=relax_fixed,
        relax_converge=relax_converge,
        sample=sample,
        bilinear=bilinear,
    )


def lane_vector(dtype: str):
    """The per-cell vector type of a field of this dtype."""
    return relax_kernels(dtype).vec


@wp.kernel
def _rotations(
    obstacle_angle: wp.array2d(dtype=wp.float64),
    # Out:
    obstacle_rotation_out: wp.array2d(dtype=wp.vec2d),
):
    sceneid, obstacleid = wp.tid()
    a = obstacle_angle[sceneid, obstacleid]
    obstacle_rotation_out[sceneid, obstacleid] = wp.vec2d(wp.cos(a), wp.sin(a))


def obstacle_rotations(batch) -> wp.array:
    """(cos, sin) of every obstacle's angle (nscene, nobstacle_max): once per batch, so the
    per-node and per-link tests of the rasterizer and the increment take no trigonometry."""
    out = wp.zeros(batch.obstacle_angle.shape, dtype=wp.vec2d, device=batch.device)
    wp.launch(_rotations, dim=out.shape, inputs=[batch.obstacle_angle], outputs=[out], device=batch.device)
    return out


def rasterize(
    dtype,
    batch,
    phi_lane,
    free_lane,
    goal_value: float,
    executor,
    device,
    active=None,
    keep: bool = False,
    rotation=None,
) -> None:
    """Write Dirichlet data and free-cell flags for every scene of the batch (or those where
    `active` (nscene,) int32 is 1); the goal cell is held at goal_value. keep: a cell free
    before and now keeps its value (a warm start), else free cells start at 0. rotation: the
    obstacles' (cos, sin) where the caller has them (`obstacle_rotations` of the batch).

    phi_lane, free_lane: (ngroup, nx_max, ny_max, nlane) views of the field to write.
    """
    ngroup, nx_max, _, nlane = phi_lane.shape
    if rotation is None:
        rotation = obstacle_rotations(batch)
    if active is None:
        active = wp.ones(batch.nscene, dtype=wp.int32, device=device)
    launch_split(
        relax_kernels(dtype).rasterize,
        ngroup,
        lambda start: [
            batch.nscene,
            nlane,
            batch.envelope_size,
            batch.goal,
            batch.grid_spacing,
            batch.grid_shape,
            batch.obstacle_center,
            batch.obstacle_radii,
            rotation,
            batch.nobstacle,
            batch.wall_start,
            batch.wall_end,
            batch.nwall,
            wp.float64(goal_value),
            active,
            int(keep),
            start,
            phi_lane,
            free_lane,
        ],
        executor,
        device,
        dim_tail=(nx_max, nlane),
    )


def scene_major(dtype, phi_lane, nscene: int, executor, device) -> wp.array:
    """A copy of the lane view (ngroup, nx_max, ny_max, nlane) with each scene's values
    contiguous: (nscene, nx_max, ny_max, 1), the layout the increment samples one scene from."""
    ngroup, nx_max, ny_max, nlane = phi_lane.shape
    out = wp.empty((nscene, nx_max, ny_max, 1), dtype=phi_lane.dtype, device=device)
    launch_split(
        relax_kernels(dtype).to_scene_major,
        ngroup,
        lambda start: [phi_lane, start, out],
        executor,
        device,
        dim_tail=(nx_max, nlane),
    )
    return out


def relax_fixed(dtype, phi, free, group_shape, lane_sweeps, executor, device) -> None:
    """lane_sweeps[groupid, lane] alternating-direction Gauss-Seidel sweeps, in place."""
    k = relax_kernels(dtype)
    launch_split(
        k.relax_fixed,
        phi.shape[0],
        lambda start: [phi, free, group_shape, lane_sweeps, start],
        executor,
        device,
    )


def relax_converge(
    dtype,
    phi,
    free,
    group_shape,
    lane_used,
    lane_nsor,
    omega,
    tolerance,
    nmax,
    ncheck,
    iterations_out,
    converged_out,
    executor,
    device,
) -> None:
    """Relax every lane until its own convergence (or `nmax` iterations); counts per lane."""
    k = relax_kernels(dtype)
    launch_split(
        k.relax_converge,
        phi.shape[0],
        lambda start: [
            phi,
            free,
            group_shape,
            lane_used,
            lane_nsor,
            k.scalar(omega),
            k.scalar(tolerance),
            nmax,
            ncheck,
            start,
            iterations_out,
            converged_out,
        ],
        executor,
        device,
    )


def sample(dtype, phi_lane, nlane, grid_spacing, grid_shape, point, value_out, gradient_out, device):
    """Bilinear value and gradient at point[sceneid, pointid] (clamped to each scene's grid)."""
    k = relax_kernels(dtype)
    wp.launch(
        k.sample,
        dim=point.shape,
        inputs=[phi_lane, nlane, grid_spacing, grid_shape, point],
        outputs=[value_out, gradient_out],
        device=device,
    )
