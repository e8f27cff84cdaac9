"""The exact check's inputs and scratch (`Check`), made once a batch (`check_state`), for the
verifier's kernel and the increment's launch alike (kernels/verify.py), and the obstacles'
frames it reads (`obstacle_frames`).
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.world import World

wp.set_module_options(MODULE_OPTIONS)

BLOCK = wp.constant(8)
"""links a block in self-contact's broad phase"""


@wp.struct
class Check:
    """What the check of a batch reads besides the motion, and its scratch: made once a batch
    (`check_state`), for the verifier's kernel and for the increment's launch alike."""

    base: wp.array(dtype=wp.vec2d)
    link_length: wp.array2d(dtype=wp.float64)
    nlink: wp.array(dtype=wp.int32)
    envelope_size: wp.array(dtype=wp.vec2d)
    obstacle_center: wp.array2d(dtype=wp.vec2d)
    obstacle_radii: wp.array2d(dtype=wp.vec2d)
    frame: wp.array2d(dtype=wp.vec4d)  # each obstacle's (cos, sin, bounding half-widths)
    nobstacle: wp.array(dtype=wp.int32)
    wall_start: wp.array2d(dtype=wp.vec2d)
    wall_end: wp.array2d(dtype=wp.vec2d)
    nwall: wp.array(dtype=wp.int32)
    world: World  # a moving scene's obstacles and walls are tested where they are at each state
    now_center: wp.array2d(dtype=wp.vec2d)  # scratch: a moving scene's obstacles at the state
    now_frame: wp.array2d(dtype=wp.vec4d)
    now_wall_start: wp.array2d(dtype=wp.vec2d)  # and its wall segments
    now_wall_end: wp.array2d(dtype=wp.vec2d)
    nsub: int  # states an increment (per turn unit, where one is given)
    turn_unit: wp.array(dtype=wp.float64)  # per scene; > 0: nsub states per turn_unit of turn
    # Scratch (nscene, nlink_max): each link's direction at the state being checked, its turn
    # per state as (cos, sin); the obstacles its motion may reach (bit o for obstacle o,
    # MASK_ALL: every one), whether it may reach a wall (NEAR_WALL) or its far joint the
    # envelope (NEAR_ENVELOPE)
    direction: wp.array2d(dtype=wp.vec2d)
    turn: wp.array2d(dtype=wp.vec2d)
    near_obstacle: wp.array2d(dtype=wp.int32)
    near_edge: wp.array2d(dtype=wp.int32)
    # Self-contact. Out (nscene,): the first increment whose motion had two links touching (0:
    # the start, `check_start`), -1 while none. Scratch: each link's box over the increment
    # grown by its motion bound (lo x, lo y, hi x, hi y) (nscene, nlink_max); the last link j
    # >= i + 2 whose box meets link i's (-1: none) (nscene, nlink_max); the union of each
    # block of BLOCK links' boxes (nscene, ceil(nlink_max / BLOCK)); the joints of the state
    # being checked (nscene, nlink_max + 1)
    self_collided_at: wp.array(dtype=wp.int32)
    self_all: int  # 1: keep testing after the first self-contact (benchmarks: a clear run's cost)
    box: wp.array2d(dtype=wp.vec4d)
    pair_last: wp.array2d(dtype=wp.int32)
    block_box: wp.array2d(dtype=wp.vec4d)
    joint: wp.array2d(dtype=wp.vec2d)


@wp.kernel
def _obstacle_frames(
    obstacle_angle: wp.array2d(dtype=wp.float64),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_frame_out: wp.array2d(dtype=wp.vec4d),
):
    sceneid, obstacleid = wp.tid()
    a = obstacle_angle[sceneid, obstacleid]
    r = obstacle_radii[sceneid, obstacleid]
    c = wp.cos(a)
    s = wp.sin(a)
    # Half-widths of the rotated ellipse's bounding box, grown by a relative 1e-9 against rounding.
    grow = wp.float64(1.000000001)
    wx = wp.sqrt(r[0] * r[0] * c * c + r[1] * r[1] * s * s) * grow
    wy = wp.sqrt(r[0] * r[0] * s * s + r[1] * r[1] * c * c) * grow
    obstacle_frame_out[sceneid, obstacleid] = wp.vec4d(c, s, wx, wy)


def obstacle_frames(batch) -> wp.array:
    """(cos, sin, bounding half-width x, y) of every obstacle (nscene, nobstacle_max): once per
    batch (the verifier's; the rasterizer and the controller take kernels/field.py
    `obstacle_rotations`, (cos, sin) alone)."""
    out = wp.zeros(batch.obstacle_angle.shape, dtype=wp.vec4d, device=batch.device)
    wp.launch(
        _obstacle_frames,
        dim=out.shape,
        inputs=[batch.obstacle_angle, batch.obstacle_radii],
        outputs=[out],
        device=batch.device,
    )
    return out


def check_state(batch, nsub: int, frame=None, turn_unit=None) -> Check:
    """The check's inputs and scratch for a batch (`Check`), made once by a caller that checks
    launch after launch. frame: `obstacle_frames(batch)` (None: computed here). turn_unit (nscene,)
    [rad] or None: where given, an increment whose largest turn is u units is checked at
    nsub * ceil(u) states (stride mode's longer steps as densely as the others)."""
    d = batch.device
    shape = (batch.nscene, batch.nlink_max)
    chk = Check()
    chk.base, chk.link_length, chk.nlink = batch.base, batch.link_length, batch.nlink
    chk.envelope_size = batch.envelope_size
    chk.obstacle_center, chk.obstacle_radii = batch.obstacle_center, batch.obstacle_radii
    chk.frame = obstacle_frames(batch) if frame is None else frame
    chk.nobstacle, chk.wall_start, chk.wall_end, chk.nwall = (
        batch.nobstacle,
        batch.wall_start,
        batch.wall_end,
        batch.nwall,
    )
    chk.world = batch.world
    moving = bool(batch.moving.any())
    ob = (batch.nscene, batch.nobstacle_max) if moving else (1, 1)
    wall = (batch.nscene, batch.nwall_max) if moving else (1, 1)
    chk.now_center = wp.zeros(ob, dtype=wp.vec2d, device=d)
    chk.now_frame = wp.zeros(ob, dtype=wp.vec4d, device=d)
    chk.now_wall_start = wp.zeros(wall, dtype=wp.vec2d, device=d)
    chk.now_wall_end = wp.zeros(wall, dtype=wp.vec2d, device=d)
    chk.nsub = int(nsub)
    chk.turn_unit = wp.zeros(batch.nscene, dtype=wp.float64, device=d) if turn_unit is None else turn_unit
    chk.direction = wp.zeros(shape, dtype=wp.vec2d, device=d)
    chk.turn = wp.zeros(shape, dtype=wp.vec2d, device=d)
    chk.near_obstacle = wp.zeros(shape, dtype=wp.int32, device=d)
    chk.near_edge = wp.zeros(shape, dtype=wp.int32, device=d)
    chk.self_collided_at = wp.full(batch.nscene, -1, dtype=wp.int32, device=d)
    chk.self_all = 0
    chk.box = wp.zeros(shape, dtype=wp.vec4d, device=d)
    chk.pair_last = wp.zeros(shape, dtype=wp.int32, device=d)
    nblock = max(1, -(-batch.nlink_max // BLOCK))
    chk.block_box = wp.zeros((batch.nscene, nblock), dtype=wp.vec4d, device=d)
    chk.joint = wp.zeros((batch.nscene, batch.nlink_max + 1), dtype=wp.vec2d, device=d)
    return chk
