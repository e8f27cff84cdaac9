"""Complete runs per second at batch 1, 100, 1000 and 10,000 random fields, and peak memory.

    python tools/bench_batch.py                 # a few minutes: 10,000 scenes are generated first
    python tools/bench_batch.py --sizes 1,100,1000 --mode paper
    python tools/bench_batch.py --sizes 1000 --ab 3   # static halves and lane view vs the launch
    python tools/bench_batch.py --ab 3 --mode slide-fast --versus slide   # two modes, same scenes
    python tools/bench_batch.py --ab 3 --mode slide-fast --versus slide-fast:freeze=0   # one setting
    python tools/bench_batch.py --ab 3 --mode slide-fast --static   # even split vs shared counter
    python tools/bench_batch.py --sizes 3000 --generate-only   # the generator's rate alone
    python tools/bench_batch.py --sizes 1000 --mode slide-fast --repeat 5   # median, best, CPU
    python tools/bench_batch.py --sizes 1000 --mode slide-fast --self-all   # self-contact all along

Scenes: manip.generate.random_scene(seed), seeds 0.., generated before timing (generation
speed is reported on its own line). Each batch size runs the first N scenes through
`run_scenes` (field + controller + verifier) in chunks of at most 1000, as `manip batch` does;
a batch of 1 is timed over 50 single-scene runs. Speed-up is against batch 1 in the same
command. Peak RSS (ru_maxrss) is read after every size. --self-all: the verifier's self-contact
test keeps testing after a run's first contact (the cost a run that never touches itself pays;
bench_control.py `self_all`).
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import statistics
import time

import warp as wp

from manip.control import MODES, ControlSettings, run_scenes
from manip.generate import random_scene

wp.config.log_level = wp.LOG_WARNING  # no banner or kernel-cache lines


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000,10000")
    ap.add_argument("--mode", default="slide", choices=sorted(MODES))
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
        help="instead: batch 1000, a baseline launch (static halves, lane-view field) and the package's, "
        "interleaved",
    )
    ap.add_argument(
        "--generate-only",
        action="store_true",
        help="only make the scenes (the largest size's count) and print the generation rate",
    )
    ap.add_argument(
        "--static",
        action="store_true",
        help="with --ab: the baseline is the same mode with the threads' even split by count",
    )
    ap.add_argument(
        "--versus",
        metavar="MODE[:KEY=VALUE,...]",
        help="with --ab: the baseline is this mode (same scenes, interleaved), not the halves launch; "
        "KEY=VALUE pairs change its ControlSettings (slide-fast:freeze=0)",
    )
    ap.add_argument(
        "--self-all",
        action="store_true",
        help="the self-contact test keeps testing after a run's first contact",
    )
    args = ap.parse_args(argv)
    hook = self_all if args.self_all else None
    if args.self_all and args.ab:
        ap.error("--self-all is for the sizes table, not --ab")
    if args.versus:
        try:
            baseline = settings_from(args.versus)
        except ValueError as e:
            ap.error(f"--versus {args.versus}: {e}")
    if (args.versus or args.static) and not args.ab:
        ap.error("--versus and --static need --ab ROUNDS")
    if args.versus and args.static:
        ap.error("--versus and --static are two different baselines: give one")
    sizes = [int(x) for x in args.sizes.split(",")]
    t0 = time.perf_counter()
    scenes = [random_scene(seed) for seed in range(max(sizes))]
    gen = time.perf_counter() - t0
    print(f"generated {len(scenes)} scenes in {gen:.1f} s ({len(scenes) / gen:.0f} scenes/s, one thread)")
    if args.generate_only:
        return 0
    control = MODES[args.mode]
    run_scenes(scenes[:2], control)  # compile / warm
    if args.ab and args.versus:
        run_scenes(scenes[:2], baseline)
        arms = [(args.versus, baseline, None), (args.mode, control, None)]
        return interleave(scenes[:1000], arms, args.ab)
    if args.ab and args.static:
        return interleave(scenes[:1000], [("static", control, static), ("dynamic", control, None)], args.ab)
    if args.ab:
        return interleave(scenes[:1000], [("halves", control, halves), ("manip", control, None)], args.ab)
    if args.repeat < 1:
        ap.error("--repeat must be at least 1")
    extra = " best runs/s | CPU core-s per 1000 runs |" if args.repeat > 1 else ""
    print(f"\n| mode | batch | runs/s | speed-up vs batch 1 | reached | peak RSS [MiB] |{extra}")
    print("|---|---|---|---|---|---|" + ("---|---|" if args.repeat > 1 else ""))
    base = None
    for n in sizes:
        rates, cpus = [], []
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.process_time()
            if n == 1:
                count = min(50, len(scenes))
                reached = sum(
                    run_scenes([s], control, on_start=hook).results[0].reached for s in scenes[:count]
                )
            else:
                count, reached = n, 0
                for start in range(0, n, args.chunk):
                    run = run_scenes(scenes[start : min(n, start + args.chunk)], control, on_start=hook)
                    reached += sum(r.reached for r in run.results)
            rates.append(count / (time.perf_counter() - t))
            cpus.append(1000 * (time.process_time() - c) / count)
        rate = statistics.median(rates)
        frac = reached / count
        base = base or rate
        more = f" {max(rates):,.0f} | {statistics.median(cpus):.2f} |" if args.repeat > 1 else ""
        print(
            f"| {args.mode} | {n} | {rate:,.0f} | {rate / base:.1f}x | {100 * frac:.1f} % "
            f"| {rss_mib():.0f} |{more}",
            flush=True,
        )
    return 0


def self_all(ctl, watch) -> None:
    """run_scenes on_start hook: the self-contact test keeps testing after a run's first contact
    (kernels/verify.py Check.self_all); a tree without the test is left as it is."""
    if hasattr(ctl.check, "self_all"):
        ctl.check.self_all = 1


def halves(ctl, watch) -> None:
    """run_scenes on_start hook: a simpler launch as a baseline (every scene in static halves,
    the field read through its lane view); results are the same."""
    ctl.balance = False
    ctl.phi, ctl.phi_nlane = ctl.field.phi_lane, ctl.field.nlane


def settings_from(spec: str) -> ControlSettings:
    """'MODE' or 'MODE:KEY=VALUE,...': a preset, with some of its settings changed (each value
    read as the setting's own type: int, float or bool)."""
    mode, _, changes = spec.partition(":")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r} (one of {', '.join(sorted(MODES))})")
    base = MODES[mode]
    fields = {f.name for f in dataclasses.fields(ControlSettings)}
    values = {}
    for item in filter(None, changes.split(",")):
        key, eq, text = item.partition("=")
        if not eq or key not in fields:
            raise ValueError(f"{item!r} is not KEY=VALUE with KEY a ControlSettings field")
        kind = type(getattr(base, key))
        if kind is bool:
            if text not in ("true", "false"):
                raise ValueError(f"{key} takes true or false, got {text!r}")
            values[key] = text == "true"
        elif kind in (int, float):
            values[key] = kind(text)
        else:
            raise ValueError(f"{key} cannot be set here")
    return dataclasses.replace(base, **values)


def static(ctl, watch) -> None:
    """run_scenes on_start hook: each thread an even share of the running scenes by count,
    instead of taking them from the shared counter (kernels/claim.py); results are the same."""
    ctl.dynamic = False


def interleave(scenes, arms, rounds: int) -> int:
    """Each arm (label, control, on_start hook) on the same scenes, the arms alternating for
    `rounds` rounds (this machine is noisy): runs/s, reach, increments, and the ratio against
    the first arm."""
    rates = {label: [] for label, _, _ in arms}
    stats = {}
    for _ in range(rounds):
        for label, control, hook in arms:
            t = time.perf_counter()
            res = run_scenes(scenes, control, on_start=hook).results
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


if __name__ == "__main__":
    raise SystemExit(main())
