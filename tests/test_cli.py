"""The command line (CONTRACT.md): `manip run`, `manip field`, and bad input's one message and exit 2."""

import json
import subprocess
import sys

import numpy as np
import pytest

from manip.cli import main
from manip.record import load_record
from manip.scene import packaged_scene_path


def test_field_writes_the_contract_keys(tmp_path, capsys):
    out = tmp_path / "f.npz"
    assert main(["field", str(packaged_scene_path("example2")), "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("example2: field 65 x 101, 7 alternating Gauss-Seidel sweeps")
    with np.load(out) as d:
        assert d["phi"].shape == (65, 101) and d["phi"].dtype == np.float64
        assert d["fixed"].shape == (65, 101) and d["fixed"].dtype == bool
        assert d["spacing"].shape == () and float(d["spacing"]) == 9.5
        assert d["origin"].shape == (2,) and (d["origin"] == 0).all()
        assert (d["phi"][d["fixed"]] <= 0).all() and d["phi"].min() == -(2.0**126)
    assert [p.name for p in tmp_path.iterdir()] == ["f.npz"]  # no temporary left behind


def test_field_default_scene_and_converge(tmp_path, capsys):
    out = tmp_path / "f.npz"
    assert main(["field", "--converge", "--out", str(out)]) == 0
    assert "converged in" in capsys.readouterr().out
    with np.load(out) as d:
        assert bool(d["converged"]) and int(d["iterations"]) > 7


def test_field_overrides_and_float32(tmp_path):
    out = tmp_path / "f.npz"
    args = ["field", "--iterations", "3", "--grid", "50", "--dtype", "float32", "--out", str(out)]
    assert main(args) == 0
    with np.load(out) as d:
        assert d["phi"].shape == (33, 51) and int(d["iterations"]) == 3


@pytest.mark.parametrize(
    "args, needle",
    [
        (["field", "missing.toml", "--out", "{tmp}/f.npz"], "missing.toml: no such file"),
        (["field", "--out", "{tmp}/nofolder/f.npz"], "does not exist"),
        (["field", "--out", "{tmp}/f.txt"], "must end in .npz"),
        (["field", "--iterations", "-2", "--out", "{tmp}/f.npz"], "--iterations"),
        (["field", "--iterations", "x", "--out", "{tmp}/f.npz"], "--iterations"),
        (["field", "--grid", "1", "--out", "{tmp}/f.npz"], "field.grid"),
        (["field", "--dtype", "float16", "--out", "{tmp}/f.npz"], "--dtype"),
        (["field", "--device", "cuda:9", "--out", "{tmp}/f.npz"], "--device cuda:9"),
        (["field", "--out", "{tmp}/f.npz", "--frobnicate"], "unrecognized arguments"),
        (["launch"], "invalid choice"),
        (["run", "--step", "-1"], "--step: must be a finite number > 0"),
        (["run", "--step", "nan"], "--step"),
        (["run", "--budget", "x"], "--budget"),
        (["run", "--budget", "0"], "--budget: must be >= 1"),
        (["run", "--method", "fly"], "--method"),
        (["run", "--mode", "slide"], "unrecognized arguments"),
        (["run", "--set", "stride"], "--set 'stride': expected KEY=VALUE"),
        (["run", "--set", "warp=9"], "--set warp: unknown setting"),
        (["run", "--set", "stall=soon"], "--set stall=soon: not a valid int"),
        (["run", "--set", "stride=99"], "stride must be a number in [1, 16]"),
        (["run", "--set", "stages=fast,guess"], "--set stages=fast,guess"),
        (["run", "--method", "paper", "--set", "stages=fast"], "only the default method has stages"),
        (["run", "--method", "paper", "--settle-only"], "--settle-only: conflicts with --method paper"),
        (["run", "--out", "{tmp}/r.csv"], "must end in .npz"),
        (["run", "--out", "{tmp}/no/r.npz"], "does not exist"),
        (["run", "--rerun", "{tmp}/r.npz"], "r.npz: must end in .rrd"),
        (["run", "missing.toml"], "missing.toml: no such file"),
        (["run", "--control-points", "0"], "control.control_points"),
    ],
)
def test_bad_command_line(tmp_path, capsys, args, needle):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_bad_scene_file_from_the_shell(tmp_path):
    """A real process: exit 2, one line on stderr, no traceback, nothing written."""
    bad = tmp_path / "bad.toml"
    good = packaged_scene_path("example2").read_text()
    bad.write_text(good.replace("size = [600.0, 950.0]", "size = [600.0, -950.0]"))
    out = tmp_path / "f.npz"
    proc = subprocess.run(
        [sys.executable, "-m", "manip", "field", str(bad), "--out", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    errors = [line for line in proc.stderr.splitlines() if line.startswith("manip")]
    assert errors == [f"manip: error: {bad}: envelope.size: must be positive, got [600.0, -950.0]"]
    assert "Traceback" not in proc.stderr and not out.exists()


CONTRACT_RECORD = {
    "angles": (np.float64, 2),
    "joints": (np.float64, 3),
    "reached": (np.bool_, 0),
    "collided": (np.bool_, 0),
    "scene": (np.str_, 0),
    "settings": (np.str_, 0),
}


def test_run_default_scene_writes_a_contract_record(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["run", "--method", "paper", "--out", str(out), "--budget", "300"]) == 1  # not reached
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("example2: paper: budget after 300") and "-> " in line
    with np.load(out) as d:
        for key, (dtype, ndim) in CONTRACT_RECORD.items():
            assert d[key].ndim == ndim and d[key].dtype.type == dtype, key
        t1, n = d["angles"].shape
        assert n == 6 and t1 == int(d["increments"]) + 1 <= 301
        assert d["joints"].shape == (t1, 7, 2)
        np.testing.assert_allclose(d["joints"][:, 0], np.broadcast_to([400.0, 50.0], (t1, 2)))
        assert "[[obstacle]]" in str(d["scene"])
        settings = json.loads(str(d["settings"]))
        assert settings["method"] == "paper" and settings["field"]["converge"] is False
        assert settings["stages"][0]["variants"][0]["control"]["mode"] == "paper"
        assert str(d["method"]) == "paper" and str(d["stage"]) == "paper"
        assert not bool(d["collided"])
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]


def test_run_settle_only_and_overrides(tmp_path, capsys):
    out = tmp_path / "r.npz"
    args = ["run", "--settle-only", "--iterations", "100", "--step", "0.01", "--budget", "200"]
    args += ["--out", str(out)]
    assert main(args) == 1  # settling alone does not reach Example 2 in 200 increments
    assert ": settle: " in capsys.readouterr().out
    with np.load(out) as d:
        text = str(d["scene"])
        assert "iterations = 7" in text  # the file as given; what ran is in settings
        assert json.loads(str(d["settings"]))["method"] == "settle"
        assert int(d["field_iterations"]) == 100
        steps = np.abs(np.diff(d["angles"], axis=0))
        assert steps.max() == pytest.approx(0.01)


def test_run_rerun_recording_verifies(tmp_path, capsys):
    rrd = tmp_path / "r.rrd"
    assert main(["run", "--method", "paper", "--rerun", str(rrd), "--budget", "50"]) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["r.rrd"]
    verify = [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)]
    proc = subprocess.run(verify, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_rerunning_onto_the_same_output_replaces_it(tmp_path, capsys):
    out = tmp_path / "r.npz"
    assert main(["run", "--method", "paper", "--budget", "30", "--out", str(out)]) == 1
    first = load_record(out)
    assert main(["run", "--method", "paper", "--budget", "60", "--out", str(out)]) == 1
    second = load_record(out)
    assert len(first["angles"]) == 31 and len(second["angles"]) == 61
    assert [p.name for p in tmp_path.iterdir()] == ["r.npz"]


def test_run_default_says_which_stage_reached_and_records_it(tmp_path, capsys):
    """A random field the fast and persistent passes miss (seed 244): `manip run` says which
    stage and field variant reached, the record says so too, and its replayed frames make a valid
    recording."""
    from manip.generate import random_scene

    scene = tmp_path / "s244.toml"
    scene.write_text(random_scene(244).text)
    out, rrd = tmp_path / "r.npz", tmp_path / "r.rrd"
    assert main(["run", str(scene), "--out", str(out), "--rerun", str(rrd)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert ": default (variants stage, " in line and ": reached after " in line and "no collision" in line
    with np.load(out) as d:
        assert str(d["stage"]) == "variants" and str(d["planned"]) in line and str(d["planned"])
        assert bool(d["reached"]) and not bool(d["collided"]) and str(d["method"]) == "default"
        settings = json.loads(str(d["settings"]))
        assert [st["name"] for st in settings["stages"]] == ["fast", "persist", "variants"]
        stage_s = json.loads(str(d["stage_s"]))
        assert set(stage_s) == {"fast", "persist", "variants"}
    verify = [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)]
    proc = subprocess.run(verify, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
