"""What a run is: its `Frame`s, its `RunResult`, the statuses a run ends with (`STATUS`) and
the helpers on results every stage shares. The controller (manip/control/controller.py) makes them."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator

import numpy as np

from manip.control.settings import ControlSettings
from manip.field.potential import Field, FieldSettings
from manip.kernels import control as control_kernels
from manip.scene import geometry
from manip.scene.files import Scene

NO_START = 7
"""status of a scene for which no collision-free default start could be laid (`no_start`): set
here, never by a kernel (they advance RUNNING scenes alone); its run has no increment"""

STATUS = {
    NO_START: "no start",
    control_kernels.RUNNING: "running",
    control_kernels.REACHED: "reached",
    control_kernels.STALLED: "stalled",
    control_kernels.BUDGET: "budget",
    control_kernels.UNREACHABLE: "unreachable",
    control_kernels.NO_DIRECTION: "no direction",
    control_kernels.FROZEN: "frozen",
    control_kernels.STRUCK: "struck",
}
"""Why a scene stopped."""


@dataclasses.dataclass
class Frame:
    """One watched scene after one increment."""

    sceneid: int
    increment: int
    angle: np.ndarray
    """absolute link angles (nlink,) [rad]"""
    joint: np.ndarray
    """joint positions, base first (nlink + 1, 2) [units]"""
    clearance: float
    """smallest exact link clearance at the start of the increment [units]"""
    corrections: int
    """soft-contact corrections in the increment (ELLIPSE, BACK or projection)"""
    scale: float
    """safety-net factor applied to the increment (1: untouched)"""
    status: str
    moved_links: int = 0
    """bit k set: the soft-contact layer moved link k in this increment (links >= 30: bit 30)"""
    margin: float = 0.0
    """largest margin in use in the increment (eq 13 in paper mode) [units]"""


@dataclasses.dataclass
class RunResult:
    """How one scene's run ended."""

    scene: Scene
    status: str
    reached: bool
    collided: bool
    """from the exact verifier (kernels/verify.py), at every increment and between"""
    collided_at: int
    """first increment whose motion touched something, -1 if none"""
    self_collided: bool
    """from the exact verifier: two links of the arm touched (non-neighbours within a 1e-9
    share of their lengths, neighbours folded onto each other), at the start or at any
    increment and between; `self_collision` keeps links apart, else it is only reported"""
    self_collided_at: int
    """first increment whose motion had two links touching (0: the start), -1 if none"""
    increments: int
    tip_error: float
    """final tip-to-goal distance [units]"""
    min_clearance: float
    """smallest exact clearance of any link over the run [units]; 0 after a collision"""
    corrections: int
    net_scaled: int
    """increments the safety net scaled down"""
    initial: np.ndarray
    angles: np.ndarray | None = None
    """(T + 1, nlink) history when kept"""
    clearance: np.ndarray | None = None
    corrections_per_increment: np.ndarray | None = None
    moved_links: np.ndarray | None = None
    """(T,) bit masks of the links the soft-contact layer moved, when kept"""
    margin: np.ndarray | None = None
    """(T,) largest margin in use per increment, when kept [units]"""
    planned: str = ""
    """the planned route or field variant the run followed ('' for the scene's own field)"""
    stage: str = ""
    """the method's stage whose run this is (manip/method/methods.py); '' outside a method"""
    stage_s: dict = dataclasses.field(default_factory=dict)
    """this scene's share of each stage's wall time, by stage name [s]"""
    infeasible_gap: float | None = None
    """status 'infeasible': how far the tip's reachable set stays from the goal tolerance [units]"""
    settings_json: str = ""
    """JSON of every setting the run used (the record's `settings`); set by manip.method.methods.solve"""
    field_iterations: int = 0
    """iterations the scene's own field received"""
    field_s: float = 0.0
    """the scene's share of the field solve's wall time [s]"""
    run_s: float = 0.0
    """the scene's share of the run's wall time, every stage [s]"""


def no_start_result(scene: Scene, initial: np.ndarray, history: bool = False) -> RunResult:
    """The result of a scene for which no default start could be laid: no run, no collision,
    no tip error or clearance (nan); `initial` the stand-in angles, the one state of a history."""
    return RunResult(
        scene=scene,
        status=STATUS[NO_START],
        reached=False,
        collided=False,
        collided_at=-1,
        self_collided=False,
        self_collided_at=-1,
        increments=0,
        tip_error=math.nan,
        min_clearance=math.nan,
        corrections=0,
        net_scaled=0,
        initial=initial,
        angles=initial[None].copy() if history else None,
        clearance=np.zeros(0) if history else None,
        corrections_per_increment=np.zeros(0, np.int32) if history else None,
        moved_links=np.zeros(0, np.int32) if history else None,
        margin=np.zeros(0) if history else None,
    )


@dataclasses.dataclass
class BatchRun:
    """Results of a batch's run (manip.method.methods.solve's `MethodRun`), with timings."""

    results: list[RunResult]
    field: Field
    field_s: float
    run_s: float
    field_settings: FieldSettings
    control: ControlSettings

    def settings_json(self) -> str:
        return json.dumps(
            {"field": dataclasses.asdict(self.field_settings), "control": self.control.to_json()},
            sort_keys=True,
        )


def frames_of(result: RunResult, sceneid: int) -> Iterator[Frame]:
    """The Frames of a finished run from its kept history (a planned run's, replayed; the
    safety net's scale is not kept: nan)."""
    sc = result.scene
    count = len(result.angles) - 1
    for t, angle in enumerate(result.angles):
        yield Frame(
            sceneid=sceneid,
            increment=t,
            angle=np.array(angle),
            joint=geometry.chain_joints(sc.base, sc.link_length, np.asarray(angle)),
            clearance=float(result.clearance[t - 1]) if t else np.nan,
            corrections=int(result.corrections_per_increment[t - 1]) if t else 0,
            scale=np.nan if t else 1.0,
            status=result.status if t == count and t else "running",
            moved_links=int(result.moved_links[t - 1]) if t else 0,
            margin=float(result.margin[t - 1]) if t else 0.0,
        )


def without_history(r: RunResult) -> RunResult:
    """The result without its per-increment history (what a batch keeps of unwatched scenes)."""
    return dataclasses.replace(
        r, angles=None, clearance=None, corrections_per_increment=None, moved_links=None, margin=None
    )
