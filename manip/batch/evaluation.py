"""Batch evaluation (README, Command line): many scenes, in chunks, to a results table.

Scenes come from files or a generator, are run `chunk` at a time in one batch each (so memory
stays bounded whatever the count), and each finished chunk appends its rows to the CSV's
temporary file; the file is renamed into place at the end, or when interrupted (Ctrl-C,
SIGTERM) with the rows finished so far, never with half a row. Every row's `collided` comes
from the exact verifier. The environment measure (docs/csv.md) of each scene is computed along
the field's descent line (kernels/route.py) and is the same for every mode.
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import glob
import itertools
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import warp as wp
from tqdm import tqdm

from manip import interrupt
from manip.batch.distributed import BatchStopped, DaskChunks, process_peak_rss_mib
from manip.batch.rows import COLUMNS, make_scenes, run_chunk, scene_key
from manip.batch.table import table_writer
from manip.control.runs import RunResult
from manip.field.potential import FieldMemoryError, FieldSettings, memory_limit
from manip.io.record import record_arrays, save_npz_atomic
from manip.kernels import field as field_kernels
from manip.method.methods import Method, method
from manip.scene.files import Scene, scene_path
from manip.scene.generate import RandomFields

OUTCOMES = (
    "reached", "collided", "stalled", "frozen", "budget", "unreachable", "infeasible", "no direction",
    "no start",
)  # fmt: skip
"""How a run ends, for the summary: `collided` where the verifier flagged any increment (whatever
the stop reason), else the run's status; so `reached` counts runs that reached with no collision,
and `no start` the scenes for which no collision-free default start could be laid (no run)."""


@dataclasses.dataclass
class Summary:
    """A batch's runs counted by outcome (OUTCOMES; each run once), with the reached runs' median
    increments and the batch's wall time."""

    n: int = 0
    outcomes: dict = dataclasses.field(default_factory=lambda: dict.fromkeys(OUTCOMES, 0))
    increments_reached: list = dataclasses.field(default_factory=list)
    wall_s: float = 0.0
    interrupted: bool = False
    stopped: str = ""
    """why the cluster could go no further (BatchStopped), where it could not"""
    recording_s: float = 0.0
    """time spent in `evaluate`'s `on_chunk` (the viewer's recording) [s]: part of `wall_s`, left
    out of the runs a second"""

    @property
    def reached(self) -> int:
        """runs that reached the goal with no collision"""
        return self.outcomes["reached"]

    @property
    def collided(self) -> int:
        """runs the verifier flagged, reached or not"""
        return self.outcomes["collided"]

    def add(self, rows: Sequence[dict]) -> None:
        """Count a chunk's rows (the table's cells: they are all a cluster sends back)."""
        for row in rows:
            collided = int(row["collided"])
            outcome = "collided" if collided else row["status"]
            self.outcomes[outcome] = self.outcomes.get(outcome, 0) + 1
            self.n += 1
            if int(row["reached"]) and not collided:
                self.increments_reached.append(int(row["increments"]))

    def line(self) -> str:
        med = f"{np.median(self.increments_reached):.0f}" if self.increments_reached else "-"
        running = self.wall_s - self.recording_s
        rate = self.n / running if running > 0 else float("nan")
        pct = 100.0 * self.reached / self.n if self.n else 0.0
        head = "STOPPED after " if self.stopped else "INTERRUPTED after " if self.interrupted else ""
        ends = ", ".join(f"{k} {v}" for k, v in self.outcomes.items() if k not in ("reached", "collided"))
        return (
            f"{head}{self.n} scenes: reached without collision {self.reached} ({pct:.1f} %), "
            f"collided {self.collided}; not reached: {ends}; "
            f"median increments (reached) {med}, {rate:.3g} runs/s"
            + (f"; recording: {self.recording_s:.3g} s (not in runs/s)" if self.recording_s > 0 else "")
        )


