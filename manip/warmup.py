"""Load the Warp kernels a command needs before anything is timed.

Warp compiles each kernel module the first time it is launched and keeps the result in its
kernel cache (``warp.config.kernel_cache_dir``, by default under ``~/.cache/warp``). On an
empty cache the controller's increment alone takes about half a minute to build, so a first
run would otherwise report that compile time as its field and run time. `load_kernels`
builds or loads every module up front, several at once, and calls `on_slow` once if that
takes longer than a cached load ever does (which is when the cache was cold).
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import warp as wp

from manip.kernels import check, control, field, grid, reach, route, start, verify, verify_path, world
from manip.kernels.types import Contact

SLOW_S = 2.0
"""Loading from a warm cache takes about 0.1 s; longer than this means kernels are compiling."""

COMPILE_NOTICE = (
    "compiling the Warp kernels into the kernel cache ({cache}); this happens once per Warp version "
    "and kernel change and takes about a minute on 2 cores"
)
"""What a command says on stderr when `load_kernels` is slow; `{cache}` is the cache folder."""


def kernel_modules(dtype: str = "float64", parts: tuple[str, ...] = ("field", "run")) -> list:
    """The Warp modules behind `parts`: "field" (rasterize, relax, sample), "run" (the increment,
    the exact clearance, the verifier, the environment measure, the planner's reachable sets)."""
    relax = field.relax_kernels(dtype)
    kernels = []
    modules = []
    if "field" in parts:
        kernels += [relax.rasterize, relax.relax_fixed, relax.relax_converge, relax.sample]
        kernels.append(relax.to_scene_major)
        modules.append(wp.get_module(field.__name__))
    if "run" in parts:
        kernels += [control.clearance_kernel(), route.route_kernel(dtype)]
        kernels += [control.increment_kernel(dtype, contact) for contact in Contact]
        modules += [wp.get_module(m.__name__) for m in (verify, verify_path, check, world, reach)]
    return [k.module for k in kernels] + modules


def load_kernels(
    dtype: str = "float64",
    device: str | None = None,
    parts: tuple[str, ...] = ("field", "run"),
    on_slow: Callable[[], None] | None = None,
    slow_s: float = SLOW_S,
) -> None:
    """Compile (or load from the cache) the kernels of `parts` on `device` (None: Warp's default
    device), and the start and random-scene kernels on the CPU, where they run. `on_slow()` is called
    once, from another thread, if this is still going after `slow_s` seconds."""
    timer = threading.Timer(slow_s, on_slow) if on_slow is not None else None
    if timer is not None:
        timer.daemon = True
        timer.start()
    try:
        wp.force_load(device=wp.get_device(device), modules=kernel_modules(dtype, parts))
        if "run" in parts:
            cpu = [wp.get_module(grid.__name__), wp.get_module(start.__name__)]  # starts: host side
            wp.force_load(device="cpu", modules=cpu)
    finally:
        if timer is not None:
            timer.cancel()
