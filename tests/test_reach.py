"""kernels/reach.py: the reachable sets hold every joint of every collision-free configuration
(soundness), exclude a goal out of reach, and guide manip/plan.py's search to a configuration."""

import numpy as np
from manip.kernels.reach import goal_excluded, reachable_cells

from manip import geometry
from manip.control import default_start
from manip.generate import hairpin, random_scene
from manip.plan import guided
from manip.scene import load_scene, packaged_scene_path


def test_sets_hold_every_joint_of_clear_configurations():
    rng = np.random.default_rng(2)
    for scene, cell, nangle, spread in [
        (random_scene(4), 6.0, 120, 0.3),
        (random_scene(10), 9.0, 90, 0.3),
        (hairpin(50, 25), 3.0, 90, 0.05),
    ]:
        cells = reachable_cells(scene, cell, nangle)
        start = scene.initial if scene.initial is not None else default_start(scene)
        angles = start + rng.normal(0.0, spread, (600, scene.nlink))
        clear = geometry.chains_clear(scene, angles)
        assert clear.sum() > 20
        for a in angles[clear]:
            joints = geometry.chain_joints(scene.base, scene.link_length, a)
            for k, p in enumerate(joints):
                i, j = (np.minimum(p // cell, np.array(cells[k].shape) - 1)).astype(int)
                assert cells[k][i, j], (scene.name, k)


def test_goal_beyond_the_arm_is_excluded_and_a_near_one_is_not():
    scene = load_scene(packaged_scene_path("example2"))
    short = scene.replace(link_length=scene.link_length * 0.3)
    assert goal_excluded(short, reachable_cells(short, 8.0, 90), 8.0)
    assert not goal_excluded(scene, reachable_cells(scene, 8.0, 90), 8.0)


def test_guided_search_finds_an_exactly_clear_goal_configuration():
    scene = load_scene(packaged_scene_path("example2"))
    a, _ = guided(scene, 4.0, 200)
    assert a is not None and not isinstance(a, str)
    assert geometry.chain_collision(scene, a) is None
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance


def test_sets_hold_links_that_graze_obstacles():
    """Every direction pair of a two-link arm on a fine grid of angles (links grazing the
    ellipses among them): the pruning must never drop a clear one."""
    for seed, cell, nangle in [(4, 6.0, 120), (6, 4.0, 200), (10, 9.0, 90)]:
        scene = random_scene(seed)
        scene = scene.replace(link_length=scene.link_length[:2], initial=None)
        cells = reachable_cells(scene, cell, nangle)
        th = np.linspace(-np.pi, np.pi, 700, endpoint=False)
        angles = np.stack(np.meshgrid(th, th, indexing="ij"), axis=-1).reshape(-1, 2)
        clear = geometry.chains_clear(scene, angles)
        assert 0 < clear.mean() < 1
        joints = geometry.chain_joints(scene.base, scene.link_length, angles[clear])
        for k in (1, 2):
            ij = np.minimum(joints[:, k] // cell, np.array(cells[k].shape) - 1).astype(int)
            assert cells[k][ij[:, 0], ij[:, 1]].all(), (seed, k)
