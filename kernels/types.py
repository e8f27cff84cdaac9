"""The controller's types: what a run is asked to do (`Option`, `Limits`, `Runtime`) and the
device data the increment reads and writes (`Model`, `State`, `Scratch`, `Out`, `OptionData`).

`Option` is the method: which contact layer (`Contact`, compiled in: kernels/control.py builds
the increment once per contact layer and field dtype), which proposal, and the switches
(`EnableBit`, `DisableBit`) and numbers of an increment, read at run time, so the methods'
stages share one compiled kernel. `Limits` says when a run stops and `Runtime` how it is
computed; neither changes what an increment does. The host derives all three from the
recorded settings (manip/control/controller.py `options`).
"""

# No `from __future__ import annotations`: Warp reads struct field types from live annotations.

import dataclasses
import enum

import warp as wp
from manip.kernels import MASK_BITS, MODULE_OPTIONS
from manip.kernels.world import World

wp.set_module_options(MODULE_OPTIONS)


class Contact(enum.IntEnum):
    """The geometric layer after settling (compiled in)."""

    NONE = 0
    """settling alone (paper Fig. 9d): no margins, no net"""
    PAPER = 1
    """the paper as read: margins (eq 13), ELLIPSE, BACK (eq 14), and the net"""
    SLIDE = 2
    """a proposal for every link projected onto the soft contacts, and the net"""


class Proposal(enum.IntEnum):
    """What proposes a slide increment's turns."""

    SETTLE = 0
    """eq 6: d_theta per link in the sense of tau, proximal first"""
    DESCENT = 1
    """the gradient of the control points' route distance -ln|phi|, tip weighted"""
    FOLLOW = 2
    """descent plus each joint's pull toward the tip's past path"""


class MarginShape(enum.IntEnum):
    """The paper's margin round an ellipse."""

    GROWN = 0
    """the ellipse with semi-axes (u + m, v + m), the paper's; the chord rule picks the side"""
    OFFSET = 1
    """every point nearer than m to the true ellipse; the nearest point's normal picks the side"""


class EnableBit(enum.IntFlag):
    """Parts of a slide increment that are off unless set."""

    APPROACH = 1
    """within the approach radius the tip steps straight to the goal"""
    SHAKE = 2
    """random pushes in joint space after a stretch without progress"""
    SHAKE_NEAR = 4
    """the shake also within the approach radius"""
    RENORM = 8
    """the projected step scaled back to full size and projected again"""
    STRIDE = 16
    """longer steps where the arm is clear"""
    FREEZE = 32
    """stop as frozen once the arm has come to rest"""
    SELF_CONTACT = 64
    """links keep off each other as they keep off obstacles"""


class DisableBit(enum.IntFlag):
    """Parts of an increment that are on unless set."""

    NET = 1
    """the exact safety net (conservative advancement)"""
    BACK = 2
    """BACK after ELLIPSE (paper layer)"""
    LAZY = 4
    """the net's and the projection's shortcuts, which change no result: with this bit the net
    computes every link at every step and the projection tests every contact in every sweep
    (the reference the tests hold the shortcuts to)"""


class Floor(enum.IntEnum):
    """The safety net's floor."""

    MARGIN = 0
    """m_min / 2"""
    START = 1
    """the smaller of m_min / 2 and half the start's own smallest clearance"""


@dataclasses.dataclass(frozen=True)
class Option:
    """The method: what an increment does."""

    contact: Contact = Contact.PAPER
    proposal: Proposal = Proposal.SETTLE
    margin_shape: MarginShape = MarginShape.GROWN
    enable: EnableBit = EnableBit(0)
    disable: DisableBit = DisableBit(0)
    floor: Floor = Floor.MARGIN
    approach: float = 0.0
    """approach radius [grid cells]"""
    cap: float = 2.0
    """largest turn of one link from BACK or the projection [d_theta]"""
    back_limit: int = 50
    tip_weight: float = 1.0
    follow_weight: float = 1.0
    sweeps: int = 8
    advance: int = 4
    shake_after: int = 0
    shake_len: int = 0
    shake_grow: float = 1.0
    shake_seed: int = 7919
    stride: float = 1.0
    net_room: float = 0.5
    start: str = "along"
    """the default start's shape (manip/control/start.py `default_start`)"""

    def enabled(self, bit: EnableBit) -> bool:
        return bool(self.enable & bit)

    def disabled(self, bit: DisableBit) -> bool:
        return bool(self.disable & bit)


@dataclasses.dataclass(frozen=True)
class Limits:
    """When a run stops."""

    stall: int = 2000
    """increments without progress"""
    budget: int = 50_000
    """increments in all"""
    freeze: int = 0
    """increments at rest (with EnableBit.FREEZE)"""


@dataclasses.dataclass(frozen=True)
class Runtime:
    """How a run is computed; no result depends on it."""

    chunk: int = 256
    """increments per launch of the increment kernel (its `nstep`; the settings' `chunk`)"""
    threads: int | None = None
    """CPU launch threads (None: one a core)"""
    substeps: int = 4
    """verifier states per increment"""


@wp.struct
class OptionData:
    """`Option` and `Limits` as the increment reads them."""

    enable: int  # EnableBit
    disable: int  # DisableBit
    proposal: int  # Proposal
    margin_shape: int  # MarginShape
    cap: wp.float64  # per-link turn cap [d_theta]
    back_limit: int
    tip_weight: wp.float64
    follow_weight: wp.float64
    nsweep: int
    nadvance: int
    shake_after: int
    shake_len: int
    shake_grow: wp.float64
    shake_seed: int  # seeds the shake's random directions with the scene's own key
    stride: wp.float64  # largest step where the arm is clear [d_theta]
    net_room: wp.float64  # share of a link's room (clearance less floor) one net step may use
    stall_window: int
    budget: int
    freeze: int  # increments within d_theta of an anchor before a run stops as frozen


