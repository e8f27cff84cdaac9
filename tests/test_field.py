"""The Laplacian field (docs/method.md): exact solutions, NumPy oracles, batch equivalence, descent."""

import numpy as np
import pytest

from manip.field.potential import (
    Field,
    FieldSettings,
    descent_path,
    rasterize_field,
    relax_field,
    solve_field,
)
from manip.scene import geometry
from manip.scene.arrays import SceneBatch
from manip.scene.files import GOAL_VALUE, load_scene, packaged_names, packaged_scene_path, parse_scene
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin

_ALL = [load_scene(packaged_scene_path(n)) for n in packaged_names()]
STATIC = [s for s in _ALL if not s.moving]  # example1, example2, example3, hairpin
PACKAGED = STATIC + [s for s in _ALL if s.moving]
EXACT = 1e-9  # relative: what a converged float64 solve must reproduce of exact data


def empty_scene(w=100.0, h=60.0, grid=50):
    return parse_scene(
        f"""[envelope]\nsize = [{w}, {h}]\n[arm]\nbase = [10.0, 10.0]\nlinks = [10.0]\n
[goal]\nposition = [90.0, 50.0]\n[field]\ngrid = {grid}\n""",
        "<empty>",
    )


def corridor_scene(length=600.0, width=20.0, grid=300):
    """A long straight corridor (L / w = 30) with the goal at one end, the base at the other."""
    return parse_scene(
        f"""name = "corridor"\n[envelope]\nsize = [{length}, {width}]\n[arm]
base = [{length - 5.0}, {width / 2}]\nlinks = [{length}]\n[goal]\nposition = [5.0, {width / 2}]
[field]\ngrid = {grid}\n""",
        "<corridor>",
    )


# --- NumPy references written for the tests -------------------------------------------------


def reference_fixed(scene):
    """Held cells by the rule kernels/field.py documents, in NumPy via manip.scene.geometry."""
    nx, ny = scene.grid_shape
    h = scene.grid_spacing
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    p = np.stack([ii * h, jj * h], axis=-1).astype(float)
    w, hh = scene.envelope_size
    held = (p[..., 0] <= 0) | (p[..., 0] >= w) | (p[..., 1] <= 0) | (p[..., 1] >= hh)
    offsets = [np.array([h, 0.0]), np.array([-h, 0.0]), np.array([0.0, h]), np.array([0.0, -h])]
    for c, r, a in zip(scene.obstacle_center, scene.obstacle_radii, scene.obstacle_angle, strict=True):
        held |= geometry.point_in_ellipse(p, c, r, a)
        for off in offsets:
            e = p + off
            held |= ~geometry.point_in_ellipse(e, c, r, a) & geometry.segment_hits_ellipse(p, e, c, r, a)
    for a, b in zip(scene.wall_start, scene.wall_end, strict=True):
        for off in offsets:
            held |= geometry.segment_hits_segment(p, p + off, a, b)
    return held


def goal_node(scene):
    return scene.goal_node


def reference_gauss_seidel(phi, fixed, nsweep):
    """In-place sweeps alternating +x+y, -x-y, +x-y, -x+y (pure Python loops)."""
    phi = phi.copy()
    nx, ny = phi.shape
    for sweep in range(nsweep):
        d = sweep % 4
        irange = range(1, nx - 1) if d in (0, 2) else range(nx - 2, 0, -1)
        jrange = list(range(1, ny - 1) if d in (0, 3) else range(ny - 2, 0, -1))
        for i in irange:
            for j in jrange:
                if not fixed[i, j]:
                    phi[i, j] = 0.25 * (phi[i + 1, j] + phi[i - 1, j] + phi[i, j + 1] + phi[i, j - 1])
    return phi


def reference_red_black(phi, fixed, omega, niter):
    """Vectorised red-black SOR: red cells (i + j even) first."""
    phi = phi.copy()
    nx, ny = phi.shape
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    for _ in range(niter):
        for color in (0, 1):
            mask = ((ii + jj) % 2 == color) & ~fixed
            mask[0, :] = mask[-1, :] = mask[:, 0] = mask[:, -1] = False
            avg = np.zeros_like(phi)
            avg[1:-1, 1:-1] = 0.25 * (phi[2:, 1:-1] + phi[:-2, 1:-1] + phi[1:-1, 2:] + phi[1:-1, :-2])
            phi[mask] = phi[mask] + omega * (avg[mask] - phi[mask])
    return phi


