"""After an increment: the state and the launch's history (`record`), progress, and why a run
stops (docs/method.md, The controller).

Progress is the tip a quarter cell nearer the goal than ever, or 0.02 nats deeper in the field
(a route distance: in a hairpin the tip must first move away). A run stops as reached (the tip
within the goal's tolerance), without direction (nothing pulls), out of budget, stalled (no
progress for the stall window) or frozen (at rest for `freeze` increments); a moving scene
never stops for want of direction or as frozen (it waits), and stops as struck
(kernels/control.py).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.propose import NPATH, field_funcs
from manip.kernels.types import Model, OptionData, Out, Proposal, Scratch, State

wp.set_module_options(MODULE_OPTIONS)

RUNNING, REACHED, STALLED, BUDGET, UNREACHABLE, NO_DIRECTION, FROZEN = 0, 1, 2, 3, 4, 5, 6
"""Scene status codes (manip/control/controller.py names them)."""
STRUCK = 8
"""A moving scene's status where an obstacle or wall could reach the arm within the next
increment wherever it moves (its clearance less the pad is 0 or less): the run ends at the last
state the net proved clear (kernels/control.py)."""
RESET_DEPTH = wp.constant(wp.float64(1e299))
"""State.best_depth after a moving scene's field is re-solved (manip/control/controller.py): the next
increment's depth becomes the best without counting as progress, so the stall window counts
progress in the current field."""


@wp.func
def record(
    state: State,
    scratch: Scratch,
    out: Out,
    sceneid: int,
    n: int,
    it: int,
    scale: wp.float64,
    worst: wp.float64,
    corrections: int,
    moved_links: int,
    margin_used: wp.float64,
):
    """Increment `it` of the launch into the state and the launch's history: every link turned by
    scale times its turn (a non-finite turn never reaches the state), the increment's
    clearance, corrections, links moved, margin and scale, and the run's totals."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    for k in range(n):
        dk = scale * scratch.delta[sceneid, k]
        if not wp.isfinite(dk):  # guard: a non-finite turn never reaches the state
            dk = zero
        state.angle[sceneid, k] = state.angle[sceneid, k] + dk
        out.angle[sceneid, it, k] = state.angle[sceneid, k]
    out.clearance[sceneid, it] = worst
    out.corrections[sceneid, it] = corrections
    out.moved[sceneid, it] = moved_links
    out.margin[sceneid, it] = margin_used
    out.scale[sceneid, it] = scale
    state.least_clearance[sceneid] = wp.min(state.least_clearance[sceneid], worst)
    state.total_corrections[sceneid] = state.total_corrections[sceneid] + wp.int64(corrections)
    if scale < one:
        state.total_scaled[sceneid] = state.total_scaled[sceneid] + 1


@functools.cache
def stop_func(scalar_name: str):
    """`stop` for one field dtype."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]
    route_depth = field_funcs(scalar_name).route_depth

    @wp.func
    def stop(
        model: Model,
        opt: OptionData,
        state: State,
        scratch: Scratch,
        sceneid: int,
        n: int,
        phi: wp.array4d(dtype=scalar),
        nlane: int,
        pulled: int,
        approach: bool,
    ):
        """After an increment: count it, keep each link's direction and, for the follow proposal,
        the tip's path; stop as reached, without direction, out of budget, stalled or frozen."""
        zero = wp.float64(0.0)
        half = wp.float64(0.5)
        groupid = sceneid // nlane
        lane = sceneid % nlane
        h = model.grid_spacing[sceneid]
        shape = model.grid_shape[sceneid]
        g = model.goal[sceneid]
        dtheta = model.step[sceneid]
        base = model.base
        link_length = model.link_length
        goal_tolerance = model.goal_tolerance
        angle = state.angle
        status = state.status
        increments = state.increments
        best_distance = state.best_distance
        best_depth = state.best_depth
        best_at = state.best_at
        anchor = state.anchor
        anchor_at = state.anchor_at
        tip_path = state.tip_path
        tip_count = state.tip_count
        direction = scratch.direction
        proposal = opt.proposal
        stall_window = opt.stall_window
        budget = opt.budget
        freeze = opt.freeze
        tcount = increments[sceneid] + 1
        increments[sceneid] = tcount
        tip = base[sceneid]
        for k in range(n):
            a = angle[sceneid, k]
            uk = wp.vec2d(wp.cos(a), wp.sin(a))
            direction[sceneid, k] = uk
            tip = tip + link_length[sceneid, k] * uk
        dist = wp.length(tip - g)
        if proposal == wp.static(int(Proposal.FOLLOW)):
            # the tip's path, one point every half cell (a ring of NPATH points)
            cnt = tip_count[sceneid]
            if cnt == 0 or wp.length(tip - tip_path[sceneid, (cnt - 1) % NPATH]) >= half * h:
                tip_path[sceneid, cnt % NPATH] = tip
                tip_count[sceneid] = cnt + 1
        if dist <= goal_tolerance[sceneid]:
            status[sceneid] = REACHED
        elif pulled == 0 and not approach and model.world.moving[sceneid] == 0:
            status[sceneid] = NO_DIRECTION  # (a moving scene waits: its route may open)
        elif tcount >= budget:
            status[sceneid] = BUDGET
        else:
            # Progress: the tip a quarter cell nearer the goal than ever, or 0.02 nats deeper
            # in the field (a route distance: in a hairpin the tip must first move away).
            depth = route_depth(phi, groupid, lane, h, shape, tip)
            if best_depth[sceneid] == RESET_DEPTH:
                best_depth[sceneid] = depth
            better = int(0)
            if dist < best_distance[sceneid] - wp.float64(0.25) * h:
                best_distance[sceneid] = dist
                better = 1
            if depth < best_depth[sceneid] - wp.float64(0.02):
                best_depth[sceneid] = depth
                better = 1
            if better == 1:
                best_at[sceneid] = tcount
            elif tcount - best_at[sceneid] >= stall_window:
                status[sceneid] = STALLED
            if freeze > 0 and status[sceneid] == RUNNING and model.world.moving[sceneid] == 0:
                # Frozen: for `freeze` increments without progress no angle has left d_theta
                # (one step's largest turn: a descent at rest zig-zags by up to that) of the
                # anchor, the angles when the arm last made progress or moved that far. (An arm
                # at rest in a moving scene may be waiting for a gap: not frozen.)
                far = zero
                for k in range(n):
                    far = wp.max(far, wp.abs(angle[sceneid, k] - anchor[sceneid, k]))
                if better == 1 or far > dtheta:
                    for k in range(n):
                        anchor[sceneid, k] = angle[sceneid, k]
                    anchor_at[sceneid] = tcount
                elif tcount - anchor_at[sceneid] >= freeze:
                    status[sceneid] = FROZEN

    return stop
