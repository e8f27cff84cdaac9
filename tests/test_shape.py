"""The shape planner (manip/planners/shape.py) and the default method's `shape` stage: OMPL's horn reached
with no collision and no two links touching, checked here in NumPy (manip.scene.geometry), apart from
the Warp verifier the planner uses; a scene the family cannot do is given up cleanly."""

import dataclasses
import math

import numpy as np
import pytest

from manip.control.controller import default_start
from manip.method.methods import method, solve
from manip.planners.shape import ShapeSettings, fit, goal_arcs, lay, plan_shape
from manip.scene import geometry
from manip.scene.generate import horn, random_scene


def _numpy_check(scene, angles: np.ndarray, nsub: int = 4, chunk: int = 2000):
    """Every state of a history (T + 1, nlink) and nsub - 1 states between each two (angles
    interpolated linearly, the run record's motion model): no link touches an obstacle, a wall
    or the envelope (chains_clear), no two links touch (self_contact_pairs), and no neighbours
    fold onto each other anywhere along an increment (turn_folds). Returns the number of states
    checked."""
    a0, a1 = angles[:-1], angles[1:]
    t = (np.arange(1, nsub + 1) / nsub)[None, :, None]
    states = np.concatenate([angles[:1], (a0[:, None] + t * (a1 - a0)[:, None]).reshape(-1, angles.shape[1])])
    for first in range(0, len(states), chunk):
        part = states[first : first + chunk]
        assert geometry.chains_clear(scene, part).all(), f"a state near {first} touches the scene"
        touching = geometry.self_contact_pairs(scene.base, scene.link_length, part).any(axis=(-1, -2))
        assert not touching.any(), f"two links touch at state {first + int(np.argmax(touching))}"
    turn0, turn1 = np.diff(a0, axis=1), np.diff(a1, axis=1)
    assert not geometry.turn_folds(turn0, turn1).any(), "neighbouring links fold onto each other"
    return len(states)


def test_lay_puts_joints_on_the_zigzag_of_the_arc():
    """lay: joint 0 at the base, joint k >= 1 at distance |1/kappa - o_k| from the arc's centre
    with o_k = +amp (k odd) or -amp (k even), the joints moving forward round the arc; unequal
    links fit too."""
    rng = np.random.default_rng(3)
    base = np.array([2.0, 1.0])
    for _ in range(20):
        length = rng.uniform(0.5, 1.5, size=9)
        psi, kappa = rng.uniform(-math.pi, math.pi), rng.uniform(-0.3, 0.3)
        amp = rng.uniform(0.0, 0.49) * length.min()
        a = lay(base, length, [psi], [amp], [kappa])[0]
        assert not np.isnan(a).any()
        joints = geometry.chain_joints(base, length, a)
        centre = base + np.array([-math.sin(psi), math.cos(psi)]) / kappa
        want = np.abs(1.0 / kappa - amp * np.where(np.arange(10) % 2 == 1, 1.0, -1.0))
        want[0] = abs(1.0 / kappa)
        np.testing.assert_allclose(np.linalg.norm(joints - centre, axis=1), want, rtol=1e-9)
        bearing = np.unwrap(np.arctan2(*(joints - centre).T[::-1]))
        assert (np.sign(kappa) * np.diff(bearing) > 0).all()
    assert np.isnan(lay(base, np.ones(4), [0.0], [0.6], [0.0])).all()  # 2 amp > a link


def test_fit_is_exact_on_an_arc_and_goal_arcs_end_at_the_goal():
    for n in (10, 50):
        sc = horn(n)
        psi, amp, kappa = fit(sc, sc.initial)
        laid = lay(sc.base, sc.link_length, [psi], [amp], [kappa])[0]
        np.testing.assert_allclose(np.unwrap(laid), sc.initial, atol=1e-12)
        assert goal_arcs(sc) == [(pytest.approx(math.pi - 0.001), 0.0)]
        past = dataclasses.replace(sc, goal=sc.base + np.array([-(1.0 + 1e-12), 0.0]))  # rounding
        assert goal_arcs(past) == [(pytest.approx(math.pi), 0.0)]
    sc = random_scene(4)
    for psi, kappa in goal_arcs(sc):  # chords of the arc: the tip a little short of the goal
        tip = geometry.chain_joints(
            sc.base, sc.link_length, lay(sc.base, sc.link_length, [psi], [0], [kappa])[0]
        )
        assert np.linalg.norm(tip[-1] - sc.goal) < 0.05 * sc.link_length.sum()