def _chunks(items: Iterable, size: int) -> Iterator:
    """`size` items at a time: slices of a RandomFields (made together, `make_scenes`), else lists."""
    if isinstance(items, RandomFields):
        for start in range(0, len(items), size):
            yield items[start : start + size]
        return
    chunk = []
    for item in items:
        chunk.append(item)
        if len(chunk) == size:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def _progress_bar(total: int | None):
    """A tqdm bar on stderr counting runs."""
    return tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True, leave=True)


def chunk_lanes(how: Method, field_settings: FieldSettings, device: str | None = None) -> int:
    """How many chunks `evaluate` runs at once in this process: one a CPU core, each launching
    its kernels from one thread, where the run is on the CPU and neither the method nor the field
    settings fix a thread count; else one, with the launch threads they ask for. Whole chunks
    side by side keep both cores busy through a chunk's host work (generation, the planner's
    search, its stage changes), where one chunk on two launch threads leaves one idle."""
    if "threads" in how.overrides or field_settings.threads is not None or not wp.get_device(device).is_cpu:
        return 1
    return max(1, os.cpu_count() or 1)


CONTROL_BYTES_LINK = 256 * 8 + 64 * 8
"""a controller's bytes a link of a scene: each increment's angles of a chunk of 256
increments, and its per-link state and scratch (about 64 numbers)"""
CONTROL_BYTES_SCENE = 256 * 8 * 6 + 64 * 8
"""a controller's bytes a scene besides its links: its per-increment outputs of a chunk and
its per-scene state"""


