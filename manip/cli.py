"""The command line (CONTRACT.md): `manip field`.

Bad input of any kind (a scene file, a flag, an output path) ends with one line on stderr
naming the file or flag, the key and the problem, exit code 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EXIT_BAD_INPUT = 2


class BadInput(Exception):
    """A problem with what the user asked for; str() is the message."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        raise BadInput(f"{self.prog}: {message}")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="manip", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    f = sub.add_parser("field", help="solve and save a scene's potential field")
    f.add_argument("scene", nargs="?", help="scene TOML file (default: packaged example2)")
    f.add_argument("--out", required=True, help="output .npz: phi, spacing, origin, fixed")
    f.add_argument("--converge", action="store_true", help="solve to the contract's tolerance")
    f.add_argument("--iterations", type=_positive_int, help="fixed-mode sweeps (overrides the scene)")
    f.add_argument("--grid", type=_positive_int, help="cells along the longer side (overrides the scene)")
    f.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    f.add_argument("--device", default="cpu", help="Warp device, e.g. cpu or cuda:0")
    return p


def _scene_from_args(args):
    from manip.scene import load_scene, packaged_scene_path

    path = args.scene if args.scene else packaged_scene_path("example2")
    scene = load_scene(path)
    changes = {}
    if args.iterations is not None:
        changes["iterations"] = args.iterations
    if args.grid is not None:
        changes["grid"] = args.grid
    return scene.replace(**changes) if changes else scene


def _check_out(path: str, suffix: str) -> Path:
    out = Path(path)
    if out.suffix != suffix:
        raise BadInput(f"--out {path}: must end in {suffix}")
    if out.is_dir():
        raise BadInput(f"--out {path}: is a folder")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise BadInput(f"--out {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise BadInput(f"--out {path}: folder {parent} is not writable")
    return out


def save_npz_atomic(path: Path, **arrays) -> None:
    """Write an .npz next to its destination, then rename: never a half-written file."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _device(name: str) -> str:
    import warp as wp

    try:
        return str(wp.get_device(name))
    except (RuntimeError, ValueError) as err:
        raise BadInput(f"--device {name}: not available ({err})") from None


def cmd_field(args) -> int:
    from manip.batch import SceneBatch
    from manip.field import FieldSettings, solve_field

    out = _check_out(args.out, ".npz")
    scene = _scene_from_args(args)
    device = _device(args.device)
    settings = FieldSettings(dtype=args.dtype, converge=args.converge)
    t0 = time.perf_counter()
    field = solve_field(SceneBatch([scene], device), settings)
    phi, fixed = field.phi_scene(0), field.fixed_scene(0)
    wall_s = time.perf_counter() - t0
    nx, ny = phi.shape
    save_npz_atomic(
        out,
        phi=phi,
        spacing=np.float64(scene.grid_spacing),
        origin=np.zeros(2),
        fixed=fixed,
        iterations=np.int64(field.iterations[0]),
        converged=np.bool_(field.converged[0]),
        settings=np.str_(json.dumps({**vars(args), **settings.__dict__, "scene": scene.source})),
    )
    if args.converge:
        how = (
            f"converged in {field.iterations[0]} iterations"
            if field.converged[0]
            else f"NOT converged after {field.iterations[0]} iterations"
        )
    else:
        how = f"{field.iterations[0]} alternating Gauss-Seidel sweeps"
    print(f"{scene.name}: field {nx} x {ny}, {how}, {args.dtype}, {wall_s:.2f} s -> {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    from manip.scene import SceneError

    try:
        args = _parser().parse_args(argv)
        return {"field": cmd_field}[args.command](args)
    except (BadInput, SceneError) as err:
        print(f"manip: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("manip: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
