"""Results tables as CSV and Parquet (same columns, types and values; settings in Parquet's
metadata; written atomically) and `manip report` on either, with its figure; bad input exit 2."""

import csv

import numpy as np
import pytest

from manip.batch.rows import COLUMNS
from manip.batch.table import TYPES, read_table, table_writer
from manip.cli import main

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")


def _rows():
    """A hand-made table: 60 scenes, three stages, one collision, one route with no bend."""
    rows = []
    for i in range(60):
        reached = int(i % 3 != 0)
        rows.append(
            {
                "scene": f"s{i:02d}",
                "links": 6 + i % 4,
                "reached": reached,
                "collided": int(i == 7),
                "increments": 100 + i,
                "wall_s": "0.01",
                "min_clearance": f"{0.5 + i / 10:.6g}",
                "tip_error": "0.25",
                "status": "reached" if reached else "stalled",
                "collided_at": 42 if i == 7 else -1,
                "self_collided": int(i % 10 == 1),  # 1, 11, ... 51: four of them reached
                "route_arrived": int(i % 5 != 0),
                "route_clearance": f"{i / 7:.6g}",
                "route_bend": "inf" if i == 3 else f"{10 + i:.6g}",
                "method": "default",
                "stage": ("settle", "ellipse", "back")[i % 3] if reached else "",
                "stage_s": f"{i / 100:.6g}",  # a column manip.batch.table does not know
                "note": "",
            }
        )
    return rows


HAND_COLUMNS = list(_rows()[0])


