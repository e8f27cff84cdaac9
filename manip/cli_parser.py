"""The command line's parser (manip/cli.py runs the commands): the commands, their flags and
help, and the checks of a flag's value. A bad flag raises `BadInput`, one line."""

from __future__ import annotations

import argparse

from manip import METHOD_NAMES, __version__

METHOD_HELP = (
    "default: the project's method (a fast pass, then the shape planner, a persistent pass, field "
    "variants and the planner, each on the scenes not yet reached); paper: the "
    "paper's method as read; settle: settling alone"
)


DESCRIPTION = """\
Move highly redundant planar manipulators (snake arms) through cluttered 2D scenes to a goal
without touching anything (Conkur & Buckingham's Laplacian field, settling and soft contact),
and evaluate that over many scenes at once. Every run is checked by an exact verifier.

A scene is a TOML file or a packaged name: example1, example2, example3, hairpin."""

EPILOG = """\
examples:
  manip run                                   the packaged default scene (example2)
  manip run example1 --out run.npz --rerun run.rrd
  manip batch example1 example2 --out results.csv
  manip batch --random 1000 --seed 0 --out random.csv
  manip field example3 --converge --out field.npz
  manip report random.csv

'manip COMMAND --help' describes each command's flags."""

HELP = {
    "run": (
        "run one scene and print a one-line summary",
        "Run one scene (a TOML file or a packaged name; default: example2) and print one line:\n"
        "reached or why not, collision, tip error, clearance, times. --out writes the run record,\n"
        "--rerun a Rerun recording. Exit code: 0 reached, 1 not reached, 2 bad input, 130 interrupted.",
        "example:\n  manip run example1 --out run.npz --rerun run.rrd",
    ),
    "batch": (
        "run many scenes in one batched run, one CSV row each",
        "Run many scenes together: files, folders (their *.toml), globs and packaged names, or\n"
        "--random N generated obstacle fields. Writes one row per scene (.csv or .parquet) and prints\n"
        "a summary; --workers N or --scheduler ADDRESS runs the chunks on Dask.\n"
        "Exit code: 0 done (a scene that fails to reach is a result), 2 bad input, 130 interrupted\n"
        "(the finished rows are kept).",
        "examples:\n  manip batch example1 example2 example3 --out examples.csv\n"
        "  manip batch --random 1000 --seed 0 --out random.csv --records records/",
    ),
    "report": (
        "summarise a results table (.csv or .parquet)",
        "Print a results table's summary: reach overall, by stage, by link count and against the\n"
        "environment measure, collisions, self-contact and throughput. --plot draws reach against the\n"
        "measure.\n"
        "Exit code: 0 done, 2 bad input.",
        "example:\n  manip report random.csv --plot reach.png",
    ),
    "field": (
        "solve and save a scene's potential field",
        "Solve one scene's Laplacian potential field and save it (.npz: phi, spacing, origin, fixed).\n"
        "Exit code: 0 done, 2 bad input, 130 interrupted.",
        "example:\n  manip field example2 --converge --out field.npz",
    ),
}
"""Each command's one-line help, description and example (`manip COMMAND --help`)."""


class BadInput(Exception):
    """A problem with what the user asked for; str() is the message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise BadInput(f"{self.prog}: {message}")


def _int_at_least(low: int):
    """An argparse type: an integer >= low, anything else one message."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    return parse


_seed = _int_at_least(0)
_count = _int_at_least(1)
"""an integer >= 1 (a count: scenes, a chunk, workers, increments)"""


