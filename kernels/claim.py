"""Dynamic scheduling on the CPU: the threads of concurrent launches take work items from one
shared counter, so two launch threads finish their work together however the items' costs vary.

Warp's own `wp.atomic_add` is a plain add on the CPU (a CPU launch runs its threads one after
another on one core), which two launches running at once on two cores would race on; this is
an atomic fetch-and-add on both CPU and CUDA.
"""

# No `from __future__ import annotations`: Warp reads closure types from live annotations.

import warp as wp

_SNIPPET = """
#if defined(__CUDA_ARCH__)
    return atomicAdd(counter.data, 1);
#else
    return __atomic_fetch_add(counter.data, 1, __ATOMIC_RELAXED);
#endif
"""


@wp.func_native(_SNIPPET)
def claim(counter: wp.array(dtype=wp.int32)) -> int:
    """The next work item's index (counter[0] before it was raised by one), atomically."""
    ...


@wp.func
def take(slot: int, counter: wp.array(dtype=wp.int32), ntake: int) -> int:
    """The work item of a thread whose own item is `slot`: with ntake > 0, the next one from
    the shared counter instead, and -1 once all ntake are taken (the thread has nothing to do)."""
    if ntake > 0:
        got = claim(counter)
        if got >= ntake:
            return -1
        return got
    return slot
