"""The controller (kernels/control.py, kernels/verify.py, manip/control/controller.py) against oracles.

- Exact clearances (segment to ellipse, segment to segment) against a dense NumPy sampling.
- ELLIPSE's direction rule and detection in a case table: hit, miss, tangent, vertical,
  horizontal, rotated, and a segment that misses although its line cuts the ellipse.
- The Warp verifier against manip.scene.geometry on random motions.
- Properties: no increment of any example touches a true obstacle, re-checked here in NumPy
  at 8 sub-steps between increments; BACK keeps the tip near where settling put it; scenes in
  one batch equal each run alone; the thread count does not change a bit.
"""

import dataclasses
import math

import numpy as np
import pytest
import warp as wp
from manip.kernels import check as ck
from manip.kernels import contact as contact_kernels
from manip.kernels import geometry as geometry_kernels
from manip.kernels import verify as vk
from manip.kernels.claim import take
from manip.kernels.types import DisableBit

from manip.control.controller import Controller, ControlSettings, default_start
from manip.field.potential import FieldSettings, solve_field
from manip.method.methods import preset_control, solve
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import Scene, load_scene, packaged_scene_path, parse_scene
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin

EXAMPLES = ["example1", "example2", "example3"]
CLEARANCE_TOL = 1e-6  # relative, against a 400,000-point sampling of the ellipse


@wp.kernel
def _clearance_kernel(
    p: wp.array(dtype=wp.vec2d),
    q: wp.array(dtype=wp.vec2d),
    center: wp.array(dtype=wp.vec2d),
    radii: wp.array(dtype=wp.vec2d),
    angle: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.vec4d),
):
    i = wp.tid()
    out[i] = geometry_kernels.segment_ellipse_clearance(p[i], q[i], center[i], radii[i], angle[i])


@wp.kernel
def _wall_kernel(
    p: wp.array(dtype=wp.vec2d),
    q: wp.array(dtype=wp.vec2d),
    a: wp.array(dtype=wp.vec2d),
    b: wp.array(dtype=wp.vec2d),
    out: wp.array(dtype=wp.vec4d),
):
    i = wp.tid()
    out[i] = geometry_kernels.segment_segment_clearance(p[i], q[i], a[i], b[i])


@wp.kernel
def _side_kernel(
    p: wp.array(dtype=wp.vec2d),
    q: wp.array(dtype=wp.vec2d),
    center: wp.array(dtype=wp.vec2d),
    radii: wp.array(dtype=wp.vec2d),
    angle: wp.array(dtype=wp.float64),
    out: wp.array(dtype=wp.float32),
):
    i = wp.tid()
    out[i] = contact_kernels.ellipse_side(p[i], q[i], center[i], radii[i], angle[i])


def _v(a):
    return wp.array(np.asarray(a, np.float64), dtype=wp.vec2d)


def _clearance(p, q, c, r, a):
    out = wp.zeros(len(p), dtype=wp.vec4d)
    wp.launch(
        _clearance_kernel,
        len(p),
        inputs=[_v(p), _v(q), _v(c), _v(r), wp.array(np.asarray(a, float), dtype=wp.float64)],
        outputs=[out],
    )
    return out.numpy()


def _ellipse_points(c, r, a, n=400_000):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    x, y = r[0] * np.cos(t), r[1] * np.sin(t)
    return np.stack([c[0] + np.cos(a) * x - np.sin(a) * y, c[1] + np.sin(a) * x + np.cos(a) * y], axis=1)


def _reference_clearance(p, q, c, r, a):
    if geometry.segment_hits_ellipse(p, q, c, r, a):
        return 0.0
    return float(geometry.point_segment_distance(_ellipse_points(c, r, a), p, q).min())


# (p, q, center, radii, angle, what)
CASES = [
    ((-5, 0), (5, 0), (0, 0), (2, 1), 0.0, "hit, through the centre"),
    ((-5, 3), (5, 3), (0, 0), (2, 1), 0.0, "horizontal miss above"),
    ((-5, 1), (5, 1), (0, 0), (2, 1), 0.0, "horizontal tangent"),
    ((3, -5), (3, 5), (0, 0), (2, 1), 0.0, "vertical miss (eq 9 would divide by zero)"),
    ((2, -5), (2, 5), (0, 0), (2, 1), 0.0, "vertical tangent"),
    ((1, -5), (1, 5), (0, 0), (2, 1), 0.0, "vertical hit"),
    ((3, 0), (6, 0), (0, 0), (2, 1), 0.0, "miss although its line cuts the ellipse"),
    ((-1, 3), (1, 2.5), (0, 0), (2, 1), math.pi / 4, "rotated, miss"),
    ((-3, -3), (3, 3), (0, 0), (2, 0.01), math.pi / 4, "rotated thin ellipse along the link: hit"),
    ((0.5, 0.1), (0.6, 0.2), (0, 0), (2, 1), 0.0, "wholly inside"),
    (
        (198.0 + 1.5, 5.0),
        (250.0, 40.0),
        (0, 0),
        (198.0, 16.0),
        0.0,
        "near the sharp end of Table II's 198 x 16",
    ),
    ((-10, 4), (10, 4.5), (0, 0), (20, 3), 0.3, "rotated, line cuts, segment end near"),
]


