"""Results tables (docs/csv.md): written as CSV or Apache Parquet, read back as columns.

Both formats hold the same columns in the same order with the same values: a CSV cell is the
text `manip.evaluate.rows_for` wrote, a Parquet cell is that text read as the column's type
(int64, float64 or string; an empty cell is null). Types are declared in `TYPES`; a column not
named there takes its type from the first rows written (all integers: int64, all numbers:
float64, else string), so a new column needs no change here. Parquet files carry the batch's
settings in their key-value metadata (`manip.*` keys, JSON values). Both are written to a
temporary file beside the destination and renamed into place when closed (`atomic_file`).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from manip.io.record import atomic_file

SUFFIXES = (".csv", ".parquet")

TYPES = {
    "scene": "string",
    "links": "int64",
    "reached": "int64",
    "collided": "int64",
    "increments": "int64",
    "wall_s": "float64",
    "min_clearance": "float64",
    "tip_error": "float64",
    "status": "string",
    "collided_at": "int64",
    "corrections": "int64",
    "net_scaled": "int64",
    "field_iterations": "int64",
    "route_arrived": "int64",
    "route_length": "float64",
    "route_clearance": "float64",
    "route_turning": "float64",
    "route_bend": "float64",
    "mode": "string",
    "method": "string",
    "stage": "string",
    "source": "string",
    "planned": "string",
    "fast_s": "float64",
    "persist_s": "float64",
    "variants_s": "float64",
    "plan_s": "float64",
    "shape_s": "float64",
    "rail_s": "float64",
    "sweep_s": "float64",
    "infeasible_gap": "float64",
    "set": "string",
    "self_collided": "int64",
    "self_collided_at": "int64",
    "insertion": "float64",
}
"""Each known column's type; other columns are inferred (`infer_type`)."""

ROW_GROUP = 65536
"""Most rows buffered (as Arrow columns) before they are written as one Parquet row group."""


class TableError(ValueError):
    """A results file that cannot be read (str(): the file and the problem)."""


def infer_type(values: Sequence) -> str:
    """int64 where every non-empty value is an integer, float64 where every one is a number,
    string otherwise (and for a column with no non-empty value)."""
    cells = [v for v in values if v != "" and v is not None]
    if not cells:
        return "string"
    kinds = set()
    for v in cells:
        if isinstance(v, bool | int | np.integer):
            kinds.add("int64")
            continue
        if isinstance(v, float | np.floating):
            kinds.add("float64")
            continue
        text = str(v)
        try:
            int(text)
            kinds.add("int64")
            continue
        except ValueError:
            pass
        try:
            float(text)
            kinds.add("float64")
        except ValueError:
            return "string"
    return "int64" if kinds == {"int64"} else "float64"


def column_types(columns: Sequence[str], rows: Sequence[dict]) -> dict[str, str]:
    return {c: TYPES.get(c) or infer_type([r.get(c, "") for r in rows]) for c in columns}


def _cell(value, kind: str, column: str):
    """A row's value as the column's type (None: null)."""
    if value is None or value == "":
        return None
    try:
        if kind == "int64":
            return int(value)
        if kind == "float64":
            return float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"column {column}: {value!r} is not {kind} (its type came from the first rows; "
            f"declare it in manip.batch.table.TYPES)"
        ) from None
    return str(value)


class _CsvWriter:
    def __init__(self, fh, columns: Sequence[str]):
        self.fh = fh
        self.writer = csv.DictWriter(fh, fieldnames=list(columns))
        self.writer.writeheader()
        fh.flush()

    def write(self, rows: Sequence[dict]) -> None:
        self.writer.writerows(rows)
        self.fh.flush()  # a finished chunk is on disk at once

    def close(self, metadata: dict) -> None:
        pass  # a CSV has no place for metadata


class _ParquetWriter:
    def __init__(self, fh, columns: Sequence[str], metadata: dict):
        self.fh, self.columns, self.metadata = fh, list(columns), metadata
        self.writer = None
        self.types: dict[str, str] = {}
        self.pending: list = []
        """Arrow tables of the rows not yet in a row group (columnar: about 100 bytes a row)"""
        self.npending = 0

    def write(self, rows: Sequence[dict]) -> None:
        import pyarrow as pa

        if not rows:
            return
        if self.writer is None:
            import pyarrow.parquet as pq

            self.types = column_types(self.columns, rows)
            self.schema = pa.schema(
                [(c, getattr(pa, self.types[c])()) for c in self.columns],
                metadata=_encode(self.metadata),
            )
            self.writer = pq.ParquetWriter(self.fh, self.schema)
        arrays = [
            pa.array([_cell(r.get(c, ""), self.types[c], c) for r in rows], self.schema.field(c).type)
            for c in self.columns
        ]
        self.pending.append(pa.Table.from_arrays(arrays, schema=self.schema))
        self.npending += len(rows)
        if self.npending >= ROW_GROUP:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa

        if not self.pending:
            return
        self.writer.write_table(pa.concat_tables(self.pending), row_group_size=self.npending)  # one group
        self.pending, self.npending = [], 0

    def close(self, metadata: dict) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if self.writer is None:  # no rows: the declared types, string for the rest
            self.types = {c: TYPES.get(c, "string") for c in self.columns}
            self.schema = pa.schema(
                [(c, getattr(pa, self.types[c])()) for c in self.columns], metadata=_encode(self.metadata)
            )
            self.writer = pq.ParquetWriter(self.fh, self.schema)
        self._flush()
        if metadata:
            self.writer.add_key_value_metadata(_encode(metadata))
        self.writer.close()

    def abort(self) -> None:
        if self.writer is not None:
            with contextlib.suppress(Exception):
                self.writer.close()
            self.writer = None