# --- rasterization ---------------------------------------------------------------------------

THIN = parse_scene(
    """name = "thin_ellipses"
[envelope]
size = [300.0, 300.0]
[arm]
base = [20.0, 20.0]
links = [100.0, 100.0, 100.0]
[goal]
position = [280.0, 280.0]
[[obstacle]]
center = [150.0, 151.3]
radii = [120.0, 0.4]
angle = 0.3
[[obstacle]]
center = [101.7, 200.0]
radii = [0.25, 60.0]
[[obstacle]]
center = [230.0, 80.0]
radii = [1.2, 45.0]
angle = -0.7
[field]
grid = 100
""",
    "<thin>",
    "test",
)
"""ellipses thinner than a cell (3 units): grid edges cross them between nodes outside"""

RASTER_SCENES = PACKAGED + [random_scene(s) for s in range(6)] + [hairpin(40, 30), hairpin(80, 60), THIN]


@pytest.mark.parametrize("scene", RASTER_SCENES, ids=lambda s: s.name)
def test_rasterize_matches_numpy_reference(scene, device):
    field = Field(SceneBatch([scene], device), FieldSettings())
    rasterize_field(field)
    expected = reference_fixed(scene)
    gi, gj = goal_node(scene)
    expected[gi, gj] = True
    np.testing.assert_array_equal(field.fixed_scene(0), expected)
    phi = field.phi_scene(0)
    assert phi[gi, gj] == GOAL_VALUE
    phi[gi, gj] = 0.0
    assert (phi == 0).all()


@pytest.mark.parametrize("width", [40.0, 50.0, 60.0, 80.0])
def test_hairpin_divider_does_not_leak(width):
    """No two free 4-neighbours sit on opposite sides of the zero-thickness divider."""
    scene = hairpin(width, width * 0.7)
    field = Field(SceneBatch([scene]), FieldSettings())
    rasterize_field(field)
    free = ~field.fixed_scene(0)
    h = scene.grid_spacing
    x = np.arange(free.shape[0]) * h
    y = np.arange(free.shape[1]) * h
    xw, ytop = scene.wall_start[0][0], scene.wall_end[0][1]
    crossing = free[:-1, :] & free[1:, :] & ((x[:-1] <= xw) & (x[1:] >= xw))[:, None] & (y <= ytop)[None, :]
    assert crossing.shape[0] > 0 and not crossing.any()


# --- relaxation --------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype, tol, rtol", [("float64", 1e-14, EXACT), ("float32", 5e-7, 2e-4)])
@pytest.mark.parametrize("harmonic", ["x2-y2", "xy", "linear"])
def test_discrete_harmonic_data_comes_back(harmonic, dtype, tol, rtol, device):
    """Dirichlet data from a discrete-harmonic function: the solve returns the function."""
    scene = empty_scene()
    nx, ny = scene.grid_shape
    i, j = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float), indexing="ij")
    exact = {"x2-y2": i**2 - j**2, "xy": i * j, "linear": 3 * i - 2 * j}[harmonic]
    exact = -(exact - exact.min() + 1000.0)  # strictly negative, like every field here
    fixed = np.zeros((nx, ny), bool)
    fixed[0, :] = fixed[-1, :] = fixed[:, 0] = fixed[:, -1] = True
    settings = FieldSettings(dtype=dtype, converge=True, tolerance=tol)
    field = Field(SceneBatch([scene], device), settings)
    field.set_scene(0, np.where(fixed, exact, 0.0), fixed)
    relax_field(field)
    assert field.converged[0]
    np.testing.assert_allclose(field.phi_scene(0), exact, rtol=rtol)


