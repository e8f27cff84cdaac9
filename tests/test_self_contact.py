"""Self-contact: two links of one arm touching (kernels/verify.py, manip/scene/geometry.py).

- Hand-built chains in a case table (crossing, touching at a joint, collinear overlap, neighbours
  folded onto each other, near misses, the default start) against the verifier's kernel and the
  NumPy reference.
- Segment distance, kernel and NumPy, against a brute-force sampler of points along both
  segments.
- The verifier's kernel on random moving chunks against NumPy at the same states, and on
  turns that pass a fold between states.
- A run's self_collided_at against a NumPy re-check of its kept history at the verifier's
  states; every obstacle verdict the same with the test as without it.
"""

import dataclasses
import math

import numpy as np
import pytest
import warp as wp
from manip.kernels import check as ck
from manip.kernels import segments
from manip.kernels import verify as vk

from manip.control.controller import ControlSettings, default_start
from manip.method.methods import preset_control, solve
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import load_scene, packaged_scene_path, parse_scene
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin

DIST_TOL = 1e-12  # absolute, kernel against NumPy (the same formulas; only rounding differs)


def _open_scene(links):
    """An empty 100 x 100 envelope, base (50, 50), the given links, no start."""
    text = (
        f'name = "chain"\n[envelope]\nsize = [100.0, 100.0]\n[arm]\nbase = [50.0, 50.0]\n'
        f"links = [{', '.join(repr(float(x)) for x in links)}]\n[goal]\nposition = [90.0, 90.0]\n"
    )
    return parse_scene(text, "<chain>")


def _kernel_start(scenes, angles) -> np.ndarray:
    """kernels/verify.py check_start on each scene's state: its self_collided_at (0 or -1)."""
    batch = SceneBatch(scenes)
    a = np.zeros((batch.nscene, batch.nlink_max))
    for sceneid, x in enumerate(angles):
        a[sceneid, : len(x)] = x
    chk = ck.check_state(batch, 1)
    vk.check_start(chk, wp.array(a, dtype=wp.float64))
    return chk.self_collided_at.numpy().copy()


def _kernel_chunk(scenes, path, nsub, turn_unit=None):
    """kernels/verify.py verify() on one chunk, path (nstep + 1, nscene, nlink_max), the state
    before it first: (collided_at, self_collided_at), each 1-based, -1 where none."""
    batch = SceneBatch(scenes)
    ns = batch.nscene
    chk = ck.check_state(batch, nsub, turn_unit=turn_unit)
    collided = wp.full(ns, -1, dtype=wp.int32)
    vk.verify(
        chk,
        wp.array(path[0], dtype=wp.float64),
        wp.array(np.ascontiguousarray(np.swapaxes(path[1:], 0, 1)), dtype=wp.float64),
        wp.full(ns, len(path) - 1, dtype=wp.int32),
        wp.zeros(ns, dtype=wp.int32),
        collided,
        0,
        ns,
    )
    return collided.numpy().copy(), chk.self_collided_at.numpy().copy()


