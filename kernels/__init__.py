"""Warp kernels: numbers in, numbers out. No files, no viewers, no policy (STYLE.md)."""

MODULE_OPTIONS = {"enable_backward": False, "optimization_level": 3}
"""Every kernel module's Warp options: no adjoints; -O3 on the CPU (Warp's CPU default is -O2;
-O3 gives the same results, bit for bit, and the controller about 1.2x: tools/bench_batch.py)."""