def test_fixed_sweeps_match_numpy_reference(device):
    for scene in PACKAGED[:2] + [random_scene(7)]:
        field = Field(SceneBatch([scene], device), FieldSettings())
        rasterize_field(field)
        start, fixed = field.phi_scene(0), field.fixed_scene(0)
        relax_field(field)
        expected = reference_gauss_seidel(start, fixed, scene.iterations)
        np.testing.assert_allclose(field.phi_scene(0), expected, rtol=1e-12, atol=0)


def test_red_black_sor_matches_numpy_reference(device):
    scene = PACKAGED[1]
    niter, omega = 60, 1.9
    field = Field(SceneBatch([scene], device), FieldSettings.red_black(niter, omega))
    rasterize_field(field)
    start, fixed = field.phi_scene(0), field.fixed_scene(0)
    relax_field(field)
    assert field.iterations[0] == niter and not field.converged[0]
    expected = reference_red_black(start, fixed, omega, niter)
    np.testing.assert_allclose(field.phi_scene(0), expected, rtol=1e-12, atol=0)


def _solve_each(scenes, settings, device="cpu"):
    return [solve_field(SceneBatch([s], device), settings) for s in scenes]


@pytest.mark.parametrize("converge", [False, pytest.param(True, marks=pytest.mark.slow)])
def test_batch_equals_each_alone(converge, device):
    """Mixed sizes, counts and grids in one batch, in two orders: bit-identical to alone."""
    scenes = PACKAGED + [random_scene(s) for s in range(13)] + [hairpin(60, 40), corridor_scene()]
    settings = FieldSettings(converge=converge)
    alone = _solve_each(scenes, settings, device)
    batch = solve_field(SceneBatch(scenes, device), settings)
    order = np.random.default_rng(1).permutation(len(scenes))
    shuffled = solve_field(
        SceneBatch([scenes[k] for k in order], device), FieldSettings(converge=converge, threads=1)
    )
    for k in range(len(scenes)):
        np.testing.assert_array_equal(batch.phi_scene(k), alone[k].phi_scene(0))
        np.testing.assert_array_equal(batch.fixed_scene(k), alone[k].fixed_scene(0))
        assert batch.iterations[k] == alone[k].iterations[0]
    for pos, k in enumerate(order):
        np.testing.assert_array_equal(shuffled.phi_scene(pos), alone[k].phi_scene(0))


def test_fixed_mode_uses_each_scenes_iterations():
    a, b = PACKAGED[1], PACKAGED[1].replace(iterations=30)
    field = solve_field(SceneBatch([a, b]))
    assert list(field.iterations) == [7, 30]
    assert not np.array_equal(field.phi_scene(0), field.phi_scene(1))
    np.testing.assert_array_equal(field.phi_scene(0), solve_field(SceneBatch([a])).phi_scene(0))


def test_seven_alternating_sweeps_leave_no_free_cell_at_zero():
    """docs/method.md, The field: after the paper's 7 sweeps, every reachable free cell has a direction."""
    field = solve_field(SceneBatch([PACKAGED[1]]))  # example2
    phi, fixed = field.phi_scene(0), field.fixed_scene(0)
    assert (phi[~fixed] < 0).all()


# --- converged fields a user relies on ------------------------------------------------------------

DESCENT_SCENES = STATIC + [hairpin(w, 0.7 * w) for w in (40, 50, 60, 80)] + [corridor_scene()]


@pytest.mark.parametrize("scene", DESCENT_SCENES, ids=lambda s: s.name)
def test_converged_descent_from_base_reaches_goal(scene, device):
    field = solve_field(SceneBatch([scene], device), FieldSettings(converge=True))
    assert field.converged[0]
    phi, fixed = field.phi_scene(0), field.fixed_scene(0)
    gi, gj = goal_node(scene)
    assert phi[gi, gj] == GOAL_VALUE
    assert (phi[fixed & (np.arange(phi.size).reshape(phi.shape) != gi * phi.shape[1] + gj)] == 0).all()
    start = scene.node(scene.base)
    assert not fixed[start], "the base node should be free in these scenes"
    path = descent_path(phi, fixed, start)
    assert path[-1] == (gi, gj), f"descent stopped at {path[-1]} after {len(path)} nodes"
    values = np.array([phi[p] for p in path])
    assert (np.diff(values) < 0).all()


