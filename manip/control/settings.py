"""Controller settings (`ControlSettings`: how the arm is driven, every default stated and
recorded with a run) and what the kernels read of them: `options` gives the method, the limits
and the runtime (kernels/types.py `Option`, `Limits`, `Runtime`), `option_data` the device
struct `OptionData`, field for field from the one table `OPTION_DATA`."""

from __future__ import annotations

import dataclasses
import enum
import math

from manip.control.start import SHAPES
from manip.kernels.types import (
    Contact,
    DisableBit,
    EnableBit,
    Floor,
    Limits,
    MarginShape,
    Option,
    OptionData,
    Proposal,
    Runtime,
)

GEOMETRY = {"settle": Contact.NONE, "paper": Contact.PAPER, "slide": Contact.SLIDE}
PROPOSALS = ("settle", "descent", "follow")
MARGIN_SHAPES = ("grown", "offset")
FLOORS = ("margin", "start")


@dataclasses.dataclass(frozen=True)
class ControlSettings:
    """How the arm is driven. Every default is stated here and recorded with a run."""

    mode: str = "paper"
    """'settle' (settling alone), 'paper' (the method as read) or 'slide' (our soft contact)"""
    margin_shape: str = "grown"
    """'grown': margin ellipse with semi-axes (u + m, v + m), the paper's; 'offset': every
    point closer than m to the true ellipse (a true gap m, also at the ends of thin ellipses)"""
    net: bool = True
    """exact safety net (not in settle mode): no point of a link may move past half its exact
    clearance (less a floor of m_min / 2) in one increment: the whole increment scaled by
    conservative advancement (`advance` steps)"""
    approach: float = 0.0
    """final approach: within this many grid cells of the goal, the tip steps straight to the
    goal (minimum-norm joint step); 0 = off. Slide mode only"""
    cap: float = 2.0
    """largest turn of one link in one increment from BACK or the slide projection [steps]"""
    back: bool = True
    """paper mode: BACK after ELLIPSE (off: the repulsed link's distal links are left alone)"""
    back_limit: int = 50
    """BACK's double-intersection counter (§4.1.2): corrections allowed per link turn"""
    proposal: str = "settle"
    """slide mode: what proposes each increment's turns: 'settle' (eq 6, d_theta per link in the
    sense of tau) or 'descent' (the gradient of the control points' route distance -ln|phi|,
    with tip_weight on the tip, largest turn d_theta)"""
    tip_weight: float = 1.0
    """descent proposal: weight of the tip against each link's (1)"""
    follow_weight: float = 1.0
    """follow proposal: weight of the joints' pull toward the tip's past path"""
    shake: tuple[int, int] = (0, 0)
    """slide mode: (after, length): after `after` increments without progress, push `length`
    increments along a random direction in joint space, then descend again, alternating;
    (0, 0) = off"""
    shake_grow: float = 1.0
    """slide mode: each shake window (and the descent window after it) is this many times
    longer than the one before; 1 = all `shake[1]` long"""
    shake_seed: int = 7919
    """slide mode: the seed of the shake's random directions (each scene's own key, from its base
    and goal, is mixed in, so a run is the same in any batch)"""
    shake_near: bool = False
    """slide mode: shake within the final approach's radius too (else the approach's straight
    tip step, once blocked, is all a stalled arm near the goal ever tries)"""
    sweeps: int = 8
    """slide mode: cyclic projection sweeps per increment"""
    renorm: bool = False
    """slide mode: after the projection, scale the step back so its largest turn is d_theta
    again (times the stride's growth) and project once more: full speed along the contacts
    (the projection alone slows an arm sliding along an obstacle)"""
    stride: float = 1.0
    """slide mode: where every link's clearance, less m_min, is at least 4 times the most any
    point of the step moves, the step grows up to this many times (to the largest turn
    stride x d_theta); the verifier then checks `substeps` states per cap x d_theta of turn.
    1 = off"""
    net_room: float = 0.5
    """safety net: the share of a link's room (its exact clearance less the floor) that any of
    its points may move through in one advancement step (0.5: half, the default; 1: all of it,
    which still keeps every clearance at or above the floor all along the motion)"""
    advance: int = 4
    """safety net: conservative-advancement steps per increment (each recomputes clearances)"""
    floor: str = "margin"
    """safety net's floor: 'margin' (m_min / 2, default) or 'start' (the smaller of m_min / 2 and
    half the start's own smallest clearance, so a start closer than m_min / 2 to something can
    move at all: with the margin floor such an arm has no room and never moves)"""
    stall: int = 2000
    """stop as stalled after this many increments without the tip getting closer"""
    budget: int = 50_000
    """stop after this many increments"""
    freeze: int = 0
    """stop as frozen after this many increments without progress in which no angle has moved
    more than d_theta (one step's largest turn; a descent at rest zig-zags by up to that) from
    where it was when the tip last made progress or the arm last moved that far; 0 = off"""
    self_collision: bool = False
    """slide mode with the net: links keep off each other as they keep off obstacles:
    a soft contact between every two non-neighbouring links within the contact band, the net's
    floor kept between them (conservative advancement on their relative motion), and
    neighbours kept FOLD_LIMIT from folded onto each other (kernels/control.py). Off: links
    are lines that do not see each other, the paper's model; the verifier reports
    self-contact either way"""
    substeps: int = 4
    """verifier states per increment (the end state and substeps - 1 between)"""
    start: str = "along"
    """default start where a scene gives none: 'along' (default; crosses itself), 'route' (a
    zigzag laid along the route, the default method's), 'across' or 'sawtooth'
    (manip/control/start.py `default_start`)"""
    refresh: int = 50
    """moving scenes: increments between looks at the world (the launches are this long): a
    scene's field is solved again where something in it has moved a grid cell since its last
    solve (docs/method.md, Moving obstacles); 0: the field of t = 0 throughout"""
    chunk: int = 256
    """increments per kernel launch"""
    threads: int | None = None
    """CPU threads launching kernels; None: one per core"""

    def __post_init__(self):
        problems = []
        if self.mode not in GEOMETRY:
            problems.append(f"mode must be one of {tuple(GEOMETRY)}, got {self.mode!r}")
        if self.margin_shape not in MARGIN_SHAPES:
            problems.append(f"margin_shape must be one of {MARGIN_SHAPES}, got {self.margin_shape!r}")
        if self.proposal not in PROPOSALS:
            problems.append(f"proposal must be one of {PROPOSALS}, got {self.proposal!r}")
        if self.start not in SHAPES:
            problems.append(f"start must be one of {SHAPES}, got {self.start!r}")
        if self.floor not in FLOORS:
            problems.append(f"floor must be one of {FLOORS}, got {self.floor!r}")
        if (
            not isinstance(self.shake_seed, int)
            or isinstance(self.shake_seed, bool)
            or not 0 <= self.shake_seed < 2**31
        ):
            problems.append(f"shake_seed must be an integer in [0, 2^31), got {self.shake_seed!r}")
        for name in ("back_limit", "sweeps", "advance", "stall", "budget", "substeps", "chunk"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                problems.append(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        for name in ("freeze", "refresh"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                problems.append(f"{name} must be an integer >= 0, got {v!r}")
        if not (isinstance(self.shake_grow, int | float) and 1.0 <= self.shake_grow <= 10.0):
            problems.append(f"shake_grow must be a number in [1, 10], got {self.shake_grow!r}")
        if not (isinstance(self.stride, int | float) and 1.0 <= self.stride <= 16.0):
            problems.append(f"stride must be a number in [1, 16], got {self.stride!r}")
        if not (isinstance(self.net_room, int | float) and 0.0 < self.net_room <= 1.0):
            problems.append(f"net_room must be a number in (0, 1], got {self.net_room!r}")
        if not isinstance(self.renorm, bool):
            problems.append(f"renorm must be true or false, got {self.renorm!r}")
        for name in ("approach", "cap", "tip_weight", "follow_weight"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                problems.append(f"{name} must be a finite number >= 0, got {v!r}")
        if (self.renorm or self.stride != 1.0) and self.mode != "slide":
            problems.append(f"renorm and stride need mode 'slide', got {self.mode!r}")
        if not isinstance(self.self_collision, bool):
            problems.append(f"self_collision must be true or false, got {self.self_collision!r}")
        elif self.self_collision and not (self.mode == "slide" and self.net):
            problems.append("self_collision needs mode 'slide' with the net")
        if problems:
            raise ValueError("; ".join(problems))

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def options(s: ControlSettings) -> tuple[Option, Limits, Runtime]:
    """The method, the limits and the runtime of a run (kernels/types.py) from its settings."""
    slide = s.mode == "slide"
    enable = EnableBit(0)
    for bit, on in (
        (EnableBit.APPROACH, slide and s.approach > 0),
        (EnableBit.SHAKE, s.shake[1] > 0),
        (EnableBit.SHAKE_NEAR, s.shake_near),
        (EnableBit.RENORM, s.renorm),
        (EnableBit.STRIDE, s.stride > 1.0),
        (EnableBit.SELF_CONTACT, s.self_collision),
    ):
        if on:
            enable |= bit
    disable = DisableBit(0)
    if not s.net:
        disable |= DisableBit.NET
    if not s.back:
        disable |= DisableBit.BACK
    option = Option(
        contact=GEOMETRY[s.mode],
        proposal=Proposal(PROPOSALS.index(s.proposal)),
        margin_shape=MarginShape(MARGIN_SHAPES.index(s.margin_shape)),
        enable=enable,
        disable=disable,
        floor=Floor(FLOORS.index(s.floor)),
        approach=float(s.approach) if slide else 0.0,
        cap=float(s.cap),
        back_limit=s.back_limit,
        tip_weight=float(s.tip_weight),
        follow_weight=float(s.follow_weight),
        sweeps=s.sweeps,
        advance=s.advance,
        shake_after=int(s.shake[0]),
        shake_len=int(s.shake[1]),
        shake_grow=float(s.shake_grow),
        shake_seed=s.shake_seed,
        stride=float(s.stride),
        net_room=float(s.net_room),
        start=s.start,
    )
    return option, Limits(s.stall, s.budget, s.freeze), Runtime(s.chunk, s.threads, s.substeps)


OPTION_DATA = {
    "enable": ("option", "enable"),
    "disable": ("option", "disable"),
    "proposal": ("option", "proposal"),
    "margin_shape": ("option", "margin_shape"),
    "cap": ("option", "cap"),
    "back_limit": ("option", "back_limit"),
    "tip_weight": ("option", "tip_weight"),
    "follow_weight": ("option", "follow_weight"),
    "nsweep": ("option", "sweeps"),
    "nadvance": ("option", "advance"),
    "shake_after": ("option", "shake_after"),
    "shake_len": ("option", "shake_len"),
    "shake_grow": ("option", "shake_grow"),
    "shake_seed": ("option", "shake_seed"),
    "stride": ("option", "stride"),
    "net_room": ("option", "net_room"),
    "stall_window": ("limits", "stall"),
    "budget": ("limits", "budget"),
    "freeze": ("limits", "freeze"),
}
"""Every field of the kernels' `OptionData`: the `Option` or `Limits` field it is read from
(tests/test_settings.py: each OptionData field once, each source field there)."""


def option_data(option: Option, limits: Limits) -> OptionData:
    """`Option` and `Limits` as the increment kernel reads them (`OPTION_DATA`)."""
    source = {"option": option, "limits": limits}
    d = OptionData()
    for name, (where, field) in OPTION_DATA.items():
        value = getattr(source[where], field)
        setattr(d, name, int(value) if isinstance(value, enum.Enum) else value)
    return d
