"""Complete runs per second at batch 1, 100, 1000 and 10,000 random fields, and peak memory.

    python tools/bench_batch.py                 # a few minutes: 10,000 scenes are generated first
    python tools/bench_batch.py --sizes 1,100,1000 --method paper
    python tools/bench_batch.py --ab 3 --method settle --versus-method paper   # two methods
    python tools/bench_batch.py --ab 3 --set stages=fast --versus-set freeze=0   # one setting
    python tools/bench_batch.py --sizes 3000 --generate-only   # the generator's rate alone
    python tools/bench_batch.py --sizes 1000 --set stages=fast --repeat 5   # median, best, CPU
    python tools/bench_batch.py --sizes 1000 --set stages=fast --self-all   # self-contact all along
    python tools/bench_batch.py --sizes 10000 --workers 1,2   # `manip batch` here, on 1 and 2 Dask workers
    python tools/bench_batch.py --task-overhead   # Dask's cost per task against a scene's run time

What runs is `manip batch`'s `--method NAME --set KEY=VALUE` (manip.method.methods.method and
parse_set; the presets as such items: docs/presets.md), default the default method. The
controller hook (--self-all) reaches the method's first stage.

Scenes: manip.scene.generate.random_scene(seed), seeds 0.., generated before timing, 250 made
together (RandomFields.scenes, as `manip batch` makes them; the rate is reported on its own
line, and with --generate-only against one scene at a time). Each batch size runs the first N scenes through
`manip.method.methods.solve` (fields + controllers + verifier) in chunks of at most 1000, as `manip
batch` does; a batch of 1 is timed over 50 single-scene runs. Speed-up is against batch 1 in the same
command. Peak RSS (ru_maxrss) is read after every size. --self-all: the verifier's self-contact
test keeps testing after a run's first contact (the cost a run that never touches itself pays;
bench_control.py `self_all`).

--workers W,..: each size runs as `manip batch --random N --out r.parquet` (scenes made inside
the batch, as a user runs it), once in a single process and once on each LocalCluster of W
worker processes (`--workers W`), alternating for --repeat rounds. runs/s is over the batch
(the file's `wall_s`: the first chunk on a fresh worker pays its Warp start) and over the whole
command (Python, Warp and cluster start included); the ratio is against the single process.
CPU s / 1000 runs: every process of the command together (the machine's other tenants move
wall-clock rates more than this); peak RSS: every process's, from the file's metadata.

--task-overhead: Dask's own cost per task on one local worker, tasks that return a chunk's
rows without running anything, with 2 tasks in flight (the client's window for one worker
thread: each task waits on the one before, a full round trip) and with 50 (throughput),
against one scene's run time on one core (the local path, threads=1): the share of a task's
time that goes to Dask at each chunk size, the round trip's taken as an upper bound.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import warp as wp

from manip.method.methods import method, parse_set, solve
from manip.scene.generate import RandomFields, random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000,10000")
    ap.add_argument("--method", default="default", help="the method, as `manip batch --method`")
    ap.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="as `manip batch --set` (repeatable)"
    )
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument(
        "--repeat",
        type=int,
        default=1,
        metavar="R",
        help="time each batch size R times: runs/s is the median, with the best and the process "
        "CPU time (not advanced while another tenant holds the core) beside it",
    )
    ap.add_argument(
        "--ab",
        type=int,
        default=0,
        metavar="ROUNDS",
        help="instead: batch 1000, the baseline (--versus-method / --versus-set) and --method, interleaved",
    )
    ap.add_argument(
        "--generate-only",
        action="store_true",
        help="only make the scenes (the largest size's count) and print the generation rate",
    )
    ap.add_argument(
        "--versus-method",
        metavar="NAME",
        help="with --ab: the baseline is this method (same scenes, interleaved)",
    )
    ap.add_argument(
        "--versus-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="with --ab: the baseline is --versus-method (default --method) with --set and then these items",
    )
    ap.add_argument(
        "--self-all",
        action="store_true",
        help="the self-contact test keeps testing after a run's first contact",
    )
    ap.add_argument(
        "--workers",
        metavar="W,...",
        help="instead: `manip batch` at each size in one process and on W local Dask workers",
    )
    ap.add_argument(
        "--task-overhead",
        action="store_true",
        help="instead: Dask's cost per task against the run time of a chunk, by chunk size",
    )
    args = ap.parse_args(argv)
    hook = self_all if args.self_all else None
    try:
        how = method(args.method, parse_set(args.set))
    except ValueError as e:
        ap.error(str(e))
    versus = args.versus_method is not None or bool(args.versus_set)
    if args.self_all and args.ab:
        ap.error("--self-all is for the sizes table, not --ab")
    if args.workers:
        return distributed_rows(
            [int(x) for x in args.sizes.split(",")],
            [int(x) for x in args.workers.split(",")],
            batch_flags(args.method, args.set),
            args.chunk,
            args.repeat,
        )
    if args.task_overhead:
        return task_overhead(how)
    if versus:
        items = args.set + args.versus_set
        try:
            baseline = method(args.versus_method or args.method, parse_set(items))
        except ValueError as e:
            ap.error(f"--versus-method/--versus-set: {e}")
    if versus and not args.ab:
        ap.error("--versus-method and --versus-set need --ab ROUNDS")
    if args.ab and not versus:
        ap.error("--ab needs a baseline: --versus-method or --versus-set")
    sizes = [int(x) for x in args.sizes.split(",")]
    t0 = time.perf_counter()
    total = max(sizes)
    scenes = [s for c in range(0, total, 250) for s in RandomFields(c, min(250, total - c)).scenes()]
    gen = time.perf_counter() - t0
    print(
        f"generated {len(scenes)} scenes in {gen:.1f} s ({len(scenes) / gen:.0f} scenes/s, one thread,"
        " 250 made together as manip batch makes them)"
    )
    if args.generate_only:
        count = min(len(scenes), 500)
        t0 = time.perf_counter()
        alone = [random_scene(seed) for seed in range(count)]
        one = time.perf_counter() - t0
        assert all(a.text == b.text for a, b in zip(alone, scenes, strict=False))
        print(
            f"one at a time (random_scene): {count} in {one:.1f} s ({count / one:.0f} scenes/s);"
            f" made together {one / count / (gen / len(scenes)):.2f}x as fast, the same files"
        )
        parts = [RandomFields(c, 250) for c in range(0, 1000, 250)]
        t0 = time.perf_counter()
        for part in parts:
            part.scenes()
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        with ThreadPoolExecutor(2) as pool:
            list(pool.map(lambda part: part.scenes(), parts))
        threaded = time.perf_counter() - t0
        print(
            f"1000 made 250 together: one thread {serial:.2f} s, two threads {threaded:.2f} s"
            f" ({threaded / serial:.2f}x the time: why manip batch makes one chunk at a time)"
        )
        return 0
    solve(scenes[:2], how)  # compile / warm
    if args.ab and versus:
        solve(scenes[:2], baseline)
        arms = [(row_name(baseline), baseline, None), (row_name(how), how, None)]
        return interleave(scenes[:1000], arms, args.ab)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    extra = " best runs/s | CPU core-s per 1000 runs |" if args.repeat > 1 else ""
    print(f"\n| method | batch | runs/s | speed-up vs batch 1 | reached | peak RSS [MiB] |{extra}")
    print("|---|---|---|---|---|---|" + ("---|---|" if args.repeat > 1 else ""))
    base = None
    for n in sizes:
        rates, cpus = [], []
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.process_time()
            if n == 1:
                count = min(50, len(scenes))
                reached = sum(solve([s], how, on_start=hook).results[0].reached for s in scenes[:count])
            else:
                count, reached = n, 0
                for start in range(0, n, args.chunk):
                    run = solve(scenes[start : min(n, start + args.chunk)], how, on_start=hook)
                    reached += sum(r.reached for r in run.results)
            rates.append(count / (time.perf_counter() - t))
            cpus.append(1000 * (time.process_time() - c) / count)
        rate = statistics.median(rates)
        frac = reached / count
        base = base or rate
        more = f" {max(rates):,.0f} | {statistics.median(cpus):.2f} |" if args.repeat > 1 else ""
        print(
            f"| {row_name(how)} | {n} | {rate:,.0f} | {rate / base:.1f}x | {100 * frac:.1f} % "
            f"| {rss_mib():.0f} |{more}",
            flush=True,
        )
    return 0


def row_name(how) -> str:
    """A method and its --set items, as a table's row names it."""
    items = [f"{k}={','.join(map(str, v)) if isinstance(v, tuple) else v}" for k, v in how.overrides.items()]
    return " ".join([how.name, *items])


