"""The hairpin's turn-round bound (tools/hairpin_bound.py) and its zigzag starts
(manip.scene.hairpin.hairpin_zigzag)."""

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from manip.scene import geometry
from manip.scene.hairpin import HAIRPIN_STARTS, hairpin, hairpin_progress, hairpin_zigzag

ROOT = Path(__file__).resolve().parent.parent


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def test_divider_distance_is_the_exact_segment_distance():
    bound = _tool("hairpin_bound")
    rng = np.random.default_rng(0)
    p = rng.uniform([0, 0], [100, 350], (20000, 2))
    q = rng.uniform([0, 0], [100, 350], (20000, 2))
    q[:2000] = p[:2000] + rng.uniform(-3, 3, (2000, 2))  # short links near everything
    q[2000:2100, 0] = p[2000:2100, 0] = 50.0  # on the divider's line
    want = geometry.segment_distance(p, q, np.array([50.0, 0.0]), np.array([50.0, 300.0]))
    np.testing.assert_allclose(bound.divider_distance(p, q, 50.0), want, atol=1e-9)


@pytest.mark.slow
def test_a_link_turns_round_below_the_bound_and_not_above():
    """Width 50, clearance 2.5 (m_max): the claim's sqrt((w - 2c)^2 + (w - c)^2) is 65.4; on a
    grid of 1 unit and 1 degree (a grid step moves a point at most e = 1.2, a pose lies at most
    e' = 1.3 from a grid pose) the claim puts the grid's critical length between f(c + e') = 62.8
    and f(c - e) = 67.9. A link of 61.5 must turn round, and still go round the bend; one of 69
    must not turn round."""
    bound = _tool("hairpin_bound")
    grid = bound.Grid(50.0, 1.0, math.radians(1.0))
    c = 2.5
    e, e_near = grid.steps(65.4)
    assert bound.formula(50.0, c + e_near) > 61.5 and bound.formula(50.0, c - e) < 69.0
    below = bound.turns_round(grid, 61.5, c)
    assert below["turns"] and below["bend"]
    above = bound.turns_round(grid, 69.0, c)
    assert not above["turns"] and above["bend"]  # forward round the bend still, never backward


def test_progress_runs_along_the_route():
    w = 50.0
    route = np.array([[25, 10], [25, 299], [0.1, 300.1], [25, 340], [50, 349], [75, 340], [99, 300.1],
                      [75, 299], [75, 25]])  # fmt: skip
    s = hairpin_progress(w, route)
    assert np.all(np.diff(s) > 0)
    assert hairpin_progress(w, [[50, 350]]) == pytest.approx(6 * w + math.pi * w / 4)


@pytest.mark.parametrize("length", [35.0, 50.0, 60.0])
def test_zigzag_starts_store_length_without_a_backward_link(length):
    w = 50.0
    for start in [s for s in HAIRPIN_STARTS if s.startswith("zigzag")]:
        reach = {"zigzag": "route"}.get(start, start[7:])
        angles = hairpin_zigzag(w, length, reach=reach)
        if start != "zigzag" and length > w:  # the arm does not fit left of the divider or in the bay
            assert angles is None
            with pytest.raises(ValueError, match="no zigzag start"):
                hairpin(w, length, start)
            continue
        scene = hairpin(w, length, start)  # the loader refuses a start that collides or crosses itself
        np.testing.assert_array_equal(scene.initial, angles)
        assert geometry.chain_collision(scene, angles) is None
        assert geometry.chain_self_contact(scene.base, scene.link_length, angles) is None
        joints = geometry.chain_joints(scene.base, scene.link_length, angles)
        assert np.all(np.diff(hairpin_progress(w, joints)) > 0)  # every link forward
        if reach == "left":
            assert joints[:, 0].max() < w
        if reach == "bay":
            assert np.all((joints[:, 0] < w) | (joints[:, 1] > 6 * w))
        if length > w and reach == "route":  # too long to fit before the right corridor
            assert joints[-1, 0] > w and joints[-1, 1] < 6 * w


def test_zigzag_fills_the_corridor_across():
    """Up the left corridor each link crosses it: its joints alternate sides, each within the
    largest gap tried (2 m_max) and a half-degree's turn of its wall."""
    w, length = 50.0, 50.0
    scene = hairpin(w, length, "zigzag-left")
    joints = geometry.chain_joints(scene.base, scene.link_length, scene.initial)
    x = joints[1:][joints[1:, 1] < 6 * w - length][:, 0]
    near = np.minimum(x, w - x)
    assert len(x) >= 10 and np.all(near < 2 * scene.margin[1] + length * math.radians(0.5))
    assert np.all(np.diff(x < w / 2))  # left, right, left, ...


@pytest.mark.slow
def test_default_method_reaches_from_the_left_zigzag():
    """Links of 50 at width 50 (the default start's longest is 45): reached, no collision."""
    import manip

    result = manip.run(hairpin(50.0, 50.0, "zigzag-left"))
    assert result.reached and not result.collided


@pytest.mark.slow
@pytest.mark.parametrize("link_length", [52.5, 65.0])
def test_default_method_turns_backward_links_round_from_a_retracted_start(link_length):
    """Links of 52.5 and 65 at width 50 (above the left zigzag's 50, below the turn-round bound
    67.5): the retracted start keeps out of the right corridor, here with at least 10 units to
    spare (so that no last bit of a long retraction decides the case), and holds backward links,
    which can turn round only about the divider's top; from it the default method reaches the
    goal with no collision and no two links touching, links that pointed backward pointing
    forward."""
    import manip

    scene = hairpin(50.0, link_length, "retracted")
    joints = geometry.chain_joints(scene.base, scene.link_length, scene.initial)
    right = joints[:, 0] >= 50.0
    assert np.all(joints[right, 1] > 300.0 + scene.margin[0] + 10.0)
    backward = np.diff(hairpin_progress(50.0, joints)) < 0
    assert backward.sum() >= 2
    result = manip.run(scene)
    assert result.reached and not result.collided and not result.self_collided
    end = geometry.chain_joints(scene.base, scene.link_length, result.angles[-1])
    turned = backward & (np.diff(hairpin_progress(50.0, end)) > 0)
    assert turned.sum() >= 2
