"""The command line: `manip run`, `manip batch`, `manip field`, `manip report` (console script
`manip`); the commands' flags and help are manip/cli_parser.py's.

Bad input of any kind (a scene file, a flag, an output path) ends with one line on stderr
naming the file or flag, the key and the problem, exit code 2, and nothing written.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np

from manip import progress
from manip.batch import report
from manip.batch.table import SUFFIXES, TableError, check_suffix, read_table
from manip.cli_parser import BadInput, parser
from manip.io.record import record_arrays, save_npz_atomic
from manip.scene.files import SceneError, check_settings, load_scene, scene_path

EXIT_BAD_INPUT = 2


def _scene_from_args(args):
    scene = load_scene(scene_path(args.scene or "example2"))  # a file, or a packaged name
    changes = _overrides(args)
    return scene.replace(**changes) if changes else scene


def _check_out(path: str, suffix: str | tuple[str, ...], flag: str = "--out") -> Path:
    out = Path(path)
    suffixes = (suffix,) if isinstance(suffix, str) else suffix
    if out.suffix not in suffixes:
        raise BadInput(f"{flag} {path}: must end in {' or '.join(suffixes)}")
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
    from manip.field.potential import FieldMemoryError, FieldSettings, solve_field
    from manip.scene.arrays import SceneBatch

    out = _check_out(args.out, ".npz")
    scene = _scene_from_args(args)
    device = _device(args.device)
    settings = FieldSettings(dtype=args.dtype, converge=args.converge)
    _load_kernels(args, ("field",))
    t0 = time.perf_counter()
    try:
        field = solve_field(SceneBatch([scene], device), settings)
    except FieldMemoryError as err:
        raise BadInput(str(err)) from None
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
    from manip.control.start import StartError, no_start
    from manip.field.potential import FieldMemoryError, FieldSettings
    from manip.method.methods import solve

    out = _check_out(args.out, ".npz") if args.out else None
    rrd = _check_out(args.rerun, ".rrd", "--rerun") if args.rerun else None
    _check_spawn(args.spawn)
    scene = _scene_from_args(args)
    device = _device(args.device)
    how = _method_from_args(args)
    field_settings = FieldSettings(dtype=args.dtype, converge=args.converge)
    _load_kernels(args, ("field", "run"))
    viewer = None
    if rrd or args.spawn:
        from manip.io import viewer as viewer_mod

        viewer = viewer_mod.RunViewer(f"manip run {scene.name}", path=rrd, spawn=args.spawn)
    line = _ProgressLine(sys.stderr) if sys.stderr.isatty() else None
    try:
        with progress.reporting(line) if line else contextlib.nullcontext():
            run = solve(
                [scene],
                how,
                field_settings,
                device=device,
                keep=True,
                watch=[0] if viewer else (),
                on_frame=viewer.log_frame if viewer else None,
                on_start=viewer.log_batch if viewer else None,
            )
    except (StartError, FieldMemoryError, SceneError) as err:
        raise BadInput(str(err)) from None
    finally:
        if line:
            line.end()
    res = run.results[0]
    if res.status == "no start":  # one scene: bad input, nothing written
        if viewer:
            viewer.discard()
        raise BadInput(str(no_start(scene)))
    if viewer:
        viewer.log_end(res)
        viewer.close()
    if out:
        save_npz_atomic(
            out,
            **record_arrays(res, run.settings_json(), int(run.field.iterations[0]), run.field_s, run.run_s),
        )
    how_ended = "reached" if res.reached else res.status
    if res.status == "infeasible":
        how_ended += f" (the tip's reachable set misses the goal by {res.infeasible_gap:.1f})"
    stage = (
        f" ({res.stage} stage{', ' + res.planned if res.planned else ''})" if how.name == "default" else ""
    )
    print(
        f"{scene.name}: {how.name}{stage}: {how_ended} after {res.increments} increments, "
        f"{'COLLIDED at increment ' + str(res.collided_at) if res.collided else 'no collision'}"
        f"{f' (links cross each other from increment {res.self_collided_at})' if res.self_collided else ''}, "
        f"tip {res.tip_error:.1f} from goal, min clearance {res.min_clearance:.2f}, "
        f"field {run.field_s * 1e3:.0f} ms + run {run.run_s * 1e3:.0f} ms"
        + (f" -> {out}" if out else "")
        + (f"{',' if out else ' ->'} recording {rrd}" if rrd else "")
    )
    return 0 if res.reached and not res.collided else 1


class _ProgressLine:
    """`manip run`'s progress on a terminal (manip/progress.py): one line on `stream`, written
    over in place, cleared at the end."""

    def __init__(self, stream):
        self.stream = stream
        self.shown = False
        self.started = time.perf_counter()

    def __call__(self, stage: str, increments: int, tip: float) -> None:
        took = time.perf_counter() - self.started
        what = f"{stage} stage, " if stage else ""
        self.stream.write(
            f"\rmanip: {what}{increments:,} increments, tip {tip:.1f} from goal, {took:.0f} s\x1b[K"
        )
        self.stream.flush()
        self.shown = True

    def end(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def _method_from_args(args):
    from manip.method.methods import method, parse_set

    name = "settle" if args.settle_only else args.method
    if args.settle_only and args.method not in ("default", "settle"):
        raise BadInput(f"--settle-only: conflicts with --method {args.method}")
    try:
        changes = parse_set(args.set)
    except ValueError as err:
        raise BadInput(str(err)) from None
    for key in ("budget", "stall"):  # each >= 1 (`_count`)
        value = getattr(args, key)
        if value is not None:
            changes[key] = value
    try:
        return method(name, changes)
    except ValueError as err:
        raise BadInput(str(err) if str(err).startswith("--set") else f"--set: {err}") from None


def _overrides(args) -> dict:
    """Scene settings given on the command line (`manip field` has no --step or --control-points)."""
    names = ("iterations", "grid", "step", "control_points")
    changes = {k: getattr(args, k) for k in names if getattr(args, k, None) is not None}
    try:
        return check_settings(changes, "command line")
    except SceneError as err:  # blame the flag, not the scene file it overrides
        flag = "--" + err.key.split(".")[-1].replace("_", "-")
        raise BadInput(f"{flag} {changes[err.key.split('.')[-1]]}: {err.problem}") from None


def cmd_batch(args) -> int:
    from manip.batch.evaluation import evaluate, expand_paths
    from manip.batch.rows import scene_key
    from manip.control.start import StartError
    from manip.field.potential import FieldMemoryError, FieldSettings
    from manip.scene.generate import RandomFields

    out = _check_out(args.out, SUFFIXES)
    try:
        check_suffix(out)
    except ValueError as err:
        raise BadInput(f"--out {err}") from None
    rrd = _check_out(args.rerun, ".rrd", "--rerun") if args.rerun else None
    _check_spawn(args.spawn)
    if args.random is None and not args.scenes:
        raise BadInput("batch: give scene files, folders or globs, or --random N")
    if args.random is not None and args.scenes:
        raise BadInput("batch: give scene files or --random N, not both")
    if args.moving and args.random is None:
        raise BadInput("--moving: needs --random N (a scene file says how its own obstacles move)")
    records = None
    if args.records:
        records = Path(args.records)
        if records.exists() and not records.is_dir():
            raise BadInput(f"--records {records}: is not a folder")
        if not records.parent.is_dir() if str(records.parent) else False:
            raise BadInput(f"--records {records}: folder {records.parent} does not exist")
    distributed = _distributed_from_args(args)
    how = _method_from_args(args)
    device = _device(args.device)
    changes = _overrides(args)
    if args.random is not None:
        total = args.random
        scenes = RandomFields(args.seed, total, changes, args.random_start, args.moving)  # made where it runs
    else:
        paths = expand_paths(args.scenes)
        if not paths:
            raise BadInput(f"batch: no scene files match {' '.join(args.scenes)}")
        scenes = [load_scene(p) for p in paths]  # every file checked before anything runs
        if changes:
            scenes = [s.replace(**changes) for s in scenes]
        total = len(scenes)
    chunk = args.chunk if not (rrd or args.spawn or records) else min(args.chunk, 250)
    if distributed is None:  # before anything is built: the chunks side by side must fit
        from manip.batch.evaluation import check_memory

        try:
            check_memory(scenes, chunk, how, FieldSettings(dtype=args.dtype), device)
        except FieldMemoryError as err:
            flags = f"--chunk {args.chunk}" + (f" --grid {args.grid}" if args.grid is not None else "")
            raise BadInput(f"{flags}: {err}") from None
    watch = None
    if rrd or args.spawn:
        from manip.io import viewer as viewer_mod

        watch = _watch_filter(args.watch or "failures")
        viewer = viewer_mod.RunViewer(f"manip batch ({how.name})", path=rrd, spawn=args.spawn)
        seen = [0]

        def on_chunk(run, results):
            for sceneid, r in enumerate(results):
                index = seen[0] + sceneid
                if watch(index, r):
                    viewer.log_history(run, sceneid, f"{index:05d}_{scene_key(r.scene)}")
            seen[0] += len(results)

    if distributed is None:
        _load_kernels(args, ("field", "run"))
    closing = contextlib.ExitStack()  # the cluster's client, where there is one
    client = None
    if distributed is not None:
        from manip.batch import distributed as dist

        try:
            client = closing.enter_context(dist.connect(**distributed))
        except dist.ClusterError as err:
            raise BadInput(str(err)) from None
    try:
        summary = evaluate(
            scenes,
            out,
            how,
            FieldSettings(dtype=args.dtype, converge=args.converge),
            chunk=chunk,
            records=records,
            total=total,
            progress=not args.quiet and sys.stderr.isatty(),
            on_chunk=on_chunk if watch else None,
            device=device,
            client=client,
            metadata={"command": ["manip", *args.argv]},
        )
    except (StartError, FieldMemoryError, SceneError) as err:
        raise BadInput(str(err)) from None
    finally:
        closing.close()
    if watch:
        viewer.close()
    print(f"{how.name}: {summary.line()} -> {out}" + (f", recording {rrd}" if rrd else ""))
    if summary.stopped:
        print(f"manip: error: {summary.stopped}; the finished rows are in {out}", file=sys.stderr)
        return 1
    return 130 if summary.interrupted else 0


def _check_spawn(spawn: bool) -> None:
    """--spawn needs a display for the viewer's window; without one, say so at once."""
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if spawn and headless:
        raise BadInput(
            "--spawn: no display here (DISPLAY and WAYLAND_DISPLAY are unset); save a recording with "
            "--rerun FILE.rrd and open it with 'rerun FILE.rrd', or in a browser with "
            "'rerun --serve-web FILE.rrd'"
        )


