"""A moving batch's field kept where the world is (docs/method.md, Moving obstacles).

`WorldField` holds a copy of a batch's field scenes (a variant's grown ellipses, say) and its
own field. At each `refresh` the scenes still running in which something has moved a grid cell
since their field was solved are moved to their time (increments times the time step;
kernels/world.py) and their fields solved again with the scene's own `iterations` sweeps
(alternating Gauss-Seidel): in the fixed mode from cold (the static method's field of the world
as it is then); a converged field warm, its free cells keeping their values (a full solve each
time would cost a thousand sweeps). The other scenes' cells are left as they are. The
controller samples this field's lane view.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from manip.field.potential import Field, FieldSettings, launch_pool
from manip.kernels import field as field_kernels
from manip.kernels import world as world_kernels
from manip.scene.arrays import SceneBatch
from manip.scene.files import GOAL_VALUE


class WorldField:
    """The field of a batch's moving world, re-solved as it moves."""

    def __init__(self, field: Field, threads: int | None, device, cells: float = 1.0):
        self.batch = SceneBatch(field.batch.scenes, device)
        """the field's scenes; their obstacle and wall arrays are rewritten at each refresh"""
        self.world = self.batch.world  # made before any rewrite: the scenes at t = 0
        self.settings: FieldSettings = field.settings
        self.field = Field(self.batch, field.settings, zero=False)
        wp.copy(self.field.phi_lane, field.phi_lane)
        wp.copy(self.field.free_lane, field.free_lane)
        self.threads = threads
        n, d = self.batch.nscene, self.batch.device
        self.active = wp.zeros(n, dtype=wp.int32, device=d)
        self.increments = wp.zeros(n, dtype=wp.int32, device=d)
        self.rotation = wp.zeros(self.batch.obstacle_angle.shape, dtype=wp.vec2d, device=d)
        self.refreshed = np.zeros(n, bool)
        """the scenes the last refresh solved again"""
        self.running = wp.zeros(n, dtype=wp.int32, device=d)
        self.solved_at = wp.zeros(n, dtype=wp.int32, device=d)
        self.threshold = wp.array(cells * self.batch.grid_spacing_np, dtype=wp.float64, device=d)
        """a scene is solved again once something in it has moved this far [units]: `cells` cells"""
        nslot = self.field.ngroup * self.field.nlane
        self._sweeps = np.zeros(nslot, np.int32)
        self._sweeps[:n] = [s.iterations if field.settings.iterations is None else field.settings.iterations
                            for s in self.batch.scenes]  # fmt: skip
        self.lane_sweeps = wp.zeros((self.field.ngroup, self.field.nlane), dtype=wp.int32, device=d)
        """each lane's sweeps at a refresh: its scene's where it is solved again, else 0"""

    def refresh(self, increments: np.ndarray, running: np.ndarray) -> None:
        """Solve again, where the world is after their `increments` (nscene,), the fields of the
        running moving scenes in which something has moved `cells` cells since their last
        solve (kernels/world.py `moved_scenes`)."""
        b, f, d = self.batch, self.field, self.batch.device
        self.running.assign(np.asarray(running, np.int32))
        self.increments.assign(np.asarray(increments, np.int32))
        world_kernels.moved_scenes(
            self.world, self.running, self.increments, b, self.threshold, self.solved_at, self.active
        )
        act = self.active.numpy().astype(bool)
        self.refreshed = act
        if not act.any():
            return
        world_kernels.place_scenes(self.world, self.active, self.increments, b, self.rotation)
        executor = launch_pool(self.threads)
        converge = self.settings.converge
        field_kernels.rasterize(
            f.dtype, b, f.phi_lane, f.free_lane, GOAL_VALUE, executor, d,
            active=self.active, keep=converge, rotation=self.rotation,
        )  # fmt: skip
        sweeps = self._sweeps.copy()
        sweeps[: b.nscene] *= act
        self.lane_sweeps.assign(sweeps.reshape(f.ngroup, f.nlane))
        field_kernels.relax_fixed(f.dtype, f.phi, f.free, f.group_shape, self.lane_sweeps, executor, d)
