"""Success against the environment measure and the link count, mode beside mode (PNG).

    manip batch --random 1000 --mode slide --out slide.csv
    manip batch --random 1000 --settle-only --out settle.csv
    python tools/plot_batch.py slide.csv settle.csv --out tools/figures/batch.png

Panels: reach rate (reached with no collision) against the narrowest clearance along the
field's descent line (relative to the link length), the total turning along it, and the link
count; one line per CSV (its `mode` column names it). Bins hold at least 20 scenes each.
"""

from __future__ import annotations

import argparse
import csv
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def load(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    ok = np.array([r["reached"] == "1" and r["collided"] == "0" for r in rows])
    links = np.array([int(r["links"]) for r in rows])
    clearance = np.array([float(r["route_clearance"]) for r in rows])
    turning = np.array([float(r["route_turning"]) for r in rows])
    length = np.array([float(r["route_length"]) for r in rows])
    mode = rows[0]["mode"] if rows else pathlib.Path(path).stem
    return mode, ok, links, clearance, turning, length


def binned(x, ok, nbin=8, least=20):
    edges = np.unique(np.quantile(x, np.linspace(0, 1, nbin + 1)))
    centers, rates = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = (x >= lo) & (x <= hi)
        if sel.sum() >= least:
            centers.append(np.median(x[sel]))
            rates.append(100 * ok[sel].mean())
    return np.array(centers), np.array(rates)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("csv", nargs="+")
    ap.add_argument("--out", default="tools/figures/batch.png")
    args = ap.parse_args(argv)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for path in args.csv:
        mode, ok, links, clearance, turning, length = load(path)
        label = f"{mode} ({100 * ok.mean():.1f} %)"
        x, y = binned(clearance, ok)
        axes[0].plot(x, y, "o-", label=label)
        x, y = binned(turning, ok)
        axes[1].plot(x, y, "o-", label=label)
        ns = np.unique(links)
        axes[2].plot(ns, [100 * ok[links == k].mean() for k in ns], "o-", label=label)
    axes[0].set_xlabel("narrowest clearance along the route [units]")
    axes[1].set_xlabel("total turning along the route [rad]")
    axes[2].set_xlabel("links")
    for ax in axes:
        ax.set_ylabel("reached, no collision [%]")
        ax.set_ylim(0, 102)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
