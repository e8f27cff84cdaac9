"""`manip batch` (README, Command line): files, folders, globs and random fields to one CSV; records;
determinism across batch size, order and threads; interruption; --watch failures."""

import csv
import dataclasses
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun.chunk as rc

from manip.batch.rows import COLUMNS
from manip.cli import main
from manip.io.record import load_record
from manip.method.methods import preset_control, solve
from manip.scene.files import packaged_scene_path
from manip.scene.generate import random_scene

CONTRACT_COLUMNS = [
    "scene",
    "links",
    "reached",
    "collided",
    "increments",
    "wall_s",
    "min_clearance",
    "tip_error",
]


def _read(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _strip_time(rows):
    return [{k: v for k, v in r.items() if not k.endswith("_s")} for r in rows]


def test_folder_of_scenes_with_records(tmp_path, capsys):
    out, records = tmp_path / "r.csv", tmp_path / "records"
    scenes = tmp_path / "scenes"  # the packaged static scenes, as a folder of files
    scenes.mkdir()
    for name in ("example1", "example2", "example3", "hairpin"):
        (scenes / f"{name}.toml").write_text(packaged_scene_path(name).read_text())
    args = ["batch", str(scenes), "--method", "paper", "--out", str(out), "--records", str(records)]
    assert main([*args, "--budget", "300"]) == 0
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert summary.startswith("paper: 4 scenes: reached without collision ")
    rows = _read(out)
    assert list(rows[0])[: len(CONTRACT_COLUMNS)] == CONTRACT_COLUMNS and list(rows[0]) == COLUMNS
    # the CSV's scene names are the record files' names: the file stems (hairpin.toml's own
    # name is hairpin_w50_l35)
    assert [r["scene"] for r in rows] == ["example1", "example2", "example3", "hairpin"]
    assert sorted(p.name for p in records.iterdir()) == [f"{r['scene']}.npz" for r in rows]
    for r in rows:
        rec = load_record(records / f"{r['scene']}.npz")
        assert int(r["increments"]) + 1 == len(rec["angles"])
        assert int(r["collided"]) == int(rec["collided"])
        for key in ("min_clearance", "tip_error", "route_length", "route_clearance", "route_turning"):
            assert np.isfinite(float(r[key])), key


def test_random_batch_is_reproducible_and_order_free(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    args = [
        "batch",
        "--random",
        "12",
        "--seed",
        "5",
        "--set",
        "stages=fast,persist",
        "--budget",
        "400",
        "--quiet",
    ]
    assert main([*args, "--out", str(a)]) == 0
    assert main([*args, "--out", str(b), "--chunk", "5"]) == 0
    rows_a, rows_b = _strip_time(_read(a)), _strip_time(_read(b))
    assert rows_a == rows_b
    assert [r["scene"] for r in rows_a] == [f"random_{s:05d}" for s in range(5, 17)]


def test_chunks_side_by_side_give_the_rows_of_one_chunk_at_a_time(tmp_path):
    from manip.batch.evaluation import chunk_lanes
    from manip.field.potential import FieldSettings
    from manip.method.methods import method

    assert chunk_lanes(method("default"), FieldSettings(), "cpu") == (os.cpu_count() or 1)
    assert chunk_lanes(method("default", {"threads": 2}), FieldSettings(), "cpu") == 1
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    args = ["batch", "--random", "9", "--seed", "30", "--set", "stages=fast,persist", "--budget", "600"]
    assert main([*args, "--chunk", "2", "--out", str(a), "--quiet"]) == 0  # side by side
    assert main([*args, "--set", "threads=2", "--out", str(b), "--quiet"]) == 0  # one chunk
    rows_a, rows_b = _strip_time(_read(a)), _strip_time(_read(b))
    assert rows_a == rows_b
    assert [r["scene"] for r in rows_a] == [f"random_{s:05d}" for s in range(30, 39)]


def test_batch_order_and_threads_change_no_bit():
    scenes = [random_scene(s) for s in (0, 1, 2, 10, 31, 33, 60, 66)]  # 10, 31, ...: long stalls
    control = dataclasses.replace(preset_control("slide-shake"), budget=900)  # the random push included
    ref = solve(scenes, control, keep=True).results
    perm = np.random.default_rng(1).permutation(len(scenes))
    shuffled = solve([scenes[i] for i in perm], dataclasses.replace(control, threads=1), keep=True).results
    for j, i in enumerate(perm):
        np.testing.assert_array_equal(shuffled[j].angles, ref[i].angles)
        assert shuffled[j].min_clearance == ref[i].min_clearance


@pytest.mark.parametrize("mode", ["paper", "slide", "slide-persist"])
def test_random_fields_never_collide(mode):
    """The enhanced and the paper's method report no collision; re-checked in NumPy. Seed 687
    starts 0.066 from something: slide-persist's net floor is then half that."""
    from manip.scene import geometry

    scenes = [random_scene(s, start="across") for s in [687, *range(100, 139)]]
    results = solve(scenes, dataclasses.replace(preset_control(mode), budget=1500), keep=True).results
    assert sum(r.collided for r in results) == 0
    for r in results[:10]:
        for t in range(1, len(r.angles), 7):
            assert geometry.chain_collision(r.scene, r.angles[t]) is None


@pytest.mark.slow
def test_watch_failures_records_exactly_the_failures(tmp_path):
    out, rrd = tmp_path / "r.csv", tmp_path / "w.rrd"
    args = ["batch", "--random", "6", "--method", "paper", "--budget", "400", "--rerun", str(rrd)]
    assert main([*args, "--watch", "failures", "--out", str(out), "--quiet"]) == 0
    rows = _read(out)
    failed = {
        f"{i:05d}_{r['scene']}" for i, r in enumerate(rows) if r["reached"] == "0" or r["collided"] == "1"
    }
    assert failed and len(failed) < len(rows), "the test needs a failure and a success"
    roots = set()
    for chunk in rc.RrdReader(rrd).stream():
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] == "scenes":
            roots.add(parts[1])
    assert roots == failed


@pytest.mark.slow
def test_interrupted_batch_keeps_complete_rows(tmp_path):
    out = tmp_path / "r.csv"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "manip",
            "batch",
            "--random",
            "5000",
            "--chunk",
            "20",
            "--out",
            str(out),
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        tmps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        if tmps and tmps[0].read_text().count("\n") >= 21:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    try:
        stdout, stderr = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
        raise AssertionError(f"running 120 s after SIGTERM; stdout {stdout!r}; stderr {stderr!r}") from None
    assert proc.returncode == 130, stderr
    assert "INTERRUPTED" in stdout and "Traceback" not in stderr
    rows = _read(out)
    assert 20 <= len(rows) < 5000 and len(rows) % 20 == 0
    assert all(len(r) == len(COLUMNS) and None not in r.values() for r in rows)
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]
    assert os.path.getsize(out) > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (["batch", "--out", "{tmp}/r.csv"], "give scene files, folders or globs, or --random N"),
        (["batch", "x.toml", "--random", "3", "--out", "{tmp}/r.csv"], "not both"),
        (["batch", "{tmp}/none/*.toml", "--out", "{tmp}/r.csv"], "no scene files match"),
        (["batch", "--random", "3", "--out", "{tmp}/r.txt"], "must end in .csv"),
        (["batch", "--random", "3", "--chunk", "0", "--out", "{tmp}/r.csv"], "--chunk"),
        (["batch", "--random", "x", "--out", "{tmp}/r.csv"], "--random"),
        (["batch", "--random", "0", "--out", "{tmp}/r.csv"], "argument --random: must be >= 1, got 0"),
        (["batch", "--random", "-3", "--out", "{tmp}/r.csv"], "argument --random: must be >= 1, got -3"),
        (
            ["batch", "--random", "3", "--chunk", "-1", "--out", "{tmp}/r.csv"],
            "--chunk: must be >= 1, got -1",
        ),
        (["batch", "--random", "2", "--grid", "5000", "--out", "{tmp}/r.csv"], "--grid 5000: must satisfy"),
        (["batch", "example9", "--out", "{tmp}/r.csv"], "example9: no such file"),
        (
            ["batch", "--random", "3", "--watch", ",", "--rerun", "{tmp}/w.rrd", "--out", "{tmp}/r.csv"],
            "--watch",
        ),
    ],
)
def test_bad_batch_command_line(tmp_path, capsys, args, needle):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_one_bad_file_among_many_stops_before_anything_runs(tmp_path, capsys):
    good = packaged_scene_path("example2").read_text()
    (tmp_path / "a.toml").write_text(good)
    (tmp_path / "b.toml").write_text(good.replace("grid = 100", "grid = -3"))
    out = tmp_path / "out" / "r.csv"
    out.parent.mkdir()
    assert main(["batch", str(tmp_path), "--out", str(out)]) == 2
    assert "b.toml: field.grid" in capsys.readouterr().err
    assert list(out.parent.iterdir()) == []


