"""Warp kernels: numbers in, numbers out. No files, no viewers, no policy (STYLE.md)."""
