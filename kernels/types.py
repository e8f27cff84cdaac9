"""The controller's types: what a run is asked to do (`Option`, `Limits`, `Runtime`).

`Option` is the method: which contact layer (`Contact`), which proposal, and the switches
(`EnableBit`, `DisableBit`) and numbers of an increment. `Limits` says when a run stops and
`Runtime` how it is computed; neither changes what an increment does. The host derives all
three from the recorded settings (manip/control.py `options`).
"""

# No `from __future__ import annotations`: Warp reads struct field types from live annotations.

import dataclasses
import enum

import warp as wp
from manip.kernels import MODULE_OPTIONS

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
    """the default start's shape (manip/control.py `default_start`)"""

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
    """increments per launch"""
    threads: int | None = None
    """CPU launch threads (None: one a core)"""
    substeps: int = 4
    """verifier states per increment"""
