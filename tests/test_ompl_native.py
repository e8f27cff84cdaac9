"""tools/ompl_native/plan.cpp's checker against manip.scene.geometry, state by state, and its planner's
paths against manip's exact verifier. Skipped where g++ or OMPL (libompl-dev) is missing."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from manip import load_scene
from manip.scene import geometry
from manip.scene.files import parse_scene
from manip.scene.generate import horn_toml, random_scene

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("ompl_native_compare", ROOT / "tools/ompl_native/compare.py")
compare = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare)

if compare.missing():
    pytest.skip(f"native OMPL comparison: {compare.missing()}", allow_module_level=True)

pytestmark = pytest.mark.slow  # a C++ build and a few thousand states a scene


@pytest.fixture(scope="module")
def binary():
    return compare.build()


def _scenes():
    return {
        "example1": load_scene("example1"),  # ellipses
        "random_00003": random_scene(3),  # rotated ellipses
        "hairpin": load_scene("hairpin"),  # a wall, a tall envelope
        "horn_10": parse_scene(horn_toml(10), "<horn 10>"),  # many wall segments
    }


SCENES = _scenes()


def _states(scene, rng, count=2000):
    """Random links crossing each other (uniform angles), smooth arms that mostly keep apart
    (random walks of the heading), the start shaken a little, and a tenth of them with one
    neighbour turned back onto the link before it (folded)."""
    n = scene.nlink
    k = count // 3
    crossing = rng.uniform(-math.pi, math.pi, (k, n))
    smooth = np.cumsum(
        np.concatenate([rng.uniform(-math.pi, math.pi, (k, 1)), rng.uniform(-0.5, 0.5, (k, n - 1))], 1), 1
    )
    start = scene.initial if scene.initial is not None else compare.start_of(scene, None)
    shaken = start + rng.normal(0.0, 0.05, (count - 2 * k, n)) * rng.uniform(0, 1, (count - 2 * k, 1))
    out = np.concatenate([crossing, smooth, shaken])
    rows = rng.choice(len(out), len(out) // 10, replace=False)
    link = rng.integers(0, n - 1, len(rows))
    out[rows, link + 1] = out[rows, link] + np.where(rng.uniform(size=len(rows)) < 0.5, math.pi, -math.pi)
    return out


def _expected(scene, angles, skin):
    """The bits plan.cpp's --check gives, from manip.scene.geometry: 1 envelope, 2 ellipse, 4 wall,
    8 non-neighbour links, 16 folded neighbours."""
    joints = geometry.chain_joints(scene.base, scene.link_length, angles)
    p, q = joints[:, :-1], joints[:, 1:]
    w, h = scene.envelope_size
    x, y = joints[..., 0], joints[..., 1]
    out = np.where(((x > skin) & (x < w - skin) & (y > skin) & (y < h - skin)).all(-1), 0, 1)
    if scene.nobstacle:
        k = 1.0 + skin / scene.obstacle_radii.min(axis=1)
        hit = geometry.segment_hits_ellipse(
            p[..., None, :],
            q[..., None, :],
            scene.obstacle_center,
            scene.obstacle_radii * k[:, None],
            scene.obstacle_angle,
        )
        out |= np.where(hit.any(axis=(-1, -2)), 2, 0)
    wall = np.zeros(len(angles), bool)
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        bad = geometry.segment_hits_segment(p, q, a, b)
        if skin > 0:
            near = np.minimum(
                np.minimum(
                    geometry.point_segment_distance(p, a, b), geometry.point_segment_distance(q, a, b)
                ),
                np.minimum(
                    geometry.point_segment_distance(a, p, q), geometry.point_segment_distance(b, p, q)
                ),
            )
            bad |= ~(near > skin)
        wall |= bad.any(axis=-1)
    out |= np.where(wall, 4, 0)
    n = scene.nlink
    if skin == 0:
        pairs = geometry.self_contact_pairs(scene.base, scene.link_length, angles)
        far = np.triu(np.ones((n, n), bool), 2)
        out |= np.where((pairs & far).any(axis=(-1, -2)), 8, 0)
    else:
        i, j = np.triu_indices(n, 2)
        dist = geometry.segment_distance(p[:, i], q[:, i], p[:, j], q[:, j])
        lim = np.maximum(geometry.SELF_CONTACT_TOL * (scene.link_length[i] + scene.link_length[j]), skin)
        out |= np.where((dist <= lim).any(axis=-1), 8, 0)
    turn = angles[:, 1:] - angles[:, :-1]
    out |= np.where(geometry.turn_folds(turn, turn).any(axis=-1), 16, 0)
    return out


@pytest.mark.parametrize("name", list(SCENES))
def test_check_agrees_with_manip_geometry(binary, name):
    scene = SCENES[name]
    rng = np.random.default_rng(7)
    angles = _states(scene, rng)
    got = compare.check_states(binary, scene, angles)
    want = _expected(scene, angles, 0.0)
    assert np.array_equal(got, want), (
        f"{np.count_nonzero(got != want)} states differ, first {np.flatnonzero(got != want)[:5]}"
    )
    # the exact rules: no bit exactly where manip's own tests find nothing
    clear = geometry.chains_clear(scene, angles)
    apart = ~geometry.self_contact_pairs(scene.base, scene.link_length, angles).any(axis=(-1, -2))
    assert np.array_equal(got == 0, clear & apart)
    assert np.array_equal(compare.check_states(binary, scene, angles, self_contact=False) == 0, clear)
    # every kind of state is there: clear ones, and each contact the scene can have
    assert (got == 0).sum() > 50
    reach_edge = scene.link_length.sum() > min(*scene.base, *(scene.envelope_size - scene.base))
    kinds = (
        8
        | 16
        | (1 if reach_edge else 0)
        | (2 if scene.nobstacle else 0)
        | (4 if len(scene.wall_start) else 0)
    )
    assert all((got & bit).any() for bit in (1, 2, 4, 8, 16) if kinds & bit), np.bincount(got)
    skin = 0.5 * compare.spacing(scene)
    got = compare.check_states(binary, scene, angles, skin)
    assert np.array_equal(got, _expected(scene, angles, skin))
    assert ((got == 0) <= (clear & apart)).all()  # the skin only takes states away


@pytest.mark.parametrize("name,planner", [("horn_10", "RRTConnect"), ("example1", "KPIECE1")])
def test_planned_paths_pass_the_exact_verifier(binary, name, planner):
    scene = SCENES[name]
    start = compare.start_of(scene, None)
    q = compare._query(binary, compare.scene_text(scene, start), planner, 0, 5.0, True)
    assert q["solved"], q
    path = np.asarray(q["path"])
    assert np.allclose(path[0], start, atol=1e-12, rtol=0)
    tip = geometry.chain_joints(scene.base, scene.link_length, path[-1])[-1]
    assert np.hypot(*(tip - scene.goal)) <= scene.goal_tolerance
    assert compare.recheck(scene, path, q["spacing"]) == (True, "")
    assert q["cpu_s"] <= 5.0 + 0.5