def test_converge_reports_iterations_per_scene():
    scenes = [PACKAGED[1], hairpin(50, 35), corridor_scene()]
    field = solve_field(SceneBatch(scenes), FieldSettings(converge=True))
    assert field.converged.all()
    for k, scene in enumerate(scenes):  # each scene stops at its own count, as if alone
        alone = solve_field(SceneBatch([scene]), FieldSettings(converge=True))
        assert field.iterations[k] == alone.iterations[0]
    assert field.iterations[2] > field.iterations[0]  # the long corridor needs more


def test_converge_gives_up_and_says_so():
    field = solve_field(SceneBatch([corridor_scene()]), FieldSettings(converge=True, max_iterations=50))
    assert not field.converged[0] and field.iterations[0] == 50


# --- sampling ----------------------------------------------------------------------------------


def test_sample_matches_numpy_bilinear(device):
    scenes = [PACKAGED[1], random_scene(3)]
    field = solve_field(SceneBatch(scenes, device), FieldSettings(converge=True))
    rng = np.random.default_rng(0)
    points = np.stack([rng.uniform([0, 0], s.envelope_size, (50, 2)) for s in scenes])
    value, gradient = field.sample(points)
    for k, s in enumerate(scenes):
        phi, h = field.phi_scene(k), s.grid_spacing
        nx, ny = phi.shape
        x = np.clip(points[k] / h, 0, [nx - 1, ny - 1])
        i = np.minimum(np.floor(x[:, 0]).astype(int), nx - 2)
        j = np.minimum(np.floor(x[:, 1]).astype(int), ny - 2)
        fx, fy = x[:, 0] - i, x[:, 1] - j
        p00, p10, p01, p11 = phi[i, j], phi[i + 1, j], phi[i, j + 1], phi[i + 1, j + 1]
        v = (1 - fx) * (1 - fy) * p00 + fx * (1 - fy) * p10 + (1 - fx) * fy * p01 + fx * fy * p11
        gx = ((1 - fy) * (p10 - p00) + fy * (p11 - p01)) / h
        gy = ((1 - fx) * (p01 - p00) + fx * (p11 - p10)) / h
        scale = np.abs(phi).max()
        np.testing.assert_allclose(value[k], v, rtol=1e-12, atol=1e-15 * scale)
        np.testing.assert_allclose(gradient[k], np.stack([gx, gy], -1), rtol=1e-9, atol=1e-12 * scale / h)
    # the gradient is the interpolant's: a finite difference of sampled values agrees
    eps = 1e-4
    p = points[:, :5]
    vx, _ = field.sample(p + [eps, 0])
    vx0, _ = field.sample(p - [eps, 0])
    _, g = field.sample(p)
    np.testing.assert_allclose((vx - vx0) / (2 * eps), g[..., 0], rtol=1e-5, atol=1e-9 * np.abs(vx).max())


def test_sample_non_finite_point_gives_zero():
    field = solve_field(SceneBatch([PACKAGED[1]]))
    value, gradient = field.sample(np.array([[[np.nan, 3.0], [np.inf, 1.0]]]))
    assert (value == 0).all() and (gradient == 0).all()


def test_rasterizer_holds_the_ring_where_the_last_node_is_rounding_short_of_the_edge():
    """Random field 10065 at grid 200: the last node along x lies 6e-14 inside the envelope's
    edge (the grid's shape rounds), yet the whole outer ring is held (about 1 in 10 random
    scenes is like this)."""
    from manip.field.potential import solve_field
    from manip.scene.arrays import SceneBatch
    from manip.scene.generate import random_scene

    scene = random_scene(10065).replace(grid=200)
    nx, _ = scene.grid_shape
    assert (nx - 1) * scene.grid_spacing < scene.envelope_size[0]
    field = solve_field(SceneBatch([scene]))
    fixed = field.fixed_scene(0)
    assert fixed[0].all() and fixed[-1].all() and fixed[:, 0].all() and fixed[:, -1].all()
