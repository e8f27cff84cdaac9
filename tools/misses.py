"""Other controllers and field variants on random fields the default method misses.

    python tools/misses.py                       # the 14 misses of seeds 0-999
    python tools/misses.py --seeds 144,190 --shake-seeds 8

Each candidate runs on every given seed, in the scene's own field and in the variants stage's
roomiest field (obstacles grown by 2 m_max, twice the grid, converged), through
`manip.run_variant` (the exact verifier and the safety net as in every run). Prints,
per candidate and field, the seeds reached with no collision. The default list of seeds is the
one `python tools/default_method.py --only random` reports for seeds 0-999.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import warp as wp

import manip
from manip.method.methods import PERSIST, preset_control
from manip.scene.generate import RANDOM_STARTS, random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

MISSED = (144, 190, 401, 402, 433, 505, 520, 645, 743, 790, 873, 889, 912, 931)


def candidates(shake_seeds: int) -> dict:
    out = {
        "slide-explore": preset_control("slide-explore"),
        "persist, follow-the-leader": dataclasses.replace(PERSIST, proposal="follow", follow_weight=10.0),
        "persist, eq 6's proposal": dataclasses.replace(PERSIST, proposal="settle", tip_weight=1.0),
        "persist, tip weight 1": dataclasses.replace(PERSIST, tip_weight=1.0),
        "persist, tip weight 20": dataclasses.replace(PERSIST, tip_weight=20.0),
        "persist, cap 4": dataclasses.replace(PERSIST, cap=4.0),
        "persist, 16 sweeps": dataclasses.replace(PERSIST, sweeps=16),
    }
    for seed in range(1, shake_seeds + 1):
        out[f"persist, shake seed {seed}"] = dataclasses.replace(PERSIST, shake_seed=seed)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", help="comma-separated random seeds (default: the 14 misses of 0-999)")
    ap.add_argument(
        "--shake-seeds", type=int, default=0, help="also the persistent stage with these shake seeds"
    )
    ap.add_argument("--start", choices=RANDOM_STARTS, default="route", help="the random fields' start")
    args = ap.parse_args()
    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else list(MISSED)
    scenes = [random_scene(s, start=args.start) for s in seeds]
    print("| candidate | field | reached | seeds | s |\n|---|---|---|---|---|")
    for name, control in candidates(args.shake_seeds).items():
        for label, field in (
            ("own", {}),
            ("grown 2 m_max, grid x2, converged", {"grow": 2.0, "grid": 2, "converge": True}),
        ):
            t0 = time.perf_counter()
            runs = manip.run_variant(scenes, control, **field)
            ok = [s for s, r in zip(seeds, runs, strict=True) if r.reached and not r.collided]
            print(
                f"| {name} | {label} | {len(ok)} | {ok or '-'} | {time.perf_counter() - t0:.1f} |", flush=True
            )


if __name__ == "__main__":
    main()
