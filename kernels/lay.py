"""Arms laid link by link from the base, one state kept per joint index and grid cell.

Level k holds joint k's states: for each cell of a grid over the envelope, at most one exact
position, the heading of the link that ends there, a cost and the state it came from. Level
k + 1 comes from every state of level k and every sampled heading theta_a of link k: the link
from p to q = p + l_k (cos theta_a, sin theta_a) is kept only if q lies strictly inside the
envelope, the link meets no ellipse and keeps more than `wall_gap` from every wall segment
(exact tests), and it turns from the link before by at most `max_turn`. Its cost is the
state's cost plus that turn squared. Each cell of q keeps the candidate of least cost, ties to
the least (source, heading) index: one int64 atomic minimum of (quantized cost, index), so
the kept states do not depend on thread order.

Every kept state is the end of an exactly clear chain of k links (links do not see each
other here). Nothing here knows files, viewers or the controller.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp
from manip.kernels import MODULE_OPTIONS
from manip.kernels.geometry import segment_segment_clearance, wrap_turn
from manip.kernels.hits import segment_hits_ellipse

wp.set_module_options(MODULE_OPTIONS)

COST_SCALE = 1048576.0
"""cost quantum 2^-20 in the packed key (costs up to 2^11 fit above the 32 index bits)"""
NONE = 9223372036854775807
"""an empty cell's key (int64 max)"""


@wp.kernel
def lay_link(
    src_point: wp.array(dtype=wp.vec2d),
    src_heading: wp.array(dtype=wp.float64),
    src_cost: wp.array(dtype=wp.float64),
    first: int,  # 1: the sources are the base (no link before to turn from)
    row0: int,  # thread t takes source row0 + t
    length: wp.float64,
    nangle: int,
    h: wp.float64,
    size: wp.vec2d,
    max_turn: wp.float64,
    wall_gap: wp.float64,
    obstacle_center: wp.array(dtype=wp.vec2d),
    obstacle_radii: wp.array(dtype=wp.vec2d),
    obstacle_rotation: wp.array(dtype=wp.vec2d),
    wall_start: wp.array(dtype=wp.vec2d),
    wall_end: wp.array(dtype=wp.vec2d),
    # Out:
    best: wp.array2d(dtype=wp.int64),  # (nx, ny) packed keys, NONE where empty
):
    s = row0 + wp.tid()
    if s >= src_point.shape[0]:
        return
    nx = best.shape[0]
    ny = best.shape[1]
    zero = wp.float64(0.0)
    p = src_point[s]
    dtheta = wp.float64(2.0 * 3.141592653589793) / wp.float64(nangle)
    for a in range(nangle):
        th = wp.float64(a) * dtheta
        turn = zero
        if first == 0:
            turn = wp.abs(wrap_turn(th - src_heading[s]))
            if turn > max_turn:
                continue
        q = p + length * wp.vec2d(wp.cos(th), wp.sin(th))
        if not (q[0] > zero and q[1] > zero and q[0] < size[0] and q[1] < size[1]):
            continue
        hit = int(0)
        for o in range(obstacle_center.shape[0]):
            if segment_hits_ellipse(p, q, obstacle_center[o], obstacle_radii[o], obstacle_rotation[o]):
                hit = 1
                break
        if hit == 0:
            for w in range(wall_start.shape[0]):
                if segment_segment_clearance(p, q, wall_start[w], wall_end[w])[0] <= wall_gap:
                    hit = 1
                    break
        if hit == 1:
            continue
        i = wp.min(int(wp.floor(q[0] / h)), nx - 1)
        j = wp.min(int(wp.floor(q[1] / h)), ny - 1)
        cost = src_cost[s] + turn * turn
        key = (
            (wp.int64(cost * wp.float64(COST_SCALE)) << wp.int64(32))
            + wp.int64(s) * wp.int64(nangle)
            + wp.int64(a)
        )
        wp.atomic_min(best, i, j, key)
