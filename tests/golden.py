"""The golden set: a fixed set of runs whose results, timing aside, are committed as a digest
(tests/golden.json), so that any change to a result shows.

    python tests/golden.py              # compare this tree's runs with tests/golden.json
    python tests/golden.py --update     # rewrite it, printing every run that changed

The set: Examples 1-3 and their mirror images, random fields 0-199 (their scene files
included), the hairpin at width 50 from each of its starts, and OMPL's horn at n = 10, 20,
30, 40, 50, all with the default method. Each run's entry: its scene text's SHA-256, every
result the run reports (status, stage, planned route, increments, collisions and self-contact
with their first increments, corrections, net-scaled increments, clearances and tip error as
float reprs, which read back exactly, the infeasible gap, field iterations) and the SHA-256 of
its whole angle history. `digest` is the SHA-256 of all the entries. tests/test_golden.py
runs the set as it is and again with NumPy's AVX-512 code paths disabled
(NPY_DISABLE_CPU_FEATURES), the stand-in for a CPU without them (docs/method.md,
Determinism).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import sys

import numpy as np

GOLDEN = pathlib.Path(__file__).with_name("golden.json")
RANDOM_SEEDS = range(200)
HAIRPIN = (
    ("default", 35.0),
    ("zigzag", 35.0),
    ("zigzag-bay", 35.0),
    ("zigzag-left", 35.0),
    ("retracted", 55.0),
)
HORN = (10, 20, 30, 40, 50)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def golden_scenes() -> list:
    """The golden set's scenes, in order."""
    import manip
    from manip.scene.generate import horn, mirror
    from manip.scene.hairpin import hairpin

    examples = [manip.load_scene(f"example{k}") for k in (1, 2, 3)]
    hairpins = [hairpin(50.0, length, start) for start, length in HAIRPIN]
    return [
        *examples,
        *(mirror(sc) for sc in examples),
        *manip.random_scenes(len(RANDOM_SEEDS), seed=RANDOM_SEEDS[0]),
        *hairpins,
        *(horn(n) for n in HORN),
    ]


def entry(result) -> dict:
    """One run's golden entry (the module docstring)."""
    gap = result.infeasible_gap
    return {
        "scene_sha256": _sha(result.scene.text.encode()),
        "status": result.status,
        "stage": result.stage,
        "planned": result.planned,
        "reached": bool(result.reached),
        "increments": int(result.increments),
        "collided": bool(result.collided),
        "collided_at": int(result.collided_at),
        "self_collided": bool(result.self_collided),
        "self_collided_at": int(result.self_collided_at),
        "corrections": int(result.corrections),
        "net_scaled": int(result.net_scaled),
        "min_clearance": repr(float(result.min_clearance)),
        "tip_error": repr(float(result.tip_error)),
        "infeasible_gap": None if gap is None else repr(float(gap)),
        "field_iterations": int(result.field_iterations),
        "angles_sha256": _sha(np.ascontiguousarray(result.angles, dtype=np.float64).tobytes()),
    }


def golden_runs() -> dict:
    """Run the golden set with the default method: {scene name: entry}, and the digest."""
    from manip.method.methods import solve

    scenes = golden_scenes()
    runs = {}
    for r in solve(scenes, "default", keep=True).results:
        assert r.scene.name not in runs, f"two golden scenes named {r.scene.name}"
        runs[r.scene.name] = entry(r)
    return {"digest": digest(runs), "runs": runs}


def digest(runs: dict) -> str:
    return _sha(json.dumps(runs, sort_keys=True).encode())


def changes(old: dict, new: dict) -> list[str]:
    """One line a run that differs: added, gone, or its changed keys with old -> new."""
    lines = []
    for name in sorted(set(old) | set(new)):
        if name not in old:
            lines.append(f"{name}: new run")
        elif name not in new:
            lines.append(f"{name}: no longer in the set")
        elif old[name] != new[name]:
            was, now = old[name], new[name]
            keys = [k for k in sorted(set(was) | set(now)) if was.get(k) != now.get(k)]
            lines.append(f"{name}: " + "; ".join(f"{k} {was.get(k)} -> {now.get(k)}" for k in keys))
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="rewrite tests/golden.json")
    parser.add_argument("--out", type=pathlib.Path, help="write this tree's runs here (JSON)")
    args = parser.parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    now = golden_runs()
    if args.out:
        args.out.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
    old = json.loads(GOLDEN.read_text())["runs"] if GOLDEN.exists() else {}
    lines = changes(old, now["runs"])
    for line in lines:
        print(line)
    print(f"{len(lines)} of {len(now['runs'])} runs differ from {GOLDEN.name}; digest {now['digest']}")
    if args.update:
        GOLDEN.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {GOLDEN}")
        return 0
    return 1 if lines else 0


if __name__ == "__main__":
    sys.exit(main())
