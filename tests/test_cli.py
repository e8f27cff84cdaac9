"""The command line (CONTRACT.md): `manip field`, and bad input's one message and exit 2."""

import subprocess
import sys

import numpy as np
import pytest

from manip.cli import main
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
