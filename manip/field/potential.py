"""The global layer: a Laplacian potential field per scene (paper §1.3; docs/method.md, The field).

`solve_field(batch, settings)` rasterizes and relaxes every scene of a SceneBatch in Warp
kernels and returns a `Field`. Two modes:
- fixed (default): each scene's own `iterations` in-place Gauss-Seidel sweeps alternating
  +x+y, -x-y, +x-y, -x+y, the reading of the paper's "7 iterations" (docs/method.md, The field);
- converge: red-black SOR until a scene's residual stops halving between checks (the
  sign-flipping noise floor SOR leaves deep in corridors), then alternating Gauss-Seidel
  sweeps, until on every free cell |5-point residual| <= tolerance * |phi| (docs/method.md, The field;
  tolerance 1e-2), each scene on its own count.
"""

from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from manip.kernels import field as field_kernels
from manip.scene.arrays import SceneBatch
from manip.scene.files import GOAL_VALUE

DTYPES = tuple(field_kernels.NLANE)


@dataclasses.dataclass(frozen=True)
class FieldSettings:
    """How to solve a field. Every default is stated here and recorded with a run."""

    dtype: str = "float64"
    """'float64' (default) or 'float32' (docs/method.md: where float32 underflows)"""
    converge: bool = False
    """solve to the --converge tolerance (docs/method.md, The field) instead of a fixed sweep count"""
    iterations: int | None = None
    """fixed-mode sweeps; None uses each scene's own [field] iterations"""
    tolerance: float = 1e-2
    """converge mode: relative 5-point residual allowed on every free cell"""
    omega: float = 1.9
    """converge mode: SOR over-relaxation for the bulk"""
    sor_iterations: int | None = None
    """converge mode: cap on red-black SOR iterations; each scene also leaves SOR for Gauss-Seidel
    as soon as its worst residual stops halving between checks (SOR's noise floor); None: no cap"""
    max_iterations: int = 200_000
    """converge mode: give up (and report not converged) after this many iterations"""
    check_every: int = 10
    """converge mode: iterations between residual checks"""
    threads: int | None = None
    """CPU threads launching kernels; None: one per core"""

    def __post_init__(self):
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {DTYPES}, got {self.dtype!r}")
        if not 0 < self.omega < 2:
            raise ValueError(f"omega must lie in (0, 2), got {self.omega}")
        if not self.tolerance > 0:
            raise ValueError(f"tolerance must be positive, got {self.tolerance}")
        if self.iterations is not None and self.iterations < 0:
            raise ValueError(f"iterations must be >= 0, got {self.iterations}")
        if self.max_iterations < 1 or self.check_every < 1:
            raise ValueError("max_iterations and check_every must be >= 1")

    @classmethod
    def red_black(cls, iterations: int, omega: float = 1.9, **changes) -> FieldSettings:
        """Exactly `iterations` red-black SOR iterations (no early stop): benchmarks, oracles."""
        return cls(
            converge=True,
            omega=omega,
            sor_iterations=iterations,
            max_iterations=iterations,
            check_every=iterations,
            tolerance=1e-300,
            **changes,
        )


class LaunchPool(ThreadPoolExecutor):
    """Threads that launch Warp kernels; `nthread` is how many chunks a launch is split into."""

    def __init__(self, nthread: int):
        super().__init__(max_workers=nthread, thread_name_prefix="manip-warp")
        self.nthread = nthread


_pools: dict[int, LaunchPool] = {}


def launch_pool(threads: int | None) -> LaunchPool | None:
    """The shared pool of `threads` launch threads (None: one a CPU core), or None for one
    thread (launches then run on the caller's)."""
    n = threads or os.cpu_count() or 1
    if n <= 1:
        return None
    if n not in _pools:
        _pools[n] = LaunchPool(n)
    return _pools[n]


class FieldMemoryError(ValueError):
    """A batch whose fields would not fit in memory (a settings problem: exit 2 in the CLI)."""


