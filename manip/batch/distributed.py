"""Batches on a Dask distributed cluster (`manip batch --scheduler ADDRESS | --workers N`).

Each chunk of a batch is one task. A task carries the chunk's scenes as they are named, not
made: random fields as a `RandomFields` slice (a first seed, a count, the scene changes and the start),
made on the worker; scene files as their parsed Scenes (a few KB each). The worker runs the
chunk through `manip.batch.rows.run_chunk`, the function a local batch runs, and sends back
its rows. The client takes the rows in chunk order and keeps at most `window` chunks
submitted ahead of the first it has not yet handed on, so memory stays bounded however many
scenes there are.

Rows are the same bits as a local run's (`wall_s` aside, a measured time): a chunk's rows
depend on its scenes only, not on the chunk size, the thread count or the process
(tests/test_batch.py, tests/test_distributed.py). When a worker dies, the scheduler runs its
tasks again on another worker (a task is given up, KilledWorker, after it was on
`distributed.scheduler.allowed-failures` dying workers, 3 by default); each chunk's rows are
taken from its one future, once, so none is lost and none doubled.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.util
import logging
import math
import os
import resource
import sys
import time
import uuid
from collections.abc import Iterator, Sequence

from manip.batch.rows import run_chunk

QUIET = logging.CRITICAL
"""Dask's log level here and on LocalCluster workers: a lost worker is handled, not news, and a
worker whose scheduler goes away while the batch stops logs its failed heartbeat as an error
with a traceback"""

LOCAL_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.scheduler.work-stealing": False,
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.tick.interval": "500ms",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Dask settings for a LocalCluster: its statistical profiler (a stack sample every 10 ms),
work stealing (tasks here are alike and few), and its monitors' polling cost CPU that the runs
need; with Dask's defaults an idle 2-worker cluster took 9.5 CPU-s a minute, with these 1.1.
A cluster of one's own (--scheduler) keeps its own settings; docs/distributed.md suggests
the same ones."""


class ClusterError(ValueError):
    """A cluster that cannot be reached or started (str(): the flag and the problem)."""


