"""kernels/reach.py: the reachable sets hold every joint of every collision-free configuration
(soundness), exclude a goal out of reach, and guide manip/planners/plan.py's search to a configuration."""

import numpy as np
import pytest
from manip.kernels.reach import goal_excluded, goal_gap, reachable_cells

from manip.control.controller import default_start
from manip.planners.plan import guided
from manip.scene import geometry
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin


@pytest.mark.slow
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
    short_sets, sets = reachable_cells(short, 8.0, 90), reachable_cells(scene, 8.0, 90)
    assert goal_excluded(short, short_sets, 8.0)
    # the sets over-approximate, so their gap is positive and at most the straight-line one
    straight = np.linalg.norm(short.goal - short.base) - short.link_length.sum() - short.goal_tolerance
    assert 0 < goal_gap(short, short_sets, 8.0) <= straight
    assert not goal_excluded(scene, sets, 8.0) and goal_gap(scene, sets, 8.0) <= 0


@pytest.mark.slow
def test_guided_search_finds_an_exactly_clear_goal_configuration():
    scene = load_scene(packaged_scene_path("example2"))
    a, _ = guided(scene, 4.0, 200)
    assert a is not None and not isinstance(a, str)
    assert geometry.chain_collision(scene, a) is None
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    assert np.linalg.norm(tip - scene.goal) <= scene.goal_tolerance


@pytest.mark.slow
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


WALLED = """name = "walled"
[envelope]
size = [200.0, 200.0]
[arm]
base = [70.0, 60.0]
links = [40.0, 45.0]
[goal]
position = [150.0, 40.0]
[[wall]]
points = [[100.0, 0.0], [100.0, 120.0]]
[[wall]]
points = [[20.0, 150.0], [90.0, 185.0], [60.0, 110.0]]
"""


def test_walls_prune_only_links_that_must_cross_them():
    """A two-link arm beside a divider and a bent wall, every direction pair on a fine grid
    (links grazing the walls' ends among them): no clear configuration's joint is pruned,
    and a link from the base cannot reach across the divider."""
    from manip.scene.files import parse_scene

    scene = parse_scene(WALLED, "<walled>", "walled")
    th = np.linspace(-np.pi, np.pi, 900, endpoint=False)
    angles = np.stack(np.meshgrid(th, th, indexing="ij"), axis=-1).reshape(-1, 2)
    clear = geometry.chains_clear(scene, angles)
    assert 0.2 < clear.mean() < 0.95
    joints = geometry.chain_joints(scene.base, scene.link_length, angles[clear])
    for cell, nangle in [(2.0, 400), (5.0, 90), (9.0, 60)]:
        cells = reachable_cells(scene, cell, nangle)
        for k in (1, 2):
            ij = np.minimum(joints[:, k] // cell, np.array(cells[k].shape) - 1).astype(int)
            assert cells[k][ij[:, 0], ij[:, 1]].all(), (cell, k)
        # Joint 1 lies 40 from the base (70, 60); across the divider only above its top end.
        nx, ny = cells[1].shape
        x = (np.arange(nx) + 0.5) * cell
        y = (np.arange(ny) + 0.5) * cell
        across = (x[:, None] > 100 + 2 * cell) & (y[None, :] < 60)
        assert not (cells[1] & across).any(), cell


def test_robust_wall_crossing_holds_for_every_nearby_link():
    """kernels/reach.py `_crosses_robustly`: where it says the model pq crosses wall ab,
    every P'Q' with P' within r of p and Q' within delta of q crosses it (sampled on the
    discs' rims and inside), and it says so often enough to prune."""
    import warp as wp
    from manip.kernels import reach

    @wp.kernel
    def predicate(
        p: wp.array(dtype=wp.vec2d),
        q: wp.array(dtype=wp.vec2d),
        r: wp.array(dtype=wp.float64),
        delta: wp.array(dtype=wp.float64),
        a: wp.array(dtype=wp.vec2d),
        b: wp.array(dtype=wp.vec2d),
        out: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        out[i] = wp.where(reach._crosses_robustly(p[i], q[i], r[i], delta[i], a[i], b[i]), 1, 0)

    rng = np.random.default_rng(7)
    n = 20000
    p = rng.uniform(0, 100, (n, 2))
    q = p + rng.uniform(5, 60, (n, 1)) * np.stack([np.cos(t := rng.uniform(0, 2 * np.pi, n)), np.sin(t)], 1)
    r = rng.uniform(0, 4, n) * (rng.random(n) > 0.2)
    delta = r + rng.uniform(0, 4, n)
    mid = 0.5 * (p + q) + rng.normal(0, 15, (n, 2))
    half = rng.uniform(2, 60, (n, 1)) * np.stack([np.cos(s := rng.uniform(0, 2 * np.pi, n)), np.sin(s)], 1)
    a, b = mid - half * rng.uniform(0, 1, (n, 1)), mid + half * rng.uniform(0, 1, (n, 1))
    arrays = [wp.array(x, dtype=wp.vec2d if x.ndim == 2 else wp.float64) for x in (p, q, r, delta, a, b)]
    out = wp.zeros(n, dtype=wp.int32)
    wp.launch(predicate, dim=n, inputs=arrays, outputs=[out])
    says = out.numpy().astype(bool)
    assert 0.1 < says.mean() < 0.9
    m = 64
    phi = rng.uniform(0, 2 * np.pi, (says.sum(), m, 2))
    rim = rng.random((says.sum(), m, 2)) < 0.7  # mostly on the rims, where it is tightest
    rad = np.where(rim, 1.0, np.sqrt(rng.random((says.sum(), m, 2))))
    idx = np.flatnonzero(says)
    pp = p[idx, None] + (r[idx, None] * rad[..., 0])[..., None] * np.stack(
        [np.cos(phi[..., 0]), np.sin(phi[..., 0])], -1
    )
    qq = q[idx, None] + (delta[idx, None] * rad[..., 1])[..., None] * np.stack(
        [np.cos(phi[..., 1]), np.sin(phi[..., 1])], -1
    )
    hit = geometry.segment_hits_segment(pp, qq, a[idx, None], b[idx, None])
    assert hit.all(), int((~hit).sum())
