"""A base on a rail (docs/rail.md): the loader, and the verifier for a moving base against
the NumPy geometry at dense sub-steps."""

import math

import numpy as np
import pytest

from manip.scene.files import SceneError, parse_scene

SCENE = """
[envelope]
size = [100.0, 100.0]
[arm]
base = [20.0, -30.0]
links = [20.0, 20.0]
{rail}
[goal]
position = [80.0, 80.0]
[[wall]]
points = [[60.0, 0.0], [60.0, 50.0]]
"""


def scene(rail="rail = [[20.0, -30.0], [20.0, 10.0]]", **kw):
    text = SCENE.replace("{rail}", rail)
    for k, v in kw.items():
        text = text.replace(k, v)
    return parse_scene(text, "<rail>")


def test_rail_accepted_start_along_it():
    sc = scene()
    assert np.allclose(sc.rail, [[20, -30], [20, 10]])
    assert np.allclose(sc.initial, math.pi / 2)  # straight along the rail


@pytest.mark.parametrize(
    "rail, words",
    [
        ("rail = [[20.0, -30.0], [20.0, -30.0]]", "coincide"),
        ("rail = [[20.0, -30.0], [20.0, 120.0]]", "not strictly inside"),
        ("rail = [[20.0, -30.0]]", "two points"),
        ("rail = [[25.0, -30.0], [25.0, 10.0]]", "not on the rail"),
        ("rail = [[20.0, -30.0], [70.0, 20.0]]", "touches wall"),
        ('rail = "x"', "two points"),
    ],
)
def test_rail_refused(rail, words):
    with pytest.raises(SceneError) as err:
        scene(rail)
    assert "arm.rail" in str(err.value) and words in str(err.value)


def test_rail_through_a_wall_refused():
    with pytest.raises(SceneError, match="arm.rail: the rail touches wall"):
        parse_scene(
            SCENE.replace("{rail}", "rail = [[40.0, 40.0], [80.0, 40.0]]").replace(
                "base = [20.0, -30.0]", "base = [40.0, 40.0]"
            ),
            "<rail>",
        )


def test_first_link_must_lie_along_the_rail():
    with pytest.raises(SceneError, match="arm.initial: the first link"):
        scene("rail = [[20.0, -30.0], [20.0, 10.0]]\ninitial = [0.0, 1.5707963267948966]")


def test_start_off_the_rail_outside_refused():
    # the second link turns while still behind the envelope: it leaves the envelope off the rail
    with pytest.raises(SceneError, match="leaves the envelope off the rail"):
        scene("rail = [[20.0, -30.0], [20.0, 10.0]]\ninitial = [1.5707963267948966, 0.0]")


def _dense_numpy(sc, bases, angles, nsub):
    from manip.planners.rail import states_clear

    f = np.arange(1, nsub + 1) / nsub
    a = angles[:-1, None] + f[None, :, None] * (angles[1:, None] - angles[:-1, None])
    a = a.reshape(-1, angles.shape[1])
    b = (bases[:-1, None] + f[None, :, None] * (bases[1:, None] - bases[:-1, None])).reshape(-1, 2)
    ok, apart = states_clear(sc, np.concatenate([bases[:1], b]), np.concatenate([angles[:1], a]))
    bad = np.flatnonzero(~ok)
    touch = np.flatnonzero(~apart)
    at = lambda g: 0 if g == 0 else (g - 1) // nsub + 1  # noqa: E731
    return (at(bad[0]) if len(bad) else -1), (at(touch[0]) if len(touch) else -1)


def test_moving_base_verifier_matches_numpy():
    from manip.kernels.verify_path import verify_moving

    from manip.planners.rail import rail_tolerance

    sc = scene()
    tol = rail_tolerance(sc)
    t = np.linspace(0, 1, 41)
    # the base slides up the rail, the arm straight along it: clear while the tip stays inside
    bases = np.stack([np.full_like(t, 20.0), -30.0 + 40.0 * t], -1)
    angles = np.full((len(t), 2), math.pi / 2)
    assert verify_moving(sc, bases, angles, 4, rail_tol=tol) == (-1, -1) == _dense_numpy(sc, bases, angles, 4)
    # then the second link turns right while the first still crosses the edge: clear (the first
    # link lies along the rail), until the second link reaches the wall at x = 60 further on
    bent = angles.copy()
    bent[:, 1] = np.linspace(math.pi / 2, 0.0, len(t))
    got = verify_moving(sc, bases, bent, 4, rail_tol=tol)
    assert got == _dense_numpy(sc, bases, bent, 4)
    # the first link turned off the rail behind the envelope: touches
    off = angles.copy()
    off[:, 0] = np.linspace(math.pi / 2, 1.2, len(t))
    got = verify_moving(sc, bases, off, 4, rail_tol=tol)
    assert got[0] > 0 and got == _dense_numpy(sc, bases, off, 4)


