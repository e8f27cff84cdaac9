"""`manip batch` (CONTRACT.md): files, folders, globs and random fields to one CSV; records;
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

from manip.cli import main
from manip.control import MODES, run_scenes
from manip.evaluate import COLUMNS
from manip.generate import random_scene
from manip.record import load_record
from manip.scene import packaged_scene_path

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
    scenes = packaged_scene_path("example1").parent
    args = ["batch", str(scenes), "--method", "paper", "--out", str(out), "--records", str(records)]
    assert main([*args, "--budget", "300"]) == 0
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert summary.startswith("paper: 4 scenes: reached")
    rows = _read(out)
    assert list(rows[0])[: len(CONTRACT_COLUMNS)] == CONTRACT_COLUMNS and list(rows[0]) == COLUMNS
    assert [r["scene"] for r in rows] == ["example1", "example2", "example3", "hairpin_w50_l35"]
    assert sorted(p.name for p in records.iterdir()) == [
        "example1.npz", "example2.npz", "example3.npz", "hairpin.npz",
    ]  # fmt: skip
    for r in rows:
        stem = "hairpin" if r["scene"].startswith("hairpin") else r["scene"]
        rec = load_record(records / f"{stem}.npz")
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


def test_batch_order_and_threads_change_no_bit():
    scenes = [random_scene(s) for s in (0, 1, 2, 10, 31, 33, 60, 66)]  # 10, 31, ...: long stalls
    control = dataclasses.replace(MODES["slide-shake"], budget=900)  # the random push included
    ref = run_scenes(scenes, control, keep=True).results
    perm = np.random.default_rng(1).permutation(len(scenes))
    shuffled = run_scenes(
        [scenes[i] for i in perm], dataclasses.replace(control, threads=1), keep=True
    ).results
    for j, i in enumerate(perm):
        np.testing.assert_array_equal(shuffled[j].angles, ref[i].angles)
        assert shuffled[j].min_clearance == ref[i].min_clearance


@pytest.mark.parametrize("mode", ["paper", "slide", "slide-persist"])
def test_random_fields_never_collide(mode):
    """The enhanced and the paper's method report no collision; re-checked in NumPy. Seed 687
    starts 0.066 from something: slide-persist's net floor is then half that."""
    from manip import geometry

    scenes = [random_scene(s) for s in [687, *range(100, 139)]]
    results = run_scenes(scenes, dataclasses.replace(MODES[mode], budget=1500), keep=True).results
    assert sum(r.collided for r in results) == 0
    for r in results[:10]:
        for t in range(1, len(r.angles), 7):
            assert geometry.chain_collision(r.scene, r.angles[t]) is None


def test_watch_failures_records_exactly_the_failures(tmp_path):
    out, rrd = tmp_path / "r.csv", tmp_path / "w.rrd"
    args = ["batch", "--random", "16", "--method", "paper", "--budget", "300", "--rerun", str(rrd)]
    assert main([*args, "--watch", "failures", "--out", str(out), "--quiet"]) == 0
    rows = _read(out)
    failed = {
        f"{i:05d}_{r['scene']}" for i, r in enumerate(rows) if r["reached"] == "0" or r["collided"] == "1"
    }
    assert failed, "the test needs at least one failure"
    roots = set()
    for chunk in rc.RrdReader(rrd).stream():
        parts = chunk.entity_path.strip("/").split("/")
        if parts[0] == "scenes":
            roots.add(parts[1])
    assert roots == failed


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
    stdout, stderr = proc.communicate(timeout=120)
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
