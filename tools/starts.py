"""The default start's two folds measured: how often each crosses itself, and what the fast stage
reaches from it.

    python tools/starts.py                   # random seeds 0-999, the examples, the hairpins
    python tools/starts.py --random 200

For every scene (random fields with their written start removed, so the controller picks one;
those where no fold touches nothing are left out and counted),
`manip.control.start.default_start` with shape "along" (the accordion, the default) and "across" (a
zigzag across the field's direction), each checked for self-contact (manip.scene.geometry
`chain_self_contact`: two non-neighbouring links touching, or neighbours folded onto each
other), then the fast stage (`--set stages=fast`) from each start in one batch: reached with no
obstacle collision, and reached with no self-contact anywhere in the run either.
"""

from __future__ import annotations

import argparse
import dataclasses

import warp as wp

from manip.control.start import StartError
from manip.method.methods import method, solve
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import random_scene
from manip.scene.geometry import chain_self_contact
from manip.scene.hairpin import hairpin

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def _has_default_start(scene, shape: str) -> bool:
    """Whether the controller finds a default start of this fold for the scene (in its own field)."""
    try:
        solve([scene], method("default", {"stages": ("fast",), "start": shape, "budget": 1}))
    except StartError:
        return False
    return True


def scene_sets(nrandom: int) -> dict:
    bare = [dataclasses.replace(random_scene(s), initial=None) for s in range(nrandom)]
    kept = [sc for sc in bare if all(_has_default_start(sc, shape) for shape in ("along", "across"))]
    return {
        f"random 0-{nrandom - 1} ({len(kept)} with both starts)": kept,
        "examples 1-3": [load_scene(packaged_scene_path(f"example{k}")) for k in (1, 2, 3)],
        "hairpins w50, links 5-100": [hairpin(50, 5.0 * k) for k in range(1, 21)],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--random", type=int, default=1000)
    args = ap.parse_args()
    print("| scenes | start | starts crossing themselves | fast stage reached | reached, no self-contact |")
    print("|---|---|---|---|---|")
    for label, scenes in scene_sets(args.random).items():
        for shape in ("along", "across"):
            run = solve(scenes, method("default", {"stages": ("fast",), "start": shape}))
            crossing = sum(
                chain_self_contact(r.scene.base, r.scene.link_length, r.initial) is not None
                for r in run.results
            )
            reached = sum(r.reached and not r.collided for r in run.results)
            clean = sum(r.reached and not r.collided and not r.self_collided for r in run.results)
            n = len(scenes)
            print(f"| {label} | {shape} | {crossing} of {n} | {reached} | {clean} |", flush=True)


if __name__ == "__main__":
    main()
