"""The random-field generator's measures against NumPy oracles: the route's breadth-first
search, the free-node mask, the vectorised chain test, and the default start."""

import numpy as np
import pytest
from manip.kernels.control import FOLD_LIMIT
from manip.kernels.grid import grid_distances, grid_steps

from manip.control.controller import default_start
from manip.control.start import ROUTE_ADVANCE, ROUTE_GAPS, free_nodes, route_distances, route_zigzag
from manip.scene import geometry
from manip.scene.generate import grid_route_length, random_scene
from manip.scene.hairpin import hairpin


def _wavefront(free, start, end):
    """Fewest 4-connected steps by a NumPy wavefront (the oracle), None if unreachable."""
    free = free.copy()
    free[start] = free[end] = True
    seen = np.zeros_like(free)
    seen[start] = True
    frontier = seen.copy()
    steps = 0
    while frontier.any():
        if seen[end]:
            return steps
        grow = np.zeros_like(frontier)
        grow[1:] |= frontier[:-1]
        grow[:-1] |= frontier[1:]
        grow[:, 1:] |= frontier[:, :-1]
        grow[:, :-1] |= frontier[:, 1:]
        frontier = grow & free & ~seen
        seen |= frontier
        steps += 1
    return steps if seen[end] else None


def _numpy_free(scene):
    nx, ny = scene.grid_shape
    h = scene.grid_spacing
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    pts = np.stack([ii, jj], axis=-1) * h
    w, hh = scene.envelope_size
    free = (pts[..., 0] > 0) & (pts[..., 0] < w) & (pts[..., 1] > 0) & (pts[..., 1] < hh)
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        free &= ~geometry.point_in_ellipse(pts, c, r, a)
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        free &= geometry.point_segment_distance(pts, a, b) > 0.5 * h
    return free


def test_grid_steps_match_a_wavefront():
    rng = np.random.default_rng(3)
    unreachable = 0
    for trial in range(60):
        nx, ny = rng.integers(3, 40, 2)
        free = rng.random((nx, ny)) < rng.uniform(0.4, 0.9)
        start = (int(rng.integers(nx)), int(rng.integers(ny)))
        end = (int(rng.integers(nx)), int(rng.integers(ny)))
        want = _wavefront(free, start, end)
        unreachable += want is None
        assert grid_steps(free, start, end) == want, trial
    assert 0 < unreachable < 60  # both outcomes exercised


@pytest.mark.parametrize(
    "make",
    [lambda: hairpin(50, 35), lambda: hairpin(40, 10)] + [(lambda s=s: random_scene(s)) for s in range(8)],
)
def test_free_nodes_and_route_match_numpy(make):
    scene = make()
    free = _numpy_free(scene)
    assert (free_nodes(scene) == free).all()
    steps = _wavefront(free, scene.node(scene.base), scene.node(scene.goal))
    assert grid_route_length(scene) == steps * scene.grid_spacing


def test_chains_clear_is_chain_collision_vectorised():
    rng = np.random.default_rng(5)
    walled = hairpin(50, 25)
    for scene in [random_scene(4), random_scene(10), walled]:
        start = default_start(scene) if scene.initial is None else scene.initial
        angles = start + rng.normal(0.0, 0.3, (400, scene.nlink))
        got = geometry.chains_clear(scene, angles)
        want = np.array([geometry.chain_collision(scene, a) is None for a in angles])
        assert (got == want).all()
        assert 0 < got.sum() < len(got)  # both outcomes exercised


def test_default_start_touches_nothing_and_is_the_random_fields_start():
    """Random fields carry the route zigzag (else the "across" fold toward the goal), which
    touches nothing and does not cross itself; the "along" accordion crosses itself; the same
    seed with the "across" start differs from it in the start alone."""
    laid = 0
    for scene in [random_scene(s) for s in range(20)]:
        start = default_start(scene, scene.goal - scene.base, "route")
        assert geometry.chain_collision(scene, start) is None
        assert geometry.chain_self_contact(scene.base, scene.link_length, start) is None
        assert (start == scene.initial).all()  # the generator wrote the same start
        zigzag = route_zigzag(scene)
        laid += zigzag is not None
        fold = default_start(scene, scene.goal - scene.base, "across")
        assert (start == (fold if zigzag is None else zigzag)).all()
        folded = random_scene(int(scene.name[-5:]), start="across")
        assert (folded.initial == fold).all()
        assert folded.text.replace(_initial(folded.text), _initial(scene.text)) == scene.text
        along = default_start(scene, scene.goal - scene.base, "along")
        assert geometry.chain_collision(scene, along) is None
    assert laid >= 15
    assert geometry.chain_collision(hairpin(50, 35), default_start(hairpin(50, 35))) is None
    crossing = default_start(random_scene(0), random_scene(0).goal - random_scene(0).base, "along")
    assert (
        geometry.chain_self_contact(random_scene(0).base, random_scene(0).link_length, crossing) is not None
    )