@pytest.mark.parametrize("p, q, c, r, a, what", CASES, ids=[c[-1] for c in CASES])
def test_segment_ellipse_clearance_cases(p, q, c, r, a, what):
    got = _clearance([p], [q], [c], [r], [a])[0]
    want = _reference_clearance(
        np.array(p, float), np.array(q, float), np.array(c, float), np.array(r, float), a
    )
    np.testing.assert_allclose(got[0], want, rtol=CLEARANCE_TOL, atol=1e-6)
    assert 0.0 <= got[1] <= 1.0 and abs(np.hypot(got[2], got[3]) - 1) < 1e-9


@pytest.mark.slow
def test_segment_ellipse_clearance_random():
    rng = np.random.default_rng(7)
    n = 200
    p = rng.uniform(-300, 300, (n, 2))
    q = p + rng.uniform(-200, 200, (n, 2))
    c = rng.uniform(-50, 50, (n, 2))
    r = rng.uniform(1, 150, (n, 2))
    r[:40, 1] = rng.uniform(0.05, 3, 40)  # thin ones
    a = rng.uniform(-3.2, 3.2, n)
    got = _clearance(p, q, c, r, a)
    for i in range(n):
        want = _reference_clearance(p[i], q[i], c[i], r[i], a[i])
        np.testing.assert_allclose(got[i, 0], want, rtol=CLEARANCE_TOL, atol=1e-6, err_msg=f"case {i}")
        if want > 0:  # the reported place and normal reproduce the distance
            on_link = p[i] + got[i, 1] * (q[i] - p[i])
            foot = on_link - got[i, 0] * got[i, 2:]
            assert geometry.point_in_ellipse(foot + 1e-7 * got[i, 2:], c[i], r[i], a[i]) == False  # noqa: E712
            assert geometry.point_in_ellipse(foot - 1e-6 * got[i, 2:] * max(1, got[i, 0]), c[i], r[i], a[i])


def test_segment_segment_clearance_random():
    rng = np.random.default_rng(3)
    n = 300
    p, q, a, b = (rng.uniform(-10, 10, (n, 2)) for _ in range(4))
    q[:20, 0] = p[:20, 0]  # vertical links
    b[20:40, 1] = a[20:40, 1]  # horizontal walls
    out = wp.zeros(n, dtype=wp.vec4d)
    wp.launch(_wall_kernel, n, inputs=[_v(p), _v(q), _v(a), _v(b)], outputs=[out])
    got = out.numpy()
    s = np.linspace(0, 1, 2001)
    for i in range(n):
        if geometry.segment_hits_segment(p[i], q[i], a[i], b[i]):
            want = 0.0
        else:
            pts = a[i] + s[:, None] * (b[i] - a[i])
            want = geometry.point_segment_distance(pts, p[i], q[i]).min()
            want = min(
                want,
                geometry.point_segment_distance(p[i], a[i], b[i]),
                geometry.point_segment_distance(q[i], a[i], b[i]),
            )
        np.testing.assert_allclose(got[i, 0], want, rtol=1e-6, atol=1e-9, err_msg=f"case {i}")


# ELLIPSE (§2.2): a link whose line cuts the margin ellipse turns toward the side with less of it.
SIDES = [
    ((-5, 0.5), (5, 0.5), (0, 0), (2, 1), 0.0, +1, "horizontal link above the centre: turn left (ccw)"),
    ((-5, -0.5), (5, -0.5), (0, 0), (2, 1), 0.0, -1, "horizontal link below the centre: turn right (cw)"),
    ((5, -0.5), (-5, -0.5), (0, 0), (2, 1), 0.0, +1, "the same link pointing the other way"),
    ((0.5, -5), (0.5, 5), (0, 0), (2, 1), 0.0, -1, "vertical link right of the centre"),
    ((-0.5, -5), (-0.5, 5), (0, 0), (2, 1), 0.0, +1, "vertical link left of the centre"),
    ((-5, -4), (5, 6), (0, 0), (3, 0.5), math.pi / 4, +1, "rotated ellipse, link above its axis"),
]


