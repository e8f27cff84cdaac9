"""Scene files (docs/scene.md): packaged scenes load; bad files get one clear SceneError."""

import numpy as np
import pytest

from manip.scene.files import SceneError, load_scene, packaged_names, packaged_scene_path, parse_scene
from manip.scene.hairpin import hairpin, hairpin_toml

VALID = """
name = "t"
[envelope]
size = [100, 80]
[arm]
base = [10.0, 10.0]
links = [20.0, 20.0]
[goal]
position = [90.0, 70.0]
[[obstacle]]
center = [50.0, 40.0]
radii = [10.0, 5.0]
angle = 0.3
[[wall]]
points = [[30.0, 0.0], [30.0, 30.0], [40.0, 30.0]]
[field]
grid = 50
iterations = 7
[control]
step = 0.005
margin = [1.5, 2.5]
control_points = 14
"""


def test_packaged_scenes_load():
    names = packaged_names()
    assert {"example1", "example2", "example3", "hairpin"} <= set(names)
    for name in names:
        scene = load_scene(packaged_scene_path(name))
        assert scene.nlink >= 1 and scene.grid == 100 and scene.iterations == 7


def test_example_parameters_are_the_papers():
    e1, e2, e3 = (load_scene(packaged_scene_path(f"example{k}")) for k in (1, 2, 3))
    assert "RECONSTRUCTION" in e1.note and e1.nobstacle == 6
    for scene, links, base, goal, env, step, margin in (
        (e1, [150] * 6, (580, 730), (496, 255), (700, 800), 0.005, (1.5, 2.5)),
        (e2, [210] * 6, (400, 50), (390, 890), (600, 950), 0.006, (1.5, 4.4)),
        (e3, [100] * 12, (580, 700), (330, 260), (700, 800), 0.005, (1.2, 2.5)),
    ):
        assert list(scene.link_length) == links
        assert tuple(scene.base) == base and tuple(scene.goal) == goal
        assert tuple(scene.envelope_size) == env
        assert scene.step == step and scene.margin == margin and scene.control_points == 14
    np.testing.assert_array_equal(e2.obstacle_center, [[600, 720], [250, 500], [600, 300], [-100, 716]])
    np.testing.assert_array_equal(e2.obstacle_radii, [[198, 16], [248, 16], [248, 16], [16, 198]])
    np.testing.assert_array_equal(e3.obstacle_radii[0], [87.5, 87.7])


def test_integers_where_floats_are_expected():
    scene = parse_scene(VALID, "<t>")
    assert scene.envelope_size.dtype == float and tuple(scene.envelope_size) == (100.0, 80.0)
    assert scene.nwall == 2  # a three-point polyline is two segments
    assert scene.goal_tolerance == scene.grid_spacing == 2.0


def test_hairpin_generator_reproduces_the_packaged_file():
    assert packaged_scene_path("hairpin").read_text() == hairpin_toml(50, 35)
    s = hairpin(40, 30)
    assert tuple(s.envelope_size) == (80.0, 280.0) and s.nlink == 20
    np.testing.assert_allclose(s.wall_end[0], [40.0, 240.0])


def _edit(old, new):
    assert old in VALID, old
    return VALID.replace(old, new, 1)