def _initial(text: str) -> str:
    return next(line for line in text.splitlines() if line.startswith("initial = "))


def test_grid_distances_match_a_wavefront():
    rng = np.random.default_rng(5)
    for trial in range(20):
        free = rng.random((int(rng.integers(2, 30)), int(rng.integers(2, 30)))) < 0.7
        source = tuple(int(rng.integers(0, n)) for n in free.shape)
        got = grid_distances(free, source)
        for end in np.ndindex(free.shape):
            want = _wavefront(free, source, end) if free[end] or end == source else None
            assert got[end] == (-1 if want is None else want), (trial, end)


def test_the_route_zigzag_keeps_its_gap_and_goes_nearer_the_goal_every_link():
    """Every link of the route zigzag is clear of everything by one of its gaps (exactly), its
    non-neighbours farther apart than that gap, its turns clear of folded, and each joint at
    least l sin(10 degrees) nearer the goal along the route than the one before."""
    laid = 0
    for seed in range(12):
        scene = random_scene(seed)
        angles = route_zigzag(scene)
        if angles is None:
            continue
        laid += 1
        gaps = [f * scene.margin[1] for f in ROUTE_GAPS]
        gap = next(g for g in gaps if geometry.chains_clear(scene, angles[None], gap=g)[0])
        nearest, room = geometry.chain_gaps(scene.base, scene.link_length, angles[None])
        assert nearest[0] > gap and room[0] > 2 * FOLD_LIMIT
        dist = route_distances(scene)
        joints = geometry.chain_joints(scene.base, scene.link_length, angles)
        drop = np.diff([dist[scene.node(j)] for j in joints])
        assert np.all(drop[1:] <= -scene.link_length[1:] * np.sin(ROUTE_ADVANCE))
    assert laid >= 10


def test_the_probe_is_what_parsing_its_text_gives():
    """The generator builds its probe Scene (links of 1, no start) without parsing its text;
    on 40 random draws, including no obstacles, it equals the parse, field for field."""
    from manip.scene import generate
    from manip.scene.files import parse_scene

    rng = np.random.default_rng(7)
    for seed in range(40):
        w, h = rng.uniform(400.0, 1000.0, 2)
        k = int(rng.integers(0, 4))
        center = rng.uniform([0, 0], [w, h], (k, 2))
        radii = rng.uniform(0.02, 0.15, (k, 2)) * max(w, h)
        angle = rng.uniform(0, np.pi, k)
        while True:  # base and goal outside every ellipse, as the generator draws them
            base, goal = rng.uniform([1, 1], [w - 1, h - 1], (2, 2))
            if not any(geometry.point_in_ellipse(p, center, radii, angle).any() for p in (base, goal)):
                break
        nlink = int(rng.integers(6, 13))
        text = generate._obstacles_text(center, radii, angle)
        probe = generate._probe_scene(seed, w, h, base, goal, nlink, center, radii, angle, 100, text)
        _assert_same_scene(probe, parse_scene(probe.text, "<probe>"))


def _assert_same_scene(a, b):
    import dataclasses

    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype and x.shape == y.shape, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y and type(x) is type(y), (f.name, x, y)


def test_a_random_scene_is_what_reading_its_text_back_gives():
    """random_scene builds its Scene from the numbers it writes, checked as the loader checks a
    file; on seeds 0-29 it equals parse_scene of its own text, field for field (the same
    comparison holds on seeds 0-2999; too slow for the test suite)."""
    from manip.scene.files import parse_scene

    for seed in range(30):
        scene = random_scene(seed)
        _assert_same_scene(scene, parse_scene(scene.text, f"<random seed={seed}>", "random"))


