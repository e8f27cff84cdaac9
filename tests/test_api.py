"""The Python API (manip/api.py), as the README uses it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import manip
from manip.batch.rows import COLUMNS
from manip.io.record import load_record


def test_readme_example_runs(tmp_path):
    scene = manip.load_scene("example2")
    result = manip.run(scene, method="default")
    assert result.reached and not result.collided and not result.self_collided
    assert result.stage in ("fast", "persist", "variants")
    assert result.angles.shape == (result.increments + 1, 6)
    path = tmp_path / "r.npz"
    manip.save_record(result, path)
    rec = load_record(path)
    np.testing.assert_array_equal(rec["angles"], result.angles)
    assert str(rec["method"]) == "default" and str(rec["stage"]) == result.stage and bool(rec["reached"])

    scenes = manip.random_scenes(6, seed=3)
    assert [s.name for s in scenes] == [f"random_{s:05d}" for s in range(3, 9)]
    rows = manip.evaluate(scenes, method="paper", settings={"budget": 300})
    assert [r["scene"] for r in rows] == [s.name for s in scenes] and list(rows[0]) == COLUMNS
    assert {r["method"] for r in rows} == {"paper"} and {r["set"] for r in rows} == {'{"budget": 300}'}


def test_run_takes_settings_as_set_items_and_refuses_bad_ones():
    scene = manip.load_scene("example2")
    r = manip.run(scene, method="paper", settings=["budget=40"])
    assert r.increments == 40 and not r.reached
    with pytest.raises(ValueError, match="--set warp: unknown setting"):
        manip.run(scene, settings=["warp=1"])
    with pytest.raises(ValueError, match="method must be one of"):
        manip.run(scene, method="slide")


def test_evaluate_writes_the_csv_it_returns(tmp_path):
    import csv

    out = tmp_path / "r.csv"
    rows = manip.evaluate(manip.random_scenes(4), method="settle", settings={"budget": 100}, out=out)
    with open(out, newline="") as fh:
        cells = list(csv.DictReader(fh))
    assert len(cells) == len(rows) == 4
    for written, row in zip(cells, rows, strict=True):
        assert written == {k: "" if v is None else str(v) for k, v in row.items()}
    assert isinstance(rows[0]["links"], int) and isinstance(rows[0]["tip_error"], float)


def test_rows_to_arrow():
    pytest.importorskip("pyarrow")
    rows = manip.evaluate(manip.random_scenes(3), method="settle", settings={"budget": 50})
    table = rows.to_arrow()
    assert table.num_rows == 3 and table.column_names == COLUMNS


def test_import_manip_loads_no_warp():
    code = (
        "import sys, manip; assert 'warp' not in sys.modules; manip.load_scene; assert 'warp' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_api_prints_nothing_of_its_own(tmp_path):
    """Warp starts as quietly as on the command line: no banner, no kernel-loading lines, no CUDA
    driver warning, on stdout or stderr; only what the script prints."""
    code = (
        "import manip; r = manip.run(manip.load_scene('example1')); "
        "rows = manip.evaluate(manip.random_scenes(2), settings={'stages': ('fast',)}); "
        "print('reached', r.reached, len(rows))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "reached True 2\n"
    assert proc.stderr == ""


def test_check_path_finds_what_the_run_verifier_finds():
    """manip.check_path on a run's own history finds nothing; the same path pushed through an
    obstacle collides, at the state the push begins; a folded pair of links touches at the
    start."""
    import dataclasses

    import numpy as np

    import manip

    scene = manip.load_scene("example1")
    r = manip.run(scene)
    assert r.reached and not r.collided
    assert manip.check_path(scene, r.angles) == (-1, -1)
    ob = 0
    centre = scene.obstacle_center[ob]
    through = np.arctan2(centre[1] - scene.base[1], centre[0] - scene.base[0])
    bad = np.array([r.angles[0], np.full(scene.nlink, through)])
    hit, _ = manip.check_path(scene, bad)
    assert hit == 1
    folded = dataclasses.replace(scene, initial=None)
    start = np.zeros(scene.nlink)
    start[1] = np.pi  # link 1 folded back onto link 0
    assert manip.check_path(folded, start[None])[1] == 0
