"""Moving obstacles and walls (docs/method.md, Moving obstacles): the scene keys, the poses, the
pads, the time-aware verifier, the field that follows the world, and the packaged scenes."""

import csv
import dataclasses
import math
import types

import numpy as np
import pytest
import warp as wp
from manip.kernels import world as world_kernels

import manip
from manip.cli import main
from manip.control.controller import Controller
from manip.field.potential import FieldSettings, solve_field
from manip.method.methods import SWEEPS, method, parse_set, preset_control, solve
from manip.method.stages import SWEEP_COPIES, _swept_for_field
from manip.scene import geometry, motion
from manip.scene.arrays import SceneBatch
from manip.scene.files import SceneError, load_scene, packaged_scene_path, parse_scene
from manip.scene.generate import RandomFields, drifting, random_scene

MOVING = ("crossing", "example2_drift", "gate", "revolving_door", "wiper")

BASE = """name = "t"
[envelope]
size = [600.0, 600.0]
[arm]
base = [300.0, 30.0]
links = [70.0, 70.0, 70.0, 70.0, 70.0, 70.0, 70.0, 70.0]
[goal]
position = [300.0, 520.0]
"""


def scene(extra: str, source: str = "<t>"):
    return parse_scene(BASE + extra, source)


def dense_collision(sc, angles, nsub: int = 16):
    """The first increment whose motion touches (NumPy, each state's own world), or -1."""
    for t in range(len(angles) - 1):
        for f in np.linspace(0.0, 1.0, nsub + 1)[1:]:
            a = angles[t] + f * (angles[t + 1] - angles[t])
            if geometry.chain_collision(motion.scene_at(sc, (t + f) * sc.time_step), a) is not None:
                return t + 1
    return -1


# Scene keys


def test_a_scene_without_motion_keys_is_static():
    sc = scene("[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [50.0, 20.0]\n")
    assert not sc.moving and sc.motion is None and sc.time_step == 0.04
    assert not scene("[time]\nstep = 0.1\n").moving


def test_motion_keys_are_read():
    sc = scene(
        "[time]\nstep = 0.05\n[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [50.0, 20.0]\n"
        "velocity = [1.0, -2.0]\nspin = 0.5\npivot = [250.0, 300.0]\n"
        "[[wall]]\npoints = [[10.0, 100.0], [100.0, 100.0], [100.0, 150.0]]\nvelocity = [3.0, 0.0]\n"
    )
    m = sc.motion
    assert sc.moving and sc.time_step == 0.05
    assert m.obstacle_velocity.tolist() == [[1.0, -2.0]] and m.obstacle_spin.tolist() == [0.5]
    assert m.obstacle_pivot.tolist() == [[250.0, 300.0]]
    assert m.wall_velocity.tolist() == [[3.0, 0.0]] * 2 and m.wall_pivot.tolist() == [[10.0, 100.0]] * 2


@pytest.mark.parametrize(
    "extra, key, words",
    [
        ("[time]\nstep = 0.0\n", "time.step", "positive"),
        ("[time]\nstep = -1.0\n", "time.step", "positive"),
        ("[time]\nrate = 1.0\n", "time.rate", "unknown key"),
        (
            "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [5.0, 5.0]\nspin = inf\n",
            "obstacle[0].spin",
            "finite",
        ),
        (
            "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [5.0, 5.0]\nvelocity = [1.0, 0.0]\n"
            "path = [[0.0, 300.0, 300.0, 0.0], [1.0, 310.0, 300.0, 0.0]]\n",
            "obstacle[0].path",
            "not both",
        ),
        (
            "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [5.0, 5.0]\n"
            "path = [[0.0, 300.0, 300.0, 0.0], [2.0, 310.0, 300.0, 0.0], [1.0, 320.0, 300.0, 0.0]]\n",
            "obstacle[0].path[2]",
            "out of time order",
        ),
        (
            "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [5.0, 5.0]\npath = [[0.0, 200.0, 300.0, 0.0]]\n",
            "obstacle[0].path",
            "pose at t = 0",
        ),
        (
            "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [5.0, 5.0]\nvelocity = [1.0]\n",
            "obstacle[0].velocity",
            "list of 2",
        ),
    ],
)
def test_bad_motion_keys_are_refused_naming_the_key(extra, key, words):
    with pytest.raises(SceneError) as err:
        scene(extra, "m.toml")
    assert err.value.key == key and words in err.value.problem
    assert str(err.value).startswith(f"m.toml: {key}: ")


