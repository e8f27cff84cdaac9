"""manip/planners/plan.py and the slide-route preset: the tube of a route field, the route field itself,
the planner's settings, and that slide-route is slide-persist-stride wherever the field's run
reaches."""

import dataclasses

import numpy as np
import pytest

from manip.control.runs import frames_of
from manip.field.potential import FieldSettings
from manip.method.methods import preset, preset_control, solve
from manip.method.stages import plan_scene
from manip.planners.plan import PlanSettings, grown, route_field, tube
from manip.scene import geometry
from manip.scene.files import load_scene, packaged_scene_path


def test_tube_holds_exactly_the_nodes_farther_than_the_width():
    scene = load_scene(packaged_scene_path("example3"))
    joints = np.array([[100.0, 100.0], [400.0, 150.0], [420.0, 600.0]])
    width = 17.0
    out = tube(scene, joints, width)
    nx, ny = scene.grid_shape
    assert out.shape == (nx, ny)
    # Oracle: distance to the polyline sampled densely (spacing 0.01, so within 0.005 of exact).
    t = np.linspace(0.0, 1.0, 50001)[:, None]
    dense = np.concatenate([a + t * (b - a) for a, b in zip(joints[:-1], joints[1:], strict=True)])
    h = scene.grid_spacing
    for i in range(0, nx, 5):
        for j in range(0, ny, 5):
            d = np.sqrt(((dense - np.array([i * h, j * h])) ** 2).sum(axis=1)).min()
            if abs(d - width) > 0.01:
                assert out[i, j] == (d > width), (i, j, d)
    assert not out.all() and out.any()


def test_route_field_is_zero_outside_its_tube_and_leads_along_it():
    scene = load_scene(packaged_scene_path("example1"))
    # A polyline from the base to the goal: the route field's cells off it are held at 0.
    joints = np.array([scene.base, scene.goal])
    width = 3 * scene.grid_spacing
    batch, field = route_field([scene], [joints], [width], FieldSettings())
    phi, fixed = field.phi_scene(0), field.fixed_scene(0)
    out = tube(scene, joints, width)
    assert fixed[out].all()
    assert (phi[out] == 0).all()
    assert field.converged[0]
    inside = ~out & ~fixed
    assert inside.sum() > 50
    assert (phi[inside] < 0).all()  # every free node of the tube connects to the goal
    # Along the segment the field deepens toward the goal.
    s = np.linspace(0.1, 0.9, 9)[:, None]
    pts = scene.base + s * (scene.goal - scene.base)
    value, _ = field.sample(pts[None])
    depth = -np.log(-value[0])
    assert np.all(np.diff(depth) < 0)


def test_grown_keeps_coordinates_shifted_by_the_gap():
    scene = load_scene(packaged_scene_path("example3"))
    g = grown(scene, 2.5)
    np.testing.assert_allclose(g.base, scene.base - 2.5)
    np.testing.assert_allclose(g.obstacle_radii, scene.obstacle_radii + 2.5)
    np.testing.assert_allclose(g.envelope_size, scene.envelope_size - 5.0)


@pytest.mark.parametrize(
    "changes",
    [dict(gaps=()), dict(gaps=(0.0,)), dict(widths=(-1.0,)), dict(grids=(0,)), dict(seeds=0), dict(cell=0.0)],
)
def test_plan_settings_refuse_impossible_values(changes):
    with pytest.raises(ValueError):
        PlanSettings(**changes)


def test_slide_route_is_slide_persist_stride_where_the_field_reaches():
    scene = load_scene(packaged_scene_path("example1"))
    a = solve([scene], preset_control("slide-persist-stride"), keep=True).results[0]
    run = solve([scene], preset("slide-route"), keep=True)
    b = run.results[0]
    assert a.reached and b.reached and not b.collided
    assert b.planned == "" and b.stage == "persist"
    assert a.increments == b.increments
    np.testing.assert_array_equal(a.angles, b.angles)


def test_frames_replayed_from_a_kept_history():
    scene = load_scene(packaged_scene_path("example1"))
    r = solve([scene], dataclasses.replace(preset_control("slide"), budget=40), keep=True).results[0]
    frames = list(frames_of(r, 3))
    assert len(frames) == r.increments + 1 == len(r.angles)
    assert all(f.sceneid == 3 for f in frames)
    assert frames[-1].status == r.status and frames[0].status == "running"
    np.testing.assert_allclose(
        frames[-1].joint, geometry.chain_joints(scene.base, scene.link_length, r.angles[-1])
    )
    assert frames[5].clearance == r.clearance[4]


