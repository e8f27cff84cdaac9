"""The command line (README): `manip run`, `manip field`, and bad input's one message and exit 2."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from manip.cli import main
from manip.io.record import load_record
from manip.scene.files import GOAL_VALUE, packaged_scene_path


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
        assert (d["phi"][d["fixed"]] <= 0).all() and d["phi"].min() == GOAL_VALUE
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
        (["field", "--grid", "1", "--out", "{tmp}/f.npz"], "--grid 1: must satisfy 2 <= grid"),
        (
            ["field", "--grid", "100000", "--out", "{tmp}/f.npz"],
            "--grid 100000: must satisfy 2 <= grid <= 4096",
        ),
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
        (["run", "--control-points", "0"], "--control-points 0: must satisfy 1 <= control_points"),
        (["run", "--grid", "5000"], "--grid 5000: must satisfy 2 <= grid <= 4096"),
        (["run", "--step", "0.9"], "--step 0.9: must lie in (0, 0.5] rad"),
        (["run", "--grid", "-1"], "--grid -1: must satisfy 2 <= grid <= 4096"),  # one bound, one message
        (["run", "--budget", "-2"], "--budget: must be >= 1, got -2"),
        (["run", "--set", "step=abc"], "--set step: a scene setting, not a controller one; use --step abc"),
        (["run", "--set", "grid=200"], "use --grid 200"),
        (["run", "--set", "iterations=9"], "use --iterations 9"),
        (["run", "--set", "control_points=3"], "use --control-points 3"),
        (["run", "--set", "margin=1"], "give it in the scene file (control.margin)"),
        (["run", "exampel2"], "exampel2: no such file; did you mean example2?"),
        (["run", "example9.toml"], "did you mean example1, example2 or example3?"),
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


def test_a_start_that_crosses_itself_is_refused(tmp_path, capsys):
    """manip run on a scene whose arm.initial crosses itself: exit 2, one line naming the file,
    arm.initial and the two links, nothing written."""
    path = tmp_path / "crossing.toml"
    path.write_text(
        "[envelope]\nsize = [100.0, 80.0]\n[arm]\nbase = [10.0, 10.0]\nlinks = [8.0, 3.0, 8.0, 6.0]\n"
        "initial = [0.0, 1.5707963267948966, 3.141592653589793, -1.27]\n[goal]\nposition = [90.0, 70.0]\n"
    )
    out = tmp_path / "r.npz"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    problem = "the initial configuration crosses itself: links 0 and 3 touch"
    assert err == f"manip: error: {path}: arm.initial: {problem}"
    assert not out.exists()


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
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.endswith(f" -> recording {rrd}"), line  # says where the recording went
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


@pytest.mark.slow
def test_run_default_says_which_stage_reached_and_records_it(tmp_path, capsys):
    """A random field the fast and persistent passes miss (seed 155 from the "across" fold):
    `manip run` says which stage and field variant reached, the record says so too, and its
    replayed frames make a valid recording."""
    from manip.scene.generate import random_scene

    scene = tmp_path / "s155.toml"
    scene.write_text(random_scene(155, start="across").text)
    out, rrd = tmp_path / "r.npz", tmp_path / "r.rrd"
    assert main(["run", str(scene), "--out", str(out), "--rerun", str(rrd)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert ": default (variants stage, " in line and ": reached after " in line and "no collision" in line
    with np.load(out) as d:
        assert str(d["stage"]) == "variants" and str(d["planned"]) in line and str(d["planned"])
        assert bool(d["reached"]) and not bool(d["collided"]) and str(d["method"]) == "default"
        settings = json.loads(str(d["settings"]))
        names = [st["name"] for st in settings["stages"]]
        assert names == ["fast", "shape", "persist", "sweep", "variants", "plan", "rail"]
        stage_s = json.loads(str(d["stage_s"]))
        assert set(stage_s) == {"fast", "shape", "persist", "variants"}
    verify = [sys.executable, "-m", "rerun", "rrd", "verify", str(rrd)]
    proc = subprocess.run(verify, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_run_says_where_both_outputs_went(tmp_path, capsys):
    """Settling alone reaches random field 1 cleanly."""
    from manip.scene.generate import random_scene

    scene, out, rrd = tmp_path / "r1.toml", tmp_path / "r.npz", tmp_path / "r.rrd"
    scene.write_text(random_scene(1).text)
    assert main(["run", str(scene), "--settle-only", "--out", str(out), "--rerun", str(rrd)]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.endswith(f" -> {out}, recording {rrd}") and ": reached after " in line, line
    assert out.exists() and rrd.exists()


@pytest.mark.parametrize("command", [["run"], ["batch", "--random", "2", "--out", "{tmp}/r.csv"]])
def test_spawn_without_a_display_fails_at_once(tmp_path, capsys, monkeypatch, command):
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    args = [a.replace("{tmp}", str(tmp_path)) for a in [*command, "--spawn"]]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("manip: error: --spawn: no display"), err
    assert "--rerun FILE.rrd" in err and "rerun --serve-web FILE.rrd" in err
    assert list(tmp_path.iterdir()) == []


def test_help_describes_the_tool_and_every_command(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "CONTRACT" not in text and "snake arms" in text
    for command in ("run", "batch", "field"):
        assert f"    {command} " in text, command  # listed with its one-line help
        with pytest.raises(SystemExit):
            main([command, "--help"])
        sub = capsys.readouterr().out
        example = sub.rsplit("\nexample", 1)[-1]
        assert f"usage: manip {command}" in sub and f"\n  manip {command} " in example, command
        assert "Exit code" in sub and "--verbose" in sub


def _manip(args, cwd, env=None):
    return subprocess.run(
        [sys.executable, "-m", "manip", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env={**os.environ, **(env or {})},
    )


@pytest.mark.slow
def test_warp_start_up_messages_only_when_asked(tmp_path):
    """No Warp banner or driver warning on stderr or stdout unless --verbose asks for them."""
    quiet = _manip(["field", "--out", "f.npz"], tmp_path)
    assert quiet.returncode == 0, quiet.stderr
    assert "Warp" not in quiet.stderr + quiet.stdout, quiet.stderr + quiet.stdout
    loud = _manip(["field", "--out", "f.npz", "--verbose"], tmp_path)
    assert loud.returncode == 0, loud.stderr
    assert "Warp " in loud.stdout + loud.stderr and "initialized" in loud.stdout + loud.stderr


def test_kernels_loaded_up_front_cover_every_launch(tmp_path):
    """After manip.warmup.load_kernels, a batch (field, increments, verifier, environment
    measure) loads no further Warp module, so no compile time falls inside the timed run."""
    code = """