@pytest.mark.parametrize("n", [10, pytest.param(20, marks=pytest.mark.slow)])
def test_horn_reached_by_the_shape_stage_with_no_touch(n):
    """The default method (its shape stage after the fast one): OMPL's horn reached by the
    shape stage, no collision and no self-contact by the verifier, and its whole history clear
    by the NumPy geometry at every state and between states, from the scene's start to a tip
    inside the goal tolerance."""
    sc = horn(n)
    r = solve([sc], "default", keep=True).results[0]
    assert r.reached and r.stage == "shape"
    assert not r.collided and not r.self_collided and r.self_collided_at == -1
    assert r.planned.startswith("squeeze")
    assert len(r.angles) == r.increments + 1
    np.testing.assert_array_equal(r.angles[0], sc.initial)
    tip = geometry.chain_joints(sc.base, sc.link_length, r.angles[-1])[-1]
    assert np.linalg.norm(tip - sc.goal) <= sc.goal_tolerance
    assert np.abs(np.diff(r.angles, axis=0)).max() <= sc.step * (1 + 1e-9)  # the planner's step bound
    assert _numpy_check(sc, r.angles) > 4 * r.increments
    assert 0 < r.min_clearance <= r.clearance.min()  # every state's exact clearance, the start's too
    unkept = solve([sc], "default").results[0]  # the least clearance found without computing each
    assert unkept.angles is None and unkept.min_clearance == r.min_clearance
    plan = plan_shape(sc, sc.initial)  # the run is the plan's path, then the controller's approach
    np.testing.assert_array_equal(r.angles[: len(plan.path)], plan.path)
    assert len(plan.legs) == 4 and list(plan.legs) == sorted(plan.legs)
    assert plan.legs[-1] == len(plan.path) - 1


def _blocked_horn(n: int):
    """The horn with an ellipse across the line from the base to the goal: no arc of the arm
    ends at the goal without touching it."""
    sc = horn(n)
    mid = sc.base + 0.5 * (sc.goal - sc.base)
    return dataclasses.replace(
        sc,
        obstacle_center=np.array([mid]),
        obstacle_radii=np.array([[0.2, 0.2]]),
        obstacle_angle=np.zeros(1),
        name=f"{sc.name}_blocked",
    )


def test_a_scene_the_family_cannot_do_is_given_up_cleanly():
    """No path: None, a reason, every candidate tried; the method keeps the earlier stage's run."""
    sc = _blocked_horn(10)
    plan = plan_shape(sc, sc.initial)
    assert plan.path is None and plan.label == ""
    assert "extend" in plan.reason or "rotate" in plan.reason
    assert plan.tried == 1 + 1 + 2  # open, compress (the first squeeze), both ways round
    looser = plan_shape(sc, sc.initial, ShapeSettings(squeezes=(0.9, 0.999)))
    assert looser.path is None and looser.tried == 4 and "squeeze 0.999" not in looser.reason
    r = solve([sc], method("default", {"stages": ("fast", "shape")})).results[0]
    fast = solve([sc], method("default", {"stages": ("fast",)})).results[0]
    assert r.stage == "shape" and not r.reached  # the last stage that ran ...
    assert (r.status, r.increments, r.tip_error) == (
        fast.status,
        fast.increments,
        fast.tip_error,
    )  # ... on fast's run
    far = dataclasses.replace(sc, goal=sc.base + np.array([1.05, 0.0]))
    assert plan_shape(far, far.initial).reason == "the goal is beyond the arm's reach"


def test_random_fields_give_up_or_reach_clean():
    """On random fields the planner either gives up with a reason or returns a path the NumPy
    geometry finds clear."""
    for seed in range(3):
        sc = random_scene(seed)
        start = default_start(sc, sc.goal - sc.base)
        plan = plan_shape(sc, start)
        if plan.path is None:
            assert plan.reason
        else:
            _numpy_check(sc, plan.path)


def test_shape_cannot_be_the_first_stage():
    with pytest.raises(ValueError, match="cannot be first"):
        method("default", {"stages": ("shape", "fast")})


def test_the_numpy_check_sees_links_crossing():
    """The independent check above fails a motion in which link 2 crosses link 0 (no walls)."""
    sc = dataclasses.replace(horn(10), wall_start=np.zeros((0, 2)), wall_end=np.zeros((0, 2)))
    crossed = np.zeros(10)
    crossed[1], crossed[2] = math.pi - 0.2, -0.3
    path = np.linspace(np.zeros(10), crossed, 50)
    with pytest.raises(AssertionError, match="two links touch"):
        _numpy_check(sc, path)
    _numpy_check(sc, path[:5])  # the first few states are clear
