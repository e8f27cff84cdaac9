"""Methods (manip/method/methods.py): the default's escalation, `--set`, and the paper's method kept as
it reads."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from manip.field.potential import FieldSettings
from manip.method.methods import (
    METHOD_NAMES,
    PERSIST,
    PRESETS,
    method,
    parse_set,
    preset,
    preset_control,
    solve,
)
from manip.scene import geometry
from manip.scene.files import load_scene, packaged_scene_path, parse_scene
from manip.scene.generate import mirror, random_scene


def _same(a, b):
    assert (a.status, a.increments, a.collided_at) == (b.status, b.increments, b.collided_at)
    assert a.min_clearance == b.min_clearance and a.tip_error == b.tip_error
    np.testing.assert_array_equal(a.angles, b.angles)


def _no_touch(result, substeps: int = 4):
    """NumPy re-check of a kept history: every recorded state and `substeps` - 1 between each
    two (the straight line in absolute link angles that the arm moves along)."""
    a = result.angles
    f = np.arange(substeps)[:, None, None] / substeps
    states = (a[:-1][None] + f * (a[1:] - a[:-1])[None]).reshape(-1, a.shape[1])
    clear = geometry.chains_clear(result.scene, np.concatenate([states, a[-1:]]))
    assert clear.all(), np.flatnonzero(~clear)[:5]


@pytest.mark.parametrize(
    "name, mirrored",
    [
        ("example1", False),
        ("example1", True),
        ("example2", False),
        ("example2", True),
        pytest.param("example3", False, marks=pytest.mark.slow),
        pytest.param("example3", True, marks=pytest.mark.slow),
    ],
)
def test_default_reaches_the_examples_and_their_mirror_images(name, mirrored):
    scene = load_scene(packaged_scene_path(name))
    scene = mirror(scene) if mirrored else scene
    r = solve([scene], "default", keep=True).results[0]
    assert r.reached and not r.collided, (r.status, r.stage, r.tip_error)
    assert r.stage in ("fast", "persist", "variants", "plan")
    assert not r.self_collided
    assert len(r.angles) == r.increments + 1
    _no_touch(r)


def test_mirror_image_reads_back_and_mirrors_back():
    for name in ("example1", "example3", "hairpin"):
        scene = load_scene(packaged_scene_path(name))
        image = mirror(scene)
        w = scene.envelope_size[0]
        np.testing.assert_allclose(image.base, [w - scene.base[0], scene.base[1]])
        np.testing.assert_allclose(image.obstacle_angle, -scene.obstacle_angle)
        back = mirror(image)
        for key in (
            "base",
            "goal",
            "obstacle_center",
            "obstacle_radii",
            "wall_start",
            "wall_end",
            "link_length",
        ):
            np.testing.assert_allclose(getattr(back, key), getattr(scene, key), err_msg=key)
        assert back.goal_tolerance == scene.goal_tolerance and back.margin == scene.margin


def test_fast_stage_is_the_fast_controller_bit_for_bit():
    """Scenes the fast stage reaches come out exactly as the fast controller's own batch run."""
    from manip.method.methods import FAST

    scenes = [random_scene(s) for s in range(16)]
    ref = solve(scenes, FAST, keep=True).results
    got = solve(scenes, method("default", {"stages": ("fast", "persist")}), keep=True).results
    fast = [i for i, r in enumerate(ref) if r.reached]
    assert len(fast) >= 12
    for i in fast:
        assert got[i].stage == "fast"
        _same(got[i], ref[i])


def test_a_first_stage_with_field_variants_runs_them_all():
    """`--set stages=variants` runs the controller in the scene's own field and then every field
    variant on what that leaves: Example 2 is reached only in the finer converged field."""
    scene = load_scene(packaged_scene_path("example2"))
    alone = solve([scene], method("default", parse_set(["stages=persist"]))).results[0]
    r = solve([scene], method("default", parse_set(["stages=variants"]))).results[0]
    assert not alone.reached
    assert r.reached and not r.collided and r.stage == "variants" and "grid x2" in r.planned
    assert set(r.stage_s) == {"variants"}