@wp.struct
class Model:
    """The scenes and their per-scene control numbers (SceneBatch's arrays, nscene first)."""

    base: wp.array(dtype=wp.vec2d)
    link_length: wp.array2d(dtype=wp.float64)
    nlink: wp.array(dtype=wp.int32)
    envelope_size: wp.array(dtype=wp.vec2d)
    goal: wp.array(dtype=wp.vec2d)
    goal_tolerance: wp.array(dtype=wp.float64)
    obstacle_center: wp.array2d(dtype=wp.vec2d)
    obstacle_radii: wp.array2d(dtype=wp.vec2d)
    obstacle_angle: wp.array2d(dtype=wp.float64)
    obstacle_rotation: wp.array2d(dtype=wp.vec2d)  # (cos, sin) of obstacle_angle
    nobstacle: wp.array(dtype=wp.int32)
    wall_start: wp.array2d(dtype=wp.vec2d)
    wall_end: wp.array2d(dtype=wp.vec2d)
    nwall: wp.array(dtype=wp.int32)
    grid_spacing: wp.array(dtype=wp.float64)
    grid_shape: wp.array(dtype=wp.vec2i)
    step: wp.array(dtype=wp.float64)  # d_theta [rad]
    margin: wp.array(dtype=wp.vec2d)  # (m_min, m_max) [units]
    control_points: wp.array(dtype=wp.int32)
    approach_radius: wp.array(dtype=wp.float64)  # [units]
    reach: wp.array(dtype=wp.float64)  # clearances exact within this, bounded beyond [units]
    net_floor: wp.array(dtype=wp.float64)  # the safety net's floor [units]
    world: World  # how the obstacles and walls move; the arrays above hold them now


@wp.struct
class State:
    """Each scene's run so far (nscene, ...), kept from launch to launch."""

    angle: wp.array2d(dtype=wp.float64)  # absolute link angles [rad]
    status: wp.array(dtype=wp.int32)
    increments: wp.array(dtype=wp.int32)
    best_distance: wp.array(dtype=wp.float64)
    best_depth: wp.array(dtype=wp.float64)
    best_at: wp.array(dtype=wp.int32)
    anchor: wp.array2d(dtype=wp.float64)  # freeze: the angles the arm has stayed near
    anchor_at: wp.array(dtype=wp.int32)  # freeze: the increment `anchor` was set
    least_clearance: wp.array(dtype=wp.float64)  # the run's smallest clearance so far
    total_corrections: wp.array(dtype=wp.int64)  # the run's soft-contact corrections so far
    total_scaled: wp.array(dtype=wp.int32)  # the run's increments the net scaled down so far
    tip_path: wp.array2d(dtype=wp.vec2d)  # follow: the tip's past path, a ring of NPATH
    tip_count: wp.array(dtype=wp.int32)
    angle_before: wp.array2d(dtype=wp.float64)  # the angles at the launch's start
    increments_before: wp.array(dtype=wp.int32)  # the increments at the launch's start
    collided_at: wp.array(dtype=wp.int32)  # the first touching increment, -1


CONTACT_SCENE = wp.constant(-1)
"""A soft contact's kind (Scratch.contact_other[0]) where its other side is the scene: an
obstacle, a wall or the envelope (a kind k >= 0: link k of the arm)."""
CONTACT_FOLD = wp.constant(-2)
"""A soft contact's kind where it is a fold: link j and its neighbour j - 1 near folded onto
each other."""


@wp.struct
class Scratch:
    """An increment's working arrays (nscene, ...)."""

    joint: wp.array2d(dtype=wp.vec2d)
    direction: wp.array2d(dtype=wp.vec2d)  # (cos, sin) of each link's angle
    delta: wp.array2d(dtype=wp.float64)  # each link's turn this increment [rad]
    link_clearance: wp.array2d(dtype=wp.float64)
    clearance_t: wp.array2d(dtype=wp.float64)  # the net: the t each link_clearance is exact at
    contact_link: wp.array2d(dtype=wp.int32)
    contact_geom: wp.array2d(dtype=wp.vec4d)  # (place along the link, normal, clearance)
    contact_other: wp.array2d(dtype=wp.vec2d)  # self-contact: (kind: other link, CONTACT_*; place)
    pair_dist: wp.array2d(dtype=wp.float64)  # self-contact: pair (a, b) at [a n + b]
    pair_t: wp.array2d(dtype=wp.float64)  # self-contact: the t each pair_dist is exact at
    pair_cand: wp.array2d(dtype=wp.vec2d)  # self-contact: (pair, its rel) that may limit a step
    target: wp.array2d(dtype=wp.vec2d)  # follow: each joint's target


@wp.struct
class Out:
    """Per increment of a launch, each scene's contiguous (nscene, nstep, ...)."""

    angle: wp.array3d(dtype=wp.float64)
    clearance: wp.array2d(dtype=wp.float64)
    corrections: wp.array2d(dtype=wp.int32)
    scale: wp.array2d(dtype=wp.float64)
    moved: wp.array2d(dtype=wp.int32)
    margin: wp.array2d(dtype=wp.float64)
    done: wp.array(dtype=wp.int32)  # increments done in the launch (nscene,)


@wp.func
def bit(flags: int, mask: int):
    """1 where `flags` has the bit `mask`, else 0."""
    if (flags & mask) != 0:
        return int(1)
    return int(0)


@wp.func
def link_bit(k: int):
    """Link k's bit in a mask of links (Out.moved): bit k, and bit MASK_BITS for every link from
    MASK_BITS on."""
    return 1 << wp.min(k, MASK_BITS)
