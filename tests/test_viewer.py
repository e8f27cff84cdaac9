"""Rerun recordings (manip/io/viewer.py), read back with Rerun's own reader, headless."""

import collections
import subprocess
import sys

import rerun.chunk as rc

from manip.cli import main
from manip.io.record import load_record


def _rows(path):
    rows = collections.Counter()
    static = set()
    for chunk in rc.RrdReader(path).stream():
        rows[chunk.entity_path] += chunk.num_rows
        if chunk.is_static:
            static.add(chunk.entity_path)
    return rows, static


def test_recording_has_the_scene_and_one_arm_frame_per_increment(tmp_path):
    rrd, out = tmp_path / "r.rrd", tmp_path / "r.npz"
    assert (
        main(["run", "--set", "stages=fast", "--budget", "120", "--rerun", str(rrd), "--out", str(out)]) == 1
    )
    verify = [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)]
    proc = subprocess.run(verify, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    rows, static = _rows(rrd)
    root = "/scenes/example2"
    for name in ("world/envelope", "world/obstacles", "world/goal", "field", "result"):
        assert f"{root}/{name}" in static, name
    nframe = len(load_record(out)["angles"])  # T + 1: the start and every increment
    assert nframe == 121
    for name in ("arm/links", "arm/joints", "arm/tip", "arm/moved", "scalars/tip_distance", "scalars/margin"):
        assert rows[f"{root}/{name}"] == nframe, name
    assert not any(p.startswith(f"{root}/arm") for p in static)


def test_unwatched_run_imports_no_rerun():
    code = (
        "import sys; from manip.method.methods import preset_control, solve; "
        "from manip.scene.files import load_scene, packaged_scene_path; import dataclasses; "
        "solve([load_scene(packaged_scene_path('example2'))], "
        "dataclasses.replace(preset_control('paper'), budget=5)); "
        "print('rerun' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.strip().splitlines()[-1] == "False", proc.stderr


def test_batch_recording_has_every_increment_and_is_timed_apart(tmp_path, capsys):
    """A watched scene of a batch is sent as columns: one row an increment (the start too) on
    every per-increment entity; the summary gives the recording's time apart from runs/s."""
    import csv

    rrd, out = tmp_path / "b.rrd", tmp_path / "b.csv"
    args = ["batch", "example2", "--set", "stages=fast", "--budget", "150", "--watch", "0"]
    assert main([*args, "--rerun", str(rrd), "--out", str(out), "--quiet"]) == 0
    line = capsys.readouterr().out
    assert "runs/s; recording: " in line and "s (not in runs/s)" in line
    with open(out) as f:
        (row,) = list(csv.DictReader(f))
    rows, static = _rows(rrd)
    root = "/scenes/00000_example2"
    nframe = int(row["increments"]) + 1
    for name in ("arm/links", "arm/joints", "arm/tip", "arm/moved", "scalars/tip_distance", "scalars/margin"):
        assert rows[f"{root}/{name}"] == nframe, name
    assert rows[f"{root}/scalars/clearance"] == nframe - 1  # none at the start
    assert not any(p.startswith(f"{root}/arm") for p in static)


def test_a_moving_scene_s_obstacles_and_walls_are_sent_at_every_step(tmp_path):
    rrd, out = tmp_path / "g.rrd", tmp_path / "g.npz"
    args = ["run", "gate", "--set", "stages=fast", "--budget", "60", "--rerun", str(rrd), "--out", str(out)]
    assert main(args) == 1  # not there yet: the gate opens at t = 4 s, increment 100
    rows, static = _rows(rrd)
    nframe = len(load_record(out)["angles"])
    assert nframe == 61
    for name in ("world/obstacles", "world/walls"):
        path = f"/scenes/gate/{name}"
        assert rows[path] == nframe and path not in static, name
