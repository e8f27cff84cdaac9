"""Moving obstacles and walls (paper §4.4; docs/scene.md, Moving scenes): their keys, their
poses at any time, and a bound on how fast any of their points moves.

A scene moves where an obstacle or a wall has `velocity`, `spin` or (obstacles) `path`. Time
runs with the increments: the state after increment k is at t = k * `[time] step` seconds.
- velocity v [units/s], spin w [rad/s] about pivot p: a point x of the shape at t = 0 is at
  p + v t + R(w t)(x - p) at time t (an ellipse's angle grows by w t); the pivot defaults to the
  ellipse's centre, or a wall's first point.
- path (obstacles): keyframes [t, cx, cy, angle], straight between, held before the first and
  after the last; `center` and `angle` must be its pose at t = 0.

The kernels compute the same poses (kernels/world.py); this module's are for the field's
re-solve, the viewer and drawings. `point_speed` bounds every point's speed over all time, the
pad the controller keeps (docs/method.md, Moving obstacles).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

TIME_STEP = 0.04
"""scene seconds per increment where a scene's [time] is silent (25 increments a second)"""


@dataclasses.dataclass(frozen=True, eq=False)
class Motion:
    """How a scene's obstacles and walls move (each array has a row per obstacle or wall
    segment; a static one has zeros and no path)."""

    time_step: float
    """scene seconds per increment"""
    obstacle_velocity: np.ndarray
    """(nobstacle, 2) [units/s]"""
    obstacle_spin: np.ndarray
    """(nobstacle,) [rad/s]"""
    obstacle_pivot: np.ndarray
    """(nobstacle, 2) [units]"""
    obstacle_path: tuple
    """per obstacle: keyframes (k, 4) of (t, cx, cy, angle), or None"""
    wall_velocity: np.ndarray
    """(nwall segments, 2) [units/s]"""
    wall_spin: np.ndarray
    """(nwall segments,) [rad/s]"""
    wall_pivot: np.ndarray
    """(nwall segments, 2) [units]"""

    @property
    def obstacle_moves(self) -> np.ndarray:
        """(nobstacle,) bool"""
        keyed = np.array([p is not None for p in self.obstacle_path], bool)
        return keyed | (self.obstacle_velocity != 0).any(axis=1) | (self.obstacle_spin != 0)

    @property
    def wall_moves(self) -> np.ndarray:
        """(nwall segments,) bool"""
        return (self.wall_velocity != 0).any(axis=1) | (self.wall_spin != 0)


def _rotate(x: np.ndarray, a) -> np.ndarray:
    """Points x (..., 2) turned by angles a (...) about the origin."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([c * x[..., 0] - s * x[..., 1], s * x[..., 0] + c * x[..., 1]], axis=-1)


def path_pose(path: np.ndarray, t: float) -> tuple[np.ndarray, float]:
    """Centre (2,) and angle of keyframes (k, 4) at time t: straight between keyframes, held
    outside them."""
    if t <= path[0, 0]:
        return path[0, 1:3].copy(), float(path[0, 3])
    if t >= path[-1, 0]:
        return path[-1, 1:3].copy(), float(path[-1, 3])
    i = int(np.searchsorted(path[:, 0], t, side="right")) - 1
    f = (t - path[i, 0]) / (path[i + 1, 0] - path[i, 0])
    pose = path[i, 1:] + f * (path[i + 1, 1:] - path[i, 1:])
    return pose[:2].copy(), float(pose[2])


def obstacle_pose(scene, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Every obstacle's centre (nobstacle, 2) and angle (nobstacle,) at time t [s]."""
    m = scene.motion
    if m is None:
        return scene.obstacle_center.copy(), scene.obstacle_angle.copy()
    center = (
        m.obstacle_pivot
        + m.obstacle_velocity * t
        + _rotate(scene.obstacle_center - m.obstacle_pivot, m.obstacle_spin * t)
    )
    angle = scene.obstacle_angle + m.obstacle_spin * t
    for o, path in enumerate(m.obstacle_path):
        if path is not None:
            center[o], angle[o] = path_pose(path, t)
    return center, angle


