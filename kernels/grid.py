"""Breadth-first search over a grid's free nodes: the route measure of the scene generator.

One thread per grid (a serial BFS with its own queue), so a batch of grids runs at once and
a single grid costs one launch. 4-connected, unit steps. The free nodes too, for many scenes
in one launch.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

from collections.abc import Sequence

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.hits import point_in_ellipse

wp.set_module_options(MODULE_OPTIONS)


@wp.kernel
def _free_nodes(
    h: wp.array(dtype=wp.float64),  # (nscene,)
    size: wp.array(dtype=wp.vec2d),
    grid_shape: wp.array(dtype=wp.vec2i),
    obstacle_center: wp.array2d(dtype=wp.vec2d),  # (nscene, nobstacle_max)
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    obstacle_rotation: wp.array2d(dtype=wp.vec2d),  # (cos, sin) of each angle
    nobstacle: wp.array(dtype=wp.int32),
    wall_start: wp.array2d(dtype=wp.vec2d),  # (nscene, nwall_max)
    wall_end: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    free_out: wp.array3d(dtype=wp.uint8),  # (nscene, nx_max, ny_max), 0 beyond a scene's grid
):
    """Node (i, j) of scene s at (i h, j h) is free: strictly inside the envelope, outside every
    closed ellipse and more than h / 2 from every wall segment."""
    s, i, j = wp.tid()
    shape = grid_shape[s]
    if i >= shape[0] or j >= shape[1]:
        free_out[s, i, j] = wp.uint8(0)
        return
    hs = h[s]
    box = size[s]
    p = wp.vec2d(wp.float64(i) * hs, wp.float64(j) * hs)
    ok = p[0] > wp.float64(0.0) and p[0] < box[0] and p[1] > wp.float64(0.0) and p[1] < box[1]
    for o in range(nobstacle[s]):
        if point_in_ellipse(p, obstacle_center[s, o], obstacle_radii[s, o], obstacle_rotation[s, o]):
            ok = False
    for w in range(nwall[s]):
        a = wall_start[s, w]
        d = wall_end[s, w] - a
        dd = wp.dot(d, d)
        t = wp.float64(0.0)
        if dd > wp.float64(0.0):
            t = wp.clamp(wp.dot(p - a, d) / dd, wp.float64(0.0), wp.float64(1.0))
        if not (wp.length(p - (a + t * d)) > wp.float64(0.5) * hs):
            ok = False
    free_out[s, i, j] = wp.uint8(1) if ok else wp.uint8(0)


@wp.kernel
def _bfs(
    free: wp.array3d(dtype=wp.uint8),  # (ngrid, nx, ny): 1 where a node may be entered
    start: wp.array(dtype=wp.vec2i),
    end: wp.array(dtype=wp.vec2i),
    # Scratch (ngrid, nx * ny):
    queue: wp.array2d(dtype=wp.int32),
    steps: wp.array3d(dtype=wp.int32),  # (ngrid, nx, ny), -1 where not reached
    # Out:
    steps_out: wp.array(dtype=wp.int32),  # steps from start to end, -1 where unreachable
):
    g = wp.tid()
    nx = free.shape[1]
    ny = free.shape[2]
    for i in range(nx):
        for j in range(ny):
            steps[g, i, j] = -1
    s = start[g]
    e = end[g]
    steps[g, s[0], s[1]] = 0
    queue[g, 0] = s[0] * ny + s[1]
    head = int(0)
    tail = int(1)
    found = int(-1)
    while head < tail:
        node = queue[g, head]
        head += 1
        i = node // ny
        j = node - i * ny
        d = steps[g, i, j]
        if i == e[0] and j == e[1]:
            found = d
            break
        for k in range(4):
            ii = i
            jj = j
            if k == 0:
                ii = i + 1
            elif k == 1:
                ii = i - 1
            elif k == 2:
                jj = j + 1
            else:
                jj = j - 1
            if ii >= 0 and ii < nx and jj >= 0 and jj < ny:
                if free[g, ii, jj] != wp.uint8(0) and steps[g, ii, jj] < 0:
                    steps[g, ii, jj] = d + 1
                    queue[g, tail] = ii * ny + jj
                    tail += 1
    steps_out[g] = found


def scene_geometry(scene, device: str = "cpu") -> tuple[wp.array, ...]:
    """One scene's obstacles and walls as Warp arrays of vec2d: centres, semi-axes, (cos, sin)
    of each angle, wall starts, wall ends (the single-scene kernels' inputs)."""

    def arr(x):
        return wp.array(np.asarray(x, float).reshape(-1, 2), dtype=wp.vec2d, device=device)

    rotation = np.stack([np.cos(scene.obstacle_angle), np.sin(scene.obstacle_angle)], axis=-1)
    return tuple(
        arr(x)
        for x in (scene.obstacle_center, scene.obstacle_radii, rotation, scene.wall_start, scene.wall_end)
    )


def batch_geometry(batch) -> list[wp.array]:
    """A CPU SceneBatch's obstacles and walls as the batched kernels take them: centres,
    semi-axes, (cos, sin) of each angle (the host's NumPy values, as manip.scene.geometry computes
    them), counts, wall starts, wall ends, counts."""
    angle = batch.obstacle_angle.numpy()
    rotation = wp.array(np.stack([np.cos(angle), np.sin(angle)], axis=-1), dtype=wp.vec2d, device="cpu")
    return [
        batch.obstacle_center, batch.obstacle_radii, rotation, batch.nobstacle,
        batch.wall_start, batch.wall_end, batch.nwall,
    ]  # fmt: skip


def free_nodes_batch(batch) -> list[np.ndarray]:
    """Each scene's free grid nodes (nx, ny) of a CPU SceneBatch, as `_free_nodes` defines them,
    in one launch."""
    shapes = batch.grid_shape_np
    nx, ny = (int(x) for x in shapes.max(axis=0))
    out = wp.zeros((batch.nscene, nx, ny), dtype=wp.uint8, device="cpu")
    wp.launch(
        _free_nodes,
        dim=out.shape,
        inputs=[batch.grid_spacing, batch.envelope_size, batch.grid_shape, *batch_geometry(batch)],
        outputs=[out],
        device="cpu",
    )
    free = out.numpy().astype(bool)
    return [free[s, :a, :b] for s, (a, b) in enumerate(shapes)]


def _run_bfs(free: Sequence[np.ndarray], start, end) -> tuple[np.ndarray, list[np.ndarray]]:
    """The search on each grid (free[g]: (nx_g, ny_g) uint8): steps from start[g] to end[g]
    (-1 where unreachable) (ngrid,), and each grid's steps to every node (-1 where none)."""
    shapes = np.array([np.shape(f) for f in free], np.int32).reshape(-1, 2)
    nx, ny = (int(x) for x in shapes.max(axis=0))
    padded = np.zeros((len(free), nx, ny), np.uint8)
    for g, f in enumerate(free):
        padded[g, : f.shape[0], : f.shape[1]] = f
    out = wp.zeros(len(free), dtype=wp.int32, device="cpu")
    steps = wp.zeros((len(free), nx, ny), dtype=wp.int32, device="cpu")
    wp.launch(
        _bfs,
        dim=len(free),
        inputs=[
            wp.array(padded, dtype=wp.uint8, device="cpu"),
            wp.array(np.array(start, np.int32).reshape(-1, 2), dtype=wp.vec2i, device="cpu"),
            wp.array(np.array(end, np.int32).reshape(-1, 2), dtype=wp.vec2i, device="cpu"),
            wp.zeros((len(free), nx * ny), dtype=wp.int32, device="cpu"),
            steps,
        ],
        outputs=[out],
        device="cpu",
    )
    all_steps = steps.numpy()
    return out.numpy(), [all_steps[g, :a, :b] for g, (a, b) in enumerate(shapes)]


def grid_distances_batch(free: Sequence[np.ndarray], sources) -> list[np.ndarray]:
    """`grid_distances` of many grids in one launch."""
    grids = []
    for f, source in zip(free, sources, strict=True):
        f = np.array(f, dtype=np.uint8)
        f[tuple(source)] = 1
        grids.append(f)
    if not grids:
        return []
    return _run_bfs(grids, sources, [(-1, -1)] * len(grids))[1]


def grid_distances(free: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """Fewest 4-connected unit steps from node `source` to every node (nx, ny) through nodes
    where the boolean grid `free` is True (`source` counts as free); -1 where none."""
    return grid_distances_batch([free], [source])[0]


def grid_steps(free: np.ndarray, start: tuple[int, int], end: tuple[int, int]) -> int | None:
    """Fewest 4-connected unit steps from node `start` to node `end` through nodes where the
    boolean grid `free` (nx, ny) is True (start and end count as free); None if none."""
    free = np.array(free, dtype=np.uint8)
    free[tuple(start)] = free[tuple(end)] = 1
    steps = int(_run_bfs([free], [start], [end])[0][0])
    return None if steps < 0 else steps
