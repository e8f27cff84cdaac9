"""`manip batch --workers N | --scheduler ADDRESS`: chunks as Dask tasks on a LocalCluster of worker
processes (one thread each). Rows equal the local run's, in order; a worker killed mid-batch
loses and doubles no row; SIGTERM keeps the finished rows; bad cluster input is exit 2."""

import csv
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from manip.batch.evaluation import evaluate
from manip.cli import main
from manip.method.methods import PRESETS, method, parse_set
from manip.scene.generate import RandomFields

distributed = pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from manip.batch import distributed as dist  # noqa: E402
from manip.batch.table import read_table  # noqa: E402

NSCENE, CHUNK = 200, 20
CONTROL = method("default", {**parse_set(PRESETS["slide"]), "budget": 400})
"""the `slide` preset (the fast stage's controller at one d_theta a step), 400 increments at most"""
SLIDE = [flag for item in PRESETS["slide"] for flag in ("--set", item)]


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _strip_time(rows):
    return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]


@pytest.fixture(scope="module")
def local_rows(tmp_path_factory):
    """The 200 scenes run in this process: the reference."""
    out = tmp_path_factory.mktemp("local") / "local.csv"
    evaluate(RandomFields(0, NSCENE), out, CONTROL, chunk=50)
    return _read(out)


@pytest.fixture(scope="module")
def client():
    with dist.connect(workers=2) as client:
        yield client


@pytest.mark.slow
def test_cluster_rows_equal_local_rows_in_order(tmp_path, local_rows, client):
    """Scenes made on the workers from (seed, index), one Warp thread per worker (2 here),
    chunks of 20 against chunks of 50 here: every row the same text but the measured time; Parquet from the
    cluster holds the same values and types as the CSV made here."""
    assert sorted(client.nthreads().values()) == [1, 1]
    out = tmp_path / "cluster.csv"
    summary = evaluate(RandomFields(0, NSCENE), out, CONTROL, chunk=CHUNK, client=client)
    rows = _read(out)
    assert [r["scene"] for r in rows] == [f"random_{i:05d}" for i in range(NSCENE)]
    assert _strip_time(rows) == _strip_time(local_rows)
    assert summary.n == NSCENE and not summary.interrupted
    assert 0 < summary.reached < NSCENE  # the comparison covers both outcomes

    pq_out = tmp_path / "cluster.parquet"
    evaluate(RandomFields(0, NSCENE), pq_out, CONTROL, chunk=CHUNK, client=client)
    got, meta = read_table(pq_out)
    ref, _ = read_table(tmp_path / "cluster.csv")
    assert list(got) == list(ref)
    for column in ref:
        if not column.endswith("_s"):
            assert got[column].dtype == ref[column].dtype, column
            np.testing.assert_array_equal(got[column], ref[column], err_msg=column)  # NaN: empty
    assert meta["settings"]["overrides"]["budget"] == 400 and meta["chunk"] == CHUNK