def _integer(text: str) -> int:
    """An integer whose bounds the scene's own checks give (--grid, --iterations, ...)."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def parser() -> argparse.ArgumentParser:
    """The parser of `manip` and its commands."""
    fmt = argparse.RawDescriptionHelpFormatter
    p = _Parser(prog="manip", description=DESCRIPTION, epilog=EPILOG, formatter_class=fmt)
    p.add_argument("--version", action="version", version=f"manip {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def command(name):
        short, long, example = HELP[name]
        return sub.add_parser(name, help=short, description=long, epilog=example, formatter_class=fmt)

    r = command("run")
    b = command("batch")
    f = command("field")
    f.add_argument("scene", nargs="?", help="scene TOML file (default: packaged example2)")
    f.add_argument("--out", required=True, help="output .npz: phi, spacing, origin, fixed")
    f.add_argument("--converge", action="store_true", help="solve to the contract's tolerance")
    f.add_argument("--iterations", type=_integer, help="fixed-mode sweeps (overrides the scene)")
    f.add_argument("--grid", type=_integer, help="cells along the longer side (overrides the scene)")
    f.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    f.add_argument("--device", default="cpu", help="Warp device, e.g. cpu or cuda:0")
    r.add_argument("scene", nargs="?", help="scene TOML file (default: packaged example2)")
    r.add_argument("--out", help="output run record .npz (default: none written)")
    _add_method_flags(r, "the scene")
    _add_device_flags(r, "")
    b.add_argument("scenes", nargs="*", help="scene files, folders (their *.toml) or globs")
    b.add_argument("--out", required=True, help="results table: .csv, or .parquet (needs pyarrow)")
    b.add_argument("--random", type=_count, help="run N random obstacle fields instead")
    b.add_argument("--seed", type=_seed, default=0, help="first random seed (default 0)")
    b.add_argument(
        "--random-start",
        choices=("route", "across"),
        default="route",
        help="the random fields' start: the route zigzag (default) or the fold at the base",
    )
    b.add_argument(
        "--moving",
        action="store_true",
        help="the random fields' obstacles drift (manip.scene.generate.drifting)",
    )
    b.add_argument("--records", help="folder for one run record per scene (<stem>.npz)")
    _add_method_flags(b, "every scene")
    b.add_argument(
        "--chunk",
        type=_count,
        default=250,
        help="scenes a batch (default 250: bounds memory; on the CPU one chunk a core runs at once)",
    )
    _add_device_flags(b, " the watched scenes")
    b.add_argument("--watch", help="scenes to record: indices and names, comma separated, or 'failures'")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.add_argument("--scheduler", metavar="ADDRESS", help="run the chunks on this Dask scheduler's cluster")
    b.add_argument("--workers", type=_count, help="run the chunks on N local Dask worker processes")
    for s in (r, b, f):
        s.add_argument(
            "--verbose", action="store_true", help="show Warp's start-up and kernel-loading messages"
        )
    rp = command("report")
    rp.add_argument("results", help="results table written by manip batch (.csv or .parquet)")
    rp.add_argument("--plot", help="also draw reach against the environment measure to this .png")
    rp.add_argument("--verbose", action="store_true", help="show Warp's start-up messages")
    rp.set_defaults(device="cpu")
    return p


def _add_method_flags(p: argparse.ArgumentParser, scenes: str) -> None:
    """The method, control and scene flags `run` and `batch` share; `scenes` names what a
    scene override overrides ('the scene', 'every scene')."""
    p.add_argument("--method", choices=METHOD_NAMES, default="default", help=METHOD_HELP)
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a control setting for experiments (repeatable; docs/presets.md)",
    )
    p.add_argument(
        "--settle-only", action="store_true", help="Graham's settling alone (same as --method settle)"
    )
    p.add_argument("--converge", action="store_true", help="solve the field to the contract's tolerance")
    p.add_argument("--iterations", type=_integer, help=f"field sweeps (overrides {scenes})")
    p.add_argument("--grid", type=_integer, help=f"cells along the longer side (overrides {scenes})")
    p.add_argument("--step", type=_positive_float, help=f"d_theta, rad (overrides {scenes})")
    p.add_argument("--control-points", type=_integer, help=f"control points per link (overrides {scenes})")
    p.add_argument("--budget", type=_count, help="most increments (default 50000)")
    p.add_argument(
        "--stall",
        type=_count,
        help="increments without progress before stopping, in every stage (default 2000; persist 6000)",
    )


def _add_device_flags(p: argparse.ArgumentParser, watched: str) -> None:
    """The dtype, device and viewer flags `run` and `batch` share; `watched` says whose runs the
    viewer shows ('' for the one scene)."""
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    p.add_argument("--device", default="cpu", help="Warp device, e.g. cpu or cuda:0")
    on = f" of{watched}" if watched else ""
    p.add_argument("--rerun", help=f"save a Rerun recording{on} to this .rrd")
    p.add_argument(
        "--spawn", action="store_true", help=f"open the Rerun viewer{' on' + watched if watched else ''}"
    )


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value
