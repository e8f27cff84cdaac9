"""Numerical edge cases: every case ends with a stated reason, finite numbers, and no
collision in the geometric modes."""

import dataclasses
import math

import numpy as np
import pytest

from manip import METHOD_NAMES
from manip.control.runs import STATUS
from manip.method.methods import preset_control, solve
from manip.scene.files import parse_scene


def _scene(arm="", obstacles="", goal="[150.0, 150.0]", size="[200.0, 200.0]", extra="", base="[50.0, 50.0]"):
    text = f"""
[envelope]
size = {size}
[arm]
base = {base}
{arm}
[goal]
position = {goal}
{obstacles}
{extra}
"""
    return parse_scene(text, "<edge>", "edge")


CASES = {
    "one link": _scene("links = [160.0]"),
    "200 links": _scene("links = [" + ", ".join(["1.5"] * 200) + "]"),
    "no obstacles": _scene("links = [40.0, 40.0, 40.0, 40.0]"),
    "overlapping obstacles": _scene(
        "links = [40.0, 40.0, 40.0, 40.0, 40.0]",
        "[[obstacle]]\ncenter = [100.0, 110.0]\nradii = [20.0, 8.0]\n"
        "[[obstacle]]\ncenter = [110.0, 100.0]\nradii = [8.0, 20.0]\nangle = 0.3\n",
    ),
    "thin wall obstacle (1e-3 of the envelope)": _scene(
        "links = [40.0, 40.0, 40.0, 40.0, 40.0]",
        "[[obstacle]]\ncenter = [100.0, 60.0]\nradii = [0.2, 50.0]\n",
    ),
    "ellipse larger than the envelope": _scene(
        "links = [40.0, 40.0, 40.0, 40.0, 40.0]",
        "[[obstacle]]\ncenter = [-480.0, 100.0]\nradii = [500.0, 500.0]\n",
    ),
    "base on a held cell by the envelope edge": _scene(
        "links = [40.0, 40.0, 40.0, 40.0, 40.0]", base="[0.6, 50.0]"
    ),
    "goal one cell from a wall": _scene("links = [50.0, 50.0, 50.0, 50.0]", goal="[150.0, 198.0]"),
    "vertical and horizontal links": _scene(
        "links = [30.0, 30.0, 30.0, 30.0]\ninitial = [1.5707963267948966, 0.0, 1.5707963267948966, 0.0]"
    ),
    "arm too short": _scene("links = [10.0, 10.0]"),
    "1000 x 1000 grid": _scene("links = [40.0, 40.0, 40.0, 40.0]", extra="[field]\ngrid = 1000"),
}


@pytest.mark.parametrize("mode", ["paper", "slide"])
@pytest.mark.parametrize("name", list(CASES))
def test_edge_case_ends_with_a_reason(name, mode):
    scene = CASES[name]
    res = solve([scene], dataclasses.replace(preset_control(mode), budget=4000)).results[0]
    assert res.status in STATUS.values() and res.status != "running"
    assert not res.collided
    assert math.isfinite(res.tip_error) and math.isfinite(res.min_clearance) and res.min_clearance > 0
    if name == "arm too short":
        assert res.status == "unreachable" and res.increments == 0


def test_goal_walled_off_ends_at_once():
    """The field is exactly 0 at the base: no direction, stated, after one increment."""
    walled = _scene(
        "links = [40.0, 40.0, 40.0, 40.0, 40.0]",
        extra="[[wall]]\npoints = [[120.0, 0.0], [120.0, 200.0]]",
    )
    res = solve([walled], preset_control("slide")).results[0]
    assert res.status == "no direction" and res.increments == 1


def test_every_method_name_builds_its_method():
    from manip.method.methods import method

    assert [method(name).name for name in METHOD_NAMES] == list(METHOD_NAMES)


def test_no_nan_reaches_a_record():
    res = solve(
        [CASES["200 links"]], dataclasses.replace(preset_control("slide"), budget=300), keep=True
    ).results[0]
    assert np.isfinite(res.angles).all() and np.isfinite(res.clearance).all()


def test_a_field_too_big_for_memory_is_refused_clearly(monkeypatch, capsys):
    import manip.field.potential

    monkeypatch.setattr(manip.field.potential, "memory_limit", lambda: 1 << 20)  # pretend 2 MiB of RAM
    from manip.cli import main

    assert main(["run", "--grid", "400"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("manip: error: field: 1 scene(s) on grids up to") and "--chunk" in err
    assert len(err.splitlines()) == 1
