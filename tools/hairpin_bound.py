"""The hairpin's turn-round bound (docs/hairpin.md, The turn-round bound), checked over one link's free poses.

    python tools/hairpin_bound.py                                  # widths 40/50/60/80, c 0.75 and 0
    python tools/hairpin_bound.py --width 50 --clearance 0.75 --cell 0.5 --dtheta 0.5   # finer

The claim: a link of the hairpin (docs/hairpin.md; corridor width w) can turn between pointing
forward (up the left corridor, right in the bay, down the right one) and backward only by
pivoting with its proximal joint over the divider's top inside the w x w corner, which needs
L^2 <= (w - 2c)^2 + (w - c)^2 for clearance c from every wall and envelope edge.

The check: one link's poses (proximal joint x, y on a grid of step h, angle theta in steps of
d_theta) are free where both joints lie more than c inside the envelope and the link stays more
than c from the divider (`manip.scene.geometry.segment_distance`). A breadth-first search over
neighbouring free poses (one step in one of x, y, theta; theta wraps) from the link pointing up
the left corridor finds whether it reaches the same segment pointing down (turned end over
end: backward). The critical L, by bisection, is the longest for which it does.

What a grid answer proves: a step between neighbouring poses moves no point of the link more
than e = max(h, 2 L sin(d_theta / 2)), so a grid path at clearance c is a true motion at
clearance c - e; and every pose of a true motion at clearance c lies within
e' = h / sqrt(2) + 2 L sin(d_theta / 4) of a grid pose, so a true motion at clearance c + e'
gives a grid path at c. If the claim holds, the grid's critical L therefore lies in
[f(c + e'), f(c - e)], f the formula; a grid critical L outside that bracket refutes it. Where
c < e the check is not made: a grid step may then jump across the zero-thickness divider
(at c = 0 every grid lets links of nearly 2w "turn round" through it)."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

from manip.scene import geometry


def formula(width: float, clearance: float) -> float:
    """The claimed bound: sqrt((w - 2c)^2 + (w - c)^2)."""
    return math.hypot(width - 2.0 * clearance, width - clearance)


@dataclasses.dataclass(frozen=True)
class Grid:
    """One link's pose grid in the hairpin of corridor width `width` (envelope w x 2w... scaled:
    2w wide, 7w high; the divider from (w, 0) to (w, 6w))."""

    width: float
    cell: float
    """position step h [units]"""
    dtheta: float
    """angle step [rad]; 2 pi / dtheta must be a multiple of 4"""

    @property
    def xs(self) -> np.ndarray:
        return (np.arange(round(2.0 * self.width / self.cell)) + 0.5) * self.cell

    @property
    def ys(self) -> np.ndarray:
        return (np.arange(round(7.0 * self.width / self.cell)) + 0.5) * self.cell

    @property
    def nangle(self) -> int:
        return round(2.0 * math.pi / self.dtheta)

    def steps(self, length: float) -> tuple[float, float]:
        """(e, e'): the most any point of the link moves in one grid step, and the farthest any
        pose lies from its nearest grid pose."""
        e = max(self.cell, 2.0 * length * math.sin(self.dtheta / 2.0))
        e_near = self.cell / math.sqrt(2.0) + 2.0 * length * math.sin(self.dtheta / 4.0)
        return e, e_near


def divider_distance(p: np.ndarray, q: np.ndarray, width: float) -> np.ndarray:
    """Distance from segments pq (..., 2) to the divider, the segment from (w, 0) to (w, 6w):
    `manip.scene.geometry.segment_distance` specialised to a vertical segment (tests compare them)."""
    top = 6.0 * width

    def to_divider(pt):  # a point's distance to the divider
        return np.hypot(pt[..., 0] - width, np.maximum(0.0, np.maximum(pt[..., 1] - top, -pt[..., 1])))

    d = np.minimum(to_divider(p), to_divider(q))
    for end in (np.array([width, top]), np.array([width, 0.0])):
        d = np.minimum(d, geometry.point_segment_distance(end, p, q))
    sp, sq = p[..., 0] - width, q[..., 0] - width
    across = sp * sq <= 0.0
    dx = q[..., 0] - p[..., 0]
    t = np.where(dx != 0.0, -sp / np.where(dx != 0.0, dx, 1.0), 0.0)
    y = p[..., 1] + t * (q[..., 1] - p[..., 1])
    hit = across & (y >= 0.0) & (y <= top)
    return np.where(hit, 0.0, d)


def free_poses(grid: Grid, length: float, clearance: float) -> np.ndarray:
    """(nx, ny, nangle) bool: the link's poses that keep more than `clearance` from the envelope
    edges and the divider."""
    w, c = grid.width, clearance
    px, py = np.meshgrid(grid.xs, grid.ys, indexing="ij")
    px, py = px[..., None], py[..., None]
    inside_p = (px > c) & (px < 2 * w - c) & (py > c) & (py < 7 * w - c)
    out = np.zeros((len(grid.xs), len(grid.ys), grid.nangle), bool)
    chunk = 16
    for k0 in range(0, grid.nangle, chunk):
        theta = np.arange(k0, min(k0 + chunk, grid.nangle)) * grid.dtheta
        qx, qy = px + length * np.cos(theta), py + length * np.sin(theta)
        ok = inside_p & (qx > c) & (qx < 2 * w - c) & (qy > c) & (qy < 7 * w - c)
        # only the poses whose link spans the divider's strip need the exact distance
        near = ok & (np.minimum(px, qx) <= w + c) & (np.maximum(px, qx) >= w - c)
        pp = np.stack(np.broadcast_arrays(px, py, qx)[:2], axis=-1)[near]
        qq = np.stack([qx, qy], axis=-1)[near]
        ok[near] = divider_distance(pp, qq, w) > c
        out[:, :, k0 : k0 + chunk] = ok
    return out


def reach(free: np.ndarray, seed: tuple[int, int, int]) -> np.ndarray:
    """The free poses joined to `seed` by steps of one cell in x, y or theta (theta wraps): a
    breadth-first search over flat indices, each pose visited once."""
    nx, ny, na = free.shape
    flat = free.reshape(-1)
    seen = np.zeros_like(flat)
    start = np.ravel_multi_index(seed, free.shape)
    if not flat[start]:
        raise ValueError(f"seed pose {seed} is not free")
    seen[start] = True
    frontier = np.array([start], np.int64)
    while len(frontier):
        ix, rest = np.divmod(frontier, ny * na)
        iy, ia = np.divmod(rest, na)
        cand = []
        for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            jx, jy = ix + dx, iy + dy
            ok = (jx >= 0) & (jx < nx) & (jy >= 0) & (jy < ny)
            cand.append(((jx * ny + jy) * na + ia)[ok])
        for da in (1, -1):
            cand.append((ix * ny + iy) * na + (ia + da) % na)
        nxt = np.unique(np.concatenate(cand))
        nxt = nxt[flat[nxt] & ~seen[nxt]]
        seen[nxt] = True
        frontier = nxt
    return seen.reshape(free.shape)


def _cell(grid: Grid, x: float, y: float, theta: float) -> tuple[int, int, int]:
    return (
        int(np.argmin(abs(grid.xs - x))),
        int(np.argmin(abs(grid.ys - y))),
        round(theta / grid.dtheta) % grid.nangle,
    )


def turns_round(grid: Grid, length: float, clearance: float) -> dict:
    """Whether the link pointing up the left corridor (proximal joint (w/2, w/5)) reaches the
    same segment pointing down (proximal joint (w/2, w/5 + L)), and the link pointing down the
    right corridor (proximal joint (3w/2, w/5 + L)): the forward set joined across the bend."""
    w = grid.width
    free = free_poses(grid, length, clearance)
    seen = reach(free, _cell(grid, w / 2, w / 5, math.pi / 2))
    y_top = w / 5 + length
    return {
        "turns": bool(seen[_cell(grid, w / 2, y_top, 1.5 * math.pi)]),
        "bend": bool(seen[_cell(grid, 1.5 * w, y_top, 1.5 * math.pi)]),
        "free": int(free.sum()),
    }


def critical(grid: Grid, clearance: float, tol: float = 0.25) -> float:
    """The longest link (to `tol`) that turns round on the grid, by bisection between w - 2c
    (it turns inside the corridor) and 2w (it fits nowhere crosswise)."""
    w = grid.width
    lo, hi = w - 2.0 * clearance - tol, 2.0 * w
    if not turns_round(grid, lo, clearance)["turns"] or turns_round(grid, hi, clearance)["turns"]:
        raise RuntimeError("bisection bracket does not hold")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if turns_round(grid, mid, clearance)["turns"] else (lo, mid)
    return 0.5 * (lo + hi)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=float, action="append", help="corridor width (default 40 50 60 80)")
    ap.add_argument("--clearance", type=float, action="append", help="c (default 0.75, 1.5, 2.5)")
    ap.add_argument("--cell", type=float, default=1.0, help="position step at width 50 (scales with w)")
    ap.add_argument("--dtheta", type=float, default=1.0, help="angle step [degrees]; 90 / it an integer")
    ap.add_argument("--tol", type=float, default=0.25, help="bisection tolerance on L")
    args = ap.parse_args(argv)
    print("| width | clearance c | formula | grid critical L | bracket if the claim holds | "
          "consistent | forward set joined across the bend at it |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for width in args.width or [40.0, 50.0, 60.0, 80.0]:
        for c in args.clearance or [0.75, 1.5, 2.5]:
            t0 = time.perf_counter()
            grid = Grid(width, args.cell * width / 50.0, math.radians(args.dtheta))
            got = critical(grid, c, args.tol)
            e, e_near = grid.steps(got)
            lo = formula(width, c + e_near)
            hi = formula(width, c - e) if c >= e else math.inf  # below e a grid path may touch
            ok = lo - args.tol <= got <= hi + args.tol
            verdict = ("yes" if ok else "NO") if c >= e else "not checked (c < e)"
            bend = turns_round(grid, got - args.tol, c)["bend"]
            print(
                f"| {width:g} | {c:g} | {formula(width, c):.1f} | {got:.1f} | [{lo:.1f}, {hi:.1f}] | "
                f"{verdict} | {'yes' if bend else 'no'} |",
                flush=True,
            )
            print(f"  (h {grid.cell:g}, d_theta {args.dtheta:g} deg, {time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