@pytest.mark.parametrize("p, q, c, r, a, want, what", SIDES, ids=[s[-1] for s in SIDES])
def test_ellipse_direction_rule(p, q, c, r, a, want, what):
    out = wp.zeros(1, dtype=wp.float32)
    wp.launch(
        _side_kernel,
        1,
        inputs=[_v([p]), _v([q]), _v([c]), _v([r]), wp.array([a], dtype=wp.float64)],
        outputs=[out],
    )
    assert out.numpy()[0] == want


def _verify_path(batch, path, nsub, rotation=None, turn_unit=None):
    """kernels/verify.py on one chunk: path (nstep + 1, nscene, nlink_max), the state before
    the chunk first. Returns each scene's first touching increment (1-based), -1 where none."""
    ns = batch.nscene
    collided = wp.full(ns, -1, dtype=wp.int32)
    vk.verify(
        ck.check_state(batch, nsub, rotation, turn_unit),
        wp.array(path[0], dtype=wp.float64),
        wp.array(np.ascontiguousarray(np.swapaxes(path[1:], 0, 1)), dtype=wp.float64),
        wp.full(ns, len(path) - 1, dtype=wp.int32),
        wp.zeros(ns, dtype=wp.int32),
        collided,
        0,
        ns,
    )
    return collided.numpy().copy()


def test_verifier_matches_numpy_geometry():
    """kernels/verify.py against manip.scene.geometry on random states of Example 2, a hairpin and
    five random fields (whose ellipses are rotated: the verifier's box reject is exercised)."""
    rng = np.random.default_rng(11)
    scenes = [load_scene(packaged_scene_path("example2")), hairpin(50, 50)]
    scenes += [random_scene(seed) for seed in (3, 4, 6, 10, 11)]
    batch = SceneBatch(scenes)
    rotation = ck.obstacle_frames(batch)
    nl = batch.nlink_max
    ns = len(scenes)
    nstate = 300
    for trial in range(nstate):
        before = np.zeros((ns, nl))
        for sceneid, sc in enumerate(scenes):
            if sc.initial is not None:  # random fields: their start, shaken (near misses and hits)
                a = sc.initial + rng.normal(0.0, 0.3, sc.nlink)
            elif trial % 2:
                a = rng.uniform(-np.pi, np.pi, sc.nlink)
            else:
                a = np.full(sc.nlink, rng.uniform(0, np.pi))
            before[sceneid, : sc.nlink] = a
        # a still motion: the state itself is checked
        got = _verify_path(batch, np.stack([before, before]), 1, rotation) >= 0
        for sceneid, sc in enumerate(scenes):
            want = geometry.chain_collision(sc, before[sceneid, : sc.nlink]) is not None
            assert got[sceneid] == want, (trial, sceneid)


@pytest.mark.slow
def test_verifier_matches_numpy_on_moving_chunks():
    """Moving chunks (3 increments of up to 0.4 rad a link, 4 states each) against
    manip.scene.geometry at the same interpolated states: the same verdicts, and the same increment
    named."""
    rng = np.random.default_rng(12)
    scenes = [load_scene(packaged_scene_path("example2")), hairpin(50, 50)]
    scenes += [random_scene(seed) for seed in (3, 4, 6, 10, 11)]
    batch = SceneBatch(scenes)
    rotation = ck.obstacle_frames(batch)
    nl, ns, nsub, nstep = batch.nlink_max, len(scenes), 4, 3
    hits = 0
    for trial in range(150):
        path = np.zeros((nstep + 1, ns, nl))
        for sceneid, sc in enumerate(scenes):
            a = sc.initial if sc.initial is not None else np.full(sc.nlink, rng.uniform(0, np.pi))
            a = a + rng.normal(0.0, 0.15, sc.nlink)
            path[0, sceneid, : sc.nlink] = a
            for t in range(nstep):
                a = a + rng.uniform(-0.4, 0.4, sc.nlink) * (rng.random(sc.nlink) < 0.5)
                path[t + 1, sceneid, : sc.nlink] = a
        got = _verify_path(batch, path, nsub, rotation)
        for sceneid, sc in enumerate(scenes):
            want = _numpy_substep_collision(sc, path[:, sceneid, : sc.nlink], nsub)
            assert got[sceneid] == want, (trial, sceneid)
            hits += want > 1  # a later increment of the chunk named
    assert hits > 20