def test_a_rail_with_moving_obstacles_is_refused():
    text = BASE.replace(
        "base = [300.0, 30.0]", "base = [300.0, 30.0]\nrail = [[300.0, -100.0], [300.0, 30.0]]"
    )
    with pytest.raises(SceneError, match="arm.rail"):
        parse_scene(text + "[[obstacle]]\ncenter = [100.0, 300.0]\nradii = [5.0, 5.0]\nspin = 1.0\n", "<r>")


# Poses and pads


def _device_poses(sc, times):
    batch = SceneBatch([sc])

    @wp.kernel
    def poses(world: world_kernels.World, t: wp.array(dtype=wp.float64), out: wp.array2d(dtype=wp.vec3d)):
        i, o = wp.tid()
        out[i, o] = world_kernels.obstacle_pose(world, 0, o, t[i])

    out = wp.zeros((len(times), sc.nobstacle), dtype=wp.vec3d)
    wp.launch(poses, dim=out.shape, inputs=[batch.world, wp.array(times, dtype=wp.float64)], outputs=[out])
    return out.numpy()


def test_kernel_and_host_poses_agree():
    sc = scene(
        "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [50.0, 20.0]\nangle = 0.3\nvelocity = [4.0, -2.0]\n"
        "spin = 0.7\npivot = [250.0, 310.0]\n"
        "[[obstacle]]\ncenter = [100.0, 400.0]\nradii = [20.0, 10.0]\n"
        "path = [[0.0, 100.0, 400.0, 0.0], [1.0, 100.0, 400.0, 0.0], [3.0, 200.0, 380.0, 1.0],"
        " [5.0, 150.0, 300.0, -1.0]]\n"
    )
    times = np.array([0.0, 0.5, 1.0, 1.7, 3.0, 4.2, 5.0, 9.0])
    got = _device_poses(sc, times)
    for i, t in enumerate(times):
        center, angle = motion.obstacle_pose(sc, t)
        np.testing.assert_allclose(got[i, :, :2], center, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got[i, :, 2], angle, rtol=0, atol=1e-12)
    # the path: held before and after, straight between keyframes
    assert motion.obstacle_pose(sc, 9.0)[0][1].tolist() == [150.0, 300.0]
    np.testing.assert_allclose(motion.obstacle_pose(sc, 2.0)[0][1], [150.0, 390.0])


def test_the_pad_bounds_every_point_s_motion_over_an_increment():
    rng = np.random.default_rng(5)
    sc = scene(
        "[[obstacle]]\ncenter = [300.0, 300.0]\nradii = [80.0, 10.0]\nangle = 0.4\nvelocity = [6.0, 3.0]\n"
        "spin = 0.9\npivot = [200.0, 320.0]\n"
        "[[obstacle]]\ncenter = [100.0, 400.0]\nradii = [20.0, 40.0]\n"
        "path = [[0.0, 100.0, 400.0, 0.0], [2.0, 160.0, 420.0, 2.0]]\n"
        "[[wall]]\npoints = [[400.0, 100.0], [500.0, 160.0]]\nspin = -0.6\npivot = [450.0, 100.0]\n"
    )
    speed, wall_speed = motion.point_speed(sc)
    dt = sc.time_step
    s = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    for t in rng.uniform(0.0, 3.0, 50):
        (c0, a0), (c1, a1) = motion.obstacle_pose(sc, t), motion.obstacle_pose(sc, t + dt)
        for o in range(sc.nobstacle):
            r = sc.obstacle_radii[o]
            local = np.stack([r[0] * np.cos(s), r[1] * np.sin(s)], 1)
            p0 = c0[o] + motion._rotate(local, np.full(len(s), a0[o]))
            p1 = c1[o] + motion._rotate(local, np.full(len(s), a1[o]))
            assert np.hypot(*(p1 - p0).T).max() <= speed[o] * dt * (1 + 1e-12)
        (w0, e0), (w1, e1) = motion.wall_pose(sc, t), motion.wall_pose(sc, t + dt)
        assert max(np.hypot(*(w1 - w0)[0]), np.hypot(*(e1 - e0)[0])) <= wall_speed[0] * dt * (1 + 1e-12)
    assert (speed > 0).all() and wall_speed[0] > 0