H = math.pi / 2
CHAINS = [
    # name, link lengths, absolute angles, the touching pairs (i, j)
    ("straight", [10, 10, 10, 10], [0.3] * 4, set()),
    ("open zigzag", [10, 10, 10, 10, 10], [0.5, -0.5, 0.5, -0.5, 0.5], set()),
    ("spiral in, no touch", [10, 8, 6, 4, 2], [0.0, H, math.pi, -H, 0.0], set()),
    ("crossing", [10, 4, 10, 8], [0.0, H, math.pi, -H + 0.3], {(0, 3)}),
    ("crossing further down the arm", [5, 10, 4, 8, 8], [-H, 0.0, H, math.pi, -H + 0.3], {(1, 4)}),
    ("a joint on a link's middle", [10, 5, 5, 5], [0.0, H, math.pi, -H], {(0, 3)}),
    ("a triangle closing on the base", [10, 10, 10], [0.0, 2 * math.pi / 3, 4 * math.pi / 3], {(0, 2)}),
    ("a joint on a link, the next link on", [10, 5, 5, 5, 5], [0.0, H, math.pi, -H, -H], {(0, 3), (0, 4)}),
    ("two joints meeting", [10, 5, 10, 5, 5], [0.0, H, math.pi, -H, math.pi], {(0, 3), (0, 4)}),
    ("collinear overlap", [10, 2, 5, 2, 10], [0.0, H, math.pi, -H, math.pi], {(0, 3), (0, 4)}),
    ("neighbours folded", [5, 10, 5], [0.0, math.pi, H], {(0, 1)}),
    ("neighbours folded, the next link on the first", [10, 5, 5], [0.0, math.pi, H], {(0, 1), (0, 2)}),
    ("neighbours folded, turn of -pi", [5, 10, 5], [1.0, 1.0 - math.pi, 2.0], {(0, 1)}),
    ("neighbours folded, turn of 3 pi", [5, 10, 5], [0.2, 0.2 + 3 * math.pi, 1.0], {(0, 1)}),
    ("near fold (1e-6 rad)", [10, 5, 5], [0.0, math.pi - 1e-6, H], set()),
    ("near miss at a link's middle (1e-5)", [10, 5, 5, 5 - 1e-5], [0.0, H, math.pi, -H], set()),
    ("near miss of two joints (1e-5)", [10, 10, 10 - 1e-5], [0.0, 2 * math.pi / 3, 4 * math.pi / 3], set()),
    ("near miss, parallel (1e-5 apart)", [10, 2, 5, 2 - 1e-5, 10], [0.0, H, math.pi, -H, math.pi], set()),
]


@pytest.mark.parametrize("links, angles, pairs", [c[1:] for c in CHAINS], ids=[c[0] for c in CHAINS])
def test_hand_built_chains(links, angles, pairs):
    """The NumPy reference names exactly the touching pairs; the verifier's start test and its
    chunk test (a still motion: the state itself is tested) say touching exactly where some pair
    does, and the chunk's obstacle verdict is untouched (nothing else is in the envelope);
    manip.scene.geometry.chain_gaps finds no gap exactly where some pair touches."""
    sc = _open_scene(links)
    angles = np.array(angles, float)
    got = geometry.self_contact_pairs(sc.base, sc.link_length, angles)
    assert {(int(i), int(j)) for i, j in np.argwhere(got)} == pairs
    first = geometry.chain_self_contact(sc.base, sc.link_length, angles)
    assert first == (min(pairs) if pairs else None)
    assert _kernel_start([sc], [angles])[0] == (0 if pairs else -1)
    path = np.stack([angles, angles])[:, None, :]
    collided, self_at = _kernel_chunk([sc], path, 4)
    assert collided[0] == -1 and self_at[0] == (1 if pairs else -1)
    # chain_gaps (the default start's test): no gap where non-neighbours touch, no room where
    # neighbours fold
    gap, room = geometry.chain_gaps(sc.base, sc.link_length, angles)
    far = any(j >= i + 2 for i, j in pairs)
    assert (gap <= geometry.SELF_CONTACT_TOL * 2 * max(links)) == far
    assert (room <= geometry.SELF_CONTACT_TOL) == any(j == i + 1 for i, j in pairs)


def test_the_default_start_crosses_itself():
    """The controller's default start (the accordion) crosses itself on Example 2 and the
    hairpin: the start test says so, the NumPy reference too."""
    for sc in [load_scene(packaged_scene_path("example2")), hairpin(50, 35)]:
        run = solve([sc], dataclasses.replace(preset_control("slide-fast"), budget=1))
        r = run.results[0]
        assert geometry.chain_self_contact(sc.base, sc.link_length, r.initial) is not None
        assert r.self_collided and r.self_collided_at == 0
        assert _kernel_start([sc], [r.initial])[0] == 0


def test_fold_shape_names_each_fold_and_nothing_else():
    from manip.control.start import FOLDS, _fold, fold_shape, start_shape

    lengths = np.full(9, 10.0)
    for shape, openings in FOLDS.items():
        for opening in openings[:3]:
            assert fold_shape(_fold(9, 0.7, shape, opening, lengths)) == shape
    assert fold_shape(np.linspace(0.0, 1.0, 9)) == "other"
    assert fold_shape(np.zeros(2)) == "other"
    # the random fields carry their start: every one is the route zigzag or a fold
    assert {start_shape(random_scene(s)) for s in range(40)} <= {"route", "across", "sawtooth"}
    assert {start_shape(random_scene(s, start="across")) for s in range(40)} <= {"across", "sawtooth"}