_SWING = [[np.pi / 2 + 0.6] * 3, [np.pi / 2 - 0.6] * 3]
_SWING_FIRST = [[np.pi / 2 + 1.2, np.pi / 2, np.pi / 2], [np.pi / 2 - 1.2, np.pi / 2, np.pi / 2]]
SWEPT = [
    ("[[obstacle]]\ncenter = [50.0, 45.0]\nradii = [3.0, 3.0]\n", (100.0, 100.0), _SWING, "an ellipse"),
    ("[[wall]]\npoints = [[47.0, 40.0], [53.0, 40.0]]\n", (100.0, 100.0), _SWING, "a wall"),
    ("", (100.0, 62.0), _SWING, "the envelope's edge"),
    ("[[obstacle]]\ncenter = [50.0, 25.0]\nradii = [3.0, 3.0]\n", (100.0, 100.0), _SWING_FIRST, "link 0"),
]


def _swing_scene(things: str, size) -> Scene:
    """Three links of 20 from (50, 10) in a `size` envelope with `things` (TOML tables)."""
    text = (
        f'name = "swing"\n[envelope]\nsize = [{size[0]}, {size[1]}]\n[arm]\nbase = [50.0, 10.0]\n'
        f"links = [20.0, 20.0, 20.0]\n[goal]\nposition = [80.0, 20.0]\n{things}"
    )
    return parse_scene(text, "<swing>")


@pytest.mark.parametrize("things, size, path, what", SWEPT, ids=[s[-1] for s in SWEPT])
def test_verifier_sees_a_touch_only_between_clear_states(things, size, path, what):
    """Three links of 20 swing from left of upright to right of it: both states are far from
    the thing (no link's box comes near it), the upright state between passes through it
    (link 1, or link 0 where only link 0 swings). The verifier tests the states between an
    increment's ends, so it sees it."""
    sc = _swing_scene(things, size)
    path = np.array(path)
    for state in path:
        assert geometry.chain_collision(sc, state) is None, what
    assert _numpy_substep_collision(sc, path, 4) == 1, what
    assert _verify_path(SceneBatch([sc]), path[:, None, :], 4)[0] == 1, what


def _numpy_substep_collision(scene, angles, nsub=8):
    """First increment whose straight joint-space motion touches anything, at nsub sub-steps."""
    for t in range(1, len(angles)):
        for f in np.arange(1, nsub + 1) / nsub:
            a = angles[t - 1] + f * (angles[t] - angles[t - 1])
            if geometry.chain_collision(scene, a) is not None:
                return t
    return -1


@pytest.fixture(scope="module")
def example_runs():
    scenes = [load_scene(packaged_scene_path(n)) for n in EXAMPLES] + [hairpin(50, 35)]
    return {
        mode: solve(scenes, dataclasses.replace(preset_control(mode), budget=3000), keep=True)
        for mode in ("settle", "paper", "slide", "slide-fast", "slide-persist-stride")
    }


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["paper", "slide", "slide-fast", "slide-persist-stride"])
def test_no_increment_of_any_example_touches(example_runs, mode):
    """The property the margins and the safety net exist for, re-checked here independently."""
    for res in example_runs[mode].results:
        assert not res.collided, res.scene.name
        assert _numpy_substep_collision(res.scene, res.angles) == -1, res.scene.name
        assert res.min_clearance > 0.5 * res.scene.margin[0] * (1 - 1e-9), res.scene.name


def test_settling_alone_collides_and_the_verifier_sees_it(example_runs):
    """Fig. 9d's contrast: settling alone passes through obstacles. The controller's flag and
    an independent NumPy re-check agree on the first touching increment's existence."""
    collided = 0
    for res in example_runs["settle"].results:
        first = _numpy_substep_collision(res.scene, res.angles, nsub=4)
        assert res.collided == (first >= 0), res.scene.name
        if res.collided:
            assert res.collided_at == first
        collided += res.collided
    assert collided >= 3


def test_batch_equals_each_alone(device):
    """On every device Warp sees (CUDA too where a GPU is present)."""
    scenes = [load_scene(packaged_scene_path(n)) for n in EXAMPLES]
    control = dataclasses.replace(preset_control("slide"), budget=600)
    together = solve(scenes, control, keep=True, device=device).results
    for sceneid, sc in enumerate(scenes):
        alone = solve([sc], control, keep=True, device=device).results[0]
        np.testing.assert_array_equal(together[sceneid].angles, alone.angles)
        assert together[sceneid].status == alone.status


def test_thread_count_changes_nothing():
    scenes = [load_scene(packaged_scene_path(n)) for n in EXAMPLES] * 3
    runs = [
        solve(scenes, dataclasses.replace(preset_control("paper"), budget=400, threads=t), keep=True).results
        for t in (1, 2)
    ]
    _assert_same_runs(*runs)