def available() -> bool:
    return importlib.util.find_spec("distributed") is not None


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the cores this process may use (a container's share)
    except AttributeError:
        return os.cpu_count() or 1


def task_threads(host_threads: int) -> int:
    """Warp threads for a task on a machine whose Dask workers hold `host_threads` threads in
    all: the machine's cores shared between them, at least one each."""
    return max(1, _cores() // max(1, host_threads))


@contextlib.contextmanager
def connect(scheduler: str | None = None, workers: int | None = None, timeout: float = 10.0):
    """A Client of the scheduler at `scheduler`, or of a new LocalCluster of `workers` worker
    processes with one thread each on this machine (each task then has cores / workers Warp
    threads: `_task`); closed (and the cluster stopped) at the
    end. Raises ClusterError where neither can be had."""
    if (scheduler is None) == (workers is None):
        raise ClusterError("give a scheduler address or a worker count, not both")
    if workers is not None and workers < 1:
        raise ClusterError(f"--workers {workers}: must be >= 1")
    if not available():
        flag = "--scheduler" if scheduler is not None else "--workers"
        raise ClusterError(f"{flag}: needs Dask distributed (pip install 'manip[distributed]')")
    import distributed

    logging.getLogger("distributed").setLevel(QUIET)
    if scheduler is not None:
        _probe(scheduler, timeout)
    cluster = None
    try:
        if scheduler is not None:
            client = distributed.Client(scheduler, timeout=timeout, set_as_default=False)
        else:
            import dask

            with dask.config.set(LOCAL_CONFIG):  # read as the scheduler and the nannies start
                cluster = distributed.LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # its HTTP server on a free port, never a clash
                    silence_logs=QUIET,
                )
            client = distributed.Client(cluster, set_as_default=False)
            client.register_plugin(_local_worker_plugin(), name="manip-ignore-sigint")
    except Exception as err:
        if cluster is not None:
            cluster.close()
        what = f"--scheduler {scheduler}" if scheduler is not None else f"--workers {workers}"
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ClusterError(f"{what}: cannot connect ({reason})") from None
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


def _local_worker_plugin():
    """A WorkerPlugin for LocalCluster workers: Ctrl-C at the terminal reaches the whole process
    group, and only this process should answer it (by writing the finished rows and stopping
    the cluster), so the workers ignore SIGINT. (Made here, not at import, so that importing
    this module needs no Dask; Dask sends the class by value.)"""
    import distributed

    class IgnoreSigint(distributed.WorkerPlugin):
        def setup(self, worker) -> None:
            import signal
            import threading

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreSigint()


def _probe(scheduler: str, timeout: float) -> None:
    """Raise ClusterError unless a Dask scheduler answers at `scheduler` (asked for its identity
    on a connection of its own, so that a wrong address costs `timeout` at most and leaves no
    half-made Client behind)."""
    from distributed.comm import connect as comm_connect

    async def identity():
        comm = await comm_connect(scheduler, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    try:
        answer = asyncio.run(identity())
    except (OSError, ValueError) as err:  # a wrong scheme, no port, nobody there
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ClusterError(f"--scheduler {scheduler}: cannot connect ({reason})") from None
    except Exception:  # something else answers, in another protocol
        raise ClusterError(f"--scheduler {scheduler}: what answers there is not a Dask scheduler") from None
    if not (isinstance(answer, dict) and answer.get("type") == "Scheduler"):
        raise ClusterError(f"--scheduler {scheduler}: what answers there is not a Dask scheduler")


def _task(scenes, how, field_settings, device, host_threads=None):
    """On a worker: one chunk's rows, as (columns, rows of values). Where the settings leave the
    thread count open, the task takes this machine's cores divided by the Dask threads on it
    (`host_threads`: host -> threads, as the client last read them from the scheduler)."""
    from manip.quiet import init_warp

    init_warp()  # once a worker: no banner, kernel-cache lines or CUDA driver warning

    _, rows = run_chunk(scenes, _worker_method(how, host_threads), field_settings, device)
    columns = tuple(rows[0]) if rows else ()
    return columns, [tuple(r[c] for c in columns) for r in rows]


def _worker_method(how, host_threads):
    """On a worker: the method `how`, its thread count fixed where it was left open (see `_task`)."""
    if "threads" in how.overrides or not host_threads:
        return how
    from distributed import get_worker
    from distributed.comm import get_address_host

    from manip.method.methods import method

    host = get_address_host(get_worker().address)
    return method(how.name, {**how.overrides, "threads": task_threads(host_threads.get(host, 1))})


def process_peak_rss_mib() -> float:
    """This process's peak resident memory [MiB] (here and, through Client.run, on a worker)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _rows(result) -> list[dict]:
    columns, values = result
    return [dict(zip(columns, v, strict=True)) for v in values]


class BatchStopped(Exception):
    """The cluster can run no more of the batch (a chunk killed its workers, the scheduler is
    gone): the rows finished so far are written, as after an interrupt; str(): what happened."""


class DaskChunks:
    """The rows of `scenes` (a Sequence: a list of Scenes, or a RandomFields) in chunks of
    `chunk`, each run as one task on the client's cluster; iterating gives each chunk's rows
    in chunk order. `window`: most chunks submitted and not yet handed on (default: twice the
    cluster's worker threads, at least 2, read again as workers come and go)."""

    def __init__(
        self,
        client,
        scenes: Sequence,
        chunk: int,
        how,
        field_settings,
        device=None,
        window=None,
        task=None,
    ):
        self.client = client
        self.scenes = scenes
        self.chunk = chunk
        self.nchunk = math.ceil(len(scenes) / chunk)
        self.args = (how, field_settings, device)
        self.fixed_window = window
        self.window, self.workers_read, self.host_threads = 2, -math.inf, {}
        self.task = task or _task
        """what a worker runs: task(scenes, how, field_settings, device, host_threads=...)"""
        self.token = uuid.uuid4().hex[:12]
        self.futures: dict[int, object] = {}
        """submitted chunks whose rows are not yet here: index -> Future"""
        self.done: dict[int, list[dict]] = {}
        """chunks whose rows are here and not yet handed on: index -> rows"""
        self.handed = 0
        """chunks handed on and taken back from (0..handed-1)"""
        self.submitted = 0

    def _window(self) -> int:
        self._read_workers()
        return self.window if self.fixed_window is None else self.fixed_window

    def _read_workers(self) -> None:
        """The cluster's threads, by host, asked of the scheduler every few seconds."""
        now = time.monotonic()
        if now - self.workers_read < 5.0:
            return
        from distributed.comm import get_address_host

        self.host_threads = {}
        for address, nthreads in self.client.nthreads().items():
            host = get_address_host(address)
            self.host_threads[host] = self.host_threads.get(host, 0) + nthreads
        self.window = max(2, 2 * sum(self.host_threads.values()))
        self.workers_read = now

    def _submit_more(self, pending) -> None:
        limit = min(self.nchunk, self.handed + self._window())
        while self.submitted < limit:
            i = self.submitted
            part = self.scenes[i * self.chunk : (i + 1) * self.chunk]
            future = self.client.submit(
                self.task,
                part,
                *self.args,
                host_threads=self.host_threads,
                key=f"manip-chunk-{self.token}-{i:07d}",
                priority=-i,
            )
            self.futures[i] = future
            pending.add(future)
            self.submitted += 1

    def __iter__(self) -> Iterator[list[dict]]:
        import distributed

        if not self.client.nthreads():
            print("manip: the scheduler has no workers yet; waiting for one", file=sys.stderr)
        index = {}
        pending = distributed.as_completed(loop=self.client.loop)
        self._submit_more(pending)
        index.update({f.key: i for i, f in self.futures.items()})
        while self.handed < self.nchunk:
            if self.handed in self.done:
                yield self.done[self.handed]  # kept until the caller is back: drain() may need it
                del self.done[self.handed]
                self.handed += 1
                self._submit_more(pending)
                index.update({f.key: i for i, f in self.futures.items() if f.key not in index})
                continue
            future = next(pending)
            i = index.pop(future.key)
            self.done[i] = _rows(self._result(i, future))
            del self.futures[i]

    def _result(self, i: int, future):
        """A chunk's result. A task's own error is raised as it would be in a local batch; the
        cluster's failing it (KilledWorker: it was on `allowed-failures` workers that died; a
        lost scheduler) is BatchStopped."""
        from distributed import KilledWorker

        try:
            return future.result()
        except Exception as err:
            if future.status == "error" and not isinstance(err, KilledWorker):
                raise
            first, last = i * self.chunk, min(len(self.scenes), (i + 1) * self.chunk) - 1
            raise BatchStopped(
                f"the cluster gave up chunk {i} (scenes {first}..{last}): {type(err).__name__}: "
                f"{str(err).splitlines()[0] if str(err) else ''}"
            ) from None

    def drain(self, written: int) -> list[list[dict]]:
        """After an interrupt: the rows of every finished chunk from index `written` on (the
        chunks before it were written), in chunk order; a gap where a chunk did not finish."""
        out = {i: rows for i, rows in self.done.items() if i >= written}
        for i, future in self.futures.items():
            if i >= written and future.status == "finished":
                with contextlib.suppress(Exception):
                    out[i] = _rows(future.result(timeout=5))
        self.close()
        return [out[i] for i in sorted(out)]

    def peak_rss_mib(self) -> dict[str, float]:
        """Each worker process's peak resident memory so far [MiB], by worker address."""
        return {
            address: round(mib, 1) for address, mib in sorted(self.client.run(process_peak_rss_mib).items())
        }

    def close(self) -> None:
        """Cancel what is still submitted."""
        futures = list(self.futures.values())
        self.futures.clear()
        if futures:
            with contextlib.suppress(Exception):
                self.client.cancel(futures)