BAD = [
    ("broken TOML", "[envelope\n", "", "not valid TOML"),
    ("unknown top key", _edit('name = "t"', 'name = "t"\ncolour = 3'), "colour", "unknown key"),
    ("unknown nested key", _edit("grid = 50", "grid = 50\nsweeps = 3"), "field.sweeps", "unknown key"),
    ("unknown obstacle key", _edit("angle = 0.3", "rotation = 0.3"), "obstacle[0].rotation", "unknown"),
    ("missing envelope", _edit("[envelope]\nsize = [100, 80]\n", ""), "envelope", "missing"),
    ("missing links", _edit("links = [20.0, 20.0]\n", ""), "arm.links", "missing"),
    ("missing radii", _edit("radii = [10.0, 5.0]\n", ""), "obstacle[0].radii", "missing"),
    ("string size", _edit("size = [100, 80]", 'size = ["100", 80]'), "envelope.size[0]", "number"),
    ("bool number", _edit("base = [10.0, 10.0]", "base = [true, 10.0]"), "arm.base[0]", "number"),
    ("short vector", _edit("base = [10.0, 10.0]", "base = [10.0]"), "arm.base", "list of 2"),
    (
        "negative radius",
        _edit("radii = [10.0, 5.0]", "radii = [10.0, -5.0]"),
        "obstacle[0].radii",
        "positive",
    ),
    ("zero link", _edit("links = [20.0, 20.0]", "links = [20.0, 0.0]"), "arm.links", "positive"),
    ("empty links", _edit("links = [20.0, 20.0]", "links = []"), "arm.links", "non-empty"),
    ("zero envelope", _edit("size = [100, 80]", "size = [0, 80]"), "envelope.size", "positive"),
    ("nan", _edit("center = [50.0, 40.0]", "center = [nan, 40.0]"), "obstacle[0].center[0]", "finite"),
    ("inf", _edit("angle = 0.3", "angle = inf"), "obstacle[0].angle", "finite"),
    ("huge", _edit("angle = 0.3", "angle = 1e300"), "obstacle[0].angle", "out of range"),
    ("base outside", _edit("base = [10.0, 10.0]", "base = [-1.0, 10.0]"), "arm.base", "inside the envelope"),
    ("base on edge", _edit("base = [10.0, 10.0]", "base = [0.0, 10.0]"), "arm.base", "inside the envelope"),
    (
        "goal outside",
        _edit("position = [90.0, 70.0]", "position = [90.0, 81.0]"),
        "goal.position",
        "envelope",
    ),
    (
        "goal in obstacle",
        _edit("position = [90.0, 70.0]", "position = [55.0, 41.0]"),
        "goal.position",
        "obstacle 0",
    ),
    ("base in obstacle", _edit("base = [10.0, 10.0]", "base = [50.0, 40.0]"), "arm.base", "inside obstacle"),
    ("base on wall", _edit("base = [10.0, 10.0]", "base = [30.0, 10.0]"), "arm.base", "wall segment 0"),
    (
        "one-point wall",
        _edit("[[30.0, 0.0], [30.0, 30.0], [40.0, 30.0]]", "[[30.0, 0.0]]"),
        "wall[0].points",
        "two or more",
    ),
    ("repeated wall point", _edit("[30.0, 30.0], [40.0", "[30.0, 0.0], [40.0"), "wall[0].points", "coincide"),
    ("wall not a table list", _edit("[[wall]]\npoints", "[wallx]\npoints"), "wallx", "unknown key"),
    (
        "obstacle not tables",
        _edit("[[obstacle]]\ncenter = [50.0, 40.0]\nradii = [10.0, 5.0]\nangle = 0.3\n", "").replace(
            'name = "t"', 'name = "t"\nobstacle = 3'
        ),
        "obstacle",
        "array of tables",
    ),
    ("grid float", _edit("grid = 50", "grid = 50.5"), "field.grid", "integer"),
    ("grid too small", _edit("grid = 50", "grid = 1"), "field.grid", "2 <= grid"),
    ("grid too large", _edit("grid = 50", "grid = 100000"), "field.grid", "<= 4096"),
    (
        "negative iterations",
        _edit("iterations = 7", "iterations = -1"),
        "field.iterations",
        "0 <= iterations",
    ),
    ("zero step", _edit("step = 0.005", "step = 0.0"), "control.step", "(0, 0.5]"),
    (
        "margin order",
        _edit("margin = [1.5, 2.5]", "margin = [2.5, 1.5]"),
        "control.margin",
        "minimum <= maximum",
    ),
    (
        "zero control points",
        _edit("control_points = 14", "control_points = 0"),
        "control.control_points",
        "1 <= control_points",
    ),
    (
        "bad tolerance",
        _edit("position = [90.0, 70.0]", "position = [90.0, 70.0]\ntolerance = -1"),
        "goal.tolerance",
        "positive",
    ),
    (
        "initial wrong length",
        _edit("links = [20.0, 20.0]", "links = [20.0, 20.0]\ninitial = [0.0]"),
        "arm.initial",
        "one angle per link",
    ),
    (
        "initial collides",
        _edit("links = [20.0, 20.0]", "links = [20.0, 20.0]\ninitial = [3.1416, 0.0]"),
        "arm.initial",
        "collides",
    ),
    (
        "initial crosses itself",
        _edit(
            "links = [20.0, 20.0]",
            "links = [8.0, 3.0, 8.0, 6.0]\ninitial = [0.0, 1.5707963267948966, 3.141592653589793, -1.27]",
        ),
        "arm.initial",
        "crosses itself: links 0 and 3 touch",
    ),
    (
        "initial folds two links onto each other",
        _edit("links = [20.0, 20.0]", "links = [8.0, 12.0, 5.0]\ninitial = [0.5, 3.641592653589793, 2.0]"),
        "arm.initial",
        "crosses itself: links 0 and 1 fold onto each other",
    ),
    ("name not string", _edit('name = "t"', "name = 3"), "name", "string"),
    ("envelope not table", _edit("[envelope]\nsize = [100, 80]", 'envelope = "big"'), "envelope", "table"),
]


@pytest.mark.parametrize("text, key, problem", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_scene_is_refused_with_file_key_and_problem(tmp_path, text, key, problem):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    message = str(err.value)
    assert message.startswith(str(path)), message
    assert key in message and problem in message, message
    assert "\n" not in message


def test_valid_initial_configuration_is_accepted():
    scene = parse_scene(_edit("links = [20.0, 20.0]", "links = [20.0, 20.0]\ninitial = [1.2, 1.0]"), "<t>")
    assert scene.initial is not None and scene.initial.shape == (2,)


def test_a_crossing_start_in_a_file_is_refused():
    """A random field's file with its start swapped for the "along" accordion (which crosses
    itself) is refused, naming the two links; the file as written reads back its own start."""
    from manip.control.controller import default_start
    from manip.scene import geometry
    from manip.scene.generate import random_scene

    scene = random_scene(5)
    np.testing.assert_array_equal(parse_scene(scene.text, "<r>").initial, scene.initial)
    along = default_start(scene, scene.goal - scene.base, "along")
    assert geometry.chain_self_contact(scene.base, scene.link_length, along) is not None
    line = next(x for x in scene.text.splitlines() if x.startswith("initial = "))
    text = scene.text.replace(line, f"initial = [{', '.join(repr(float(a)) for a in along)}]")
    with pytest.raises(SceneError, match="<r>: arm.initial: the initial configuration crosses itself: links"):
        parse_scene(text, "<r>")


def test_missing_and_folder_paths(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        load_scene(tmp_path / "none.toml")
    with pytest.raises(SceneError, match="folder"):
        load_scene(tmp_path)
