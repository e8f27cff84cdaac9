"""Success against the environment measure and the link count, mode beside mode (PNG).

    manip batch --random 1000 --set stages=fast --out fast.csv
    manip batch --random 1000 --settle-only --out settle.parquet
    python tools/plot_batch.py fast.csv settle.parquet --out tools/figures/batch.png

Panels: reach rate (reached with no collision) against the narrowest clearance along the
field's descent line (relative to the link length), the total turning along it, and the link
count; one line per table (its `method` or `mode` column names it). Bins hold at least 20
scenes each. The drawing is `manip.batch.report.plot_reach`, which `manip report --plot` draws too.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from manip.batch.report import plot_reach
from manip.batch.table import read_table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tables", nargs="+", metavar="RESULTS", help=".csv or .parquet")
    ap.add_argument("--out", default="tools/figures/batch.png")
    args = ap.parse_args(argv)
    tables = [(read_table(path)[0], pathlib.Path(path).stem) for path in args.tables]
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_reach(tables, out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