def field_bytes(batch: SceneBatch, dtype: str) -> int:
    """Bytes the lane-packed field arrays of a batch take (values and free flags)."""
    nlane = field_kernels.NLANE[dtype]
    ngroup = -(-batch.nscene // nlane)
    nx_max, ny_max = (int(v) for v in batch.grid_shape_np.max(axis=0))  # Python ints: no int32 wrap
    itemsize = 8 if dtype == "float64" else 4
    return 2 * ngroup * nx_max * ny_max * nlane * itemsize


def memory_limit() -> int:
    """Half of this machine's physical memory [bytes]: the most a batch's fields may take."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):
        return 8 << 30


class Field:
    """Solved fields of a batch, lane-packed on the batch's device (kernels/field.py)."""

    def __init__(self, batch: SceneBatch, settings: FieldSettings, zero: bool = True):
        need, limit = field_bytes(batch, settings.dtype), memory_limit()
        if need > limit:
            nx, ny = batch.grid_shape_np.max(axis=0)
            raise FieldMemoryError(
                f"field: {batch.nscene} scene(s) on grids up to {nx} x {ny} need {need / 2**30:.1f} GiB, "
                f"more than half this machine's memory ({2 * limit / 2**30:.1f} GiB); use a smaller grid "
                "(--grid) or fewer scenes a batch (--chunk)"
            )
        self.batch = batch
        self.settings = settings
        self.dtype = settings.dtype
        self.nlane = field_kernels.NLANE[self.dtype]
        self.ngroup = -(-batch.nscene // self.nlane)
        nx_max, ny_max = batch.grid_shape_np.max(axis=0)
        scalar = field_kernels.SCALAR[self.dtype]
        vec = field_kernels.lane_vector(self.dtype)
        d = batch.device
        make = wp.zeros if zero else wp.empty  # empty: the caller rasterizes, which writes every value
        self.phi_lane = make((self.ngroup, nx_max, ny_max, self.nlane), dtype=scalar, device=d)
        """field values, lane view (ngroup, nx_max, ny_max, nlane)"""
        self.free_lane = make((self.ngroup, nx_max, ny_max, self.nlane), dtype=scalar, device=d)
        """1 where a cell is free, 0 where a boundary condition holds it (same shape)"""
        self.phi = self.phi_lane.view(vec)
        """field values, one lane vector a cell (ngroup, nx_max, ny_max)"""
        self.free = self.free_lane.view(vec)
        shapes = np.ones((self.ngroup * self.nlane, 2), np.int32) * 3
        shapes[: batch.nscene] = batch.grid_shape_np
        self.group_shape = wp.array(
            shapes.reshape(self.ngroup, self.nlane, 2).max(axis=1), dtype=wp.vec2i, device=d
        )
        """largest grid of each group's lanes (ngroup, 2)"""
        self.iterations = np.zeros(batch.nscene, np.int64)
        """iterations each scene's field received (nscene,)"""
        self.converged = np.zeros(batch.nscene, bool)
        """converge mode: whether each scene met the tolerance (nscene,)"""

    def _slot(self, sceneid: int):
        return sceneid // self.nlane, sceneid % self.nlane

    def phi_scene(self, sceneid: int) -> np.ndarray:
        """One scene's field as float64 (nx, ny); phi[i, j] is at (i, j) * spacing."""
        g, lane = self._slot(sceneid)
        nx, ny = self.batch.grid_shape_np[sceneid]
        return self.phi_lane.numpy()[g, :nx, :ny, lane].astype(np.float64)

    def fixed_scene(self, sceneid: int) -> np.ndarray:
        """Cells held by a boundary condition (nx, ny) bool."""
        g, lane = self._slot(sceneid)
        nx, ny = self.batch.grid_shape_np[sceneid]
        return self.free_lane.numpy()[g, :nx, :ny, lane] == 0

    def sample(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bilinear value (nscene, npoint) and gradient (nscene, npoint, 2) at point (nscene, npoint, 2)."""
        point = np.asarray(point, np.float64)
        d = self.batch.device
        pts = wp.array(point, dtype=wp.vec2d, device=d)
        value = wp.zeros(point.shape[:2], dtype=wp.float64, device=d)
        gradient = wp.zeros(point.shape[:2], dtype=wp.vec2d, device=d)
        field_kernels.sample(
            self.dtype,
            self.phi_lane,
            self.nlane,
            self.batch.grid_spacing,
            self.batch.grid_shape,
            pts,
            value,
            gradient,
            d,
        )
        return value.numpy(), gradient.numpy()

    def set_scene(self, sceneid: int, phi: np.ndarray, fixed: np.ndarray) -> None:
        """Overwrite one scene's values and held cells (nx, ny): any Dirichlet data, for tests
        and for callers with their own boundary conditions. Call `relax_field` after."""
        g, lane = self._slot(sceneid)
        nx, ny = self.batch.grid_shape_np[sceneid]
        for name, a in (("phi", phi), ("fixed", fixed)):
            if np.shape(a) != (nx, ny):
                raise ValueError(f"{name} must have shape {(nx, ny)}, got {np.shape(a)}")
        fixed = np.asarray(fixed, bool)
        ring = np.zeros((nx, ny), bool)
        ring[0, :] = ring[-1, :] = ring[:, 0] = ring[:, -1] = True
        if not fixed[ring].all():
            raise ValueError("the grid's outer ring must be held")
        values, free = self.phi_lane.numpy(), self.free_lane.numpy()
        values[g, :nx, :ny, lane] = phi
        free[g, :nx, :ny, lane] = ~fixed
        self.phi_lane.assign(values)
        self.free_lane.assign(free)


def field_depth(phi: np.ndarray) -> np.ndarray:
    """The field's depth ln(|GOAL_VALUE| / |phi|) [nats] at every node: 0 at the goal, growing
    down the field's tails (|phi| below 1e-300 counts as 1e-300). The viewer's and the figures'
    image of a field."""
    return np.log(-GOAL_VALUE) - np.log(np.maximum(np.abs(phi), 1e-300))


def rasterize_field(field: Field) -> None:
    """Dirichlet cells and values of every scene (kernels/field.py `rasterize`)."""
    executor = launch_pool(field.settings.threads)
    field_kernels.rasterize(
        field.dtype, field.batch, field.phi_lane, field.free_lane, GOAL_VALUE, executor, field.batch.device
    )


def relax_field(field: Field) -> None:
    """Relax a rasterized field in place, in the mode its settings name."""
    settings, batch = field.settings, field.batch
    d = batch.device
    executor = launch_pool(settings.threads)
    nslot = field.ngroup * field.nlane
    if not settings.converge:
        sweeps = np.zeros(nslot, np.int32)
        sweeps[: batch.nscene] = [
            s.iterations if settings.iterations is None else settings.iterations for s in batch.scenes
        ]
        lane_sweeps = wp.array(sweeps.reshape(field.ngroup, field.nlane), dtype=wp.int32, device=d)
        field_kernels.relax_fixed(
            settings.dtype, field.phi, field.free, field.group_shape, lane_sweeps, executor, d
        )
        field.iterations = sweeps[: batch.nscene].astype(np.int64)
        field.converged = np.zeros(batch.nscene, bool)
        return
    used = np.zeros((nslot,), np.float64)
    used[: batch.nscene] = 1.0
    lane_used = wp.array(
        used.reshape(field.ngroup, field.nlane), dtype=field_kernels.lane_vector(settings.dtype), device=d
    )
    nsor = np.zeros(nslot, np.int32)
    nsor[: batch.nscene] = (
        settings.max_iterations if settings.sor_iterations is None else settings.sor_iterations
    )
    lane_nsor = wp.array(nsor.reshape(field.ngroup, field.nlane), dtype=wp.int32, device=d)
    iterations = wp.zeros((field.ngroup, field.nlane), dtype=wp.int32, device=d)
    converged = wp.zeros((field.ngroup, field.nlane), dtype=wp.int32, device=d)
    field_kernels.relax_converge(
        settings.dtype,
        field.phi,
        field.free,
        field.group_shape,
        lane_used,
        lane_nsor,
        settings.omega,
        settings.tolerance,
        settings.max_iterations,
        settings.check_every,
        iterations,
        converged,
        executor,
        d,
    )
    field.iterations = iterations.numpy().reshape(-1)[: batch.nscene].astype(np.int64)
    field.converged = converged.numpy().reshape(-1)[: batch.nscene].astype(bool)


def solve_field(batch: SceneBatch, settings: FieldSettings | None = None) -> Field:
    """Rasterize and relax every scene of the batch (see the module docstring)."""
    field = Field(batch, settings or FieldSettings(), zero=False)  # the rasterizer writes every value
    rasterize_field(field)
    relax_field(field)
    return field


def descent_path(phi: np.ndarray, fixed: np.ndarray, start: tuple[int, int], max_steps: int | None = None):
    """Steepest 4-neighbour descent over grid nodes from `start`: the list of nodes visited.

    Stops at a held node (the goal, when the field is sound) or where no neighbour is
    strictly lower (a flat or a local minimum: the field gives no direction there).
    """
    nx, ny = phi.shape
    path = [tuple(start)]
    i, j = start
    for _ in range(max_steps or nx * ny):
        if fixed[i, j]:
            break
        best, nxt = phi[i, j], None
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            a, b = i + di, j + dj
            if 0 <= a < nx and 0 <= b < ny and phi[a, b] < best:
                best, nxt = phi[a, b], (a, b)
        if nxt is None:
            break
        i, j = nxt
        path.append(nxt)
    return path