def wall_pose(scene, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Every wall segment's start and end (nwall, 2) at time t [s]."""
    m = scene.motion
    if m is None:
        return scene.wall_start.copy(), scene.wall_end.copy()
    move = m.wall_pivot + m.wall_velocity * t
    start, end = (
        move + _rotate(x - m.wall_pivot, m.wall_spin * t) for x in (scene.wall_start, scene.wall_end)
    )
    return start, end


def scene_at(scene, t: float):
    """The static scene of the world at time t: obstacles and walls where they are then, no
    motion (the field's re-solve, drawings)."""
    if scene.motion is None:
        return scene
    center, angle = obstacle_pose(scene, t)
    start, end = wall_pose(scene, t)
    return dataclasses.replace(
        scene, obstacle_center=center, obstacle_angle=angle, wall_start=start, wall_end=end, motion=None
    )


def point_speed(scene) -> tuple[np.ndarray, np.ndarray]:
    """A bound on the speed of every point of each obstacle (nobstacle,) and wall segment
    (nwall,) over all time [units/s]: |v| + |w| (|c - p| + the largest semi-axis) for a
    velocity and spin (a point keeps its distance from the pivot), and for a path the largest
    over its pieces of |dc/dt| + |da/dt| times the largest semi-axis."""
    m = scene.motion
    if m is None:
        return np.zeros(scene.nobstacle), np.zeros(scene.nwall)
    reach = np.hypot(*(scene.obstacle_center - m.obstacle_pivot).T) + scene.obstacle_radii.max(
        axis=1, initial=0
    )
    ob = np.hypot(*m.obstacle_velocity.T) + np.abs(m.obstacle_spin) * reach
    for o, path in enumerate(m.obstacle_path):
        if path is not None and len(path) > 1:
            dt = np.diff(path[:, 0])
            lin = np.hypot(*np.diff(path[:, 1:3], axis=0).T) / dt
            ang = np.abs(np.diff(path[:, 3])) / dt
            ob[o] = float(np.max(lin + ang * scene.obstacle_radii[o].max()))
        elif path is not None:
            ob[o] = 0.0
    wall_reach = np.maximum(
        np.hypot(*(scene.wall_start - m.wall_pivot).T), np.hypot(*(scene.wall_end - m.wall_pivot).T)
    )
    wall = np.hypot(*m.wall_velocity.T) + np.abs(m.wall_spin) * wall_reach
    return ob, wall


# Parsing (parse_scene calls `parse_motion` with its own checkers).


def parse_motion(source, doc, obstacles, walls, center, angle, radii, check):
    """The moving keys of a scene file: [time] step, each obstacle's velocity, spin, pivot or
    path, each wall's velocity, spin, pivot. `walls` are (key, points (k, 2)) per wall table;
    `check` is the scene module's checkers (number, vector, error). Returns a Motion, or None
    where nothing moves."""
    number, vector, error = check
    time_table = doc.get("time", {})
    if not isinstance(time_table, dict):
        raise error(source, "time", f"must be a table [time], got {type(time_table).__name__}")
    for key in time_table:
        if key != "step":
            raise error(source, f"time.{key}", "unknown key (allowed: step)")
    step = number(source, "time.step", time_table.get("step", TIME_STEP))
    if not step > 0:
        raise error(source, "time.step", f"must be positive [s], got {step}")

    nob = len(obstacles)
    velocity, spin, pivot = np.zeros((nob, 2)), np.zeros(nob), center.copy()
    paths = [None] * nob
    for o, ob in enumerate(obstacles):
        key = f"obstacle[{o}]"
        if "path" in ob:
            for other in ("velocity", "spin", "pivot"):
                if other in ob:
                    raise error(source, f"{key}.path", f"give path or {other}, not both")
            paths[o] = _path(source, f"{key}.path", ob["path"], center[o], angle[o], number, error)
            continue
        if "velocity" in ob:
            velocity[o] = vector(source, f"{key}.velocity", ob["velocity"], 2)
        if "spin" in ob:
            spin[o] = number(source, f"{key}.spin", ob["spin"])
        if "pivot" in ob:
            pivot[o] = vector(source, f"{key}.pivot", ob["pivot"], 2)

    w_velocity, w_spin, w_pivot = [], [], []
    for w, (wall, pts) in enumerate(walls):
        key = f"wall[{w}]"
        v = vector(source, f"{key}.velocity", wall["velocity"], 2) if "velocity" in wall else np.zeros(2)
        s = number(source, f"{key}.spin", wall["spin"]) if "spin" in wall else 0.0
        p = vector(source, f"{key}.pivot", wall["pivot"], 2) if "pivot" in wall else pts[0]
        for _ in range(len(pts) - 1):
            w_velocity.append(v)
            w_spin.append(s)
            w_pivot.append(p)
    motion = Motion(
        time_step=step,
        obstacle_velocity=velocity,
        obstacle_spin=spin,
        obstacle_pivot=pivot,
        obstacle_path=tuple(paths),
        wall_velocity=np.array(w_velocity, float).reshape(-1, 2),
        wall_spin=np.array(w_spin, float),
        wall_pivot=np.array(w_pivot, float).reshape(-1, 2),
    )
    if not motion.obstacle_moves.any() and not motion.wall_moves.any():
        return None
    return motion


def _path(source, key, value, center, angle, number, error) -> np.ndarray:
    """An obstacle's keyframes, checked: a list of [t, cx, cy, angle], t >= 0 and increasing,
    the pose at t = 0 the obstacle's `center` and `angle`."""
    if not isinstance(value, list) or not value:
        raise error(source, key, f"must be a list of keyframes [t, cx, cy, angle], got {value!r}")
    rows = []
    for i, kf in enumerate(value):
        if not isinstance(kf, list) or len(kf) != 4:
            raise error(source, f"{key}[{i}]", f"must be a keyframe [t, cx, cy, angle], got {kf!r}")
        rows.append([number(source, f"{key}[{i}]", v) for v in kf])
    path = np.array(rows)
    if path[0, 0] < 0:
        raise error(source, f"{key}[0]", f"time must be >= 0, got {path[0, 0]}")
    for i in range(1, len(path)):
        if not path[i, 0] > path[i - 1, 0]:
            raise error(
                source, f"{key}[{i}]", f"keyframes out of time order ({path[i, 0]} after {path[i - 1, 0]})"
            )
    c0, a0 = path_pose(path, 0.0)
    scale = 1e-9 * max(1.0, float(np.abs(center).max()))
    if np.abs(c0 - center).max() > scale or not math.isclose(a0, float(angle), abs_tol=1e-9):
        raise error(
            source,
            key,
            f"its pose at t = 0 ({c0.tolist()}, {a0:.6g} rad) must be the obstacle's center "
            f"{center.tolist()} and angle {float(angle):.6g}",
        )
    return path
