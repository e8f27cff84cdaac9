"""Warp kernels: numbers in, numbers out. No files, no viewers, no policy (README, Layout)."""

import warp as wp

MODULE_OPTIONS = {"enable_backward": False, "optimization_level": 3}
"""Every kernel module's Warp options: no adjoints; -O3 on the CPU (Warp's CPU default is -O2;
-O3 gives the same results, bit for bit, and the controller about 1.2x: tools/bench_batch.py)."""

MASK_BITS = wp.constant(30)
"""Bit masks of one bit an item, in an int32: items 0 .. MASK_BITS - 1 get bit k each. An
obstacle mask (kernels/field.py's rasterizer rows, kernels/verify.py's cells) holds a scene of at
most MASK_BITS obstacles, a scene of more tests every obstacle; `moved_links` gives every link
from MASK_BITS on the one bit MASK_BITS (kernels/types.py `link_bit`)."""

MASK_ALL = wp.constant(-1)
"""An obstacle mask of every obstacle (every bit set): a scene of more than MASK_BITS obstacles."""
