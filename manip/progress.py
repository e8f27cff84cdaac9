"""Progress of a long run, for a terminal: the stage, its increments and the tip's distance.

A caller (the command line's `manip run`, where stderr is a terminal) installs a reporter with
`reporting(fn)`; the controller calls `tick` after each chunk of increments and the default
method names its stage with `set_stage(name)`. The reporter is called only from the thread that
installed it, once the run has gone `after` seconds, and at most `every` seconds apart, with
(stage, increments, tip distance). Without a reporter a tick costs one attribute read.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable

import numpy as np

SHOW_AFTER = 3.0
"""seconds a run goes before its progress shows [s]"""
EVERY = 0.25
"""the least time between two reports [s]"""

_local = threading.local()
_reporter: dict = {}
"""the installed reporter: fn, thread, started, last, after, every (empty: none)"""


@contextlib.contextmanager
def reporting(fn: Callable[[str, int, float], None], after: float | None = None, every: float | None = None):
    """Report progress to fn(stage, increments, tip_distance) while the block runs on this thread."""
    now = time.perf_counter()
    _reporter.update(
        fn=fn,
        thread=threading.get_ident(),
        started=now,
        last=-float("inf"),
        after=SHOW_AFTER if after is None else after,
        every=EVERY if every is None else every,
    )
    try:
        yield
    finally:
        _reporter.clear()


def set_stage(name: str) -> None:
    """Name the stage this thread's ticks belong to, from now on."""
    _local.stage = name


def tick(ctl) -> None:
    """After a controller's chunk: report the most increments of its running scenes' runs and the
    nearest tip to its goal, where a reporter is due."""
    rep = _reporter
    if not rep or rep["thread"] != threading.get_ident():
        return
    now = time.perf_counter()
    if now - rep["started"] < rep["after"] or now - rep["last"] < rep["every"]:
        return
    rep["last"] = now
    increments = int(ctl.increments.numpy().max())
    rep["fn"](getattr(_local, "stage", ""), increments, float(np.min(ctl.tip_distance())))