def _encode(metadata: dict) -> dict[str, str]:
    return {f"manip.{k}": json.dumps(v, sort_keys=True) for k, v in metadata.items()}


def check_suffix(path: Path) -> None:
    if Path(path).suffix not in SUFFIXES:
        raise ValueError(f"{path}: must end in {' or '.join(SUFFIXES)}")
    if Path(path).suffix == ".parquet":
        try:
            import pyarrow.parquet  # noqa: F401
        except ImportError:
            raise ValueError(f"{path}: Parquet needs pyarrow (pip install 'manip[parquet]')") from None


@contextlib.contextmanager
def table_writer(path: Path, columns: Sequence[str], metadata: dict | None = None):
    """A writer with `write(rows)` (rows: dicts keyed by column) and `end(metadata)` (more
    metadata known only at the end: Parquet only); the file is published when the block ends
    without an exception, and never appears otherwise."""
    path = Path(path)
    check_suffix(path)
    if path.suffix == ".csv":
        with atomic_file(path, "w", newline="") as fh:
            writer = _CsvWriter(fh, columns)
            yield _Table(writer)
            writer.close({})
    else:
        with atomic_file(path, "wb") as fh:
            writer = _ParquetWriter(fh, columns, dict(metadata or {}))
            table = _Table(writer)
            try:
                yield table
                writer.close(table.end_metadata)
            except BaseException:
                writer.abort()
                raise


class _Table:
    def __init__(self, writer):
        self._writer = writer
        self.end_metadata: dict = {}

    def write(self, rows: Sequence[dict]) -> None:
        self._writer.write(rows)

    def end(self, metadata: dict) -> None:
        self.end_metadata.update(metadata)


def read_table(path) -> tuple[dict[str, np.ndarray], dict]:
    """A results file's columns (int64 or float64 arrays, NaN for an empty numeric cell; str
    arrays for strings) and its metadata ({} for a CSV). Raises TableError."""
    path = Path(path)
    if path.suffix not in SUFFIXES:
        raise TableError(f"{path}: must end in {' or '.join(SUFFIXES)}")
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    if path.suffix == ".csv":
        return _read_csv(path), {}
    return _read_parquet(path)


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if not header:
                raise TableError(f"{path}: empty file, no header")
            body = list(reader)
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise TableError(f"{path}: cannot read ({err})") from None
    for lineno, cells in enumerate(body, start=2):
        if len(cells) != len(header):
            raise TableError(f"{path}: line {lineno} has {len(cells)} cells, the header {len(header)}")
    out = {}
    for j, column in enumerate(header):
        values = [cells[j] for cells in body]
        kind = TYPES.get(column) or infer_type(values)
        try:
            out[column] = _as_array([_cell(v, kind, column) for v in values], kind)
        except ValueError as err:
            raise TableError(f"{path}: {err}") from None
    return out


def _as_array(values: list, kind: str) -> np.ndarray:
    if kind == "string":
        return np.array(["" if v is None else v for v in values], dtype=str)
    if kind == "int64" and all(v is not None for v in values):
        return np.array(values, dtype=np.int64)
    return np.array([math.nan if v is None else v for v in values], dtype=np.float64)


def _read_parquet(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(path)
        table = pf.read()
        raw = pf.metadata.metadata or {}
    except (OSError, pa.ArrowException) as err:
        raise TableError(f"{path}: not a readable Parquet file ({err})") from None
    metadata = {}
    for key, value in raw.items():
        key = key.decode()
        if key.startswith("manip."):
            metadata[key.removeprefix("manip.")] = json.loads(value)
    out = {}
    for field in table.schema:
        values = table.column(field.name).to_pylist()
        if pa.types.is_integer(field.type):
            kind = "int64"
        elif pa.types.is_floating(field.type):
            kind = "float64"
        else:
            kind = "string"
        out[field.name] = _as_array(values, kind)
    return out, metadata
