"""How often a method's arm touches itself: runs with two links touching, at the start and anywhere.

    python tools/self_contact.py --mode slide-fast                 # seeds 0-999, 10000-10999, ...
    python tools/self_contact.py --mode paper --seeds 0-99 --held-out 10000-10099

For each set (random fields manip.scene.generate.random_scene(seed) over --seeds, the held-out seeds
--held-out, Examples 1-3, and the hairpin at width 50 with links of 5, 10, ..., 100), every scene
is run with the mode (`solve`, in batches of --chunk) from its own start (random fields:
the one in their file; the rest: the controller's default start). Self-contact comes from the
exact verifier (kernels/verify.py, RunResult.self_collided_at). Each run is counted where its
start crosses itself ("start"); where its motion does (some increment's states, or a fold
between them; the start's verdict is put aside for this, so a run whose start crosses is asked
again from increment 1: "in motion"); either ("anywhere"); where its final state does ("end",
the NumPy reference manip.scene.geometry.chain_self_contact); where it reached its goal with
self-contact anywhere ("reached, touched"). And, for runs whose start crosses itself, how many
ever come clear of themselves ("came clear": a kept state with no two links touching, by the
NumPy reference) and how many of those touch again after the first clear state ("touched
again": the exact verifier, manip.check_path, on the kept history from that state, at the
run's own states per increment). Self-contact is reported, not acted on: the runs are the mode's.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import warp as wp

import manip
from manip.method.methods import PRESETS, preset, solve
from manip.scene import geometry
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import random_scene
from manip.scene.hairpin import hairpin

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

KEYS = (
    "runs", "reached", "start", "in motion", "anywhere", "end", "reached, touched",
    "came clear", "touched again",
)  # fmt: skip


def seed_range(text: str) -> list[int]:
    """'0-999' or '5' or '1,4,9-12' as a list of seeds ('' for none)."""
    out: list[int] = []
    for part in filter(None, text.split(",")):
        lo, _, hi = part.partition("-")
        out.extend(range(int(lo), int(hi or lo) + 1))
    return out


def count(scenes, mode: str, chunk: int) -> dict:
    """The counts (KEYS) of one set of scenes run with `mode`."""
    out = dict.fromkeys(KEYS, 0)
    for first in range(0, len(scenes), chunk):
        batch = scenes[first : first + chunk]
        held = {}
        hook = _put_start_aside(held)
        results = solve(batch, preset(mode), keep=True, on_start=hook).results
        ctl = held["ctl"]
        final = ctl.angle.numpy()
        clear_at = [first_clear(r) for r in results]
        again = touched_after(ctl, results, clear_at)
        for sceneid, r in enumerate(results):
            sc = r.scene
            start = bool(held["start"][sceneid] == 0)
            moving = r.self_collided_at > 0
            end = geometry.chain_self_contact(sc.base, sc.link_length, final[sceneid, : sc.nlink])
            out["runs"] += 1
            out["reached"] += r.reached
            out["start"] += start
            out["in motion"] += moving
            out["anywhere"] += start or moving
            out["end"] += end is not None
            out["reached, touched"] += r.reached and (start or moving)
            out["came clear"] += start and clear_at[sceneid] >= 0
            out["touched again"] += start and bool(again[sceneid])
    return out


def _put_start_aside(held: dict):
    """A solve on_start hook that keeps the controller and its start verdicts (0 where the
    start crosses itself) in `held`, then clears them: the verifier then names each run's first
    touching increment in motion."""

    def hook(ctl, watch):
        held["start"] = ctl.check.self_collided_at.numpy().copy()
        ctl.check.self_collided_at.fill_(-1)
        held["ctl"] = ctl

    return hook


def first_clear(r) -> int:
    """The first kept state of a run with no two links touching (NumPy reference), -1 if none."""
    sc = r.scene
    block = max(1, 20_000 // sc.nlink**2)  # states a block, so a long arm's pairs stay small
    for first in range(0, len(r.angles), block):
        states = r.angles[first : first + block]
        touching = geometry.self_contact_pairs(sc.base, sc.link_length, states).any(axis=(-1, -2))
        if not touching.all():
            return first + int(np.argmin(touching))
    return -1


def touched_after(ctl, results, clear_at) -> np.ndarray:
    """(nscene,) bool: the run's motion after its first clear state touches itself, by the exact
    verifier (manip.check_path) on the kept history from that state, each increment at the
    run's own states (`states_per_increment`). Runs never clear, or clear only at their end:
    False."""
    nsub = int(ctl.check.nsub)
    unit = ctl.check.turn_unit.numpy()
    out = np.zeros(len(results), bool)
    for sceneid, (r, u) in enumerate(zip(results, clear_at, strict=True)):
        if u < 0 or u >= len(r.angles) - 1:
            continue
        angles = r.angles[u:]
        counts = states_per_increment(angles, nsub, unit[sceneid])
        cuts = [0, *(np.flatnonzero(np.diff(counts)) + 1), len(counts)]
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):  # increments lo + 1 .. hi, one count
            _, self_at = manip.check_path(r.scene, angles[lo : hi + 1], substeps=int(counts[lo]))
            if self_at > 0:  # state lo is clear, or was checked as the end of the last piece
                out[sceneid] = True
                break
    return out


def states_per_increment(angles: np.ndarray, nsub: int, unit: float) -> np.ndarray:
    """The states the controller's verifier checks each increment of `angles` (T + 1, nlink) at
    (kernels/verify.py): nsub, or, with a turn unit (> 0), nsub for every unit (or part of one,
    at most 1024) of the increment's largest turn."""
    counts = np.full(len(angles) - 1, nsub)
    if unit > 0:
        most = np.abs(np.diff(angles, axis=0)).max(axis=1)
        units = np.minimum(np.ceil(most / unit), 1024.0)
        counts = np.where(units > 1.0, nsub * units.astype(int), nsub)
    return counts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="slide-fast", choices=sorted(PRESETS))
    ap.add_argument("--seeds", default="0-999", help="random fields, e.g. 0-999 ('' for none)")
    ap.add_argument("--held-out", default="10000-10999", help="held-out random fields ('' for none)")
    ap.add_argument("--no-examples", action="store_true", help="leave out Examples 1-3 and the hairpins")
    ap.add_argument("--chunk", type=int, default=1000, help="scenes a batch")
    ap.add_argument("--json", help="also write the counts here")
    args = ap.parse_args(argv)
    sets = {}
    for name, text in (("random", args.seeds), ("held out", args.held_out)):
        seeds = seed_range(text)
        if seeds:
            sets[f"{name} {seeds[0]}-{seeds[-1]}"] = [random_scene(s) for s in seeds]
    if not args.no_examples:
        sets["examples 1-3"] = [load_scene(packaged_scene_path(f"example{k}")) for k in (1, 2, 3)]
        sets["hairpins w50, links 5-100"] = [hairpin(50, 5.0 * k) for k in range(1, 21)]
    table = {name: count(scenes, args.mode, args.chunk) for name, scenes in sets.items()}
    print(f"\n| {args.mode} | " + " | ".join(KEYS) + " |")
    print("|---" * (len(KEYS) + 1) + "|")
    for name, row in table.items():
        n = row["runs"]
        cells = [str(n)] + [f"{row[k]} ({100 * row[k] / n:.1f} %)" for k in KEYS[1:]]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"mode": args.mode, "sets": table}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
