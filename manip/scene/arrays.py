"""SceneBatch: any number of scenes stacked into padded arrays on one Warp device.

Scenes may differ in obstacle, wall and link counts, envelope size and grid; each array is
padded to the batch's largest count and carries a count per scene (`nobstacle[sceneid]`),
so kernels loop over a scene's own items only. Names follow Scene's, one level up:
`obstacle_center` is (nobstacle, 2) in a Scene and (nscene, nobstacle_max, 2) here.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import warp as wp

from manip.kernels.world import World, make_world
from manip.scene.files import Scene
from manip.scene.motion import point_speed


class SceneBatch:
    """Scenes as device arrays. Every array attribute is indexed [sceneid, ...]."""

    def __init__(self, scenes: Sequence[Scene], device: str | None = None):
        if not scenes:
            raise ValueError("a batch needs at least one scene")
        self.scenes = list(scenes)
        self.device = wp.get_device(device)
        n = self.nscene = len(self.scenes)
        self.nlink_max = max(s.nlink for s in self.scenes)
        self.nobstacle_max = max(1, max(s.nobstacle for s in self.scenes))
        self.nwall_max = max(1, max(s.nwall for s in self.scenes))

        def stack(get, width, shape_tail=()):
            out = np.zeros((n, width, *shape_tail))
            for sceneid, s in enumerate(self.scenes):
                v = get(s)
                out[sceneid, : len(v)] = v
            return out

        d = self.device
        self.envelope_size = wp.array(
            np.array([s.envelope_size for s in self.scenes]), dtype=wp.vec2d, device=d
        )
        """envelope width and height (nscene, 2) [units]"""
        self.base = wp.array(np.array([s.base for s in self.scenes]), dtype=wp.vec2d, device=d)
        """arm base (nscene, 2) [units]"""
        self.goal = wp.array(np.array([s.goal for s in self.scenes]), dtype=wp.vec2d, device=d)
        """goal point (nscene, 2) [units]"""
        self.goal_tolerance = wp.array(
            np.array([s.goal_tolerance for s in self.scenes]), dtype=wp.float64, device=d
        )
        """goal tolerance (nscene,) [units]"""
        self.link_length = wp.array(
            stack(lambda s: s.link_length, self.nlink_max), dtype=wp.float64, device=d
        )
        """link lengths, 0 past a scene's own links (nscene, nlink_max) [units]"""
        self.nlink = wp.array(np.array([s.nlink for s in self.scenes], np.int32), dtype=wp.int32, device=d)
        """links per scene (nscene,)"""
        self.obstacle_center = wp.array(
            stack(lambda s: s.obstacle_center, self.nobstacle_max, (2,)), dtype=wp.vec2d, device=d
        )
        """ellipse centres (nscene, nobstacle_max, 2) [units]"""
        radii = stack(lambda s: s.obstacle_radii, self.nobstacle_max, (2,))
        radii[radii == 0] = 1.0  # padding: never read, but keep divisions finite
        self.obstacle_radii = wp.array(radii, dtype=wp.vec2d, device=d)
        """ellipse semi-axes (nscene, nobstacle_max, 2) [units]"""
        self.obstacle_angle = wp.array(
            stack(lambda s: s.obstacle_angle, self.nobstacle_max), dtype=wp.float64, device=d
        )
        """ellipse rotations (nscene, nobstacle_max) [rad]"""
        self.nobstacle = wp.array(
            np.array([s.nobstacle for s in self.scenes], np.int32), dtype=wp.int32, device=d
        )
        """ellipses per scene (nscene,)"""
        self.wall_start = wp.array(
            stack(lambda s: s.wall_start, self.nwall_max, (2,)), dtype=wp.vec2d, device=d
        )
        """wall segment starts (nscene, nwall_max, 2) [units]"""
        self.wall_end = wp.array(stack(lambda s: s.wall_end, self.nwall_max, (2,)), dtype=wp.vec2d, device=d)
        """wall segment ends (nscene, nwall_max, 2) [units]"""
        self.nwall = wp.array(np.array([s.nwall for s in self.scenes], np.int32), dtype=wp.int32, device=d)
        """wall segments per scene (nscene,)"""
        self.grid_spacing_np = np.array([s.grid_spacing for s in self.scenes])
        self.grid_spacing = wp.array(self.grid_spacing_np, dtype=wp.float64, device=d)
        """distance between grid nodes (nscene,) [units]; node (i, j) sits at (i, j) * spacing"""
        self.grid_shape_np = np.array([s.grid_shape for s in self.scenes], np.int32)
        self.grid_shape = wp.array(self.grid_shape_np, dtype=wp.vec2i, device=d)
        """grid nodes along x and y (nscene, 2)"""

    @functools.cached_property
    def moving(self) -> np.ndarray:
        """(nscene,) bool: whether anything in each scene moves"""
        return np.array([s.moving for s in self.scenes], bool)

    @functools.cached_property
    def world(self) -> World:
        """How each scene's obstacles and walls move, as the kernels read it (kernels/world.py);
        the pads are each thing's speed bound times the scene's time step (manip/scene/motion.py)."""
        n, nob, nw = self.nscene, self.nobstacle_max, self.nwall_max
        z2 = lambda width: np.zeros((n, width, 2))  # noqa: E731
        a = {
            "moving": self.moving.astype(np.int32),
            "time_step": np.array([s.time_step for s in self.scenes]),
            "center0": self.obstacle_center.numpy().copy(),
            "angle0": self.obstacle_angle.numpy().copy(),
            "velocity": z2(nob),
            "spin": np.zeros((n, nob)),
            "pivot": z2(nob),
            "key_first": np.zeros((n, nob), np.int32),
            "key_count": np.zeros((n, nob), np.int32),
            "obstacle_pad": np.zeros((n, nob)),
            "wall_start0": self.wall_start.numpy().copy(),
            "wall_end0": self.wall_end.numpy().copy(),
            "wall_velocity": z2(nw),
            "wall_spin": np.zeros((n, nw)),
            "wall_pivot": z2(nw),
            "wall_pad": np.zeros((n, nw)),
        }
        keys = []
        for sceneid, sc in enumerate(self.scenes):
            m = sc.motion
            rows = []
            if m is not None:
                no, nws = sc.nobstacle, sc.nwall
                a["velocity"][sceneid, :no] = m.obstacle_velocity
                a["spin"][sceneid, :no] = m.obstacle_spin
                a["pivot"][sceneid, :no] = m.obstacle_pivot
                a["wall_velocity"][sceneid, :nws] = m.wall_velocity
                a["wall_spin"][sceneid, :nws] = m.wall_spin
                a["wall_pivot"][sceneid, :nws] = m.wall_pivot
                ob_speed, wall_speed = point_speed(sc)
                a["obstacle_pad"][sceneid, :no] = ob_speed * sc.time_step
                a["wall_pad"][sceneid, :nws] = wall_speed * sc.time_step
                for o, path in enumerate(m.obstacle_path):
                    if path is not None:
                        a["key_first"][sceneid, o] = len(rows)
                        a["key_count"][sceneid, o] = len(path)
                        rows.extend(path)
            keys.append(rows)
        a["key"] = np.zeros((n, max(1, max(len(r) for r in keys)), 4))
        for sceneid, rows in enumerate(keys):
            if rows:
                a["key"][sceneid, : len(rows)] = rows
        return make_world(self.device, **a)