def test_parquet_holds_the_csv_columns_types_and_values(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "a.parquet"
    args = ["batch", "--random", "12", "--set", "stages=fast", "--budget", "300", "--chunk", "5", "--quiet"]
    assert main([*args, "--out", str(a)]) == 0
    assert main([*args, "--out", str(b)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.parquet"]  # no temporary left
    csv_cols, csv_meta = read_table(a)
    pq_cols, meta = read_table(b)
    assert list(csv_cols) == list(pq_cols) == COLUMNS and csv_meta == {}
    for column in COLUMNS:
        assert csv_cols[column].dtype == pq_cols[column].dtype, column
        if not column.endswith("_s"):  # times differ; empty cells read back as NaN or None in both
            np.testing.assert_array_equal(csv_cols[column], pq_cols[column], err_msg=column)
    schema = pq.read_schema(b)
    for column in COLUMNS:
        assert (
            str(schema.field(column).type)
            == {"int64": "int64", "float64": "double", "string": "string"}[TYPES[column]]
        )
    assert meta["command"][:4] == ["manip", "batch", "--random", "12"]
    assert meta["settings"]["method"] == "default" and meta["settings"]["overrides"]["budget"] == 300
    assert meta["settings"]["stages"][0]["variants"][0]["control"]["budget"] == 300
    assert meta["settings"]["field"]["dtype"] == "float64" and meta["chunk"] == 5
    assert meta["rows"] == 12 and meta["interrupted"] is False and meta["wall_s"] > 0


def test_unknown_columns_take_their_type_from_the_rows(tmp_path):
    for name in ("t.csv", "t.parquet"):
        with table_writer(tmp_path / name, HAND_COLUMNS, {"x": 1}) as table:
            table.write(_rows()[:30])
            table.write(_rows()[30:])
    csv_cols, _ = read_table(tmp_path / "t.csv")
    pq_cols, meta = read_table(tmp_path / "t.parquet")
    assert meta == {"x": 1}
    schema = pq.read_schema(tmp_path / "t.parquet")
    assert str(schema.field("stage_s").type) == "double" and str(schema.field("note").type) == "string"
    assert str(schema.field("route_bend").type) == "double"
    assert np.isinf(pq_cols["route_bend"][3])
    for column in HAND_COLUMNS:
        assert csv_cols[column].dtype == pq_cols[column].dtype, column
        assert csv_cols[column].tolist() == pq_cols[column].tolist(), column


def test_row_groups_split_anywhere_hold_the_same_rows(tmp_path, monkeypatch):
    import manip.batch.table

    monkeypatch.setattr(manip.batch.table, "ROW_GROUP", 7)
    rows = _rows()
    with table_writer(tmp_path / "t.parquet", HAND_COLUMNS) as table:
        for start in range(0, len(rows), 25):
            table.write(rows[start : start + 25])
    assert pq.ParquetFile(tmp_path / "t.parquet").num_row_groups == 3  # 25 + 25 + 10 rows
    got, _ = read_table(tmp_path / "t.parquet")
    assert got["scene"].tolist() == [r["scene"] for r in rows]
    assert got["stage_s"].tolist() == [float(r["stage_s"]) for r in rows]


def test_a_failed_write_leaves_nothing(tmp_path):
    for name in ("t.csv", "t.parquet"):
        with pytest.raises(RuntimeError):
            with table_writer(tmp_path / name, HAND_COLUMNS) as table:
                table.write(_rows())
                raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_a_row_against_its_column_type_is_an_error_naming_it(tmp_path):
    rows = _rows()
    rows[-1]["stage_s"] = "slow"
    with pytest.raises(ValueError, match="column stage_s: 'slow' is not float64"):
        with table_writer(tmp_path / "t.parquet", HAND_COLUMNS) as table:
            table.write(rows[:30])
            table.write(rows[30:])
    assert list(tmp_path.iterdir()) == []


def test_report_counts_reach_stages_measures_and_collisions(tmp_path, capsys):
    for name in ("t.csv", "t.parquet"):
        with table_writer(tmp_path / name, HAND_COLUMNS) as table:
            table.write(_rows())
    assert main(["report", str(tmp_path / "t.csv")]) == 0
    text_csv = capsys.readouterr().out
    assert main(["report", str(tmp_path / "t.parquet")]) == 0
    text_pq = capsys.readouterr().out
    assert text_csv.splitlines()[1:] == text_pq.splitlines()[1:]  # the first line names the file
    lines = text_csv.splitlines()
    # 40 reached (i % 3 != 0), one of them (7) collided: 39 reach
    assert "reach (reached, no collision): 39 (65.0 %); reached 40, collided 1" in lines
    assert "  status: reached 40, stalled 20" in lines
    stage = lines.index("by stage:")
    assert [ln.split() for ln in lines[stage + 1 : stage + 5]] == [
        ["stage", "scenes", "reach", "%"],
        ["(none)", "20", "0.0"],
        ["back", "20", "100.0"],  # i % 3 == 2
        ["ellipse", "20", "95.0"],  # i % 3 == 1; 7 collided
    ]
    assert lines[stage + 5] == "by link count:"
    links = lines.index("by link count:")
    assert [ln.split()[0] for ln in lines[links + 2 : links + 6]] == ["6", "7", "8", "9"]
    assert "by route_arrived:" in lines
    assert "by route_clearance (quantile bins of at least 20 scenes):" in lines
    bend = lines.index("by route_bend (quantile bins of at least 20 scenes):")
    assert any(ln.split()[:2] == ["not", "finite"] for ln in lines[bend : bend + 6])
    assert "collisions (exact verifier): 1" in lines and "  s07 at increment 42" in lines
    assert "self-contact (exact verifier): 6 runs with two links touching, 4 of them reached" in lines
    assert lines[-1].startswith("throughput: 0.6 s inside the batched runs, 100 runs/s per process")


def test_report_says_where_the_default_methods_time_went(tmp_path, capsys):
    """Each stage's scenes entered (its `<stage>_s` cell filled), scenes reached there and
    seconds (the cells summed), in the method's order, with its share of the whole."""
    rows = []
    for i in range(10):  # all enter fast; 2..9 persist; 6..9 plan; plan reaches 6, 7
        stage = "fast" if i < 2 else ("persist" if i < 6 else "plan")
        rows.append(
            {
                "scene": f"s{i}", "reached": int(i < 8), "collided": 0, "stage": stage,
                "fast_s": "0.1", "persist_s": "" if i < 2 else "0.2", "plan_s": "" if i < 6 else "1.5",
                "variants_s": "",
            }
        )  # fmt: skip
    with table_writer(tmp_path / "t.csv", list(rows[0])) as table:
        table.write(rows)
    assert main(["report", str(tmp_path / "t.csv")]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = lines.index("time by stage (each row's share of the stage's wall time, summed):")
    assert [ln.split() for ln in lines[at + 1 : at + 5]] == [
        ["stage", "entered", "reached", "there", "seconds", "share", "%"],
        ["fast", "10", "2", "1.00", "11.6"],  # of 8.6 s in all
        ["persist", "8", "4", "1.60", "18.6"],
        ["plan", "4", "2", "6.00", "69.8"],
    ]
    assert not any(ln.split()[:1] == ["variants"] for ln in lines)  # a stage none entered


def test_report_plot_draws_the_batch_figure(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    with table_writer(tmp_path / "t.parquet", HAND_COLUMNS) as table:
        table.write(_rows())
    png = tmp_path / "f.png"
    assert main(["report", str(tmp_path / "t.parquet"), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"wrote {png}" in capsys.readouterr().out


def _garbage_parquet(path):
    path.write_bytes(b"PAR1 not really")


def _no_reached_csv(path):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows([["scene", "links"], ["a", "3"]])


@pytest.mark.parametrize(
    "name, make, message",
    [
        ("none.csv", None, "none.csv: no such file"),
        ("r.txt", lambda p: p.write_text("x"), "must end in .csv or .parquet"),
        ("bad.parquet", _garbage_parquet, "not a readable Parquet file"),
        ("short.csv", lambda p: p.write_text("scene,reached\na\n"), "line 2 has 1 cells, the header 2"),
        ("noreach.csv", _no_reached_csv, "no column 'reached'"),
        ("empty.csv", lambda p: p.write_text(""), "empty file, no header"),
    ],
)
def test_bad_report_input_is_one_line_exit_2(tmp_path, capsys, name, make, message):
    path = tmp_path / name
    if make:
        make(path)
    png = tmp_path / "f.png"
    assert main(["report", str(path), "--plot", str(png)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("manip: error: ") and message in err and "\n" not in err
    assert not png.exists()


def test_bad_out_suffix_and_plot_suffix_are_exit_2(tmp_path, capsys):
    assert main(["batch", "--random", "2", "--out", str(tmp_path / "r.txt")]) == 2
    assert "--out" in capsys.readouterr().err and list(tmp_path.iterdir()) == []
    with table_writer(tmp_path / "t.csv", HAND_COLUMNS) as table:
        table.write(_rows())
    assert main(["report", str(tmp_path / "t.csv"), "--plot", str(tmp_path / "f.jpg")]) == 2
    assert "--plot" in capsys.readouterr().err and not (tmp_path / "f.jpg").exists()