@wp.kernel
def _distance_kernel(
    p: wp.array(dtype=wp.vec2d),
    q: wp.array(dtype=wp.vec2d),
    a: wp.array(dtype=wp.vec2d),
    b: wp.array(dtype=wp.vec2d),
    out: wp.array(dtype=wp.float64),
):
    i = wp.tid()
    out[i] = segments.segment_distance(p[i], q[i], a[i], b[i])


def _segment_pairs(rng, n):
    """n random segment pairs in [0, 10]^2: general, crossing, parallel, collinear, sharing an
    end, and degenerate (a point)."""
    p, q, a, b = (rng.uniform(0, 10, (n, 2)) for _ in range(4))
    kind = np.arange(n) % 6
    d = q - p
    # parallel: ab = pq shifted sideways; collinear: shifted along the line
    side = np.stack([-d[:, 1], d[:, 0]], axis=1) * rng.uniform(-0.3, 0.3, (n, 1))
    a[kind == 1], b[kind == 1] = (p + side)[kind == 1], (q + side)[kind == 1]
    along = d * rng.uniform(-1.5, 1.5, (n, 1))
    a[kind == 2], b[kind == 2] = (p + along)[kind == 2], (q + along)[kind == 2]
    a[kind == 3] = q[kind == 3]  # sharing an end
    b[kind == 4] = a[kind == 4]  # a point
    return p, q, a, b


def _sampled_distance(p, q, a, b, nsample):
    s = np.linspace(0.0, 1.0, nsample)[:, None]
    x = p + s * (q - p)
    y = a + s * (b - a)
    return np.sqrt(((x[:, None, :] - y[None, :, :]) ** 2).sum(-1)).min()


@pytest.mark.slow
def test_segment_distance_against_a_brute_force_sampler():
    """Exact segment distance (NumPy and kernel) against points sampled along both segments: the
    sampled minimum is never below it and at most half a sample spacing of each segment above."""
    rng = np.random.default_rng(21)
    n, nsample = 240, 401
    p, q, a, b = _segment_pairs(rng, n)
    exact = geometry.segment_distance(p, q, a, b)
    out = wp.zeros(n, dtype=wp.float64)
    v = [wp.array(x, dtype=wp.vec2d) for x in (p, q, a, b)]
    wp.launch(_distance_kernel, n, inputs=v, outputs=[out])
    np.testing.assert_allclose(out.numpy(), exact, rtol=0, atol=DIST_TOL)
    touching = 0
    for i in range(n):
        sampled = _sampled_distance(p[i], q[i], a[i], b[i], nsample)
        bound = 0.5 * (np.linalg.norm(q[i] - p[i]) + np.linalg.norm(b[i] - a[i])) / (nsample - 1)
        assert exact[i] <= sampled + 1e-12, i
        assert sampled <= exact[i] + bound + 1e-12, i
        touching += exact[i] == 0.0
    assert 20 < touching < n - 20  # both outcomes exercised


def _numpy_self_contact_at(scene, path, nsub, unit=0.0):
    """First increment (1-based) of a path (nstep + 1, nlink) whose motion has two links
    touching, at the verifier's states (nsub an increment, nsub per `unit` of the largest turn
    where unit > 0), neighbours also folding between them; -1 if none."""
    for t in range(1, len(path)):
        a0, a1 = path[t - 1], path[t]
        nstate = nsub
        if unit > 0:
            units = min(math.ceil(np.abs(a1 - a0).max() / unit), 1024)
            if units > 1:
                nstate = nsub * units
        if geometry.turn_folds(np.diff(a0), np.diff(a1)).any():
            return t
        f = np.arange(1, nstate + 1)[:, None] / nstate
        states = a0 + f * (a1 - a0)
        pairs = geometry.self_contact_pairs(scene.base, scene.link_length, states)
        if pairs.any():
            return t
    return -1


