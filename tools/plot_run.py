"""Render runs to PNG: the field's depth, the true obstacles, a few arm poses and the tip path.

    pip install matplotlib
    python tools/plot_run.py example2 hairpin --mode slide --out tools/figures/runs.png
    python tools/plot_run.py example1 example2 example3 hairpin --method paper --method default
    python tools/plot_run.py random:144 random:190 --method default --out tools/figures/missed.png

Scenes are files, packaged names, `mirror:NAME` (manip.scene.generate.mirror), `random:SEED[:START]`
(manip.scene.generate.random_scene, START `route` or `across`),
`horn:N` (manip.scene.generate.horn, OMPL's horn) or `hairpin:W:L[:rail]` (manip.scene.hairpin.hairpin; with
`rail`, its base on a rail). Rows
are methods (`--method`, manip.method.methods; `--set KEY=VALUE` as in `manip run`, e.g. `--set
stages=fast,persist,variants`) or presets (`--mode`, manip.method.methods.PRESETS).

One panel per scene: background ln(2^126 / |phi|) (the field the arm follows), obstacles as
their true ellipses and walls, arm poses at evenly spaced increments (pale to dark), the tip
path, and the final state in the title (reached / stalled, collided or not, from the verifier).
Where slide-route planned the run, the goal configuration its route field was built round is
drawn dashed green (the background stays the scene's own field).
"""

from __future__ import annotations

import argparse
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import warp as wp  # noqa: E402

from manip.field.potential import FieldSettings  # noqa: E402
from manip.io.drawing import draw_run, save  # noqa: E402
from manip.method.methods import METHOD_NAMES, PRESETS, method, parse_set, preset, solve  # noqa: E402
from manip.scene.files import load_scene, packaged_names, scene_path  # noqa: E402
from manip.scene.generate import horn, mirror, random_scene  # noqa: E402
from manip.scene.hairpin import hairpin  # noqa: E402

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def scene_of(spec: str):
    """A file, a packaged name, `mirror:NAME`, `random:SEED[:START]`, `horn:N` (OMPL's horn) or
    `hairpin:W:L[:rail]` (manip.scene.hairpin.hairpin)."""
    if spec.startswith("mirror:"):
        return mirror(scene_of(spec.split(":", 1)[1]))
    if spec.startswith("random:"):
        seed, _, start = spec.split(":", 1)[1].partition(":")
        return random_scene(int(seed), start=start or "route")
    if spec.startswith("horn:"):
        return horn(int(spec.split(":", 1)[1]))
    if spec.startswith("hairpin:"):  # hairpin:W:L or hairpin:W:L:rail
        parts = spec.split(":")[1:]
        return hairpin(float(parts[0]), float(parts[1]), rail=parts[2:] == ["rail"])
    return load_scene(scene_path(spec))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenes", nargs="+", help=f"scene files, {packaged_names()}, mirror:NAME or random:SEED")
    ap.add_argument("--method", action="append", choices=METHOD_NAMES, help="a row per method")
    ap.add_argument("--mode", action="append", choices=sorted(PRESETS), help="a row per preset")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="method settings")
    ap.add_argument("--converge", action="store_true")
    ap.add_argument("--out", default="tools/figures/runs.png")
    args = ap.parse_args(argv)
    rows = [("method", m) for m in args.method or []] + [("mode", m) for m in args.mode or []]
    rows = rows or [("method", "default")]
    scenes = [scene_of(s) for s in args.scenes]
    fig, axes = plt.subplots(
        len(rows), len(scenes), figsize=(3.6 * len(scenes), 4.4 * len(rows)), squeeze=False
    )
    field = FieldSettings(converge=args.converge)
    for row, (kind, name) in enumerate(rows):
        if kind == "method":
            run = solve(scenes, method(name, parse_set(args.set)), field, keep=True)
        else:
            run = solve(scenes, preset(name), field, keep=True)
        for col in range(len(scenes)):
            draw_run(axes[row, col], run, col, title=f"{scenes[col].name} ({name})")
    save(fig, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
