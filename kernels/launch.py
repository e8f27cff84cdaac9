"""CPU launches split across threads: Warp runs one CPU launch on one core and releases the GIL,
so a launch over many groups runs as one launch a thread, each over its own contiguous range."""

import warp as wp


def split(count: int, nthread: int):
    """Contiguous (start, count) ranges of count items, one per thread."""
    nthread = max(1, min(nthread, count))
    base, extra = divmod(count, nthread)
    start = 0
    for k in range(nthread):
        n = base + (1 if k < extra else 0)
        yield start, n
        start += n


def launch_split(kernel, count: int, inputs_for, executor, device, dim_tail=()):
    """Launch `kernel` over `count` groups, split across the executor's threads on CPU.

    Warp runs one CPU launch on one core and releases the GIL, so two Python threads that
    launch half the groups each use both cores. On CUDA it is one launch.
    """
    if count == 0:
        return
    if executor is None or not wp.get_device(device).is_cpu:
        wp.launch(kernel, dim=(count, *dim_tail), inputs=inputs_for(0), device=device)
        return
    futures = [
        executor.submit(wp.launch, kernel, dim=(n, *dim_tail), inputs=inputs_for(start), device=device)
        for start, n in split(count, executor.nthread)
    ]
    for f in futures:
        f.result()
