"""Where a default-method batch spends its time, stage by stage (PNG).

    manip batch --random 1000 --out r.csv
    python tools/plot_stages.py r.csv --out tools/figures/stage_time.png

For each stage that some scene entered: the scenes it took and the scenes it reached (left,
a log scale), and its seconds (right: the rows' `<stage>_s` shares of the stage's wall time
summed, as `manip report` prints them, `manip.batch.report.stage_time`).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from manip.batch.report import reach, stage_time
from manip.batch.table import read_table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", metavar="RESULTS", help=".csv or .parquet of a default-method batch")
    ap.add_argument("--out", default="tools/figures/stage_time.png")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns, _ = read_table(args.table)
    rows = stage_time(columns, reach(columns))
    if not rows:
        print(f"{args.table}: no <stage>_s columns filled (not a default-method batch)", file=sys.stderr)
        return 2
    names = [r[0] for r in rows]
    x = range(len(rows))
    total = sum(r[3] for r in rows)
    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.4))
    left.bar([i - 0.2 for i in x], [r[1] for r in rows], 0.4, label="entered", color="#9ab")
    won = [r[2] or float("nan") for r in rows]  # none reached: no bar (a log scale)
    left.bar([i + 0.2 for i in x], won, 0.4, label="reached there", color="#357")
    for i, r in zip(x, rows, strict=True):
        if not r[2]:
            left.text(i + 0.2, 1, "0", ha="center", va="bottom")
    left.set_yscale("log")
    left.set_ylim(bottom=0.8)
    left.set_xticks(list(x), names)
    left.set_ylabel("scenes")
    left.legend(frameon=False)
    left.set_title(f"{len(columns['scene'])} scenes")
    right.bar(list(x), [r[3] for r in rows], 0.6, color="#c63")
    for i, r in zip(x, rows, strict=True):
        right.text(i, r[3], f"{100 * r[3] / total:.0f} %", ha="center", va="bottom")
    right.set_xticks(list(x), names)
    right.set_ylabel("seconds (summed over the chunks)")
    right.set_title(f"{total:.1f} s in the stages")
    for ax in (left, right):
        ax.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
