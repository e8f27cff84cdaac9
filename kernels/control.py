"""One increment of the paper's Fig. 8 loop, batched over scenes (paper §1.4, §2;
docs/method.md, The controller).

One Warp thread advances one scene by up to `nstep` increments a launch (the settings'
`chunk`, Runtime.chunk); a host loop (manip/control/controller.py) launches again until every run
stops, and turns the history into frames. This file is the increment's
top level; each step is a pass in a file of its own:

0. in a moving scene, its obstacles and walls where they are now (kernels/world.py);
1. the joints at the increment's start (kernels/chain.py);
2. the proposal (kernels/propose.py): settling (eq 6), descent, follow-the-leader, the final
   approach, the shake;
3. the geometric layer (kernels/contact.py), by `Contact`:
   - NONE: settling alone (paper Fig. 9d), link by link, no margins, no net;
   - PAPER: settling link by link with the margins of eq 13, ELLIPSE (eq 12) and BACK (eq 14);
   - SLIDE: the proposal projected onto the soft contacts, so a link meeting an obstacle
     slides along it (the moving pivot, §4.2);
4. the safety net (kernels/net.py): conservative advancement on exact clearances, so no
   motion between two states can reach a true obstacle;
5. the state, the launch's history and the stop conditions (kernels/stop.py);
6. the exact check of the scene's increments (kernels/verify.py), right after them.

The contact layer is compiled in (`wp.static`): a slide kernel holds none of the paper's
code and a paper kernel none of the projection. Everything else an `Option` says is read at
run time, so the methods' stages share one kernel per contact layer and field dtype
(`increment_kernel`, cached like mujoco_warp's cache_kernel).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import functools

import warp as wp
from manip.kernels import MODULE_OPTIONS, chain, contact, net, propose, stop, world
from manip.kernels.chain import FOLD_LIMIT, NCONTACT_MAX, chain_clearance
from manip.kernels.claim import take
from manip.kernels.geometry import BIG
from manip.kernels.propose import NPATH
from manip.kernels.stop import (
    BUDGET,
    FROZEN,
    NO_DIRECTION,
    REACHED,
    RESET_DEPTH,
    RUNNING,
    STALLED,
    STRUCK,
    UNREACHABLE,
)
from manip.kernels.types import Contact, DisableBit, EnableBit, Model, OptionData, Out, Scratch, State, bit
from manip.kernels.verify import Check, check_scene

wp.set_module_options(MODULE_OPTIONS)

__all__ = [
    "BUDGET",
    "FOLD_LIMIT",
    "FROZEN",
    "NCONTACT_MAX",
    "NO_DIRECTION",
    "NPATH",
    "REACHED",
    "RESET_DEPTH",
    "RUNNING",
    "STALLED",
    "STRUCK",
    "UNREACHABLE",
    "clearance_kernel",
    "increment_kernel",
]


@wp.func
def begin_increment(
    model: Model, opt: OptionData, state: State, scratch: Scratch, sceneid: int, n: int, it: int
):
    """Steps 0-1 of an increment: a moving scene's obstacles and walls placed where they are at
    its start (kernels/world.py); the joints at the start (each link's (cos, sin) computed once a
    launch, then kept). Returns (the tip, whether it is in the final approach, the shake window's
    (shaking, window): shaking within the approach's radius too where `shake_near` is on)."""
    if model.world.moving[sceneid] != 0:
        t_now = wp.float64(state.increments[sceneid]) * model.world.time_step[sceneid]
        world.place(
            model.world, sceneid, model.nobstacle[sceneid], model.nwall[sceneid], t_now,
            model.obstacle_center, model.obstacle_angle, model.obstacle_rotation,
            model.wall_start, model.wall_end,
        )  # fmt: skip
    chain.start_joints(model, state, scratch, sceneid, n, it)
    tip = scratch.joint[sceneid, n]
    approach = False
    if bit(opt.enable, wp.static(int(EnableBit.APPROACH))) == 1:
        approach = wp.length(tip - model.goal[sceneid]) < model.approach_radius[sceneid]
    shaking, window = propose.shake_window(opt, state, sceneid)
    if shaking == 1 and bit(opt.enable, wp.static(int(EnableBit.SHAKE_NEAR))) == 1:
        approach = False
    return tip, approach, shaking, window


@functools.cache
def increment_kernel(scalar_name: str, layer: Contact):
    """The increment kernel for one field dtype and contact layer."""
    scalar = {"float64": wp.float64, "float32": wp.float32}[scalar_name]
    proposals = propose.proposal_funcs(scalar_name)
    settle_links = contact.settle_links_func(scalar_name, layer)
    stop_here = stop.stop_func(scalar_name)
    slide = layer == Contact.SLIDE
    paper = layer == Contact.PAPER

    @wp.kernel(module="unique")
    def increment(
        # Scene:
        model: Model,
        # Field, lane view (ngroup, nx_max, ny_max, nlane):
        phi: wp.array4d(dtype=scalar),
        nlane: int,
        # Method and limits:
        opt: OptionData,
        nstep: int,
        # Which scenes: thread t runs scene order[scene_offset + t], or with nclaim > 0 the
        # scene order[take(...)] of the shared counter `claims` (kernels/claim.py):
        order: wp.array(dtype=wp.int32),
        scene_offset: int,
        claims: wp.array(dtype=wp.int32),
        nclaim: int,
        # State in / out, and scratch:
        state: State,
        scratch: Scratch,
        # The exact check of the scene's increments, right after them (kernels/verify.py check_scene):
        check_state: Check,
        # Out, per increment of this launch:
        out: Out,
    ):
        slot = take(wp.tid() + scene_offset, claims, nclaim)
        if slot < 0:
            return
        sceneid = int(order[slot])
        one = wp.float64(1.0)
        n = int(model.nlink[sceneid])
        m_min = model.margin[sceneid][0]
        moving = model.world.moving[sceneid]
        done = int(0)
        for it in range(nstep):
            if state.status[sceneid] != RUNNING:
                break  # the host reads only the first out.done increments of a launch

            # 0-1. The world and the joints at the increment's start; approach; shake.
            tip, approach, shaking, window = begin_increment(model, opt, state, scratch, sceneid, n, it)
            corrections = int(0)
            pulled = int(0)
            moved_links = int(0)
            margin_used = m_min

            # 2-3. The proposal; settling link by link with the paper's margins, ELLIPSE, BACK.
            if wp.static(slide):
                pulled = proposals.slide_step(
                    model, opt, state, scratch, sceneid, n, phi, nlane, tip, approach, shaking, window
                )
            else:
                pulled, corrections, moved_links, margin_used = settle_links(
                    model, opt, state, scratch, sceneid, n, phi, nlane
                )

            # 3. Exact clearances (and, sliding, the soft contacts); the stride; the projection.
            rch, dprop, ncontact, worst, roomiest = contact.find_contacts(
                model, opt, state, scratch, sceneid, n, wp.static(1 if slide else 0)
            )
            if wp.static(slide or paper):
                # with the net: something moving may reach a link within this increment
                # wherever it goes (settling alone has no net and runs on into it)
                netted = bit(opt.disable, wp.static(int(DisableBit.NET))) == 0
                if moving != 0 and worst <= wp.float64(0.0) and netted:
                    state.status[sceneid] = STRUCK
                    break
            grow = one
            if wp.static(slide):
                if opt.stride > one and pulled == 1 and not approach and shaking == 0:
                    grow = propose.stride_growth(model, opt, scratch, sceneid, n, dprop, roomiest)
                corrections, moved_links = contact.project(
                    model, opt, scratch, sceneid, n, ncontact, approach, grow
                )

            # 4. The safety net.
            scale = one
            if wp.static(slide or paper):
                if bit(opt.disable, wp.static(int(DisableBit.NET))) == 0:
                    scale = net.advance(model, opt, state, scratch, sceneid, n, rch, worst)

            # 5. The state, the launch's history, the stop conditions.
            stop.record(
                state, scratch, out, sceneid, n, it, scale, worst, corrections, moved_links, margin_used
            )
            stop_here(model, opt, state, scratch, sceneid, n, phi, nlane, pulled, approach)
            done += 1
        out.done[sceneid] = done

        # 6. The exact check of this scene's increments of this launch.
        check_scene(
            sceneid,
            check_state,
            state.angle_before,
            out.angle,
            done,
            state.increments_before,
            state.collided_at,
        )

    return increment


@functools.cache
def clearance_kernel():
    """The smallest exact link clearance of each scene's state `angle` (nscene,) [units]."""

    @wp.kernel(module="unique")
    def clearance(
        model: Model,
        angle: wp.array2d(dtype=wp.float64),
        scratch: Scratch,
        # Out:
        clearance_out: wp.array(dtype=wp.float64),
    ):
        sceneid = wp.tid()
        n = int(model.nlink[sceneid])
        zero = wp.float64(0.0)
        chain_clearance(model, scratch, angle, sceneid, 0, zero, model.reach[sceneid], zero, zero, 0, n, 0)
        worst = wp.float64(BIG)
        for k in range(n):
            worst = wp.min(worst, scratch.link_clearance[sceneid, k])
        clearance_out[sceneid] = worst

    return clearance