def _assert_same_runs(runs_a, runs_b):
    """Two lists of RunResults are the same runs, bit for bit: every kept angle history, and
    each run's status, increments, first touching increment, least clearance, tip error,
    corrections and net-scaled count."""
    for a, b in zip(runs_a, runs_b, strict=True):
        if a.angles is not None or b.angles is not None:
            np.testing.assert_array_equal(a.angles, b.angles)
        fields = (
            "status",
            "increments",
            "collided_at",
            "min_clearance",
            "tip_error",
            "corrections",
            "net_scaled",
        )
        assert [getattr(a, f) for f in fields] == [getattr(b, f) for f in fields], a.scene.name


def test_shared_counter_and_scene_major_field_change_nothing():
    """The running scenes taken one at a time by the threads from a shared counter, from a
    scene-major copy of the field (Controller.phi), against one thread's launch of them all
    from the lane view: the same runs, bit for bit, on scenes that stop at different times."""
    from manip.scene.generate import random_scene

    scenes = [random_scene(s) for s in range(12)]
    control = dataclasses.replace(preset_control("slide"), chunk=64)

    def lane_view(ctl, watch):
        ctl.phi, ctl.phi_nlane = ctl.field.phi_lane, ctl.field.nlane

    one = solve(scenes, dataclasses.replace(control, threads=1), keep=True, on_start=lane_view).results
    two = solve(scenes, dataclasses.replace(control, threads=2), keep=True).results
    assert len({r.increments for r in two}) > 6
    _assert_same_runs(one, two)


@wp.kernel
def _claim_kernel(counter: wp.array(dtype=wp.int32), n: int, who: int, owner: wp.array(dtype=wp.int32)):
    from_counter = take(wp.tid(), counter, n)
    if from_counter >= 0:
        if owner[from_counter] != -1:
            owner[from_counter] = -2  # taken twice
        else:
            owner[from_counter] = who
        s = wp.float64(0.0)
        for k in range(200 * (from_counter % 5)):  # uneven work, so the launches interleave
            s += wp.sin(wp.float64(k))
        if s > wp.float64(1e300):
            owner[from_counter] = -3


@wp.kernel
def _own_item_kernel(counter: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.int32)):
    out[wp.tid()] = take(wp.tid() + 3, counter, 0)