# The verifier in time


def _still_arm_and_a_sweeping_bar(velocity: float):
    """A straight arm standing still and a bar moving along x toward it from the left."""
    sc = scene(f"[[obstacle]]\ncenter = [100.0, 200.0]\nradii = [10.0, 40.0]\nvelocity = [{velocity}, 0.0]\n")
    angles = np.full((101, sc.nlink), math.pi / 2)  # straight up from the base: x = 300
    return sc, angles


def test_check_path_sees_an_obstacle_where_it_is_at_each_state():
    sc, angles = _still_arm_and_a_sweeping_bar(100.0)  # reaches x = 290 (its edge) at t = 1.9 s
    hit, selfs = manip.check_path(sc, angles)
    assert selfs == -1
    assert hit == dense_collision(sc, angles) == 48  # t = 1.9 s lies inside increment 48
    # the same path in the world frozen at t = 0 touches nothing: the check is the world's now
    assert manip.check_path(motion.scene_at(sc, 0.0), angles) == (-1, -1)


def test_check_path_passes_an_obstacle_that_moves_away_in_time():
    sc, angles = _still_arm_and_a_sweeping_bar(-100.0)
    assert manip.check_path(sc, angles) == (-1, -1) == (dense_collision(sc, angles), -1)


def test_the_controller_s_check_flags_what_a_moving_obstacle_runs_into():
    """Without the net (settling alone), the bar sweeps through the arm and the exact verifier
    says so, at the increment check_path and a dense NumPy check find."""
    sc = scene("[[obstacle]]\ncenter = [60.0, 250.0]\nradii = [12.0, 200.0]\nvelocity = [150.0, 0.0]\n")
    run = solve([sc], "settle", keep=True).results[0]
    assert run.collided and run.collided_at > 0
    hit, _ = manip.check_path(sc, run.angles)
    assert hit == run.collided_at == dense_collision(sc, run.angles)


# Runs


def test_a_static_scene_runs_the_same_in_a_batch_with_moving_scenes():
    alone = solve([random_scene(4)], "default", keep=True).results[0]
    mixed = solve([load_scene(packaged_scene_path("gate")), random_scene(4)], "default", keep=True).results[1]
    assert alone.increments == mixed.increments and alone.status == mixed.status
    np.testing.assert_array_equal(alone.angles, mixed.angles)


def test_the_gate_waits_until_the_gate_opens():
    sc = load_scene(packaged_scene_path("gate"))
    run = solve([sc], "default", keep=True).results[0]
    assert run.reached and not run.collided and not run.self_collided
    tips = geometry.chain_joints(sc.base, sc.link_length, run.angles)[:, -1]
    opened = int(4.0 / sc.time_step)
    assert (tips[:opened, 1] < 300.0).all()  # below the wall while the gate is shut
    assert run.increments > opened