@pytest.mark.slow
def test_verifier_matches_numpy_on_moving_chunks():
    """Random chains in Example 2, hairpins (15 and 60 links: the broad phase's blocks of 8) and
    random fields, 3 increments of random turns a chunk: the kernel names the same first
    self-touching increment as NumPy at the same states, or none where NumPy finds none."""
    rng = np.random.default_rng(22)
    scenes = [load_scene(packaged_scene_path("example2")), hairpin(50, 50), hairpin(50, 12.5)]
    scenes += [random_scene(seed) for seed in (3, 4, 6)]
    batch = SceneBatch(scenes)
    nl, ns, nsub, nstep = batch.nlink_max, len(scenes), 4, 3
    seen = {-1: 0, 1: 0, 2: 0, 3: 0}
    for trial in range(120):
        path = np.zeros((nstep + 1, ns, nl))
        for sceneid, sc in enumerate(scenes):
            a = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0.0, 1.2, sc.nlink))
            path[0, sceneid, : sc.nlink] = a
            for t in range(nstep):
                a = a + rng.uniform(-0.3, 0.3, sc.nlink) * (rng.random(sc.nlink) < 0.5)
                path[t + 1, sceneid, : sc.nlink] = a
        _, got = _kernel_chunk(scenes, path, nsub)
        for sceneid, sc in enumerate(scenes):
            want = _numpy_self_contact_at(sc, path[:, sceneid, : sc.nlink], nsub)
            assert got[sceneid] == want, (trial, sceneid)
            seen[want] += 1
    assert min(seen.values()) > 5, seen  # clear chunks and each increment named


def test_a_fold_between_states_is_seen():
    """Link 1 swings through link 0 (turn pi - 0.25 -> pi + 0.15): no state at 4 an increment is
    folded, the links never touch at them, yet the motion passes a fold: the verifier names it;
    the same swing the other way round (turn -(pi - 0.15) -> pi - 0.25, through 0) is clear."""
    sc = _open_scene([10, 5])
    through = np.array([[0.0, math.pi - 0.25], [0.0, math.pi + 0.15]])
    around = np.array([[0.0, -(math.pi - 0.15)], [0.0, math.pi - 0.25]])
    for states in (through, around):
        f = np.arange(1, 5)[:, None] / 4
        mid = states[0] + f * (states[1] - states[0])
        assert not geometry.self_contact_pairs(sc.base, sc.link_length, mid).any()
    assert _kernel_chunk([sc], through[:, None, :], 4)[1][0] == 1
    assert _kernel_chunk([sc], around[:, None, :], 4)[1][0] == -1
    assert _numpy_self_contact_at(sc, through, 4) == 1 and _numpy_self_contact_at(sc, around, 4) == -1


def _clear_start(ctl, watch):
    """solve's on_start hook: forget each start's verdict, so self_collided_at names the first
    increment whose motion touches (0 otherwise where the start crosses itself)."""
    ctl.check.self_collided_at.fill_(-1)