def _distributed_from_args(args) -> dict | None:
    """connect()'s arguments for --scheduler or --workers (None: run here); checked before
    anything is written."""
    if args.scheduler is None and args.workers is None:
        return None
    flag = "--scheduler" if args.scheduler is not None else "--workers"
    if args.scheduler is not None and args.workers is not None:
        raise BadInput("batch: give --scheduler ADDRESS or --workers N, not both")
    if args.scheduler is not None and not args.scheduler.strip():
        raise BadInput("--scheduler: give an address, such as tcp://10.0.0.5:8786")
    for name, given in (("--records", args.records), ("--rerun", args.rerun), ("--spawn", args.spawn)):
        if given:
            raise BadInput(f"{flag}: {name} needs the runs in this process; run without {flag}")
    from manip.batch import distributed as dist  # the Dask extra's module, loaded only for it

    if not dist.available():
        raise BadInput(f"{flag}: needs Dask distributed (pip install 'manip[distributed]')")
    return {"scheduler": args.scheduler} if args.scheduler is not None else {"workers": args.workers}


def cmd_report(args) -> int:
    plot = _check_out(args.plot, ".png", "--plot") if args.plot else None
    if plot is not None and not report.can_plot():
        raise BadInput("--plot: needs matplotlib (pip install 'manip[figures]')")
    try:
        columns, metadata = read_table(args.results)
        text = report.summary(columns, metadata, Path(args.results).name)
    except (TableError, report.ReportError) as err:
        raise BadInput(str(err)) from None
    print(text)
    if plot is not None:
        report.plot_reach([(columns, Path(args.results).stem)], plot)
        print(f"wrote {plot}")
    return 0


