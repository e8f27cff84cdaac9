"""The controller: the paper's Fig. 8 loop over a batch, increment by increment.

`Controller(batch, field, settings)` holds the state of every scene on the batch's device and
advances all of them in chunks of increments (kernels/control.py), checks every chunk's motion
with the exact verifier (kernels/verify.py), and yields `Frame`s for the scenes being watched.
It knows nothing of files or viewers. Every run goes through `manip.method.methods.solve`, which builds
the controllers a method's stages need.

Modes (ControlSettings.mode; docs/method.md, The controller):
- "settle": Graham's settling alone (paper Fig. 9d): no geometric layer, no safety net;
- "paper": the paper's method as read: settling, margin ellipses (u + m, v + m), ELLIPSE,
  BACK (eq 14 as docs/method.md reads it), dynamic margins (eq 13), and an exact safety net;
- "slide": our soft contact that keeps the arm moving (see kernels/control.py).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator, Sequence

import numpy as np
import warp as wp

from manip import fmath, interrupt, progress
from manip.control.runs import NO_START, STATUS, Frame, RunResult, no_start_result
from manip.control.settings import ControlSettings, option_data, options
from manip.control.start import SHAPES, StartError, default_start, default_starts, no_start  # noqa: F401  (StartError: also manip.control.controller.StartError)
from manip.field.potential import Field
from manip.field.potential import launch_pool as _executor
from manip.field.world import WorldField
from manip.kernels import check as check_kernels
from manip.kernels import control as control_kernels
from manip.kernels import field as field_kernels
from manip.kernels import verify as verify_kernels
from manip.kernels.types import (
    EnableBit,
    Floor,
    Model,
    Out,
    Proposal,
    Scratch,
    State,
)
from manip.scene import geometry
from manip.scene.arrays import SceneBatch


def _struct(cls, **fields):
    """A Warp struct instance of `cls` with `fields` set."""
    out = cls()
    for name, value in fields.items():
        setattr(out, name, value)
    return out


_CONTROLLER_MODEL = (
    "obstacle_rotation",
    "step",
    "margin",
    "control_points",
    "approach_radius",
    "reach",
    "net_floor",
    "world",
)
"""Model's arrays that the controller makes; the others are the SceneBatch's"""
_MOVING_MODEL = ("obstacle_center", "obstacle_angle", "obstacle_rotation", "wall_start", "wall_end")
"""Model's arrays that a moving batch's increments rewrite (kernels/world.py `place`): the
controller's own copies"""
_BATCH_MODEL = tuple(name for name in Model.vars if name not in _CONTROLLER_MODEL)