@pytest.mark.parametrize(
    "mode",
    [
        "slide-fast",
        pytest.param("paper", marks=pytest.mark.slow),
        pytest.param("settle", marks=pytest.mark.slow),
    ],
)
def test_a_runs_self_contact_matches_numpy_on_its_history(mode):
    """Runs of random fields from the "across" start (most clear of themselves at the start; some
    runs touch later) and Example 1, 2 and the hairpin from the default start (which crosses
    itself), in chunks of 16 increments (the check runs inside the increment's launch; a chunk's
    end must not be missed): each run's self_collided_at is the first increment NumPy finds
    touching on the kept history at the verifier's states (0: the start). With the start's
    verdict forgotten, the first touching increment in motion, again as NumPy finds it. The runs,
    obstacle verdicts included, are the same either way."""
    control = dataclasses.replace(preset_control(mode), chunk=16, budget=500)
    scenes = []
    for seed in range(30):
        sc = random_scene(seed)
        scenes.append(dataclasses.replace(sc, initial=default_start(sc, sc.goal - sc.base, "across")))
    scenes += [load_scene(packaged_scene_path(n)) for n in ("example1", "example2")] + [hairpin(50, 35)]
    plain = solve(scenes, control, keep=True).results
    cleared = solve(scenes, control, keep=True, on_start=_clear_start).results
    unit = 0.0
    at = {"start": 0, "first increment": 0, "later": 0, "never": 0}
    for a, b in zip(plain, cleared, strict=True):
        sc = a.scene
        np.testing.assert_array_equal(a.angles, b.angles)
        assert (a.collided_at, a.status, a.increments) == (b.collided_at, b.status, b.increments)
        if control.stride > 1.0:
            unit = sc.step * max(1.0, control.cap)
        start = geometry.chain_self_contact(sc.base, sc.link_length, a.angles[0]) is not None
        moving = _numpy_self_contact_at(sc, b.angles, control.substeps, unit)
        assert a.self_collided == (start or moving > 0), sc.name
        assert a.self_collided_at == (0 if start else moving), (sc.name, a.self_collided_at, moving)
        assert b.self_collided_at == moving, (sc.name, b.self_collided_at, moving)
        when = "first increment" if moving == 1 else "later" if moving > 1 else "never"
        at["start" if start else when] += 1
    assert at["start"] > 2 and at["later"] > 0 and at["never"] > 2, at


def _pair_floor_margin(sc, angles, nsub=8):
    """Over states and nsub - 1 straight-line states between each two: the smallest distance
    between non-neighbouring links, and the largest turn between neighbours from straight."""
    t = np.linspace(0.0, 1.0, nsub + 1)[:-1]
    path = angles[:-1, None, :] + t[None, :, None] * np.diff(angles, axis=0)[:, None, :]
    path = np.concatenate([path.reshape(-1, angles.shape[1]), angles[-1:]])
    gap, room = geometry.chain_gaps(sc.base, sc.link_length, path)
    return gap.min(), np.pi - room.min()


@pytest.mark.parametrize("stage", ["fast", pytest.param("persist", marks=pytest.mark.slow)])
def test_self_collision_keeps_links_apart_all_along_the_motion(stage):
    """The default method's controllers (self_collision on) from starts clear of themselves:
    random fields from their own start, Examples 1 and 2 (and, slow, the hairpin) from the
    "across" fold. No state, nor any of 3 (slow: 7) between each two, brings two
    non-neighbouring links nearer than the net's floor, nor two neighbours nearer than
    FOLD_LIMIT to folded; the verifier finds no self-contact. The same scenes without it touch
    themselves."""
    from manip.kernels import control as ck

    from manip.method.methods import FAST, PERSIST

    scenes = [random_scene(s) for s in range(12)]
    scenes += [load_scene(packaged_scene_path(n)) for n in ("example1", "example2")]
    if stage == "persist":
        scenes.append(hairpin(50, 35))  # 22 links: the longest check
    control = FAST if stage == "fast" else dataclasses.replace(PERSIST, budget=3000)
    results = solve(scenes, control, keep=True).results
    for r in results:
        sc = r.scene
        assert not r.self_collided and not r.collided, sc.name
        dist, turn = _pair_floor_margin(sc, r.angles, 8 if stage == "persist" else 4)
        floor = 0.5 * sc.margin[0] if control.floor == "margin" else 0.0
        assert dist >= floor * (1 - 1e-9) and dist > 0, (sc.name, dist)
        assert turn <= np.pi - ck.FOLD_LIMIT + 1e-9, (sc.name, turn)
    assert sum(r.reached for r in results) >= len(scenes) - 4
    off = solve(scenes, dataclasses.replace(control, self_collision=False)).results
    assert sum(r.self_collided for r in off) > 0


def test_self_collision_needs_the_slide_controller_and_its_net():
    for bad in (
        dict(mode="paper"),
        dict(mode="slide", net=False),
    ):
        with pytest.raises(ValueError, match="self_collision needs mode 'slide' with the net"):
            ControlSettings(self_collision=True, **bad)
    with pytest.raises(ValueError, match="self_collision must be true or false"):
        ControlSettings(mode="slide", self_collision=1)
