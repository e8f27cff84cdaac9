"""Benchmark: batched field solves on random 100 x 100 scenes, against baselines run here.

    python tools/bench_field.py                 # batches 1, 100, 1000; prints a Markdown table
    python tools/bench_field.py --batches 1000 --iterations 200
    python tools/bench_field.py --rasterize      # the rasterizer alone, best of 7

Rows: the package's red-black SOR (lane-packed Warp kernels, all CPU cores), the same on one
thread, a scalar Warp kernel with one thread per scene (the obvious design, defined here as a
baseline), and a vectorised NumPy red-black solver over the whole batch. Cell-updates count
interior cells x iterations. Every figure is a ratio against a baseline timed in the same
process, because these machines are noisy; absolute numbers are for orientation only.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import warp as wp

from manip.field.potential import Field, FieldSettings, rasterize_field, relax_field
from manip.scene.arrays import SceneBatch
from manip.scene.generate import random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


@wp.kernel(enable_backward=False)
def _scalar_red_black(
    phi: wp.array3d(dtype=wp.float64),
    free: wp.array3d(dtype=wp.float64),
    omega: wp.float64,
    niter: int,
    sceneid_start: int,
):
    """Baseline: one scalar thread per scene, loops inside (the brief's 'beats per-cell 7x')."""
    sceneid = wp.tid() + sceneid_start
    nx = phi.shape[1]
    ny = phi.shape[2]
    q = wp.float64(0.25)
    for _it in range(niter):
        for color in range(2):
            for i in range(1, nx - 1):
                for j in range(1 + (i + 1 + color) % 2, ny - 1, 2):
                    p = phi[sceneid, i, j]
                    a = q * (
                        phi[sceneid, i + 1, j]
                        + phi[sceneid, i - 1, j]
                        + phi[sceneid, i, j + 1]
                        + phi[sceneid, i, j - 1]
                    )
                    phi[sceneid, i, j] = p + omega * free[sceneid, i, j] * (a - p)


def numpy_red_black(phi: np.ndarray, free: np.ndarray, omega: float, niter: int) -> np.ndarray:
    """Vectorised red-black SOR over a whole batch (nscene, nx, ny)."""
    phi = phi.copy()
    nx, ny = phi.shape[1:]
    ii, jj = np.meshgrid(np.arange(1, nx - 1), np.arange(1, ny - 1), indexing="ij")
    weight = [omega * free[:, 1:-1, 1:-1] * (((ii + jj) % 2) == c) for c in (0, 1)]
    for _ in range(niter):
        for c in (0, 1):
            inner = phi[:, 1:-1, 1:-1]
            avg = 0.25 * (phi[:, 2:, 1:-1] + phi[:, :-2, 1:-1] + phi[:, 1:-1, 2:] + phi[:, 1:-1, :-2])
            inner += weight[c] * (avg - inner)
    return phi


def _time(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        wp.synchronize()
        best = min(best, time.perf_counter() - t)
    return best


def bench_batch(scenes_all, nscene, niter, omega, ncell, numpy_max_cells):
    """One batch size: the table rows of every solver."""
    batch = SceneBatch(scenes_all[:nscene])
    rows = {}

    def warp_sor(threads):
        field = Field(batch, FieldSettings.red_black(niter, omega, threads=threads))
        rasterize_field(field)
        start_phi = field.phi_lane.numpy().copy()

        def run():
            field.phi_lane.assign(start_phi)
            relax_field(field)

        return run, field

    run2, field = warp_sor(None)
    rows["warp lanes, 2 threads"] = _time(run2)
    run1, _ = warp_sor(1)
    rows["warp lanes, 1 thread"] = _time(run1)

    phi0 = np.stack([field.phi_scene(k) for k in range(nscene)])
    free0 = np.stack([~field.fixed_scene(k) for k in range(nscene)]).astype(np.float64)
    wphi = wp.array(phi0, dtype=wp.float64)
    wfree = wp.array(free0, dtype=wp.float64)

    def scalar():
        wphi.assign(phi0)
        half = nscene // 2

        with ThreadPoolExecutor(2) as ex:
            futs = [
                ex.submit(
                    wp.launch, _scalar_red_black, dim=n, inputs=[wphi, wfree, wp.float64(omega), niter, s]
                )
                for s, n in ((0, half), (half, nscene - half))
                if n > 0
            ]
            [f.result() for f in futs]

    rows["warp scalar per scene, 2 threads"] = _time(scalar, repeat=1 if nscene > 100 else 3)

    np_iter = max(1, min(niter, int(numpy_max_cells / (nscene * ncell))))
    t_np = _time(lambda: numpy_red_black(phi0, free0, omega, np_iter), repeat=1) * niter / np_iter
    rows[f"numpy red-black ({np_iter} it, scaled)"] = t_np
    for name, t in rows.items():
        print(
            f"| {nscene} | {name} | {nscene / t:,.0f} | {nscene * ncell * niter / t / 1e9:.2f} "
            f"| {t_np / t:.1f}x |"
        )


def rasterize_only(n: int = 1000, rounds: int = 7) -> None:
    """The rasterizer alone on random fields 0..n-1 (their own sizes), best of `rounds`, into
    the same arrays (no first-touch page faults) and into fresh ones."""
    batch = SceneBatch([random_scene(seed) for seed in range(n)])
    field = Field(batch, FieldSettings(), zero=False)
    rasterize_field(field)  # compile / warm
    same, fresh = [], []
    for _ in range(rounds):
        t = time.perf_counter()
        rasterize_field(field)
        same.append(time.perf_counter() - t)
        new = Field(batch, FieldSettings(), zero=False)
        t = time.perf_counter()
        rasterize_field(new)
        fresh.append(time.perf_counter() - t)
    print(
        f"rasterize {n} random fields, best of {rounds}: {1e3 * min(same):.1f} ms into the same arrays, "
        f"{1e3 * min(fresh):.1f} ms into fresh ones"
    )


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 100, 1000])
    ap.add_argument("--iterations", type=int, default=200, help="SOR iterations per solve")
    ap.add_argument("--numpy-max-cells", type=float, default=2e8, help="cap NumPy's cell-updates per row")
    ap.add_argument("--rasterize", action="store_true", help="the rasterizer alone (random fields)")
    args = ap.parse_args(argv)
    wp.init()
    if args.rasterize:
        rasterize_only()
        return
    niter, omega = args.iterations, 1.9
    scenes_all = [random_scene(seed, size=(1000.0, 1000.0)) for seed in range(max(args.batches))]
    ncell = (np.array(scenes_all[0].grid_shape) - 2).prod()
    print(
        f"random scenes 1000 x 1000, grid {scenes_all[0].grid_shape}, {niter} SOR iterations, omega {omega}"
    )
    print("| batch | solver | scenes/s | Gcell-updates/s | vs NumPy |")
    print("|---|---|---|---|---|")
    for nscene in args.batches:
        bench_batch(scenes_all, nscene, niter, omega, ncell, args.numpy_max_cells)


if __name__ == "__main__":
    main()