def test_follow_puts_every_joint_on_the_path_a_link_from_the_next():
    # an oracle for follow-the-leader: on a path that turns a right angle, every joint lies on
    # the path (not only near a vertex of it) and exactly a link from the next joint
    from manip.planners.insertion import _follow
    from manip.planners.tip_path import TipPath, resample
    from manip.scene.geometry import point_segment_distance

    pts = resample(np.array([[0.0, 0.0], [0.0, 100.0], [80.0, 100.0]]), 0.37)
    path = TipPath(pts, 0.37, 0.0, 0.0, "corner")
    lengths = np.array([30.0, 25.0, 20.0])
    tip = np.linspace(80.0, 175.0, 57)
    joints, at = _follow(path, lengths, tip)
    flat = joints.reshape(-1, 2)
    on = np.min([point_segment_distance(flat, pts[i], pts[i + 1]) for i in range(len(pts) - 1)], axis=0)
    np.testing.assert_allclose(on, 0.0, atol=1e-9)
    link = np.hypot(*np.diff(joints, axis=1).transpose(2, 0, 1))
    np.testing.assert_allclose(link, np.broadcast_to(lengths, link.shape))
    assert (np.diff(at) > 0).all()  # the base only advances


def test_rail_settings_refuse_bad_clearances():
    from manip.planners.rail import RailSettings

    with pytest.raises(ValueError, match="clearances"):
        RailSettings(clearances=("wide",))


def test_only_the_rail_stage_moves_a_base_on_a_rail():
    from manip.method.methods import solve

    with pytest.raises(SceneError, match="arm.rail: a base on a rail moves only in the default"):
        solve([scene()], "paper")


@pytest.mark.slow
def test_hairpin_w50_links_of_90_reached_on_a_rail_and_every_state_rechecked():
    import manip
    from manip.io.record import record_arrays
    from manip.scene import hairpin as generate_hairpin

    sc = generate_hairpin.hairpin(50.0, 90.0, rail=True)
    r = manip.run(sc, method="default")
    assert r.stage == "rail" and r.reached and not r.collided and not r.self_collided
    arrays = record_arrays(r, r.settings_json, r.field_iterations, r.field_s, r.run_s)
    bases, angles = arrays["base"], arrays["angles"]
    # the base slides along the rail, up to its end at most, and never back
    a, b = sc.rail
    assert np.allclose(bases[:, 0], a[0]) and (np.diff(bases[:, 1]) >= 0).all() and bases[-1, 1] <= b[1]
    np.testing.assert_allclose(arrays["insertion"], bases[:, 1] - a[1])
    np.testing.assert_allclose(arrays["joints"][-1, -1], sc.goal, atol=sc.goal_tolerance)
    # every recorded state and one between each two, in NumPy apart from the kernel
    assert _dense_numpy(sc, bases, angles, 2) == (-1, -1)


@pytest.mark.slow
def test_a_rail_run_through_the_command_line_writes_a_valid_recording_and_csv(tmp_path, capsys):
    import csv
    import subprocess
    import sys

    from manip.cli import main
    from manip.scene import hairpin as generate_hairpin

    path = tmp_path / "rail.toml"
    path.write_text(generate_hairpin.hairpin_toml(50.0, 90.0, "default", True))
    rrd = tmp_path / "r.rrd"
    assert main(["run", str(path), "--rerun", str(rrd)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "(rail stage, " in line and "reached after" in line and "no collision" in line
    proc = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "b.csv"
    assert main(["batch", str(path), "example1", "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [(r["stage"], r["reached"]) for r in rows] == [("rail", "1"), ("fast", "1")]
    assert float(rows[0]["insertion"]) > 0 and rows[1]["insertion"] == ""
