"""The start kernels (kernels/start.py) against their NumPy references in manip/control/start.py."""

import math

import numpy as np
import pytest
from manip.kernels.grid import grid_distances

from manip.control.start import (
    FOLDS,
    default_start,
    fold_candidates,
    fold_search,
    free_nodes,
    lay_zigzag,
    route_along,
    route_zigzag,
)
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import _route_from, grid_route_length, mirror, random_scene
from manip.scene.hairpin import hairpin


def _scenes():
    """Random fields from both starts, the examples (walls, no walls) and their mirrors, a
    hairpin (walls)."""
    out = [random_scene(s, start="across") for s in range(0, 120, 3)]
    out += [load_scene(packaged_scene_path(f"example{k}")) for k in (1, 2, 3)]
    out += [mirror(s) for s in out[-3:]]
    out.append(hairpin(50, 35))
    return out


def test_the_route_zigzag_kernel_lays_the_numpy_angles_bit_for_bit():
    laid = 0
    for scene in _scenes():
        got = route_zigzag(scene)
        want = lay_zigzag(scene, route_along(scene))
        assert (got is None) == (want is None), scene.name
        if want is not None:
            laid += 1
            assert np.array_equal(got, want), scene.name
    assert laid >= 40  # the comparison saw real zigzags


@pytest.mark.slow
def test_the_fold_kernel_picks_the_numpy_fold_for_every_shape_and_direction():
    rng = np.random.default_rng(3)
    fallbacks = 0
    for scene in _scenes():
        for shape in FOLDS:
            descent = rng.normal(size=2)
            want = fold_search(scene, descent, shape)
            if want is None:
                with pytest.raises(ValueError, match="no collision-free default start"):
                    default_start(scene, descent, shape)
                continue
            assert np.array_equal(default_start(scene, descent, shape), want), (scene.name, shape)
            angles, _ = fold_candidates(scene, descent, shape)
            fallbacks += not np.array_equal(want, angles[0])
    assert fallbacks > 10  # many scenes' first candidate was refused: the order was tested


def test_fold_candidates_are_the_folds_one_by_one():
    from manip.control.start import _fold

    scene = random_scene(5)
    angles, apart = fold_candidates(scene, np.array([1.0, 2.0]), "across")
    psi0 = math.atan2(2.0, 1.0)
    k = 0
    for fold in ("across", "sawtooth"):
        for turn in range(13):
            for sign in (1, -1) if 0 < turn < 12 else (1,):
                for opening in FOLDS[fold]:
                    psi = psi0 + sign * turn * math.pi / 12
                    one = _fold(scene.nlink, psi, fold, opening, scene.link_length)
                    assert np.array_equal(angles[k], one)
                    assert apart[k]
                    k += 1
    assert k == len(angles)


def test_one_search_from_the_goal_gives_the_route_length():
    """`_route_from` (the steps of one search from the goal) against a search from the node,
    from free nodes and from nodes inside an obstacle, at its centre and just inside its rim
    (the search from the node counts the node free, so a rim node steps out to a neighbour)."""
    rim = 0
    for seed in range(0, 60, 7):
        scene = random_scene(seed)
        free = free_nodes(scene)
        steps = grid_distances(free, scene.node(scene.goal))
        inside = []
        for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
            inside += [scene.node(c), scene.node(c + 0.99 * r[0] * np.array([np.cos(a), np.sin(a)]))]
        for node in (scene.node(scene.base), (1, 1), (3, 5), *inside):
            far = scene.replace(base=np.array(node, float) * scene.grid_spacing)
            got = _route_from(steps, node, scene.grid_spacing)
            assert got == grid_route_length(far, free), (seed, node)
            rim += not free[node] and got is not None
    assert rim >= 3  # nodes that are not free, with a route out of them
