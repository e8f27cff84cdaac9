"""The moving world (docs/method.md, Moving obstacles): where each obstacle and wall is at a
time, batched over scenes.

`World` holds each scene's obstacles and walls at t = 0 and how they move (manip/scene/motion.py
reads the same keys): a velocity v and spin w about a pivot p move a point x of the shape to
p + v t + R(w t)(x - p); an obstacle with keyframes follows them straight, held outside them.
`pad` is a bound on how far any point of an obstacle or wall moves in one increment
(its speed bound times the scene's time step), 0 where it does not move.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import numpy as np
import warp as wp
from manip.kernels import MODULE_OPTIONS

wp.set_module_options(MODULE_OPTIONS)


@wp.struct
class World:
    """Each scene's moving things (nscene, ...), made once a batch (manip/control/controller.py)."""

    moving: wp.array(dtype=wp.int32)  # 1 where something in the scene moves
    time_step: wp.array(dtype=wp.float64)  # scene seconds per increment [s]
    # obstacles (nscene, nobstacle_max): at t = 0, their motion, their pad [units]
    center0: wp.array2d(dtype=wp.vec2d)
    angle0: wp.array2d(dtype=wp.float64)
    velocity: wp.array2d(dtype=wp.vec2d)
    spin: wp.array2d(dtype=wp.float64)
    pivot: wp.array2d(dtype=wp.vec2d)
    key_first: wp.array2d(dtype=wp.int32)  # the obstacle's first keyframe in `key`
    key_count: wp.array2d(dtype=wp.int32)  # its keyframes; 0: velocity and spin
    key: wp.array2d(dtype=wp.vec4d)  # (nscene, nkey_max): (t, cx, cy, angle)
    obstacle_pad: wp.array2d(dtype=wp.float64)
    # wall segments (nscene, nwall_max): at t = 0, their motion, their pad [units]
    wall_start0: wp.array2d(dtype=wp.vec2d)
    wall_end0: wp.array2d(dtype=wp.vec2d)
    wall_velocity: wp.array2d(dtype=wp.vec2d)
    wall_spin: wp.array2d(dtype=wp.float64)
    wall_pivot: wp.array2d(dtype=wp.vec2d)
    wall_pad: wp.array2d(dtype=wp.float64)


@wp.func
def turned(x: wp.vec2d, a: wp.float64):
    """x turned by a about the origin."""
    c = wp.cos(a)
    s = wp.sin(a)
    return wp.vec2d(c * x[0] - s * x[1], s * x[0] + c * x[1])


@wp.func
def obstacle_pose(world: World, sceneid: int, o: int, t: wp.float64):
    """Obstacle o's centre and angle at time t [s]: (cx, cy, angle)."""
    count = world.key_count[sceneid, o]
    if count == 0:
        p = world.pivot[sceneid, o]
        w = world.spin[sceneid, o]
        c = p + t * world.velocity[sceneid, o] + turned(world.center0[sceneid, o] - p, w * t)
        return wp.vec3d(c[0], c[1], world.angle0[sceneid, o] + w * t)
    first = world.key_first[sceneid, o]
    k = world.key[sceneid, first]
    pose = wp.vec3d(k[1], k[2], k[3])
    for i in range(1, count):
        k1 = world.key[sceneid, first + i]
        if t >= k1[0]:
            pose = wp.vec3d(k1[1], k1[2], k1[3])
        elif t > k[0]:
            f = (t - k[0]) / (k1[0] - k[0])
            pose = wp.vec3d(k[1] + f * (k1[1] - k[1]), k[2] + f * (k1[2] - k[2]), k[3] + f * (k1[3] - k[3]))
            break
        else:
            break
        k = k1
    return pose


@wp.func
def wall_pose(world: World, sceneid: int, w: int, t: wp.float64):
    """Wall segment w's start and end at time t [s]: (ax, ay, bx, by)."""
    p = world.wall_pivot[sceneid, w]
    a = world.wall_spin[sceneid, w] * t
    move = p + t * world.wall_velocity[sceneid, w]
    s = move + turned(world.wall_start0[sceneid, w] - p, a)
    e = move + turned(world.wall_end0[sceneid, w] - p, a)
    return wp.vec4d(s[0], s[1], e[0], e[1])


@wp.func
def place(
    world: World,
    sceneid: int,
    nobstacle: int,
    nwall: int,
    t: wp.float64,
    center_out: wp.array2d(dtype=wp.vec2d),
    angle_out: wp.array2d(dtype=wp.float64),
    rotation_out: wp.array2d(dtype=wp.vec2d),
    wall_start_out: wp.array2d(dtype=wp.vec2d),
    wall_end_out: wp.array2d(dtype=wp.vec2d),
):
    """The scene's obstacles and walls where they are at time t, into the controller's arrays
    (centre, angle and its (cos, sin); wall segment ends)."""
    for o in range(nobstacle):
        pose = obstacle_pose(world, sceneid, o, t)
        center_out[sceneid, o] = wp.vec2d(pose[0], pose[1])
        angle_out[sceneid, o] = pose[2]
        rotation_out[sceneid, o] = wp.vec2d(wp.cos(pose[2]), wp.sin(pose[2]))
    for w in range(nwall):
        ends = wall_pose(world, sceneid, w, t)
        wall_start_out[sceneid, w] = wp.vec2d(ends[0], ends[1])
        wall_end_out[sceneid, w] = wp.vec2d(ends[2], ends[3])