class Controller:
    """Every scene of a batch, advanced together (paper Fig. 8)."""

    def __init__(
        self,
        batch: SceneBatch,
        field: Field,
        settings: ControlSettings,
        initial: Sequence[np.ndarray | None] | None = None,
    ):
        self.batch = batch
        self.field = field
        self.settings = settings
        self.option, self.limits, self.runtime = options(settings)
        """what an increment does, when a run stops, how it is computed (kernels/types.py); a
        caller may replace them before `run` (a chunk no longer than the one made for)"""
        self.moving = bool(batch.moving.any())
        if self.moving and settings.refresh > 0:  # a moving world is looked at every `refresh`
            self.runtime = dataclasses.replace(self.runtime, chunk=settings.refresh)
        self.executor = _executor(self.runtime.threads)
        self._lay_starts(initial)
        self._start_state()
        self._scene_numbers()
        self._scratch_arrays()
        self._out_arrays(self.runtime.chunk)
        self._check_arrays()
        self._structs()

    def _lay_starts(self, initial) -> None:
        """Each scene's start: the caller's, the scene's own, or the default start
        (`settings.start`), every default start of the batch laid in one launch."""
        scenes, n = self.batch.scenes, self.batch.nscene
        starts = [initial[sceneid] if initial is not None else None for sceneid in range(n)]
        starts = [sc.initial if given is None else given for sc, given in zip(scenes, starts, strict=True)]
        laid = [sceneid for sceneid, given in enumerate(starts) if given is None]
        self.no_start = []
        """scenes for which no default start could be laid: status 'no start', never advanced
        (their angles all 0, a stand-in no result reads)"""
        if laid:
            _, grad = self.field.sample(np.array([[sc.base + 1e-9] for sc in scenes]))  # every scene's row
            made = default_starts([scenes[k] for k in laid], [-grad[k, 0] for k in laid], self.option.start)
            for k, given in zip(laid, made, strict=True):
                if given is None:
                    self.no_start.append(k)
                    given = np.zeros(scenes[k].nlink)
                starts[k] = given
        self.initial = [np.asarray(given, np.float64) for given in starts]
        angle = np.zeros((n, self.batch.nlink_max))
        for sceneid, a in enumerate(self.initial):
            angle[sceneid, : len(a)] = a
        self.angle = wp.array(angle, dtype=wp.float64, device=self.batch.device)
        """absolute link angles (nscene, nlink_max) [rad]"""

    def _start_state(self) -> None:
        """Each run's state at its start: reached or unreachable already, best so far, totals."""
        scenes, n, d = self.batch.scenes, self.batch.nscene, self.batch.device
        angle = self.angle.numpy()
        status = np.zeros(n, np.int32)
        lengths = np.zeros((n, self.batch.nlink_max))
        for sceneid, sc in enumerate(scenes):
            lengths[sceneid, : sc.nlink] = sc.link_length
        # zero-length padding adds exact zeros: each tip is the one of its own chain, bit for bit
        self._bases, self._lengths = np.array([sc.base for sc in scenes]), lengths
        tip = geometry.chain_joints(self._bases, lengths, angle)[:, -1]
        dist = np.linalg.norm(tip - np.array([sc.goal for sc in scenes]), axis=1)
        reach = np.array([sc.link_length.sum() for sc in scenes])
        base_goal = np.array([fmath.norm(sc.goal - sc.base) for sc in scenes])
        tol = np.array([sc.goal_tolerance for sc in scenes])
        status[dist <= tol] = control_kernels.REACHED
        status[(status == 0) & (reach + tol < base_goal)] = control_kernels.UNREACHABLE
        status[self.no_start] = NO_START
        self.status = wp.array(status, dtype=wp.int32, device=d)
        self.increments = wp.zeros(n, dtype=wp.int32, device=d)
        self.best_distance = wp.array(dist, dtype=wp.float64, device=d)
        self.best_depth = wp.full(n, 1e300, dtype=wp.float64, device=d)
        self.best_at = wp.zeros(n, dtype=wp.int32, device=d)
        self.anchor = wp.array(angle, dtype=wp.float64, device=d)
        self.anchor_at = wp.zeros(n, dtype=wp.int32, device=d)
        """freeze: the angles each arm has stayed near, and the increment they were set"""
        self.least_clearance = wp.zeros(n, dtype=wp.float64, device=d)
        """each run's smallest clearance, start included (set by `run`) [units]"""
        self.total_corrections = wp.zeros(n, dtype=wp.int64, device=d)
        self.total_scaled = wp.zeros(n, dtype=wp.int32, device=d)
        """each run's soft-contact corrections and net-scaled increments so far"""

    def _scene_numbers(self) -> None:
        """The control numbers of each scene the kernels read: step, margins, control points,
        the final approach's radius, the exact-clearance reach, the net's floor."""
        scenes, d, opt = self.batch.scenes, self.batch.device, self.option
        self.step = wp.array([sc.step for sc in scenes], dtype=wp.float64, device=d)
        self.margin = wp.array(np.array([sc.margin for sc in scenes]), dtype=wp.vec2d, device=d)
        self.control_points = wp.array([sc.control_points for sc in scenes], dtype=wp.int32, device=d)
        approach = opt.approach * self.batch.grid_spacing_np
        self.approach_radius = wp.array(approach, dtype=wp.float64, device=d)
        biggest_turn = np.array([sc.step * max(1.0, opt.cap) for sc in scenes])
        reach = np.array([sc.link_length.sum() for sc in scenes])
        self.reach = wp.array(
            3.0 * np.array([sc.margin[1] for sc in scenes]) + 2.5 * biggest_turn * reach,
            dtype=wp.float64,
            device=d,
        )
        """distance within which clearances are computed exactly [units]; beyond it a bound"""
        self.net_floor = wp.array(0.5 * np.array([sc.margin[0] for sc in scenes]), dtype=wp.float64, device=d)
        """the safety net's floor: no link's clearance falls to it (`ControlSettings.floor`)"""
        self.obstacle_rotation = field_kernels.obstacle_rotations(self.batch)
        """(cos, sin) of each obstacle's angle (nscene, nobstacle_max), once per batch"""
        self.world = self.batch.world
        """how the obstacles and walls move (kernels/world.py)"""

    def _scratch_arrays(self) -> None:
        """The increment's scratch (kernels/types.py Scratch), made once a batch."""
        n, nl, d, opt = self.batch.nscene, self.batch.nlink_max, self.batch.device, self.option
        ncontact = control_kernels.NCONTACT_MAX
        self.joint = wp.zeros((n, nl + 1), dtype=wp.vec2d, device=d)
        self.delta = wp.zeros((n, nl), dtype=wp.float64, device=d)
        self.direction = wp.zeros((n, nl), dtype=wp.vec2d, device=d)
        """(cos, sin) of each link's angle, the kernel's cache within a chunk"""
        self.link_clearance = wp.zeros((n, nl), dtype=wp.float64, device=d)
        self.clearance_t = wp.zeros((n, nl), dtype=wp.float64, device=d)
        self.contact_link = wp.zeros((n, ncontact), dtype=wp.int32, device=d)
        self.contact_geom = wp.zeros((n, ncontact), dtype=wp.vec4d, device=d)
        self.contact_other = wp.zeros((n, ncontact), dtype=wp.vec2d, device=d)
        """self-contact: each contact's other link (-1 none, -2 a fold) and place along it"""
        npair = nl * nl if opt.enabled(EnableBit.SELF_CONTACT) else 1
        self.pair_dist = wp.zeros((n, npair), dtype=wp.float64, device=d)
        self.pair_t = wp.zeros((n, npair), dtype=wp.float64, device=d)
        self.pair_cand = wp.zeros((n, npair), dtype=wp.vec2d, device=d)
        """self-contact: the distance of links a, b at [a nlink + b], the t it is exact at, and
        the pairs that may limit a step of the net (each with its relative-motion bound)"""
        self.target = wp.zeros((n, nl + 1), dtype=wp.vec2d, device=d)
        npath = control_kernels.NPATH if opt.proposal == Proposal.FOLLOW else 1
        self.tip_path = wp.zeros((n, npath), dtype=wp.vec2d, device=d)
        """the tip's past path, a ring of NPATH points (follow proposal) [units]"""
        self.tip_count = wp.zeros(n, dtype=wp.int32, device=d)
        self.order = wp.zeros(n, dtype=wp.int32, device=d)
        """the running scenes' ids, first, for each chunk's launch"""
        self.claims = wp.zeros(1, dtype=wp.int32, device=d)
        """the shared counter the threads take scenes from (kernels/claim.py)"""

    def _out_arrays(self, c: int) -> None:
        """A launch's per-increment history (kernels/types.py Out), for launches of c increments
        at most."""
        n, nl, d = self.batch.nscene, self.batch.nlink_max, self.batch.device
        self.angle_out = wp.zeros((n, c, nl), dtype=wp.float64, device=d)
        self.clearance_out = wp.zeros((n, c), dtype=wp.float64, device=d)
        self.corrections_out = wp.zeros((n, c), dtype=wp.int32, device=d)
        self.scale_out = wp.zeros((n, c), dtype=wp.float64, device=d)
        self.moved_out = wp.zeros((n, c), dtype=wp.int32, device=d)
        """links the soft-contact layer moved in each increment, a bit per link (link 30 on: bit 30)"""
        self.margin_out = wp.zeros((n, c), dtype=wp.float64, device=d)
        """largest margin in use in each increment (eq 13 in paper mode) [units]"""
        self.done = wp.zeros(n, dtype=wp.int32, device=d)

    def _check_arrays(self) -> None:
        """The exact check's inputs and scratch, and the run's start checked for self-contact."""
        scenes, n, d, opt = self.batch.scenes, self.batch.nscene, self.batch.device, self.option
        turn_unit = None
        if opt.enabled(EnableBit.STRIDE):  # `substeps` states per this much turn [rad]
            unit = np.array([sc.step * max(1.0, opt.cap) for sc in scenes])
            turn_unit = wp.array(unit, dtype=wp.float64, device=d)
        self.check = check_kernels.check_state(self.batch, self.runtime.substeps, turn_unit=turn_unit)
        """the exact check's inputs and scratch (kernels/verify.py), made once a batch; its
        `self_collided_at` (nscene,) is each run's first self-contact (0: the start)"""
        verify_kernels.check_start(self.check, self.angle)
        self.angle_before = wp.zeros_like(self.angle)
        self.increments_before = wp.zeros_like(self.increments)
        self.collided_at = wp.full(n, -1, dtype=wp.int32, device=d)

    def _structs(self) -> None:
        """The kernels' structs over the arrays above (kernels/types.py): the field each scene
        samples (a moving batch's own, kept where the world is), the model (a moving batch's own
        copies of the obstacle and wall arrays its increments rewrite), state, scratch, out."""
        n, d = self.batch.nscene, self.batch.device
        self.phi = field_kernels.scene_major(self.field.dtype, self.field.phi_lane, n, self.executor, d)
        """the field, each scene's values contiguous (nscene, nx_max, ny_max, 1): the increment
        samples one scene for a whole chunk, so its values stay in cache (the lane view mixes 8)"""
        self.phi_nlane = 1
        """scenes a group of `phi` holds (`field.phi_lane` with `field.nlane` works the same)"""
        model_arrays = {
            **{name: getattr(self.batch, name) for name in _BATCH_MODEL},
            **{name: getattr(self, name) for name in _CONTROLLER_MODEL},
        }
        self._world_field = None
        self._option_data = None
        if self.moving:
            model_arrays.update({name: wp.clone(model_arrays[name]) for name in _MOVING_MODEL})
            if self.settings.refresh > 0:
                self._world_field = WorldField(self.field, self.runtime.threads, d)
                self.phi, self.phi_nlane = self._world_field.field.phi_lane, self._world_field.field.nlane
        self.model = _struct(Model, **model_arrays)
        """the scenes and their control numbers as the kernels read them (kernels/types.py)"""
        self.state = _struct(State, **{name: getattr(self, name) for name in State.vars})
        """each scene's run so far, the arrays above (kernels/types.py)"""
        self.scratch = _struct(Scratch, **{name: getattr(self, name) for name in Scratch.vars})
        outs = {name: getattr(self, f"{name}_out") for name in Out.vars if name != "done"}
        self.out = _struct(Out, **outs, done=self.done)
        """the chunk's per-increment history, the arrays above"""
        if self.option.floor == Floor.START:
            floor = np.minimum(self.net_floor.numpy(), 0.5 * self.start_clearance())
            self.net_floor.assign(floor)

    def start_clearance(self) -> np.ndarray:
        """Smallest exact link clearance of every scene's current state (nscene,) [units]."""
        b = self.batch
        out = wp.zeros(b.nscene, dtype=wp.float64, device=b.device)
        wp.launch(
            control_kernels.clearance_kernel(),
            dim=b.nscene,
            inputs=[self.model, self.angle, self.scratch],
            outputs=[out],
            device=b.device,
        )
        return out.numpy().copy()

    def _split_launch(self, launch_for, n: int):
        """launch_for(start, count) over `order[0:n]`: on the CPU threads all n each (the
        kernels then take scenes from a shared counter), else one launch."""
        if self.executor is None or not self.batch.device.is_cpu:
            launch_for(0, n)
            return
        futures = [self.executor.submit(launch_for, 0, n) for _ in range(self.executor.nthread)]
        for f in futures:
            f.result()

    def _launch(self):
        """One chunk for the running scenes only, listed in `order`. On a CPU with several
        threads, each thread's launch takes scenes one at a time from a shared counter until
        none is left (kernels/claim.py), each scene's exact check (kernels/verify.py
        check_scene) right after its increments, while its states are in cache: the threads
        finish together however the scenes' costs vary (an even split by count left one
        thread idle for a fifth of a chunk). Otherwise (a GPU, one thread) one launch of them
        all, each scene checked the same way."""
        b = self.batch
        running = np.flatnonzero(self.status.numpy() == control_kernels.RUNNING).astype(np.int32)
        self.order.assign(np.concatenate([running, np.zeros(b.nscene - len(running), np.int32)]))
        self.done.zero_()
        nrun = len(running)
        dynamic = self.executor is not None and b.device.is_cpu
        if dynamic:
            self.claims.zero_()

        if self._option_data is None or self._option_data[0] != (self.option, self.limits):
            self._option_data = ((self.option, self.limits), option_data(self.option, self.limits))
        opt = self._option_data[1]  # made again only where a caller replaced option or limits
        kernel = control_kernels.increment_kernel(self.field.dtype, self.option.contact)

        def increment(start, count):
            wp.launch(
                kernel,
                dim=count,
                inputs=[
                    self.model,
                    self.phi,
                    self.phi_nlane,
                    opt,
                    min(self.runtime.chunk, self.angle_out.shape[1]),
                    self.order,
                    start,
                    self.claims,
                    nrun if dynamic else 0,
                    self.state,
                    self.scratch,
                    self.check,
                    self.out,
                ],
                device=b.device,
            )

        self._split_launch(increment, nrun)

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """One chunk of increments for every running scene, then the exact check of its motion.

        Returns (increments before the chunk, increments done in it), both (nscene,).
        """
        before = self.increments.numpy().copy()  # .numpy() is a view on CPU
        if self._world_field is not None and before.any():
            self._world_field.refresh(before, self.status.numpy() == control_kernels.RUNNING)
            depth = self.best_depth.numpy().copy()
            depth[self._world_field.refreshed] = float(control_kernels.RESET_DEPTH)
            self.best_depth.assign(depth)
        wp.copy(self.angle_before, self.angle)
        wp.copy(self.increments_before, self.increments)
        self._launch()
        return before, self.done.numpy().copy()

    def tip_distance(self) -> np.ndarray:
        """Each scene's tip distance from its goal now (nscene,) [units]."""
        tips = geometry.chain_joints(self._bases, self._lengths, self.angle.numpy())[:, -1]
        return np.linalg.norm(tips - np.array([sc.goal for sc in self.batch.scenes]), axis=1)

    @property
    def running(self) -> bool:
        return bool((self.status.numpy() == control_kernels.RUNNING).any())

    def run(
        self, watch: Sequence[int] = (), keep: bool | Sequence[int] = False, stop=None
    ) -> Iterator[Frame]:
        """Advance until every scene has stopped; yield a Frame per increment of each watched
        scene. `keep`: True (all) or scene ids whose history `results()` returns. `stop`: a
        function of the controller called after each chunk (its motion checked), returning
        the ids of scenes to end where they are, with status 'budget'."""
        n = self.batch.nscene
        keep_ids = set(range(n)) if keep is True else set(keep or ())
        watch = list(watch)
        track = keep_ids | set(watch)
        self._history = {i: [self.initial[i].copy()] for i in track}
        self._clear_hist = {i: [] for i in track}
        self._corr_hist = {i: [] for i in track}
        self._moved_hist = {i: [] for i in track}
        self._margin_hist = {i: [] for i in track}
        self._keep = keep_ids
        self.least_clearance.assign(self.start_clearance())
        self.total_corrections.zero_()
        self.total_scaled.zero_()
        self._started = time.perf_counter()
        nlink = [sc.nlink for sc in self.batch.scenes]
        for sceneid in watch:
            yield self._frame(sceneid, 0, self.initial[sceneid], np.nan, 0, 1.0)
        while self.running:
            interrupt.check()  # Ctrl-C or SIGTERM: a batch's chunk ends within one chunk of increments
            before, done = self.advance()
            progress.tick(self)
            if track:
                clear = self.clearance_out.numpy()
                corr = self.corrections_out.numpy()
                scale = self.scale_out.numpy()
                moved = self.moved_out.numpy()
                margin = self.margin_out.numpy()
                angles = self.angle_out.numpy()
                for sceneid in track:
                    m = int(done[sceneid])
                    a = angles[sceneid, :m, : nlink[sceneid]].copy()  # .numpy() is a view on CPU
                    self._history[sceneid].extend(a)
                    self._clear_hist[sceneid].extend(clear[sceneid, :m])
                    self._corr_hist[sceneid].extend(corr[sceneid, :m])
                    self._moved_hist[sceneid].extend(moved[sceneid, :m])
                    self._margin_hist[sceneid].extend(margin[sceneid, :m])
                    if sceneid in watch:
                        for t in range(m):
                            frame = self._frame(
                                sceneid,
                                int(before[sceneid]) + t + 1,
                                a[t],
                                float(clear[sceneid, t]),
                                int(corr[sceneid, t]),
                                float(scale[sceneid, t]),
                            )
                            frame.moved_links = int(moved[sceneid, t])
                            frame.margin = float(margin[sceneid, t])
                            yield frame
            if stop is not None:
                ended = np.asarray(stop(self), dtype=int)
                if len(ended):
                    status = self.status.numpy()  # a view on the CPU
                    ended = ended[status[ended] == control_kernels.RUNNING]
                    if len(ended):
                        status[ended] = control_kernels.BUDGET
                        if not self.batch.device.is_cpu:
                            self.status.assign(status)
        self.wall_s = time.perf_counter() - self._started

    def _frame(self, sceneid, increment, angle, clearance, corrections, scale) -> Frame:
        sc = self.batch.scenes[sceneid]
        return Frame(
            sceneid=sceneid,
            increment=increment,
            angle=np.array(angle),
            joint=geometry.chain_joints(sc.base, sc.link_length, np.asarray(angle)),
            clearance=clearance,
            corrections=corrections,
            scale=scale,
            status=STATUS[int(self.status.numpy()[sceneid])] if increment else "running",
        )

    def results(self) -> list[RunResult]:
        """How each scene ended (call after `run` is exhausted)."""
        status = self.status.numpy()
        increments = self.increments.numpy()
        collided_at = self.collided_at.numpy()
        self_collided_at = self.check.self_collided_at.numpy()
        angle = self.angle.numpy()
        least = self.least_clearance.numpy()
        corrections = self.total_corrections.numpy()
        scaled = self.total_scaled.numpy()
        out = []
        tips = geometry.chain_joints(self._bases, self._lengths, angle)[:, -1]  # padding adds zeros
        for sceneid, sc in enumerate(self.batch.scenes):
            if sceneid in self.no_start:
                out.append(no_start_result(sc, self.initial[sceneid], sceneid in self._keep))
                continue
            tip = tips[sceneid]
            hist = self._history.get(sceneid) if sceneid in self._keep else None
            collided = bool(collided_at[sceneid] >= 0)
            min_clear = 0.0 if collided else float(least[sceneid])
            out.append(
                RunResult(
                    scene=sc,
                    status=STATUS[int(status[sceneid])],
                    reached=bool(status[sceneid] == control_kernels.REACHED),
                    collided=collided,
                    collided_at=int(collided_at[sceneid]),
                    self_collided=bool(self_collided_at[sceneid] >= 0),
                    self_collided_at=int(self_collided_at[sceneid]),
                    increments=int(increments[sceneid]),
                    tip_error=float(fmath.norm(tip - sc.goal)),
                    min_clearance=min_clear,
                    corrections=int(corrections[sceneid]),
                    net_scaled=int(scaled[sceneid]),
                    initial=self.initial[sceneid],
                    angles=np.array(hist) if hist is not None else None,
                    clearance=np.array(self._clear_hist[sceneid]) if hist is not None else None,
                    corrections_per_increment=(
                        np.array(self._corr_hist[sceneid], np.int32) if hist is not None else None
                    ),
                    moved_links=np.array(self._moved_hist[sceneid], np.int32) if hist is not None else None,
                    margin=np.array(self._margin_hist[sceneid]) if hist is not None else None,
                )
            )
        return out