def _watch_filter(spec: str):
    """--watch: 'failures' (not reached, or collided), or indices and names."""
    items = [x.strip() for x in spec.split(",") if x.strip()]
    if not items:
        raise BadInput("--watch: give indices, names or 'failures'")
    if items == ["failures"]:
        return lambda index, r: (not r.reached) or r.collided
    from manip.batch.rows import scene_key

    indices = {int(x) for x in items if x.isdigit()}
    names = {x for x in items if not x.isdigit()}
    return lambda index, r: index in indices or bool({r.scene.name, scene_key(r.scene)} & names)


def _init_warp(verbose: bool, device: str) -> None:
    """Start Warp quietly unless --verbose, or a CUDA device, asks to hear from it."""
    from manip.quiet import init_warp

    init_warp(verbose, device)


def _load_kernels(args, parts: tuple[str, ...]) -> None:
    """Compile or load the kernels before anything is timed; say so when that takes a while."""
    import warp as wp

    from manip.warmup import COMPILE_NOTICE, load_kernels

    def notice():
        cache = wp.config.kernel_cache_dir
        print(f"manip: {COMPILE_NOTICE.format(cache=cache)} ...", file=sys.stderr, flush=True)

    load_kernels(args.dtype, args.device, parts, on_slow=notice)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)  # kept in a Parquet file's metadata
        _init_warp(args.verbose, args.device)

        def _terminate(signum, frame):  # SIGTERM finishes like Ctrl-C: completed rows kept
            raise KeyboardInterrupt

        signal.signal(signal.SIGTERM, _terminate)
        commands = {"field": cmd_field, "run": cmd_run, "batch": cmd_batch, "report": cmd_report}
        return commands[args.command](args)
    except (BadInput, SceneError) as err:
        print(f"manip: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("manip: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