def batch_flags(name: str, items) -> list[str]:
    """`manip batch` flags that run method `name` with --set `items`."""
    return ["--method", name, *(flag for item in items for flag in ("--set", item))]


def self_all(ctl, watch) -> None:
    """solve on_start hook: the self-contact test keeps testing after a run's first contact
    (kernels/verify.py Check.self_all); a tree without the test is left as it is."""
    if hasattr(ctl.check, "self_all"):
        ctl.check.self_all = 1


def interleave(scenes, arms, rounds: int) -> int:
    """Each arm (label, method, on_start hook) on the same scenes, the arms alternating for
    `rounds` rounds (this machine is noisy): runs/s, reach, increments, and the ratio against
    the first arm."""
    rates = {label: [] for label, _, _ in arms}
    stats = {}
    for _ in range(rounds):
        for label, how, hook in arms:
            t = time.perf_counter()
            res = solve(scenes, how, on_start=hook).results
            rates[label].append(len(scenes) / (time.perf_counter() - t))
            stats[label] = (
                sum(r.reached for r in res),
                sum(r.collided for r in res),
                sum(r.increments for r in res),
            )
            print(f"{label}: {rates[label][-1]:.0f} runs/s", flush=True)
    mean = {label: sum(v) / rounds for label, v in rates.items()}
    first = arms[0][0]
    print(f"\n| run | batch | runs/s | reached | collided | increments | runs/s vs {first} |")
    print("|---|---|---|---|---|---|---|")
    for label, _, _ in arms:
        reached, collided, increments = stats[label]
        print(
            f"| {label} | {len(scenes)} | {mean[label]:.0f} | {reached} | {collided} | {increments:,} "
            f"| {mean[label] / mean[first]:.2f}x |"
        )
    return 0