@pytest.mark.slow
def test_ending_beaten_variant_runs_changes_no_pick():
    """The variants stage ends a run once another run of its scene has reached cleanly (in its
    batch, or before it in fewer increments): each scene's pick is the same as with every run
    going on to its own end."""
    from manip.method.methods import VARIANT_FIELDS
    from manip.method.stages import _pick, run_variants

    scenes = [load_scene(packaged_scene_path("example2"))] + [
        random_scene(s, start="across") for s in (137, 155)
    ]
    (stage,) = [st for st in method("default").stages if st.name == "variants"]
    assert len(stage.variants) == len(VARIANT_FIELDS)
    picks, ended = [], []
    for beaten in (False, True):
        runs = run_variants(scenes, stage.variants, FieldSettings(), "cpu", set(), beaten=beaten)
        picks.append([_pick([runs[v][i] for v in range(len(runs))], stage) for i in range(len(scenes))])
        ended.append(sum(r.status == "budget" for v in runs for r in v))
    assert any(p.reached for p in picks[0])
    assert ended[0] == 0 and ended[1] > 0  # runs were ended early
    for a, b in zip(*picks, strict=True):
        assert (a.reached, a.planned, a.increments) == (b.reached, b.planned, b.increments)
        assert (a.status, a.tip_error) == (b.status, b.tip_error)


def test_later_stages_take_only_the_scenes_not_yet_reached():
    """Seed 137 from the "across" fold is one the fast and persistent passes miss and a field
    variant reaches."""
    scenes = [random_scene(s, start="across") for s in (0, 137)]
    run = solve(scenes, "default", keep=True)
    r0, r137 = run.results
    assert r0.stage == "fast" and set(r0.stage_s) == {"fast"}
    assert r137.stage == "variants" and r137.reached and not r137.collided
    assert set(r137.stage_s) == {"fast", "shape", "persist", "variants"} and r137.planned
    persist = solve([scenes[1]], PERSIST).results[0]
    assert not persist.reached  # the persistent pass alone misses it
    assert set(run.stage_s) == {"fast", "shape", "persist", "variants"}


@pytest.mark.parametrize("name", ["paper", "settle"])
def test_paper_and_settle_are_the_methods_as_read(name):
    scenes = [random_scene(s) for s in range(6)] + [load_scene(packaged_scene_path("example2"))]
    control = dataclasses.replace(preset_control(name), budget=1500)
    ref = solve(scenes, control, keep=True).results
    got = solve(scenes, method(name, {"budget": 1500}), keep=True).results
    for a, b in zip(got, ref, strict=True):
        _same(a, b)
        assert a.stage == name


TOO_SHORT = """name = "too_short"
note = "a wall of an ellipse the arm cannot reach round"
[envelope]
size = [400.0, 400.0]
[arm]
base = [50.0, 200.0]
links = [80.0, 80.0, 80.0, 80.0]
[goal]
position = [350.0, 200.0]
[[obstacle]]
center = [200.0, 200.0]
radii = [20.0, 185.0]
"""


@pytest.mark.slow
def test_a_goal_no_clear_arm_can_touch_is_proven_infeasible():
    """The arm (320 long) is longer than the base-goal distance (300) but every way round the
    ellipse is longer than the arm: the planner's reachable sets prove it."""
    scene = parse_scene(TOO_SHORT, "<test>")
    r = solve([scene], method("default", {"stages": ("fast", "plan")})).results[0]
    assert r.status == "infeasible" and r.stage == "plan" and not r.reached
    # The sets over-approximate where a clear arm's tip can be, so the proof's gap is positive
    # and at most the tip-goal distance of any clear configuration, such as this one (its tip
    # pressed against the ellipse's left side, 170.5 from the goal).
    clear = np.array([-1.131, -0.1257, 2.3876, 0.377])
    assert geometry.chain_collision(scene, clear) is None
    tip = geometry.chain_joints(scene.base, scene.link_length, clear)[-1]
    assert 0 < r.infeasible_gap <= np.linalg.norm(tip - scene.goal) - scene.goal_tolerance


@pytest.mark.parametrize(
    "items, expected",
    [
        (["stall=600"], {"stall": 600}),
        (["renorm=false", "stride=2.5"], {"renorm": False, "stride": 2.5}),
        (["shake=300,150"], {"shake": (300, 150)}),
        (["proposal=settle"], {"proposal": "settle"}),
        (["threads=none"], {"threads": None}),
        (["threads=1"], {"threads": 1}),
        (["stages=fast,variants"], {"stages": ("fast", "variants")}),
    ],
)
def test_set_parses_typed_values(items, expected):
    assert parse_set(items) == expected