import dataclasses, warp as wp
wp.config.log_level = wp.LOG_WARNING
from manip.warmup import load_kernels
load_kernels("float64", "cpu")
print("LOADED", flush=True)
wp.config.log_level = wp.LOG_INFO
from manip.control.controller import ControlSettings
from manip.batch.rows import route_measures
from manip.scene.generate import random_scene
from manip.method.methods import solve
run = solve([random_scene(s) for s in range(3)], ControlSettings(budget=30))
route_measures(run)
print("DONE", flush=True)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    after = proc.stdout.split("LOADED", 1)[1]
    assert "DONE" in after and "load on device" not in after, after


def test_load_kernels_says_once_when_it_is_slow(monkeypatch):
    """A load still going after slow_s calls on_slow once; a quick one never does."""
    import time

    import warp as wp

    from manip import warmup

    calls = []
    warmup.load_kernels("float64", "cpu", ("field",), on_slow=lambda: calls.append("warm"), slow_s=60.0)
    force_load = wp.force_load

    def slow_load(**kw):  # a cold cache, without compiling anything
        time.sleep(0.5)
        force_load(**kw)

    monkeypatch.setattr(wp, "force_load", slow_load)
    warmup.load_kernels("float64", "cpu", ("field",), on_slow=lambda: calls.append("cold"), slow_s=0.1)
    assert calls == ["cold"]


@pytest.mark.slow
def test_first_run_on_an_empty_kernel_cache_says_it_compiles(tmp_path):
    """A cold kernel cache: one line on stderr says the kernels are being compiled; the run
    still runs and its summary line follows."""
    proc = _manip(
        ["run", "--settle-only", "--budget", "20"], tmp_path, env={"WARP_CACHE_PATH": str(tmp_path / "cache")}
    )
    assert proc.returncode == 1, proc.stderr  # ran, and did not reach in 20 increments
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "compiling the Warp kernels" in lines[0], proc.stderr
    assert str(tmp_path / "cache") in lines[0]
    assert proc.stdout.startswith("example2: settle: ")


def test_run_shows_progress_on_a_terminal_only(capsys, monkeypatch):
    """On a terminal `manip run` keeps one progress line on stderr (stage, increments, tip),
    written over in place and cleared before the summary; elsewhere it writes none. The delay
    before it shows (3 s) is set to 0 here."""
    from manip import progress

    args = ["run", "example2", "--set", "stages=fast", "--budget", "300"]
    assert main(args) == 1
    quiet = capsys.readouterr()
    assert quiet.err == ""
    monkeypatch.setattr(progress, "SHOW_AFTER", 0.0)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    assert main(args) == 1
    shown = capsys.readouterr()
    assert shown.out.split(", field ")[0] == quiet.out.split(", field ")[0]  # the same line, bar the times
    assert shown.err.startswith("\rmanip: fast stage, ") and shown.err.endswith("\r\x1b[K")
    first = shown.err.split("\r")[1]
    assert " increments, tip " in first and " from goal, " in first and "\n" not in shown.err