def distributed_rows(sizes, workers, flags: list[str], chunk: int, repeat: int) -> int:
    """`manip batch` at each size: one process against LocalClusters of `workers` processes."""
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    from manip.batch.table import read_table

    arms = [("single process", None)] + [(f"{w} worker{'s' if w > 1 else ''}", w) for w in workers]
    print(
        "\n| path | batch | chunk | runs/s (batch) | vs single | runs/s (command) | CPU s / 1000 runs "
        "| reached | peak RSS MiB |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        got = {label: [] for label, _ in arms}
        for _ in range(repeat):
            for label, w in arms:
                with tempfile.TemporaryDirectory() as tmp:
                    out = Path(tmp) / "r.parquet"
                    cmd = [sys.executable, "-m", "manip", "batch", "--random", str(n), *flags]
                    cmd += ["--chunk", str(chunk), "--out", str(out), "--quiet"]
                    cmd += ["--workers", str(w)] if w else []
                    t, c = time.perf_counter(), _children_cpu()
                    subprocess.run(cmd, check=True, capture_output=True, text=True)
                    whole, cpu = time.perf_counter() - t, _children_cpu() - c
                    columns, meta = read_table(out)
                rss = meta["peak_rss_mib"]
                every = [rss["this process"], *rss.get("workers", {}).values()]
                got[label].append((n / meta["wall_s"], n / whole, int(columns["reached"].sum()), every, cpu))
                print(f"{label}: {n / meta['wall_s']:.1f} runs/s", flush=True)
        base = statistics.median(r[0] for r in got[arms[0][0]])
        for label, _ in arms:
            rate = statistics.median(r[0] for r in got[label])
            whole = statistics.median(r[1] for r in got[label])
            reached = got[label][-1][2]
            every = " + ".join(f"{m:.0f}" for m in got[label][-1][3])
            cpu = statistics.median(1000 * r[4] / n for r in got[label])
            print(
                f"| {label} | {n} | {chunk} | {rate:.1f} | {rate / base:.2f}x | {whole:.1f} | {cpu:.2f} "
                f"| {reached} | {every} |",
                flush=True,
            )
    return 0


def _children_cpu() -> float:
    """CPU seconds of the finished child processes and theirs (a command and its workers)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _echo_task(row, scenes, how, field_settings, device, host_threads=None):
    """A task that runs nothing: `row` once per scene, as a real task returns its rows."""
    columns = tuple(row)
    return columns, [tuple(row[c] for c in columns)] * len(scenes)


def task_overhead(how, chunks=(1, 10, 50, 250, 1000), ntask: int = 200) -> int:
    """Dask's seconds per task (echo tasks, one local worker, the client's ordered window) against
    one scene's run time on one core: the share of a real task's time that Dask takes."""
    import csv
    import functools
    import tempfile
    from pathlib import Path

    from manip.batch import distributed as dist
    from manip.batch.evaluation import evaluate
    from manip.field.potential import FieldSettings
    from manip.scene.generate import RandomFields

    one_core = method(how.name, {**how.overrides, "threads": 1})
    n = 400
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.csv"
        evaluate(RandomFields(0, 2), out, one_core)  # compile / warm
        t = time.perf_counter()
        evaluate(RandomFields(0, n), out, one_core, chunk=200)
        per_scene = (time.perf_counter() - t) / n
        with open(out, newline="") as fh:
            row = next(csv.DictReader(fh))
    where = f"the local path, {n} scenes, threads=1"
    print(f"{row_name(how)}: {per_scene * 1e3:.1f} ms per scene on one core ({where})")
    print(
        "\n| chunk | tasks | Dask ms/task, 2 in flight | 50 in flight | Dask share of a task (2 in flight) |"
    )
    print("|---|---|---|---|---|")
    with dist.connect(workers=1) as client:
        task = functools.partial(_echo_task, row)
        for c in chunks:
            count = min(ntask, max(20, 20000 // c))
            per_task = {}
            for window in (2, 50):
                source = dist.DaskChunks(
                    client, RandomFields(0, c * count), c, one_core, FieldSettings(), window=window, task=task
                )
                t = time.perf_counter()
                rows = sum(len(r) for r in source)
                per_task[window] = (time.perf_counter() - t) / count
                assert rows == c * count
            share = per_task[2] / (per_task[2] + c * per_scene)
            ms = {w: f"{t * 1e3:.2f}" for w, t in per_task.items()}
            print(f"| {c} | {count} | {ms[2]} | {ms[50]} | {100 * share:.2f} % |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
