"""`manip report RESULTS`: a results table (CSV or Parquet) summarised, and its reach figure.

Reach is a scene reached with no collision. The summary gives reach overall and by stage
(where the table has a `stage` column) with the time each of the default method's stages
took (its `<stage>_s` column, `stage_time`), against each environment measure (the `route_*`
columns: the field's descent line, docs/csv.md) and the link count, the collisions the exact
verifier found, and the throughput (the rows' `wall_s`: time inside the batched runs; a
Parquet file's metadata adds the batch's whole time). Only the columns named here are needed;
any others are carried along unread.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from manip.io.record import atomic_file

NEEDED = ("scene", "reached", "collided")


class ReportError(ValueError):
    """A table this report cannot summarise (str(): the file and the problem)."""


def can_plot() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def reach(columns: dict[str, np.ndarray]) -> np.ndarray:
    """(nrow,) bool: reached with no collision."""
    return (columns["reached"] == 1) & (columns["collided"] == 0)


def binned(x: np.ndarray, ok: np.ndarray, nbin: int = 8, least: int = 20):
    """Quantile bins of the finite `x` holding at least `least` rows each: (lo, hi, median,
    count, reach %) per bin."""
    finite = np.isfinite(x)
    x, ok = x[finite], ok[finite]
    if len(x) == 0:
        return []
    least = min(least, len(x))  # a small table: fewer, smaller bins
    nbin = max(1, min(nbin, len(x) // least))
    edges = np.unique(np.quantile(x, np.linspace(0, 1, nbin + 1)))
    out = []
    for k, (lo, hi) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        sel = (x >= lo) & ((x < hi) if k < len(edges) - 2 else (x <= hi))
        if sel.sum() >= least:
            out.append((lo, hi, float(np.median(x[sel])), int(sel.sum()), 100.0 * ok[sel].mean()))
    return out


def _groups(values: np.ndarray, ok: np.ndarray) -> list[tuple[str, int, str]]:
    """(value, rows, reach %) for each distinct value."""
    out = []
    for v in np.unique(values):
        sel = values == v
        out.append((str(v) if str(v) != "" else "(none)", int(sel.sum()), f"{100.0 * ok[sel].mean():.1f}"))
    return out


def _table(head: str, rows: list[tuple[str, ...]]) -> list[str]:
    cells = [head.split("|"), *rows]
    widths = [max(len(str(r[j])) for r in cells) for j in range(len(cells[0]))]
    return ["  " + "  ".join(str(c).rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells]


def stage_time(columns: dict[str, np.ndarray], ok: np.ndarray) -> list[tuple[str, int, int, float]]:
    """Where the default method's time went: for each stage with a `<stage>_s` column that some
    row entered, (stage, scenes that entered it, scenes it reached with no collision, seconds:
    the rows' shares of its wall time summed), in the order the default method runs them."""
    from manip.method.methods import DEFAULT_STAGES, STAGE_NAMES

    out = []
    for st in (*DEFAULT_STAGES, *(x for x in STAGE_NAMES if x not in DEFAULT_STAGES)):
        t = columns.get(f"{st}_s")
        if t is None or t.dtype.kind != "f":
            continue
        entered = np.isfinite(t)
        if entered.any():
            won = int((ok & (columns["stage"] == st)).sum()) if "stage" in columns else 0
            out.append((st, int(entered.sum()), won, float(t[entered].sum())))
    return out


def _stage_time(columns, ok) -> list[str]:
    rows = stage_time(columns, ok)
    total = sum(r[3] for r in rows)
    if not rows or total <= 0:
        return []
    lines = ["time by stage (each row's share of the stage's wall time, summed):"]
    return lines + _table(
        "stage|entered|reached there|seconds|share %",
        [(st, n, won, f"{sec:.2f}", f"{100 * sec / total:.1f}") for st, n, won, sec in rows],
    )


def summary(columns: dict[str, np.ndarray], metadata: dict, name: str) -> str:
    for key in NEEDED:
        if key not in columns:
            raise ReportError(f"{name}: no column {key!r} (is it a manip batch results table?)")
    n = len(columns["scene"])
    if n == 0:
        return f"{name}: no rows"
    ok = reach(columns)
    reached, collided = int((columns["reached"] == 1).sum()), int((columns["collided"] == 1).sum())
    lines = []
    how = [f"{key} {', '.join(sorted(set(columns[key])))}" for key in ("method", "mode") if key in columns]
    lines.append(f"{name}: {n} scenes" + (f" ({'; '.join(how)})" if how else ""))
    if "command" in metadata:
        lines.append(f"  written by: {' '.join(metadata['command'])}")
    if metadata.get("stopped"):
        lines.append(f"  STOPPED: {metadata['stopped']}; these are the rows it finished")
    elif metadata.get("interrupted"):
        lines.append("  INTERRUPTED: the batch was stopped; these are the rows it finished")
    lines.append(
        f"reach (reached, no collision): {int(ok.sum())} ({100 * ok.mean():.1f} %); "
        f"reached {reached}, collided {collided}"
    )
    if "status" in columns:
        counts = ", ".join(f"{s} {c}" for s, c, _ in _groups(columns["status"], ok))
        lines.append(f"  status: {counts}")
        unstarted = int((columns["status"] == "no start").sum())
        if unstarted:
            lines.append(f"  no start: {unstarted} scenes had no collision-free default start (no run)")
    for key, title in (("stage", "by stage"), ("links", "by link count")):
        if key in columns:
            lines.append(f"{title}:")
            lines += _table(f"{key}|scenes|reach %", _groups(columns[key], ok))
        if key == "stage":
            lines += _stage_time(columns, ok)
    for key in sorted(k for k in columns if k.startswith("route_")):
        x = columns[key]
        if x.dtype.kind not in "if":
            continue
        distinct = np.unique(x[np.isfinite(x)]) if x.dtype.kind == "f" else np.unique(x)
        if len(distinct) <= 8:
            lines.append(f"by {key}:")
            lines += _table(f"{key}|scenes|reach %", _groups(x, ok))
            continue
        rows = [(f"{lo:.4g} .. {hi:.4g}", f"{med:.4g}", c, f"{r:.1f}") for lo, hi, med, c, r in binned(x, ok)]
        other = int((~np.isfinite(x.astype(float))).sum())
        if other:
            rows.append(("not finite", "-", other, f"{100 * ok[~np.isfinite(x.astype(float))].mean():.1f}"))
        lines.append(f"by {key} (quantile bins of at least {min(20, n)} scenes):")
        lines += _table("range|median|scenes|reach %", rows)
    lines.append(f"collisions (exact verifier): {collided}")
    if collided:
        hit = np.flatnonzero(columns["collided"] == 1)
        at = columns.get("collided_at")
        shown = [
            f"{columns['scene'][i]}" + (f" at increment {at[i]}" if at is not None else "") for i in hit[:10]
        ]
        lines.append("  " + ", ".join(shown) + (f", ... ({collided - 10} more)" if collided > 10 else ""))
    if "self_collided" in columns:
        touching = columns["self_collided"] == 1
        text = f"self-contact (exact verifier): {int(touching.sum())} runs with two links touching"
        lines.append(text + f", {int((touching & ok).sum())} of them reached")
    if "wall_s" in columns:
        wall = columns["wall_s"][np.isfinite(columns["wall_s"])]
        total = float(wall.sum())
        text = f"throughput: {total:.1f} s inside the batched runs, {n / total:.3g} runs/s per process"
        if "wall_s" in metadata and metadata["wall_s"] > 0:
            whole = float(metadata["wall_s"])
            text += f"; the whole batch {whole:.1f} s, {n / whole:.3g} runs/s"
        lines.append(text)
    rss = metadata.get("peak_rss_mib")
    if rss:
        workers = rss.get("workers", {})
        text = f"peak RSS: {rss.get('this process', float('nan')):.0f} MiB in the batch's own process"
        if workers:
            text += "; workers " + ", ".join(f"{mib:.0f}" for mib in workers.values()) + " MiB"
        lines.append(text)
    return "\n".join(lines)


def plot_reach(tables: list[tuple[dict[str, np.ndarray], str]], out: Path) -> None:
    """Reach against the narrowest clearance along the field's descent line, the total turning
    along it, and the link count: one line per table (labelled by its method or mode, else the
    given label), bins of at least 20 scenes; a PNG written atomically."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(13, 4))
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    for columns, label in tables:
        ok = reach(columns)
        for key in ("method", "mode"):
            if key in columns and len(columns[key]):
                label = str(columns[key][0])
                break
        label = f"{label} ({100 * ok.mean():.1f} %)" if len(ok) else label
        for ax, key in ((axes[0], "route_clearance"), (axes[1], "route_turning")):
            if key in columns:
                bins = binned(columns[key].astype(float), ok)
                ax.plot([b[2] for b in bins], [b[4] for b in bins], "o-", label=label)
        links = columns["links"]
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
    out = Path(out)
    with atomic_file(out) as fh:
        fig.savefig(fh, format="png", dpi=100)
