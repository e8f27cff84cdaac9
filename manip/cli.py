"""The command line (CONTRACT.md): `manip run`, `manip field`.

Bad input of any kind (a scene file, a flag, an output path) ends with one line on stderr
naming the file or flag, the key and the problem, exit code 2, and nothing written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from manip.record import save_npz_atomic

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
    r = sub.add_parser("run", help="run one scene and write its run record")
    r.add_argument("scene", nargs="?", help="scene TOML file (default: packaged example2)")
    r.add_argument("--out", help="output run record .npz (default: none written)")
    r.add_argument(
        "--mode",
        choices=tuple(sorted(("paper", "slide", "slide-eq6", "settle"))),
        default="paper",
        help="paper: the method as read (default); slide: improved soft contact; settle: settling alone",
    )
    r.add_argument(
        "--settle-only", action="store_true", help="Graham's settling alone (same as --mode settle)"
    )
    r.add_argument("--converge", action="store_true", help="solve the field to the contract's tolerance")
    r.add_argument("--iterations", type=_positive_int, help="field sweeps (overrides the scene)")
    r.add_argument("--grid", type=_positive_int, help="cells along the longer side (overrides the scene)")
    r.add_argument("--step", type=_positive_float, help="d_theta, rad (overrides the scene)")
    r.add_argument(
        "--control-points", type=_positive_int, help="control points per link (overrides the scene)"
    )
    r.add_argument("--budget", type=_positive_int, help="most increments (default 50000)")
    r.add_argument(
        "--stall", type=_positive_int, help="increments without progress before stopping (default 2000)"
    )
    r.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    r.add_argument("--device", default="cpu", help="Warp device, e.g. cpu or cuda:0")
    r.add_argument("--rerun", help="save a Rerun recording to this .rrd")
    r.add_argument("--spawn", action="store_true", help="open the Rerun viewer")
    return p


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _scene_from_args(args):
    from manip.scene import load_scene, packaged_names, packaged_scene_path

    path = args.scene if args.scene else packaged_scene_path("example2")
    if args.scene and not Path(args.scene).exists() and args.scene in packaged_names():
        path = packaged_scene_path(args.scene)  # a packaged scene by name: `manip run hairpin`
    scene = load_scene(path)
    changes = {}
    if args.iterations is not None:
        changes["iterations"] = args.iterations
    if args.grid is not None:
        changes["grid"] = args.grid
    if getattr(args, "step", None) is not None:
        changes["step"] = args.step
    if getattr(args, "control_points", None) is not None:
        changes["control_points"] = args.control_points
    return scene.replace(**changes) if changes else scene


def _check_out(path: str, suffix: str, flag: str = "--out") -> Path:
    out = Path(path)
    if out.suffix != suffix:
        raise BadInput(f"{flag} {path}: must end in {suffix}")
    if out.is_dir():
        raise BadInput(f"{flag} {path}: is a folder")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise BadInput(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise BadInput(f"{flag} {path}: folder {parent} is not writable")
    return out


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


def cmd_run(args) -> int:
    import dataclasses

    from manip.control import MODES, StartError, run_scenes
    from manip.field import FieldSettings
    from manip.record import record_arrays

    out = _check_out(args.out, ".npz") if args.out else None
    rrd = _check_out(args.rerun, ".rrd", "--rerun") if args.rerun else None
    scene = _scene_from_args(args)
    device = _device(args.device)
    mode = "settle" if args.settle_only else args.mode
    changes = {k: v for k, v in (("budget", args.budget), ("stall", args.stall)) if v is not None}
    if changes.get("budget") == 0 or changes.get("stall") == 0:
        raise BadInput("--budget and --stall must be >= 1")
    control = dataclasses.replace(MODES[mode], **changes)
    field_settings = FieldSettings(dtype=args.dtype, converge=args.converge)
    viewer = None
    if rrd or args.spawn:
        from manip import viewer as viewer_mod

        viewer = viewer_mod.RunViewer(f"manip run {scene.name}", path=rrd, spawn=args.spawn)
    try:
        run = run_scenes(
            [scene],
            control,
            field_settings,
            device=device,
            keep=True,
            watch=[0] if viewer else (),
            on_frame=viewer.log_frame if viewer else None,
            on_start=viewer.log_batch if viewer else None,
        )
    except StartError as err:
        raise BadInput(str(err)) from None
    res = run.results[0]
    if viewer:
        viewer.log_end(res)
        viewer.close()
    if out:
        save_npz_atomic(
            out,
            **record_arrays(res, run.settings_json(), int(run.field.iterations[0]), run.field_s, run.run_s),
        )
    how = "reached" if res.reached else res.status
    print(
        f"{scene.name}: {mode}: {how} after {res.increments} increments, "
        f"{'COLLIDED at increment ' + str(res.collided_at) if res.collided else 'no collision'}, "
        f"tip {res.tip_error:.1f} from goal, min clearance {res.min_clearance:.2f}, "
        f"field {run.field_s * 1e3:.0f} ms + run {run.run_s * 1e3:.0f} ms" + (f" -> {out}" if out else "")
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    from manip.scene import SceneError

    try:
        args = _parser().parse_args(argv)
        return {"field": cmd_field, "run": cmd_run}[args.command](args)
    except (BadInput, SceneError) as err:
        print(f"manip: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("manip: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
