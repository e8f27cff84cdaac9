"""Breadth-first search over a grid's free nodes: the route measure of the scene generator.

One thread per grid (a serial BFS with its own queue), so a batch of grids runs at once and
a single grid costs one launch. 4-connected, unit steps.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.field import _point_in_ellipse

wp.set_module_options(MODULE_OPTIONS)


@wp.kernel
def _free_nodes(
    h: wp.float64,
    size: wp.vec2d,
    obstacle_center: wp.array(dtype=wp.vec2d),
    obstacle_radii: wp.array(dtype=wp.vec2d),
    obstacle_rotation: wp.array(dtype=wp.vec2d),  # (cos, sin) of each angle
    wall_start: wp.array(dtype=wp.vec2d),
    wall_end: wp.array(dtype=wp.vec2d),
    free_out: wp.array3d(dtype=wp.uint8),  # (1, nx, ny)
):
    """Node (i, j) at (i h, j h) is free: strictly inside the envelope, outside every closed
    ellipse and more than h / 2 from every wall segment."""
    i, j = wp.tid()
    p = wp.vec2d(wp.float64(i) * h, wp.float64(j) * h)
    ok = p[0] > wp.float64(0.0) and p[0] < size[0] and p[1] > wp.float64(0.0) and p[1] < size[1]
    for o in range(obstacle_center.shape[0]):
        if _point_in_ellipse(p, obstacle_center[o], obstacle_radii[o], obstacle_rotation[o]):
            ok = False
    for w in range(wall_start.shape[0]):
        a = wall_start[w]
        d = wall_end[w] - a
        dd = wp.dot(d, d)
        t = wp.float64(0.0)
        if dd > wp.float64(0.0):
            t = wp.clamp(wp.dot(p - a, d) / dd, wp.float64(0.0), wp.float64(1.0))
        if not (wp.length(p - (a + t * d)) > wp.float64(0.5) * h):
            ok = False
    free_out[0, i, j] = wp.uint8(1) if ok else wp.uint8(0)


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


def free_nodes(scene) -> np.ndarray:
    """The scene's free grid nodes (nx, ny) as `_free_nodes` defines them."""
    nx, ny = scene.grid_shape
    out = wp.zeros((1, nx, ny), dtype=wp.uint8, device="cpu")
    wp.launch(
        _free_nodes,
        dim=(nx, ny),
        inputs=[float(scene.grid_spacing), wp.vec2d(*scene.envelope_size), *scene_geometry(scene)],
        outputs=[out],
        device="cpu",
    )
    return out.numpy()[0].astype(bool)


def _run_bfs(free: np.ndarray, start, end) -> tuple[int, np.ndarray]:
    nx, ny = free.shape
    out = wp.zeros(1, dtype=wp.int32, device="cpu")
    steps = wp.zeros((1, nx, ny), dtype=wp.int32, device="cpu")
    wp.launch(
        _bfs,
        dim=1,
        inputs=[
            wp.array(np.asarray(free, np.uint8)[None], dtype=wp.uint8, device="cpu"),
            wp.array([start], dtype=wp.vec2i, device="cpu"),
            wp.array([end], dtype=wp.vec2i, device="cpu"),
            wp.zeros((1, nx * ny), dtype=wp.int32, device="cpu"),
            steps,
        ],
        outputs=[out],
        device="cpu",
    )
    return int(out.numpy()[0]), steps.numpy()[0]


def grid_distances(free: np.ndarray, source: tuple[int, int]) -> np.ndarray:
    """Fewest 4-connected unit steps from node `source` to every node (nx, ny) through nodes
    where the boolean grid `free` is True (`source` counts as free); -1 where none."""
    free = np.array(free, dtype=np.uint8)
    free[tuple(source)] = 1
    return _run_bfs(free, source, (-1, -1))[1]


def grid_steps(free: np.ndarray, start: tuple[int, int], end: tuple[int, int]) -> int | None:
    """Fewest 4-connected unit steps from node `start` to node `end` through nodes where the
    boolean grid `free` (nx, ny) is True (start and end count as free); None if none."""
    free = np.array(free, dtype=np.uint8)
    free[tuple(start)] = free[tuple(end)] = 1
    steps = _run_bfs(free, start, end)[0]
    return None if steps < 0 else steps