@pytest.mark.slow
def test_slide_route_reaches_a_random_field_that_slide_persist_stride_does_not():
    """Random field 155 from the "across" fold: slide-persist-stride stalls; the planner's first
    goal configuration (the roomiest gap, seed 0) gives a route field in which the same
    controller, from the same start, reaches it. Checked again here in NumPy at 8 sub-steps an increment."""
    from manip.io.record import record_arrays
    from manip.scene.generate import random_scene

    scene = random_scene(155, start="across")
    first = solve([scene], preset_control("slide-persist-stride")).results[0]
    assert not first.reached and not first.collided
    one = PlanSettings(seeds=1, configurations=1)
    how = preset("slide-route")
    how = dataclasses.replace(how, stages=(how.stages[0], dataclasses.replace(how.stages[1], plan=one)))
    run = solve([scene], how, keep=True)
    r = run.results[0]
    assert r.reached and not r.collided and r.stage == "plan"
    assert r.planned.startswith(f"gap {2 * scene.margin[1]:g}, seed 0, ")
    plan = plan_scene(scene, first.initial, preset_control("slide-route"), FieldSettings(), one)
    assert plan.reached and plan.configurations == 1 and plan.variants == 6
    np.testing.assert_array_equal(r.angles[0], first.initial)  # the field's run's start
    assert r.scene is scene
    a = r.angles
    for f in np.linspace(0.0, 1.0, 9)[:-1]:
        assert geometry.chains_clear(scene, a[:-1] + f * (a[1:] - a[:-1])).all()
    assert geometry.chains_clear(scene, a[-1:]).all()
    tip = geometry.chain_joints(scene.base, scene.link_length, a[-1])[-1]
    assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance
    assert str(record_arrays(r, run.settings_json(), 0, 0.0, 0.0)["planned"]) == r.planned
    # The goal configuration is a true one: clear, with its tip at the goal.
    assert geometry.chains_clear(scene, plan.configuration[None]).all()
    tip = geometry.chain_joints(scene.base, scene.link_length, plan.configuration)[-1]
    assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance


@pytest.mark.parametrize("name", ["example3", "example2"])
def test_laid_goal_configurations_are_clear_at_the_goal_and_the_smoothest_first(name):
    from manip.planners.plan import goal_configurations, laid_configurations

    scene = load_scene(packaged_scene_path(name))
    settings = PlanSettings()
    gap = settings.gaps[0] * float(scene.margin[1])
    configs = laid_configurations(grown(scene, gap), gap, settings, 3)
    assert len(configs) == 3
    turns = []
    for a in configs:
        assert geometry.chain_collision(scene, a) is None
        assert geometry.chains_clear(scene, a[None], gap=0.999 * gap)[0]
        tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
        assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance
        pair, room = geometry.chain_gaps(scene.base, scene.link_length, a[None])
        assert pair[0] > gap and room[0] >= settings.fold_room
        t = np.diff(a)
        turns.append(float(np.sum((t - 2 * np.pi * np.floor((t + np.pi) / (2 * np.pi))) ** 2)))
    assert turns == sorted(turns)
    again = [got for got, _ in zip(goal_configurations(scene, settings), range(3), strict=False)]
    for rank, (a, (b, g, r)) in enumerate(zip(configs, again, strict=True)):
        np.testing.assert_array_equal(a, b)
        assert (g, r) == (gap, rank)


def test_laid_configurations_are_none_where_the_arm_is_too_short():
    from manip.planners.plan import laid_configurations

    scene = load_scene(packaged_scene_path("example1"))
    short = dataclasses.replace(scene, link_length=scene.link_length * 0.05)
    assert laid_configurations(short, 0.0, PlanSettings(), 3) == []


@pytest.mark.slow
def test_plan_scenes_in_one_batch_plan_each_scene_as_alone(monkeypatch):
    """And ending a scene's route-field runs once one has reached changes no plan: alone, every
    run goes on to its own end."""
    import manip.method.stages as stages
    from manip.method.methods import PERSIST
    from manip.method.stages import plan_scenes
    from manip.scene.generate import random_scene

    scenes = [random_scene(s, start="across") for s in (423, 592, 440)]
    settings = PlanSettings()
    together = plan_scenes(scenes, [s.initial for s in scenes], PERSIST, FieldSettings(), settings, chunk=2)
    monkeypatch.setattr(stages, "_beaten", lambda owner: None)
    for scene, plan in zip(scenes, together, strict=True):
        alone = plan_scene(scene, scene.initial, PERSIST, FieldSettings(), settings)
        assert (plan.reached, plan.route, plan.configurations) == (
            alone.reached,
            alone.route,
            alone.configurations,
        )
        if plan.reached:
            assert plan.result.increments == alone.result.increments
            np.testing.assert_array_equal(plan.result.angles, alone.result.angles)
    assert [p.reached for p in together] == [True, True, False]