def test_two_concurrent_launches_take_every_item_once():
    """kernels/claim.py: two CPU launches at once, on two Python threads, each of all n items,
    take every item exactly once between them (the counter ends at 2 n: every thread took one
    number), and both take some; with no shared count each thread keeps its own item."""
    import threading

    n = 20000
    # Load the kernel first: on a cold kernel cache the first launch compiles it while the
    # other thread waits, and would then find every item taken.
    scratch = [wp.zeros(1, dtype=wp.int32, device="cpu"), 1, 0, wp.full(1, -1, dtype=wp.int32, device="cpu")]
    wp.launch(_claim_kernel, 1, scratch, device="cpu")
    counter = wp.zeros(1, dtype=wp.int32, device="cpu")
    owner = wp.full(n, -1, dtype=wp.int32, device="cpu")
    threads = [
        threading.Thread(
            target=wp.launch, args=(_claim_kernel, n, [counter, n, who, owner]), kwargs={"device": "cpu"}
        )
        for who in (0, 1)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    got = owner.numpy()
    assert counter.numpy()[0] == 2 * n
    assert set(np.unique(got)) <= {0, 1}
    assert min((got == 0).sum(), (got == 1).sum()) > 0
    # Without a shared count a thread keeps its own item and the counter is left alone.
    own = wp.zeros(5, dtype=wp.int32, device="cpu")
    wp.launch(_own_item_kernel, 5, [counter, own], device="cpu")
    assert own.numpy().tolist() == [3, 4, 5, 6, 7] and counter.numpy()[0] == 2 * n


def test_full_room_net_keeps_every_clearance_above_the_floor():
    """slide-fast's net lets a link use all its room to the floor (net_room 1): on random
    fields 5, 26, 30 and 39 (where half the room scales hundreds of increments) no recorded
    state comes nearer anything than the floor, m_min / 2, and the runs are scaled less often
    and take fewer increments than with half the room; bad values are refused."""
    scenes = [random_scene(s, start="across") for s in (5, 26, 30, 39)]
    full = solve(scenes, preset_control("slide-fast"), keep=True).results
    half = solve(scenes, dataclasses.replace(preset_control("slide-fast"), net_room=0.5)).results
    for r in full:
        assert not r.collided
        assert r.min_clearance >= 0.5 * r.scene.margin[0] * (1 - 1e-12), r.scene.name
    assert sum(r.increments for r in full) < sum(r.increments for r in half)
    assert sum(r.net_scaled for r in full) < sum(r.net_scaled for r in half) / 4
    for bad in (0.0, 1.5, "1"):
        with pytest.raises(ValueError, match="net_room must be"):
            ControlSettings(mode="slide", net_room=bad)


@pytest.mark.slow
def test_check_in_the_increment_launch_finds_what_the_verifier_kernel_finds():
    """Each scene's chunk is checked in the increment's own launch, right after its increments
    (kernels/verify.py check_scene), in chunks of 4 (a check that missed a chunk's end would
    show). Settling alone collides on most of these fields: the verifier's own kernel, run on
    each whole kept history as one chunk, finds the same first touching increment, both with
    two threads taking scenes from the shared counter and with one thread's launch."""
    scenes = [random_scene(s) for s in range(24)]
    control = dataclasses.replace(preset_control("settle"), chunk=4)
    runs = [solve(scenes, dataclasses.replace(control, threads=t), keep=True).results for t in (1, 2)]
    assert sum(r.collided for r in runs[1]) >= 12
    _assert_same_runs(*runs)
    for r in runs[1]:
        path = r.angles[:, None, :]  # (nstep + 1, 1 scene, nlink)
        assert int(_verify_path(SceneBatch([r.scene]), path, control.substeps)[0]) == r.collided_at, (
            r.scene.name
        )


def test_shortcuts_take_the_steps_of_the_long_way():
    """The shortcuts (off with kernels/types.py DisableBit.LAZY): the safety net computes
    exactly only the link whose lower bound (its exact clearance at an earlier t, less the
    motion since) limits a step, until that link is exact, and only the joints up to it; the
    projection stops a sweep at the contacts that nothing has moved since the last sweep found
    them satisfied. The same runs, bit for bit,
    as the long way (every link at every step, every contact in every sweep), on random fields
    where the net steps more than once (0-11, and 5, 26, 30, 39, where half the room scaled
    hundreds of increments; 31 and 58, where a step computes a link beyond the one before it
    at the same t), with half the room and the full room, and in `slide`."""
    scenes = [random_scene(s) for s in (*range(12), 5, 26, 30, 39, 31, 58)]

    def long_way(ctl, watch):
        ctl.option = dataclasses.replace(ctl.option, disable=ctl.option.disable | DisableBit.LAZY)

    controls = [dataclasses.replace(preset_control("slide-fast"), net_room=room) for room in (0.5, 1.0)]
    controls.append(preset_control("slide"))
    for control in controls:
        runs = [solve(scenes, control, keep=True, on_start=hook).results for hook in (long_way, None)]
        assert sum(r.net_scaled for r in runs[0]) > 100
        _assert_same_runs(*runs)


def _one_increment(scene, settings):
    batch = SceneBatch([scene])
    field = solve_field(batch, FieldSettings())
    ctl = Controller(batch, field, dataclasses.replace(settings, chunk=1))
    ctl.advance()
    a = ctl.angle.numpy()[0, : scene.nlink]
    tip = geometry.chain_joints(scene.base, scene.link_length, a)[-1]
    return a, tip, int(ctl.corrections_out.numpy()[0, 0])


def test_back_keeps_the_tip_near_where_settling_put_it():
    """A link repulsed by ELLIPSE moves the distal chain; BACK turns distal links back so the
    tip ends nearer where settling alone would have put it than without BACK."""
    sc = load_scene(packaged_scene_path("example2"))
    start = default_start(sc, np.array([0.0, 1.0]), "across")
    free = dataclasses.replace(
        sc,
        initial=start,
        obstacle_center=np.zeros((0, 2)),
        obstacle_radii=np.zeros((0, 2)),
        obstacle_angle=np.zeros(0),
    )
    settled, tip_settle, _ = _one_increment(free, preset_control("settle"))
    # An obstacle beside link 0's far half, on the side settling turns it toward.
    joints = geometry.chain_joints(sc.base, sc.link_length, start)
    u = (joints[1] - joints[0]) / sc.link_length[0]
    side = np.sign(settled[0] - start[0]) * np.array([-u[1], u[0]])
    spot = joints[0] + 0.8 * (joints[1] - joints[0]) + side * 12.0
    near = dataclasses.replace(
        free,
        obstacle_center=np.array([spot]),
        obstacle_radii=np.array([[10.0, 10.0]]),
        obstacle_angle=np.zeros(1),
    )
    assert geometry.chain_collision(near, start) is None
    paper = dataclasses.replace(preset_control("paper"), net=False)
    _, tip_back, corrections = _one_increment(near, paper)
    _, tip_no_back, _ = _one_increment(near, dataclasses.replace(paper, back=False))
    assert corrections >= 1
    assert np.linalg.norm(tip_back - tip_settle) < np.linalg.norm(tip_no_back - tip_settle)


def test_settings_are_validated():
    with pytest.raises(ValueError, match="mode must be one of"):
        ControlSettings(mode="fly")
    with pytest.raises(ValueError, match="budget must be an integer >= 1"):
        ControlSettings(budget=0)
    with pytest.raises(ValueError, match="cap must be a finite number"):
        ControlSettings(cap=float("nan"))


def test_unreachable_goal_ends_at_once():
    sc = load_scene(packaged_scene_path("example2"))
    short = dataclasses.replace(sc, link_length=np.full(6, 100.0), initial=None)
    res = solve([short], preset_control("paper")).results[0]
    assert res.status == "unreachable" and res.increments == 0


def test_slide_reaches_examples_1_2_and_the_paper_hairpin(example_runs):
    """End to end where the method gets through (docs/results.md): Examples 1 (our reconstruction) and 2,
    and the width-50 hairpin with the paper's 35-unit links. Example 3 stalls (docs/results.md)."""
    by_name = {r.scene.name: r for r in example_runs["slide"].results}
    for name in ("example1", "example2", "hairpin_w50_l35"):
        r = by_name[name]
        assert r.reached and not r.collided, (name, r.status, r.tip_error)
        assert r.tip_error <= r.scene.goal_tolerance
    assert not any(r.reached for r in example_runs["paper"].results)  # the paper as read: stalls


def test_fast_mode_reaches_the_same_examples_sooner(example_runs):
    """slide-fast reaches Examples 1 and 2 and the width-50 hairpin with links of 35, as slide
    does, in fewer increments (511, 860, 1447 against 681, 1623, 1872); renorm alone
    shortens Example 1 (643) and Example 2 (1303), whose runs slide along obstacles."""
    slide = {r.scene.name: r for r in example_runs["slide"].results}
    fast = {r.scene.name: r for r in example_runs["slide-fast"].results}
    for name in ("example1", "example2", "hairpin_w50_l35"):
        assert fast[name].reached and not fast[name].collided, name
        assert fast[name].increments < slide[name].increments, name
    scenes = [load_scene(packaged_scene_path(n)) for n in ("example1", "example2")]
    renorm = solve(scenes, dataclasses.replace(preset_control("slide"), renorm=True, budget=3000)).results
    for r in renorm:
        assert r.reached and not r.collided and r.increments < slide[r.scene.name].increments


def test_watched_frames_count_every_increment_once():
    """Frames of a watched scene carry increments 0, 1, ..., T in order, across chunks."""
    sc = load_scene(packaged_scene_path("example1"))
    frames = []
    control = dataclasses.replace(preset_control("slide"), chunk=64)
    run = solve([sc], control, keep=True, watch=[0], on_frame=frames.append)
    res = run.results[0]
    assert [f.increment for f in frames] == list(range(res.increments + 1))
    np.testing.assert_array_equal(np.array([f.angle for f in frames]), res.angles)


def test_start_floor_lets_a_tight_start_move():
    """Random seed 687 starts 0.07 from something, under the net's floor m_min / 2 = 0.75: with
    the margin floor the arm never moves; with floor="start" it moves, touches nothing, and
    keeps above half its start clearance."""
    sc = random_scene(687, start="across")
    frozen = solve([sc], dataclasses.replace(preset_control("slide"), budget=300), keep=True).results[0]
    assert np.all(frozen.angles == frozen.angles[0])
    control = dataclasses.replace(preset_control("slide"), budget=300, floor="start")
    batch = SceneBatch([sc])
    start = Controller(batch, solve_field(batch, FieldSettings()), control).start_clearance()[0]
    assert start < 0.5 * sc.margin[0]
    moved = solve([sc], control, keep=True).results[0]
    assert np.abs(moved.angles[-1] - moved.angles[0]).max() > 0.1
    assert not moved.collided
    assert moved.min_clearance > 0.5 * start


def test_fast_mode_strides_only_in_the_clear_and_keeps_full_speed():
    """slide-fast on random seeds 0-3 and 5: some increments turn a link further than d_theta (the
    stride), and those the projection left alone start at least 4 times their motion (plus
    m_min) from everything; the runs touch
    nothing (verifier, and NumPy at 8 states an increment) and take fewer increments than
    slide; renorm alone leaves runs without contacts as they were; bad values are refused."""
    scenes = [random_scene(s, start="across") for s in (0, 1, 2, 3, 5)]
    fast = solve(scenes, preset_control("slide-fast"), keep=True).results
    slide = solve(scenes, preset_control("slide")).results
    renorm = solve(scenes, dataclasses.replace(preset_control("slide"), renorm=True)).results
    strided = 0
    for r in fast:
        sc = r.scene
        assert r.reached and not r.collided, (sc.name, r.status)
        assert _numpy_substep_collision(sc, r.angles) == -1, sc.name
        turns = np.abs(np.diff(r.angles, axis=0))
        long = turns.max(axis=1) > sc.step * (1 + 1e-9)  # grown past the proposal's d_theta
        strided += long.sum()
        # Where no contact changed the step, it grew by at most (clearance - m_min) / 4 over its
        # motion: the start is at least 4 times the step's largest displacement from anything.
        free = long & (r.corrections_per_increment == 0)
        motion = turns @ sc.link_length
        assert np.all(r.clearance[free] - sc.margin[0] >= 4 * motion[free] * (1 - 1e-9)), sc.name
    assert strided > 100
    assert sum(r.increments for r in fast) < sum(r.increments for r in slide)
    assert [r.increments for r in renorm] == [r.increments for r in slide]  # no contact on these
    with pytest.raises(ValueError, match="stride must be"):
        ControlSettings(mode="slide", stride=0.5)
    with pytest.raises(ValueError, match="renorm and stride need mode 'slide'"):
        ControlSettings(mode="paper", renorm=True)


def test_freeze_stops_an_arm_at_rest_and_only_one():
    """Random fields 58 and 60 stall under slide-fast without its freeze; with it they stop as
    frozen before, and their last 200 states lie within d_theta of the one 200 before the end.
    Field 188, reached after a long stretch without progress in which the arm keeps moving,
    still reaches, in the same increments. Bad values are refused."""
    fast = preset_control("slide-fast")
    assert fast.freeze == 200
    scenes = [random_scene(s, start="across") for s in (58, 60, 188)]
    on = solve(scenes, fast, keep=True).results
    off = solve(scenes, dataclasses.replace(fast, freeze=0)).results
    for r, r0 in zip(on[:2], off[:2], strict=True):
        assert r0.status == "stalled" and not r0.reached
        assert r.status == "frozen" and not r.reached and not r.collided
        assert r.increments < r0.increments
        rest = r.angles[-201:]
        assert np.abs(rest - rest[0]).max() <= r.scene.step * (1 + 1e-12)
    assert on[2].reached and off[2].reached and on[2].increments == off[2].increments > 1500
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="freeze must be"):
            ControlSettings(mode="slide", freeze=bad)