def test_packaged_names_from_any_folder_and_empty_cells_for_no_collision(tmp_path, monkeypatch, capsys):
    """`manip batch example2 r1.toml` in a folder with no scenes/: a packaged name is found as
    `manip run` finds it; collided_at is the first touching increment where the verifier flagged
    one and an empty cell where it flagged none (settling alone: example2 collides, random
    field 1 is reached cleanly)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r1.toml").write_text(random_scene(1).text)
    assert main(["batch", "example2", "r1.toml", "--settle-only", "--out", "r.csv", "--quiet"]) == 0
    rows = {r["scene"]: r for r in _read(tmp_path / "r.csv")}
    assert list(rows) == ["example2", "r1"]
    assert rows["example2"]["collided"] == "1" and int(rows["example2"]["collided_at"]) >= 1
    assert rows["r1"]["collided"] == "0" and rows["r1"]["collided_at"] == ""
    assert rows["r1"]["reached"] == "1"
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert ": 2 scenes: reached without collision 1 (50.0 %), collided 1; not reached: stalled 0," in summary


def test_summary_counts_each_outcome_apart():
    """A run that reached but collided counts as collided, never as reached."""
    from manip.batch.evaluation import Summary

    summary = Summary()
    rows = [
        {"reached": int(reached), "collided": int(collided), "status": status, "increments": 10}
        for reached, collided, status in [
            (True, False, "reached"), (True, False, "reached"), (True, True, "reached"),
            (False, True, "stalled"), (False, False, "stalled"), (False, False, "frozen"),
            (False, False, "budget"), (False, False, "unreachable"),
        ]
    ]  # fmt: skip
    summary.add(rows[:3])
    summary.add(rows[3:])
    summary.wall_s = 2.0
    assert summary.n == 8 and summary.reached == 2 and summary.collided == 2
    assert summary.line() == (
        "8 scenes: reached without collision 2 (25.0 %), collided 2; not reached: stalled 1, frozen 1, "
        "budget 1, unreachable 1, infeasible 0, no direction 0, no start 0; median increments (reached) 10, "
        "4 runs/s"
    )


def test_progress_bar_counts_runs(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    out = tmp_path / "r.csv"
    assert (
        main(["batch", "--random", "3", "--settle-only", "--budget", "20", "--chunk", "2", "--out", str(out)])
        == 0
    )
    err = capsys.readouterr().err
    assert "3/3" in err and "run/s" in err, err


def test_field_bytes_do_not_wrap_at_the_largest_grid():
    """250 scenes on 4097 x 4097 grids: 64 GiB, past what int32 arithmetic can hold."""
    from manip.field.potential import field_bytes
    from manip.scene.arrays import SceneBatch
    from manip.scene.files import MAX_GRID

    scene = random_scene(0).replace(grid=MAX_GRID)
    nx, ny = scene.grid_shape
    ngroup = -(-250 // 8)
    assert field_bytes(SceneBatch([scene] * 250), "float64") == 2 * ngroup * nx * ny * 8 * 8 > 2**32


@pytest.mark.slow
def test_memory_guard_refuses_the_largest_grid_before_allocating(tmp_path, capsys):
    """`manip batch --random 1000 --grid 4096` at its real size: exit 2, one line, nothing written
    (the first chunk's 250 fields need about 64 GiB; the guard allows half the machine's memory)."""
    from manip.field.potential import memory_limit

    if memory_limit() >= 64 * 2**30:
        pytest.skip("this machine has the memory for it")
    out, records = tmp_path / "r.csv", tmp_path / "records"
    args = ["batch", "--random", "1000", "--grid", "4096", "--out", str(out), "--records", str(records)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "GiB" in err and "--chunk" in err, err
    assert list(tmp_path.iterdir()) == []


TIGHT = """name = "tight"
[envelope]
size = [100.0, 100.0]
[arm]
base = [50.0, 50.0]
links = [60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
[goal]
position = [20.0, 20.0]
"""
"""eight links of 60 from the middle of a 100 x 100 envelope: no fold of them fits, so no
collision-free default start can be laid"""


def test_a_scene_with_no_start_is_a_row_and_the_batch_goes_on(tmp_path, capsys):
    from manip.control.start import no_start
    from manip.scene.files import load_scene

    tight = tmp_path / "tight.toml"
    tight.write_text(TIGHT)
    out = tmp_path / "r.csv"
    assert main(["batch", str(tight), "example1", "--out", str(out), "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert "reached without collision 1 (50.0 %)" in summary and "no start 1;" in summary
    first, second = _read(out)
    assert first["scene"] == "tight" and first["status"] == "no start"
    assert (first["reached"], first["collided"], first["increments"]) == ("0", "0", "0")
    assert first["tip_error"] == first["min_clearance"] == first["collided_at"] == ""
    assert first["self_collided"] == "0" and first["stage"] == "fast"
    assert second["scene"] == "example1" and second["reached"] == "1"
    assert main(["report", str(out)]) == 0
    report = capsys.readouterr().out
    assert "status: no start 1, reached 1" in report and "no start: 1 scenes" in report
    # one scene on its own is bad input: exit 2, the start's message, nothing written
    rrd = tmp_path / "t.rrd"
    assert main(["run", str(tight), "--rerun", str(rrd)]) == 2
    assert capsys.readouterr().err.strip() == f"manip: error: {no_start(load_scene(tight))}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.csv", "tight.toml"]


@pytest.mark.slow
@pytest.mark.parametrize("what", ["generation", "stages"])
def test_sigterm_ends_a_large_chunk_within_seconds(tmp_path, what):
    """One chunk of 10,000 random fields (SIGTERM while they are made), or of 200 copies of
    Example 3 read from files (while the stages run): the batch ends soon after, exit 130, with
    the rows it finished (here none) and nothing left half-written. The bound is generous: a
    behaviour check, not a benchmark (a chunk ran on for minutes before)."""
    out = tmp_path / "gen.csv"
    if what == "generation":
        scenes = ["--random", "10000", "--chunk", "10000"]
    else:
        text = packaged_scene_path("example3").read_text()
        folder = tmp_path / "scenes"
        folder.mkdir()
        for k in range(200):
            (folder / f"e{k:03d}.toml").write_text(text)
        scenes = [str(folder), "--chunk", "200"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "manip", "batch", *scenes, "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 60
    while time.time() < deadline and not any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
        time.sleep(0.1)  # the table's temporary file: the batch has started
    time.sleep(4.0)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    sent = time.time()
    try:
        stdout, stderr = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        stdout, stderr = proc.communicate()
        raise AssertionError(f"running 20 s after SIGTERM; stderr {stderr!r}") from None
    assert proc.returncode == 130, stderr
    assert "INTERRUPTED" in stdout and "Traceback" not in stderr, stderr
    assert time.time() - sent < 20
    assert out.exists() and not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_memory_guard_counts_the_chunk_before_anything_is_made(tmp_path, capsys):
    """One chunk of 200,000 random fields on grids of 2000: refused at once (no scene made),
    exit 2, one line naming both flags, nothing written. A chunk of files is counted from the
    files' own grids: two examples in one chunk refused where the limit is set below them."""
    out = tmp_path / "g.csv"
    args = ["batch", "--random", "200000", "--chunk", "200000", "--grid", "2000", "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("manip: error: --chunk 200000 --grid 2000: a chunk of 200000 scenes on grids")
    assert "GiB" in err and "scenes a chunk fit" in err
    assert list(tmp_path.iterdir()) == []


def test_memory_guard_counts_chunks_side_by_side(monkeypatch):
    from manip.batch import evaluation
    from manip.field.potential import FieldMemoryError, FieldSettings
    from manip.method.methods import method
    from manip.scene.files import load_scene
    from manip.scene.generate import RandomFields

    how, fs = method("default"), FieldSettings()
    scenes = [load_scene(packaged_scene_path(n)) for n in ("example1", "example2", "example3")]
    need, n, nx, ny = evaluation.chunk_bytes(scenes, 2, fs)
    assert n == 2 and (nx, ny) == tuple(np.max([s.grid_shape for s in scenes[:2]], axis=0))
    assert need > 3 * 8 * 8 * nx * ny  # 8 lanes of three arrays of float64 cells at least
    monkeypatch.setattr(evaluation, "chunk_lanes", lambda *a: 2)
    monkeypatch.setattr(evaluation, "memory_limit", lambda: int(1.5 * need))
    evaluation.check_memory(scenes, 3, how, fs)  # one chunk of 3: fits
    with pytest.raises(FieldMemoryError, match="2 chunks side by side"):
        evaluation.check_memory(scenes, 2, how, fs)  # two chunks at once: do not
    grid = RandomFields(0, 10, {"grid": 300})
    need, n, nx, ny = evaluation.chunk_bytes(grid, 4, fs)
    assert (n, nx, ny) == (4, 301, 301)