@pytest.mark.parametrize(
    "initial",
    [
        [2.9, 2.9, 2.9, 1.4, 0.2, 0.2, 0.2, 0.2],  # lying out to the left, the tip back right
        [0.1, 0.1, 0.1, 1.7, 3.0, 3.0, 3.0, 3.0],  # out to the right, the tip back left
    ],
)
def test_a_start_off_the_route_behind_the_closed_gate_still_reaches(initial):
    """Starting from the wrong place (paper §4.4): the arm lies off the field's route, below a
    gate that is shut until t = 4 s."""
    text = packaged_scene_path("gate").read_text()
    links = "links = [70.0, 70.0, 70.0, 70.0, 70.0, 70.0, 70.0, 70.0]"
    sc = parse_scene(text.replace(links, f"{links}\ninitial = {initial}"), "<off the route>")
    tip = geometry.chain_joints(sc.base, sc.link_length, np.asarray(initial))[-1]
    assert abs(tip[0] - sc.base[0]) > 60 and tip[1] < 300  # off the base's vertical, below the gate
    run = solve([sc], "default", keep=True).results[0]
    assert run.reached and not run.collided and not run.self_collided
    assert manip.check_path(sc, run.angles) == (-1, -1)
    assert run.increments > int(4.0 / sc.time_step)  # it could not pass before the gate opened


@pytest.mark.parametrize("name", MOVING)
def test_each_packaged_moving_scene_is_reached_clean(name):
    sc = load_scene(packaged_scene_path(name))
    assert sc.moving
    run = solve([sc], "default", keep=True).results[0]
    assert run.reached and not run.collided and not run.self_collided, (run.status, run.stage)
    assert manip.check_path(sc, run.angles) == (-1, -1)
    assert dense_collision(sc, run.angles, nsub=4) == -1


def test_a_revolving_door_that_fills_its_doorway_strikes_the_arm_it_cannot_let_past():
    """The bars reach the doorway's sides: a chain anchored on one side crosses the door's disk
    once its tip is through, and the bars sweep the whole disk, so they meet it; the run ends as
    struck, before any contact."""
    text = packaged_scene_path("revolving_door").read_text().replace("radii = [60.0", "radii = [80.0")
    sc = parse_scene(text, "<closed door>")
    run = solve([sc], method("default", parse_set(["stages=fast,persist"])), keep=True).results[0]
    assert run.status == "struck" and not run.reached
    assert not run.collided and manip.check_path(sc, run.angles)[0] == -1


def test_drifting_random_fields_keep_their_static_field_and_never_cover_base_or_goal():
    static = random_scene(11)
    moved = drifting(static)
    assert moved.moving and moved.text != static.text
    np.testing.assert_array_equal(moved.obstacle_center, static.obstacle_center)
    assert parse_scene(moved.text, "<again>").motion.obstacle_velocity.tolist() == (
        moved.motion.obstacle_velocity.tolist()
    )
    speed = np.hypot(*moved.motion.obstacle_velocity.T)
    assert (speed <= 0.02 * max(moved.envelope_size)).all()
    for t in np.linspace(0.0, 500.0, 201):
        center, angle = motion.obstacle_pose(moved, t)
        for p in (moved.base, moved.goal):
            assert not geometry.point_in_ellipse(p, center, moved.obstacle_radii, angle).any()
    fields = RandomFields(11, 2, moving=True)
    assert fields[0]().text == moved.text and fields[:1].scenes()[0].text == moved.text


def test_a_swept_field_lays_copies_of_each_moving_ellipse_where_it_will_be():
    moved = drifting(random_scene(11))
    swept = _swept_for_field(moved, 16.0)
    n, moves = moved.nobstacle, moved.motion.obstacle_moves
    assert swept.moving and swept.nobstacle == n + SWEEP_COPIES * int(moves.sum())
    for t in (0.0, 3.7, 40.0):
        here, _ = motion.obstacle_pose(swept, t)
        np.testing.assert_allclose(here[:n], motion.obstacle_pose(moved, t)[0])
        want = [
            motion.obstacle_pose(moved, t + 16.0 * k / SWEEP_COPIES)[0][moves]
            for k in range(1, SWEEP_COPIES + 1)
        ]
        np.testing.assert_allclose(here[n:], np.concatenate(want), atol=1e-9)
    spun = load_scene(packaged_scene_path("wiper"))  # a spin about a pivot
    laid = _swept_for_field(spun, 4.0)
    k = SWEEP_COPIES // 2
    c, a = motion.obstacle_pose(laid, 1.5)
    c0, a0 = motion.obstacle_pose(spun, 1.5 + 4.0 * k / SWEEP_COPIES)
    o = spun.nobstacle + (k - 1) * int(spun.motion.obstacle_moves.sum())
    np.testing.assert_allclose(c[o], c0[np.flatnonzero(spun.motion.obstacle_moves)[0]], atol=1e-9)
    static = random_scene(11)
    assert _swept_for_field(static, 16.0) is static and _swept_for_field(moved, 0.0) is moved