def chunk_bytes(scenes: Sequence, chunk: int, field_settings: FieldSettings) -> tuple[int, int, int, int]:
    """What the largest chunk of `scenes` (Scenes, or a RandomFields) takes in its first stage:
    (bytes, scenes in it, nx_max, ny_max). Its fields are three arrays of the padded grid a
    scene (values and free flags, lane-packed, and the controller's scene-major copy of the
    values), measured at 23-24 bytes a cell in float64 (grids 800 and 1600, 16 scenes); its
    controller adds `CONTROL_BYTES_LINK` a link, the link pairs' distances where links keep
    apart (3 x 8 bytes a pair), and `CONTROL_BYTES_SCENE`. A later stage on a grid twice as fine
    (the variants) takes more for the scenes it runs; that is not counted."""
    itemsize = 8 if field_settings.dtype == "float64" else 4
    nlane = field_kernels.NLANE[field_settings.dtype]

    def need(n, nx, ny, nlink):
        groups = -(-n // nlane) * nlane
        per_link = CONTROL_BYTES_LINK + 24 * nlink
        return 3 * groups * nx * ny * itemsize + n * (CONTROL_BYTES_SCENE + nlink * per_link)

    if isinstance(scenes, RandomFields):  # not made yet: every envelope side is at most the longer
        grid = int(scenes.changes.get("grid", 100))
        n = min(chunk, len(scenes))
        return need(n, grid + 1, grid + 1, 12), n, grid + 1, grid + 1
    best = (0, 0, 0, 0)
    for start in range(0, len(scenes), chunk):
        part = scenes[start : start + chunk]
        shapes = np.array([s.grid_shape for s in part])
        nx, ny = (int(v) for v in shapes.max(axis=0))
        got = need(len(part), nx, ny, max(s.nlink for s in part))
        best = max(best, (got, len(part), nx, ny))
    return best


def check_memory(scenes: Sequence, chunk: int, how: Method, field_settings: FieldSettings, device=None):
    """Raise FieldMemoryError where the chunks that run side by side (`chunk_lanes`) would take
    more than half this machine's memory in their first stage (`chunk_bytes`); the message says
    how many scenes a chunk would fit. Nothing is built."""
    need, n, nx, ny = chunk_bytes(scenes, chunk, field_settings)
    most = chunk_lanes(how, field_settings, device)
    lanes = min(most, -(-len(scenes) // chunk))
    limit = memory_limit()
    if need * lanes <= limit:
        return
    side = f" ({lanes} chunks side by side: {need * lanes / 2**30:.1f} GiB)" if lanes > 1 else ""
    fit = int(n * limit / (need * most))  # smaller chunks run `most` side by side
    raise FieldMemoryError(
        f"a chunk of {n} scenes on grids up to {nx} x {ny} needs about {need / 2**30:.1f} GiB{side}, "
        f"more than half this machine's memory ({2 * limit / 2**30:.1f} GiB); "
        + (f"at most about {fit} scenes a chunk fit: use a smaller chunk (--chunk) or grid (--grid)"
           if fit else "use a smaller grid (--grid)")
    )  # fmt: skip


def _make_chunk(items, making: threading.Lock, how, field_settings, device, keep, stop: threading.Event):
    """`run_chunk` of one chunk, its scenes made first while holding `making`; it ends early
    (manip.interrupt.Interrupted) once `stop` is set."""
    with interrupt.bound(stop):
        with making:
            interrupt.check()
            made = make_scenes(items)
        return run_chunk(made, how, field_settings, device=device, keep=keep)


def _local_rows(scenes, chunk, how, field_settings, records, on_chunk, device) -> Iterator[list[dict]]:
    """Each chunk's rows, run in this process (records written, `on_chunk` called), in order:
    `chunk_lanes` chunks at a time, each made and run on a thread of its own (the kernels release
    the GIL), the next one queued behind them. The chunks' scenes are made one chunk at a time
    (`_make_chunk`), beside the other chunks' runs: the generator's launches from two threads at
    once gain nothing (tools/bench_batch.py --generate-only)."""
    keep = records is not None or on_chunk is not None
    lanes = chunk_lanes(how, field_settings, device)
    if lanes > 1:  # one launch thread a chunk; every run is the same on any thread count
        how = method(how.name, {**how.overrides, "threads": 1})
        field_settings = dataclasses.replace(field_settings, threads=1)
    pool = ThreadPoolExecutor(max_workers=lanes, thread_name_prefix="manip-chunk")
    making = threading.Lock()
    stop = threading.Event()  # set on the way out: the chunks still running end within seconds
    pending: collections.deque = collections.deque()
    try:
        batches = _chunks(scenes, chunk)
        for items in itertools.chain(batches, [None]):
            if items is not None:
                job = pool.submit(_make_chunk, items, making, how, field_settings, device, keep, stop)
                pending.append((len(items), job))
            while pending and (items is None or len(pending) > lanes):
                size, future = pending.popleft()
                run, rows = future.result()
                if records is not None:
                    records.mkdir(exist_ok=True)  # made by the first finished chunk: nothing before
                    for sceneid, r in enumerate(run.results):
                        arrays = record_arrays(
                            r,
                            run.settings_json(),
                            int(run.field.iterations[sceneid]),
                            run.field_s / size,
                            run.run_s / size,
                        )
                        save_npz_atomic(records / f"{scene_key(r.scene)}.npz", **arrays)
                if on_chunk is not None:
                    on_chunk(run, run.results)
                yield rows
    finally:  # interrupted: what is queued is dropped, the chunks running end at their next look
        stop.set()
        pool.shutdown(wait=False, cancel_futures=True)


class _NoTable:
    """table_writer's stand-in where no file is asked for."""

    def write(self, rows) -> None:
        pass

    def end(self, info) -> None:
        pass


def evaluate(
    scenes: Iterable[Scene | Callable[[], Scene]],
    out: Path | None,
    how: Method,
    field_settings: FieldSettings | None = None,
    chunk: int = 1000,
    records: Path | None = None,
    total: int | None = None,
    progress: bool = False,
    on_chunk: Callable[[object, Sequence[RunResult]], None] | None = None,
    device: str | None = None,
    client=None,
    metadata: dict | None = None,
    on_rows: Callable[[list[dict]], None] | None = None,
) -> Summary:
    """Run every scene, write the results table (CSV or Parquet, by `out`'s suffix) and the
    records, return the summary.

    `scenes` may hold callables that make a scene (generated fields are made a chunk at a
    time). `on_chunk(run, results)` sees each finished chunk (the viewer uses it). With a
    Dask `client`, the chunks run as tasks on its cluster (manip/batch/distributed.py; `scenes` a
    Sequence, no records or `on_chunk`), the rows the same and in the same order.
    `metadata` joins the settings in a Parquet file's metadata. `on_rows(rows)` sees each chunk's
    rows; `out` None writes no file."""
    field_settings = field_settings or FieldSettings()
    if client is not None and (records is not None or on_chunk is not None):
        raise ValueError("records and on_chunk need the runs in this process, not on a cluster")
    if client is None and isinstance(scenes, Sequence):  # before anything is made or written
        check_memory(scenes, chunk, how, field_settings, device)
    summary = Summary()
    started = time.perf_counter()
    if on_chunk is not None:  # timed apart: a recording's cost is not the runs'
        watched = on_chunk

        def on_chunk(run, results):
            t0 = time.perf_counter()
            try:
                watched(run, results)
            finally:
                summary.recording_s += time.perf_counter() - t0

    meta = {
        "settings": {"field": dataclasses.asdict(field_settings), **how.to_json()},
        "chunk": chunk,
        **(metadata or {}),
    }
    if client is None:
        source = _local_rows(scenes, chunk, how, field_settings, records, on_chunk, device)
    else:
        source = DaskChunks(client, scenes, chunk, how, field_settings, device)
    written = 0
    bar = _progress_bar(total) if progress else None
    writing = table_writer(out, COLUMNS, meta) if out is not None else contextlib.nullcontext(_NoTable())
    with contextlib.ExitStack() as stack, writing as table:
        if bar is not None:
            stack.callback(bar.close)
        try:
            for rows in source:
                with _signals_held():  # a chunk's rows are written whole, or not at all
                    table.write(rows)
                    summary.add(rows)
                    written += 1
                if on_rows is not None:
                    on_rows(rows)
                if bar is not None:
                    bar.update(len(rows))
        except (KeyboardInterrupt, BatchStopped) as err:  # the finished rows are kept and published
            if client is None:
                source.close()  # its chunks still running are told to end (manip/interrupt.py)
            summary.interrupted = True
            summary.stopped = str(err) if isinstance(err, BatchStopped) else ""
            for rows in source.drain(written) if client is not None else ():
                table.write(rows)
                summary.add(rows)
                if on_rows is not None:
                    on_rows(rows)
        finally:
            if client is not None:
                source.close()
        summary.wall_s = time.perf_counter() - started
        rss = {"this process": round(process_peak_rss_mib(), 1)}
        if client is not None and not summary.interrupted:
            rss["workers"] = source.peak_rss_mib()
        table.end(
            {
                "wall_s": summary.wall_s,
                "rows": summary.n,
                "interrupted": summary.interrupted,
                "stopped": summary.stopped,
                "peak_rss_mib": rss,
            }
        )
    return summary


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM, where Python handles them, wait until the block is done; then the
    handler runs (and raises KeyboardInterrupt, as both do here). Off the main thread, a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held = []
    old = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(signum)
        if callable(handler):
            old[signum] = handler
            signal.signal(signum, lambda s, f: held.append((s, f)))
    try:
        yield
    finally:
        for signum, handler in old.items():
            signal.signal(signum, handler)
        for signum, frame in held[:1]:
            old[signum](signum, frame)


def expand_paths(patterns: Sequence[str]) -> list[Path]:
    """Files, folders (their *.toml, sorted), globs and packaged scene names (`example2`, where no
    file of that name exists), in the order given, no duplicates."""
    out: list[Path] = []
    for pattern in patterns:
        p = scene_path(pattern)
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
        elif any(ch in pattern for ch in "*?["):
            found = sorted(Path(x) for x in glob.glob(pattern, recursive=True))
        else:
            found = [p]
        for f in found:
            if f not in out:
                out.append(f)
    return out


def isfinite_row(row: dict) -> bool:
    """True where every numeric cell of a row is finite (NaN or inf never reach a CSV)."""
    for key in ("min_clearance", "tip_error", "route_length", "route_clearance", "route_turning"):
        if not math.isfinite(float(row[key])):
            return False
    return True