@pytest.mark.parametrize(
    "items, needle",
    [
        (["stall"], "expected KEY=VALUE"),
        (["=3"], "expected KEY=VALUE"),
        (["nope=1"], "--set nope: unknown setting"),
        (["mode=slide"], "--set mode: unknown setting"),
        (["renorm=maybe"], "--set renorm=maybe: not a valid bool"),
        (["stall=1.5"], "--set stall=1.5: not a valid int"),
        (["shake=a,b"], "--set shake=a,b"),
        (["stages=fast,later"], "--set stages=fast,later"),
        (["stages="], "--set stages="),
    ],
)
def test_set_refuses_bad_items(items, needle):
    with pytest.raises(ValueError) as err:
        parse_set(items)
    assert needle in str(err.value)


def test_set_values_reach_every_stage_and_are_checked():
    how = method("default", parse_set(["stall=700", "sweeps=4"]))
    controls = [v.control for st in how.stages for v in st.variants]
    assert controls and all(c.stall == 700 and c.sweeps == 4 for c in controls)
    assert how.to_json()["overrides"] == {"stall": 700, "sweeps": 4}
    with pytest.raises(ValueError, match="stride must be"):
        method("default", {"stride": 99.0})
    with pytest.raises(ValueError, match="method must be one of"):
        method("slide-fast")
    assert METHOD_NAMES == ("default", "paper", "settle")


def _presets() -> dict:
    """What each preset's command line means, from the method's named controllers."""
    from manip.method.methods import FAST, PAPER, SETTLE, SLIDE

    apart = {"self_collision": False, "start": "along"}
    persist = dataclasses.replace(PERSIST, **apart)
    follow = {"proposal": "follow", "follow_weight": 10.0}
    return {
        "paper": PAPER,
        "settle": SETTLE,
        "slide-fast": dataclasses.replace(FAST, **apart),
        "slide": SLIDE,
        "slide-eq6": dataclasses.replace(SLIDE, proposal="settle", tip_weight=1.0),
        "slide-follow": dataclasses.replace(SLIDE, **follow),
        "slide-shake": dataclasses.replace(SLIDE, shake=(300, 150)),
        "slide-explore": dataclasses.replace(SLIDE, **follow, shake=(200, 400)),
        "slide-persist-stride": persist,
        "slide-persist": dataclasses.replace(persist, renorm=False, stride=1.0),
        "slide-route": persist,
    }


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_preset_is_a_command_line(name):
    from manip.planners.plan import PlanSettings

    assert set(PRESETS) == set(_presets())
    how = preset(name)
    first = how.stages[0]
    assert preset_control(name) == first.variants[0].control == _presets()[name]
    if name == "slide-route":
        assert [st.name for st in how.stages] == ["persist", "plan"] and how.stages[1].plan == PlanSettings()
    else:
        assert len(how.stages) == 1


def test_presets_page_lists_the_presets():
    """docs/presets.md's table rows are PRESETS, item for item."""
    from pathlib import Path

    page = Path(__file__).parent.parent / "docs" / "presets.md"
    rows = {}
    for line in page.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 2 and cells[0].startswith("`") and cells[0].endswith("`"):
            rows[cells[0].strip("`")] = cells[1]
    for name, items in PRESETS.items():
        want = items[0] if items[0].startswith("--method") else " ".join(f"--set {x}" for x in items)
        assert rows.get(name) == f"`{want}`", name


def test_the_rail_stage_takes_no_fixed_base():
    """Example 2's fast stage stalls; a rail stage after it leaves the scene as the fast stage
    left it (it moves only bases on a rail), and a method of the rail stage alone refuses it."""
    from manip.scene.files import SceneError

    scene = load_scene(packaged_scene_path("example2"))
    run = solve([scene], method("default", parse_set(["stages=fast,rail"])))
    r = run.results[0]
    assert r.stage == "fast" and not r.reached
    assert set(run.stage_s) == {"fast"}
    settings = run.settings_json()
    assert '"rail"' in settings  # the method as asked for is recorded whole
    with pytest.raises(SceneError, match="a fixed base needs a stage other than rail"):
        solve([scene], method("default", parse_set(["stages=rail"])))


def test_stage_names_the_last_stage_that_ran_where_none_reached():
    """Where no stage reaches, `stage` is the last stage that ran on the scene, even one that made
    no run of its own (the shape planner finding nothing keeps the fast stage's run)."""
    import manip

    r = manip.run(manip.load_scene("example2"), settings={"stages": ("fast", "shape"), "budget": 20})
    assert not r.reached and r.status == "budget" and r.increments == 20
    assert r.stage == "shape" and set(r.stage_s) == {"fast", "shape"}