def test_the_generator_checks_a_start_as_the_loader_does():
    """check_placement, which parse_scene and the generator share, refuses a colliding start
    and a goal inside an obstacle, naming the key."""
    import dataclasses

    from manip.scene.files import SceneError, check_placement

    scene = random_scene(3)
    check_placement(scene)
    with pytest.raises(SceneError, match="arm.initial"):
        check_placement(dataclasses.replace(scene, initial=np.zeros(scene.nlink)))
    inside = scene.obstacle_center[0] if scene.nobstacle else None
    if inside is not None:
        with pytest.raises(SceneError, match="goal.position"):
            check_placement(dataclasses.replace(scene, goal=inside.copy()))


@pytest.mark.parametrize("n", [10, 20, 50])
def test_horn_is_ompls_channel(n):
    """manip.scene.generate.horn(n): OMPL's horn shifted by (1.1, 1.1): two polylines of n - 1
    segments 2e apart at the mouth, headings k pi / n, segment lengths (1 +- pi e) / n; the start
    along the channel touches nothing, and the goal is the tip of the arm laid straight left."""
    import math

    from manip.scene import geometry
    from manip.scene.generate import horn

    scene = horn(n)
    e, w = math.log(n) / n, 1.0 / n
    assert scene.nlink == n and np.allclose(scene.link_length, w) and scene.nwall == 2 * (n - 1)
    outer, inner = scene.wall_start[: n - 1], scene.wall_start[n - 1 :]
    np.testing.assert_allclose(outer[0], [1.1 + w, 1.1 - e])
    np.testing.assert_allclose(inner[0], [1.1 + w, 1.1 + e])
    seg = scene.wall_end - scene.wall_start
    np.testing.assert_allclose(np.linalg.norm(seg[: n - 1], axis=1), w * (1 + math.pi * e))
    np.testing.assert_allclose(np.linalg.norm(seg[n - 1 :], axis=1), w * (1 - math.pi * e))
    heading = np.arctan2(seg[: n - 1, 1], seg[: n - 1, 0])
    np.testing.assert_allclose(np.unwrap(heading), math.pi / n * np.arange(1, n))
    assert geometry.chain_collision(scene, scene.initial) is None
    straight = np.full(n, math.pi - 0.001)
    tip = geometry.chain_joints(scene.base, scene.link_length, straight)[-1]
    np.testing.assert_allclose(tip, scene.goal, atol=1e-12)


def test_random_fields_are_made_with_the_start_asked_for(tmp_path):
    """`RandomFields` (what `manip batch --random` runs, here and on a cluster) makes each seed's
    scene with its start, slices keep it, and `--random-start across` runs the fold's fields."""
    import pickle

    from manip.cli import main
    from manip.scene.generate import RandomFields

    for start in ("route", "across"):
        fields = RandomFields(3, 4, start=start)
        part = pickle.loads(pickle.dumps(fields[1:3]))
        assert [s().initial.tolist() for s in part] == [
            random_scene(s, start=start).initial.tolist() for s in (4, 5)
        ]
    assert random_scene(4).initial.tolist() != random_scene(4, start="across").initial.tolist()
    with pytest.raises(ValueError, match="start must be one of"):
        RandomFields(0, 1, start="accordion")
    out = tmp_path / "r.csv"
    args = ["batch", "--random", "2", "--random-start", "across", "--out", str(out), "--quiet"]
    assert main([*args, "--set", "stages=fast"]) == 0 and len(out.read_text().splitlines()) == 3


def test_random_fields_made_together_are_the_scenes_made_one_at_a_time():
    """`RandomFields.scenes` (one launch a search step for all the seeds still drawing) gives
    each seed's scene exactly: the same file, the same numbers; the changes applied to each."""
    from manip.scene.generate import RandomFields, random_scenes_made

    seeds = [*range(28, 36), 402, 433, 460]  # 31, 402, 433, 460: base and goal drawn again
    together = random_scenes_made(seeds)  # after no route or no fold (460: 15 rounds)
    for seed, scene in zip(seeds, together, strict=True):
        alone = random_scene(seed)
        assert scene.text == alone.text and scene.source == alone.source
        np.testing.assert_array_equal(scene.initial, alone.initial)
        np.testing.assert_array_equal(scene.link_length, alone.link_length)
    fields = RandomFields(7, 5, changes={"grid": 60}, start="across")
    made = fields[1:4].scenes()
    assert [s.text for s in made] == [random_scene(s, start="across").text for s in (8, 9, 10)]
    assert {s.grid for s in made} == {60}
    assert random_scenes_made([]) == []