def test_the_sweep_stage_takes_moving_scenes_only():
    (stage,) = [st for st in method().stages if st.name == "sweep"]
    assert [v.sweep for v in stage.variants] == list(SWEEPS)
    for sc, takes in ((random_scene(11), False), (drifting(random_scene(11)), True)):
        assert stage.takes(types.SimpleNamespace(scene=sc, reached=False, status="struck")) is takes
        assert stage.takes(types.SimpleNamespace(scene=sc, reached=True, status="reached")) is False


def test_a_drifting_field_the_earlier_stages_leave_struck_is_reached_in_a_swept_field():
    sc = drifting(random_scene(116))
    r = manip.run(sc)
    assert r.reached and not r.collided and not r.self_collided
    assert r.stage == "sweep" and r.planned.startswith("swept ")
    assert manip.check_path(sc, r.angles) == (-1, -1)


@pytest.mark.parametrize("seed", [48, 200])
def test_the_net_keeps_a_floor_in_a_moving_scene(seed):
    """Settling as the proposal pushes these drifting fields' arms against the envelope: the net's
    floor, halved toward a near obstacle, keeps a share of itself, so no link creeps by halves
    until a rounding makes it touch."""
    sc = RandomFields(seed, 1, moving=True)[0]()
    run = solve([sc], method("default", parse_set(["stages=fast", "proposal=settle"])), keep=True).results[0]
    assert not run.collided, (run.status, run.collided_at)
    assert manip.check_path(sc, run.angles) == (-1, -1)


# The command line


def test_batch_moving_runs_drifting_random_fields(tmp_path, capsys):
    out = tmp_path / "m.csv"
    assert main(["batch", "--random", "3", "--seed", "11", "--moving", "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r["scene"] for r in rows] == ["random_00011", "random_00012", "random_00013"]
    assert all(r["collided"] in ("0", "False") for r in rows)
    assert {r["status"] for r in rows} <= {"reached", "struck"}
    assert "reached without collision" in capsys.readouterr().out


def test_moving_without_random_is_bad_input(tmp_path, capsys):
    out = tmp_path / "m.csv"
    assert main(["batch", "example1", "--moving", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--moving" in err[0] and "--random" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("refresh", [10, 500])
def test_a_moving_batch_s_launches_are_its_refresh_long_and_their_history_holds_them(refresh):
    """A moving batch's launches run `refresh` increments, longer or shorter than `chunk` (256),
    and the launch's history arrays are made that long."""
    sc = load_scene(packaged_scene_path("gate"))
    batch = SceneBatch([sc])
    settings = dataclasses.replace(preset_control("slide-fast"), refresh=refresh)
    ctl = Controller(batch, solve_field(batch, FieldSettings()), settings)
    assert ctl.runtime.chunk == refresh and ctl.angle_out.shape[1] == refresh
    before, done = ctl.advance()
    assert before[0] == 0 and done[0] == refresh


def test_an_arm_waiting_at_rest_for_a_gap_is_not_frozen():
    """The fast stage stops an arm at rest for 200 increments (`freeze`) in a static scene; behind
    the gate, whose field is not solved again before increment 500, the arm waits at rest longer
    and then goes through."""
    sc = load_scene(packaged_scene_path("gate"))
    run = solve([sc], method("default", parse_set(["stages=fast", "refresh=500"])), keep=True).results[0]
    assert run.reached and not run.collided and run.increments > 500