@pytest.mark.slow
def test_workers_share_the_cores(client):
    """Two one-thread workers on this machine: each task runs with cores / 2 Warp threads."""
    source = dist.DaskChunks(client, RandomFields(0, 2), 1, CONTROL, None)
    source._read_workers()
    assert source.host_threads == {"127.0.0.1": 2} and source.window == 4
    how = client.submit(dist._worker_method, CONTROL, source.host_threads).result()
    assert how.stages[0].variants[0].control.threads == max(1, len(os.sched_getaffinity(0)) // 2)
    fixed = method("default", {**CONTROL.overrides, "threads": 3})
    got = client.submit(dist._worker_method, fixed, source.host_threads).result()
    assert got.stages[0].variants[0].control.threads == 3


@pytest.mark.slow
def test_killed_worker_loses_and_doubles_no_row(tmp_path, local_rows, client):
    """SIGKILL to a worker process while it holds a chunk, after the first chunks were written:
    its chunks run again elsewhere and the table is the reference's, row for row."""
    out = tmp_path / "killed.csv"
    pids = client.run(os.getpid)
    killed = {}
    done = threading.Event()

    def kill_when_busy():
        deadline = time.time() + 60
        while time.time() < deadline and not done.is_set():
            tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
            if tmps and tmps[0].read_text().count("\n") > CHUNK:  # a chunk written: mid-batch
                busy = {w: keys for w, keys in client.processing().items() if keys}
                if busy:
                    worker, keys = next(iter(busy.items()))
                    os.kill(pids[worker], signal.SIGKILL)
                    killed.update(worker=worker, keys=keys)
                    return
            time.sleep(0.01)

    killer = threading.Thread(target=kill_when_busy)
    killer.start()
    try:
        evaluate(RandomFields(0, NSCENE), out, CONTROL, chunk=CHUNK, client=client)
    finally:
        done.set()
        killer.join()
    assert killed, "no worker was killed mid-batch"
    rows = _read(out)
    assert _strip_time(rows) == _strip_time(local_rows)
    assert pids[killed["worker"]] not in client.run(os.getpid).values()  # that process is gone
    for key in killed["keys"]:  # each chunk it held went to processing again, on another worker
        starts = [e for e in client.story(key) if e[0] == "scheduler" and e[3] == "processing"]
        assert len(starts) >= 2, key


@pytest.mark.slow
def test_a_chunk_the_cluster_gives_up_stops_the_batch_with_its_finished_rows(tmp_path, local_rows):
    """With allowed-failures 0, the chunk on a killed worker is given up (KilledWorker): the
    batch stops as after an interrupt, its finished rows written, each the reference's."""
    import dask

    out = tmp_path / "stopped.csv"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        with dist.connect(workers=1) as client:
            (pid,) = client.run(os.getpid).values()

            def kill_when_a_chunk_is_written():
                deadline = time.time() + 60
                while time.time() < deadline:
                    tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
                    if tmps and tmps[0].read_text().count("\n") > CHUNK:
                        os.kill(pid, signal.SIGKILL)
                        return
                    time.sleep(0.01)

            killer = threading.Thread(target=kill_when_a_chunk_is_written)
            killer.start()
            summary = evaluate(RandomFields(0, NSCENE), out, CONTROL, chunk=CHUNK, client=client)
            killer.join()
    assert summary.interrupted and summary.stopped.startswith("the cluster gave up chunk ")
    assert "KilledWorker" in summary.stopped and summary.line().startswith("STOPPED after ")
    rows = _read(out)
    assert CHUNK <= len(rows) < NSCENE and len(rows) % CHUNK == 0 and summary.n == len(rows)
    reference = {r["scene"]: r for r in _strip_time(local_rows)}
    index = [int(r["scene"].removeprefix("random_")) for r in rows]
    assert index == sorted(set(index))
    assert all(reference[r["scene"]] == r for r in _strip_time(rows))


def _children(pid: int) -> list[int]:
    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as fh:
            out += [int(x) for x in fh.read().split()]
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.slow
def test_sigterm_keeps_finished_rows_and_stops_the_workers(tmp_path):
    out = tmp_path / "r.csv"
    args = ["--random", "5000", "--workers", "2", "--chunk", "20", "--budget", "400", *SLIDE]
    proc = subprocess.Popen(
        [sys.executable, "-m", "manip", "batch", *args, "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        if tmps and tmps[0].read_text().count("\n") >= 41:
            break
        time.sleep(0.2)
    workers = [p for p in _children(proc.pid) if _alive(p)]
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "INTERRUPTED" in stdout and "Traceback" not in stderr
    assert "Warp" not in stdout + stderr  # the workers start Warp as quietly as the command line
    rows = _read(out)
    assert 40 <= len(rows) < 5000 and len(rows) % 20 == 0
    index = [int(r["scene"].removeprefix("random_")) for r in rows]
    assert index == sorted(set(index))  # in order, none twice
    assert index[:40] == list(range(40))  # the chunks written before the signal
    assert len(workers) >= 2
    time.sleep(1)
    assert not [p for p in workers if _alive(p)]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--workers", "0"], "--workers: must be >= 1"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not both"),
        (["--scheduler", "nonsense"], "--scheduler nonsense: cannot connect"),
        (["--scheduler", "foo://bar:1"], "--scheduler foo://bar:1: cannot connect"),
        (["--workers", "2", "--records", "recs"], "--workers: --records needs the runs in this process"),
        (["--scheduler", "tcp://127.0.0.1:1", "--rerun", "w.rrd"], "--rerun needs the runs in this process"),
    ],
)
def test_bad_cluster_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    assert main(["batch", "--random", "4", "--out", "r.csv", *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("manip: error: ") and message in err and "\n" not in err
    assert list(tmp_path.iterdir()) == []


def test_unreachable_scheduler_is_a_cluster_error():
    t0 = time.perf_counter()
    with pytest.raises(dist.ClusterError, match=r"--scheduler tcp://127.0.0.1:1: cannot connect"):
        with dist.connect(scheduler="tcp://127.0.0.1:1", timeout=0.5):
            pass
    assert time.perf_counter() - t0 < 30  # the probe's timeout, not Dask's retries


def test_chunks_cross_as_seeds_not_scenes():
    """A task's scenes are a RandomFields slice: a few numbers, however many scenes."""
    import pickle

    fields = RandomFields(7, 100_000, {"grid": 60})
    part = fields[40_000:41_000]
    assert isinstance(part, RandomFields) and (part.seed, len(part)) == (40_007, 1000)
    assert len(pickle.dumps(part)) < 300
    assert part[3]().name == fields[40_003]().name == "random_40010"
    assert part[3]().grid_shape == fields[40_003]().grid_shape
