"""The default method with links kept off each other (`self_collision`, its default) against the
same method with it off, on everything, in one command.

    python tools/self_collision.py                          # all of it (about 5 minutes)
    python tools/self_collision.py --only random --random 200
    python tools/self_collision.py --only cost

For each set (random fields from seeds 0.. and 10000.., each from the start in its file;
Examples 1-3 and their mirror images; the hairpin at widths 40, 50, 60, 80 with links of 5, 10,
..., 2w), the default method with `self_collision` on and with `--set self_collision=false`:
reached with no collision of either kind, obstacle collisions, runs in which two links touch
(both from the exact verifier, RunResult.collided and self_collided), and with it off also
reached with self-contact ignored (the arm as lines that do not see each other); and the scenes
reached one way only (on: no collision of either kind; off: self-contact ignored).
The hairpin's row is the longest link reached with neither kind of collision.
--only cost: the time of an increment of the fast stage's controller (manip.method.methods.FAST) with
`self_collision` on against off, one thread, random fields 0..149 from their own start, each
held running for 400 increments, alternating rounds, best of 6 each; the ratio is taken in the
same process (the runs differ where links come near each other).
Writes tools/results/self_collision.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import warp as wp

from manip.control.start import StartError
from manip.method.methods import FAST, method, solve
from manip.scene.files import load_scene, packaged_scene_path
from manip.scene.generate import mirror, random_scene
from manip.scene.hairpin import hairpin, hairpin_lengths

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines

RESULTS = pathlib.Path(__file__).parent / "results"
WIDTHS = (40, 50, 60, 80)
SETTINGS = {"on": {}, "off": {"self_collision": False}}


def _clean(r) -> bool:
    return bool(r.reached and not r.collided and not r.self_collided)


def compare(label: str, scenes: list) -> dict:
    out = {"set": label, "runs": len(scenes)}
    runs = {}
    for key, over in SETTINGS.items():
        runs[key] = solve(scenes, method("default", over)).results
        out[f"reached ({key})"] = sum(_clean(r) for r in runs[key])
        out[f"reached, links touching ({key})"] = sum(bool(r.reached and r.self_collided) for r in runs[key])
        out[f"collided ({key})"] = sum(bool(r.collided) for r in runs[key])
        out[f"self-contact ({key})"] = sum(bool(r.self_collided) for r in runs[key])
    out["reached, self-contact ignored (off)"] = sum(bool(r.reached and not r.collided) for r in runs["off"])
    names = [sc.name for sc in scenes]
    on = [_clean(r) for r in runs["on"]]
    off = [bool(r.reached and not r.collided) for r in runs["off"]]
    out["reached on only"] = [n for n, a, b in zip(names, on, off, strict=True) if a and not b]
    out["reached off only (self-contact ignored)"] = [
        n for n, a, b in zip(names, on, off, strict=True) if b and not a
    ]
    if len(scenes) <= 10:  # a few scenes: each one's outcome, both ways
        out["outcomes"] = [
            f"{n}: on {_outcome(a)}; off {_outcome(b)}"
            for n, a, b in zip(names, runs["on"], runs["off"], strict=True)
        ]
    return out


def _outcome(r) -> str:
    touch = f", links touching from increment {r.self_collided_at}" if r.self_collided else ""
    return f"{r.status} ({r.stage}){', COLLIDED' if r.collided else ''}{touch}"


def hairpins() -> list[dict]:
    rows = []
    for w in WIDTHS:
        row = {"width": w}
        lengths = hairpin_lengths(w)
        for key, over in SETTINGS.items():
            best = 0.0
            for length in lengths:  # one at a time: a length without a default start is not run
                try:
                    r = solve([hairpin(w, length)], method("default", over)).results[0]
                except StartError:
                    continue
                if _clean(r):
                    best = max(best, length)
            row[f"longest ({key})"] = best
        rows.append(row)
    return rows


def cost(n: int = 150, increments: int = 400, rounds: int = 6) -> dict:
    scenes = [random_scene(seed) for seed in range(n)]
    base = dataclasses.replace(FAST, budget=increments, stall=10**9, freeze=0, threads=1)
    runs = {on: dataclasses.replace(base, self_collision=on) for on in (False, True)}
    for control in runs.values():
        solve(scenes[:2], control)  # compile / warm
    best = {False: 0.0, True: 0.0}
    for _ in range(rounds):
        for on, control in runs.items():
            run = solve(scenes, control)
            best[on] = max(best[on], sum(r.increments for r in run.results) / run.run_s)
    return {
        "us an increment (off)": 1e6 / best[False],
        "us an increment (on)": 1e6 / best[True],
        "ratio on / off": best[False] / best[True],
    }


def _table(rows: list[dict]) -> str:
    keys = [k for k in rows[0] if not isinstance(rows[0][k], list)]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for row in rows:
        lines.append(
            "| "
            + " | ".join(f"{row[k]:.2f}" if isinstance(row[k], float) else str(row[k]) for k in keys)
            + " |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("examples", "hairpin", "random", "cost"))
    ap.add_argument("--random", type=int, default=1000, help="random fields a set (default 1000)")
    args = ap.parse_args(argv)
    out: dict = {}
    if args.only in (None, "examples"):
        ex = [load_scene(packaged_scene_path(f"example{k}")) for k in (1, 2, 3)]
        out["examples"] = [compare("examples 1-3 and mirrors", ex + [mirror(sc) for sc in ex])]
    if args.only in (None, "random"):
        out["random"] = [
            compare(f"random {s}-{s + args.random - 1}", [random_scene(s + i) for i in range(args.random)])
            for s in (0, 10000)
        ]
    if args.only in (None, "hairpin"):
        out["hairpin"] = hairpins()
    if args.only in (None, "cost"):
        out["cost"] = [cost()]
    for key, rows in out.items():
        print(f"\n{key}\n{_table(rows)}")
        for row in rows:
            for k in ("reached on only", "reached off only (self-contact ignored)"):
                if row.get(k):
                    print(f"  {row['set']}: {k}: {' '.join(row[k])}")
            for line in row.get("outcomes", []):
                print(f"  {line}")
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / "self_collision.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    path.write_text(json.dumps({**old, **out}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
