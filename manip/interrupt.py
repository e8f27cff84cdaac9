"""The interrupt flag: Ctrl-C or SIGTERM ends a batch within a few seconds, whatever its chunk.

Python runs signal handlers on the main thread only, while a batch's chunks run on threads of
their own (manip/batch/evaluation.py). Each batch has its own flag (a threading.Event), bound to the
threads that run its chunks (`bound`); on KeyboardInterrupt (the command line raises it for
SIGTERM too) the batch sets it. The loops that can run long on those threads (scene generation
a block of seeds at a time, every controller's chunk of increments, the stages' loops over
scenes) call `check`, which raises `Interrupted` once their thread's flag is set, so the chunks
end and the process can exit with the rows finished so far. On a thread with no flag bound
(the main thread, where KeyboardInterrupt arrives itself) `check` does nothing.
"""

from __future__ import annotations

import contextlib
import threading

_local = threading.local()


class Interrupted(KeyboardInterrupt):
    """A run ended early because its batch's interrupt flag is set (handled as a KeyboardInterrupt)."""


@contextlib.contextmanager
def bound(flag: threading.Event):
    """`check` on this thread looks at `flag` while the block runs."""
    before = getattr(_local, "flag", None)
    _local.flag = flag
    try:
        yield
    finally:
        _local.flag = before


def check() -> None:
    """Raise Interrupted where this thread's flag is set."""
    flag = getattr(_local, "flag", None)
    if flag is not None and flag.is_set():
        raise Interrupted("interrupted")
