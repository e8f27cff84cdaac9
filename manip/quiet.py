"""Starting Warp quietly: no banner, no line a kernel module loaded, no CUDA driver warning.

The command line starts Warp through `init_warp` (its `--verbose` asks to hear it), the Python
API on import of manip.api and a Dask worker before its first chunk. Warp writes the CUDA
driver's warning from native code on file descriptor 2, below Python's sys.stderr, so the
start runs with that descriptor sent to the null device.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading

_lock = threading.Lock()
_started = False


@contextlib.contextmanager
def quiet_stderr():
    """Send file descriptor 2 to the null device for a while."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _warp_running() -> bool:
    """Whether this process has already started Warp (then its settings are the caller's)."""
    try:
        from warp._src import context
    except ImportError:  # another Warp layout: take it as not started
        return False
    return getattr(context, "runtime", None) is not None


def init_warp(verbose: bool = False, device: str | None = None) -> None:
    """Start Warp once in this process: quiet unless `verbose` (its start-up and kernel-loading
    messages) or a CUDA `device` asks to hear from it. Where Warp was started before (by the
    caller, or an earlier call), nothing changes."""
    global _started
    with _lock:
        if _started:
            return
        _started = True
        import warp as wp

        if _warp_running():
            return
        wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING  # banner, kernel loads
        if verbose or str(device).startswith("cuda"):
            wp.init()
            return
        with quiet_stderr():
            wp.init()