def test_verifier_checks_a_longer_step_as_densely():
    """One increment swinging 1.2 rad, checked at 1 state: only its end, which is clear; with a
    turn unit of 0.35 rad it is checked at ceil(1.2 / 0.35) = 4 states, and the upright one
    between (the second) touches."""
    things, size, path, _ = SWEPT[0]
    batch = SceneBatch([_swing_scene(things, size)])
    path = np.array(path)[:, None, :]
    got = [
        int(_verify_path(batch, path, 1, turn_unit=unit)[0])
        for unit in (None, wp.array([0.35], dtype=wp.float64))
    ]
    assert got == [-1, 1]


def test_persist_settings():
    """Escalating shake windows (shake_grow) match the constant ones through the first shake and
    descent windows, 300 + 2 x 300 increments without progress, and differ later; slide-persist
    touches nothing (verifier) on scenes it shakes in; bad values are refused."""
    scenes = [random_scene(s, start="across") for s in (223, 278)]  # long stretches without progress
    constant = dataclasses.replace(preset_control("slide-shake"), shake=(300, 300), budget=2500)
    a = solve(scenes, constant, keep=True).results
    b = solve(scenes, dataclasses.replace(constant, shake_grow=1.3), keep=True).results
    for x, y in zip(a, b, strict=True):
        m = min(len(x.angles), len(y.angles))
        differ = np.flatnonzero((x.angles[:m] != y.angles[:m]).any(axis=1))
        assert len(differ) > 0 and differ[0] > 300 + 2 * 300
    persist = solve(scenes, dataclasses.replace(preset_control("slide-persist"), budget=3000)).results
    assert not any(r.collided for r in persist)
    with pytest.raises(ValueError, match="floor must be one of"):
        ControlSettings(floor="zero")
    with pytest.raises(ValueError, match="shake_grow must be"):
        ControlSettings(shake_grow=0.5)
