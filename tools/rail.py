"""The hairpin with its base on a rail (docs/rail.md): the default method's rail stage at each
link length, as a markdown table.

    python tools/rail.py                                   # width 50, L = 50, 60, ..., 100
    python tools/rail.py --widths 40 60 80 --lengths 0.9   # lengths as shares of 2w

Each scene is `manip.scene.hairpin.hairpin(w, L, rail=True)`: the rail runs straight down from the
base's place (25 s, 10 s) for the arm's length, the whole arm starts on it behind the envelope.
`manip.run(scene, method="default")` runs it; collisions and self-contact are the exact
verifier's (RunResult.collided, self_collided), and every recorded state is checked again in
NumPy (manip.planners.rail.states_clear, apart from the kernel). Time: the run's wall time on this
machine, kernels already compiled.
"""

from __future__ import annotations

import argparse
import time

import warp as wp

import manip
from manip.io.record import record_arrays
from manip.planners.rail import states_clear
from manip.scene import hairpin as hairpins


def measure(width: float, length: float) -> dict:
    sc = hairpins.hairpin(width, length, rail=True)
    t0 = time.perf_counter()
    r = manip.run(sc, method="default")
    wall = time.perf_counter() - t0
    arrays = record_arrays(r, r.settings_json, r.field_iterations, r.field_s, r.run_s)
    ok, apart = states_clear(sc, arrays["base"], arrays["angles"])
    return {
        "width": width,
        "length": length,
        "links": sc.nlink,
        "reached": bool(r.reached and not r.collided and not r.self_collided),
        "status": r.status,
        "collided": bool(r.collided),
        "self": bool(r.self_collided),
        "recheck": "clear"
        if ok.all() and apart.all()
        else f"{int((~ok).sum())} touch, {int((~apart).sum())} self",
        "path": r.planned or "-",
        "increments": r.increments,
        "clearance": r.min_clearance,
        "insertion": r.insertion,
        "seconds": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--widths", type=float, nargs="+", default=[50.0])
    ap.add_argument(
        "--lengths",
        type=float,
        nargs="+",
        default=[50.0, 60.0, 70.0, 80.0, 90.0, 95.0, 100.0],
        help="link lengths at width 50, scaled by w / 50 at other widths (a value <= 1: a share of 2w)",
    )
    args = ap.parse_args(argv)
    wp.config.quiet = True  # the table alone on stdout
    manip.run(hairpins.hairpin(50.0, 90.0, rail=True), method="default")  # compile the kernels first
    head = "width | L | links | reached | collisions | self-contact | NumPy re-check | tip path | increments"
    print(f"| {head} | min clearance | insertion | time [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    best: dict = {}
    for w in args.widths:
        for value in args.lengths:
            length = value * 2.0 * w if value <= 1.0 else value * w / 50.0
            m = measure(w, length)
            if m["reached"]:
                best[w] = max(best.get(w, 0.0), length)
            reached = "yes" if m["reached"] else f"no ({m['status']})"
            print(
                f"| {w:g} | {length:g} | {m['links']} | {reached} "
                f"| {int(m['collided'])} | {int(m['self'])} | {m['recheck']} | {m['path']} "
                f"| {m['increments']} "
                f"| {m['clearance']:.2f} | {m['insertion']:.1f} | {m['seconds']:.1f} |",
                flush=True,
            )
    for w in args.widths:
        print(
            f"\nwidth {w:g}: longest link reached {best.get(w, 0.0):g}"
            if w in best
            else f"\nwidth {w:g}: none"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