_DTYPES = {
    "moving": wp.int32,
    "time_step": wp.float64,
    "center0": wp.vec2d,
    "angle0": wp.float64,
    "velocity": wp.vec2d,
    "spin": wp.float64,
    "pivot": wp.vec2d,
    "key_first": wp.int32,
    "key_count": wp.int32,
    "key": wp.vec4d,
    "obstacle_pad": wp.float64,
    "wall_start0": wp.vec2d,
    "wall_end0": wp.vec2d,
    "wall_velocity": wp.vec2d,
    "wall_spin": wp.float64,
    "wall_pivot": wp.vec2d,
    "wall_pad": wp.float64,
}


def make_world(device, **arrays) -> World:
    """A World from NumPy arrays named as its fields (every field given)."""
    world = World()
    for name, dtype in _DTYPES.items():
        setattr(world, name, wp.array(arrays[name], dtype=dtype, device=device))
    return world


def static_world(nscene: int, nobstacle: int, nwall: int, device) -> World:
    """A World in which nothing moves (nscene scenes of up to nobstacle obstacles and nwall
    wall segments)."""
    ob, wall = (nscene, max(1, nobstacle)), (nscene, max(1, nwall))
    shapes = {"moving": (nscene,), "time_step": (nscene,), "key": (nscene, 1)}
    shapes.update({name: wall for name in _DTYPES if name.startswith("wall")})
    arrays = {}
    for name, dtype in _DTYPES.items():
        shape = shapes.get(name, ob)
        if dtype in (wp.vec2d, wp.vec4d):
            shape = (*shape, 2 if dtype == wp.vec2d else 4)
        arrays[name] = np.zeros(shape, np.int32 if dtype == wp.int32 else np.float64)
    return make_world(device, **arrays)


@wp.kernel
def _place_scenes(
    world: World,
    active: wp.array(dtype=wp.int32),
    increments: wp.array(dtype=wp.int32),
    nobstacle: wp.array(dtype=wp.int32),
    nwall: wp.array(dtype=wp.int32),
    # Out (nscene, ...):
    center_out: wp.array2d(dtype=wp.vec2d),
    angle_out: wp.array2d(dtype=wp.float64),
    rotation_out: wp.array2d(dtype=wp.vec2d),
    wall_start_out: wp.array2d(dtype=wp.vec2d),
    wall_end_out: wp.array2d(dtype=wp.vec2d),
):
    sceneid = wp.tid()
    if active[sceneid] == 0:
        return
    t = wp.float64(increments[sceneid]) * world.time_step[sceneid]
    place(
        world, sceneid, nobstacle[sceneid], nwall[sceneid], t,
        center_out, angle_out, rotation_out, wall_start_out, wall_end_out,
    )  # fmt: skip


def place_scenes(world: World, active, increments, batch, rotation_out) -> None:
    """The obstacles and walls of the scenes where `active` (nscene,) is 1 where they are after
    `increments` (nscene,) increments, into the batch's own arrays (and their (cos, sin) into
    rotation_out)."""
    wp.launch(
        _place_scenes,
        dim=batch.nscene,
        inputs=[world, active, increments, batch.nobstacle, batch.nwall],
        outputs=[batch.obstacle_center, batch.obstacle_angle, rotation_out, batch.wall_start, batch.wall_end],
        device=batch.device,
    )


@wp.kernel
def _moved_scenes(
    world: World,
    running: wp.array(dtype=wp.int32),
    increments: wp.array(dtype=wp.int32),
    nobstacle: wp.array(dtype=wp.int32),
    obstacle_radii: wp.array2d(dtype=wp.vec2d),
    nwall: wp.array(dtype=wp.int32),
    threshold: wp.array(dtype=wp.float64),
    # In / out: the increments at each scene's last solve; out: 1 where it is solved now
    solved_at: wp.array(dtype=wp.int32),
    active_out: wp.array(dtype=wp.int32),
):
    sceneid = wp.tid()
    active_out[sceneid] = 0
    if running[sceneid] == 0 or world.moving[sceneid] == 0:
        return
    dt = world.time_step[sceneid]
    t = wp.float64(increments[sceneid]) * dt
    t0 = wp.float64(solved_at[sceneid]) * dt
    most = wp.float64(0.0)
    for o in range(nobstacle[sceneid]):
        p1 = obstacle_pose(world, sceneid, o, t)
        p0 = obstacle_pose(world, sceneid, o, t0)
        r = obstacle_radii[sceneid, o]
        shift = wp.length(wp.vec2d(p1[0] - p0[0], p1[1] - p0[1]))
        most = wp.max(most, shift + wp.abs(p1[2] - p0[2]) * wp.max(r[0], r[1]))
    for w in range(nwall[sceneid]):
        e1 = wall_pose(world, sceneid, w, t)
        e0 = wall_pose(world, sceneid, w, t0)
        most = wp.max(most, wp.length(wp.vec2d(e1[0] - e0[0], e1[1] - e0[1])))
        most = wp.max(most, wp.length(wp.vec2d(e1[2] - e0[2], e1[3] - e0[3])))
    if most >= threshold[sceneid]:
        active_out[sceneid] = 1
        solved_at[sceneid] = increments[sceneid]


def moved_scenes(world: World, running, increments, batch, threshold, solved_at, active_out) -> None:
    """active_out (nscene,) = 1 for the running moving scenes in which some point of an
    obstacle or wall has moved at least `threshold` (nscene,) [units] from where it was at the
    scene's last solve (`solved_at`, increments; set to `increments` where active): the
    ellipse's centre shift plus its turn times its largest semi-axis, a segment's farther end."""
    wp.launch(
        _moved_scenes,
        dim=batch.nscene,
        inputs=[world, running, increments, batch.nobstacle, batch.obstacle_radii, batch.nwall, threshold],
        outputs=[solved_at, active_out],
        device=batch.device,
    )
