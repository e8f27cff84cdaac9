"""The golden set (tests/golden.py) as another x86-64 CPU would run it, on this one.

    python tools/golden_other_cpu.py               # AMD Zen 3 code, AVX2 paths (compiles the first time)
    python tools/golden_other_cpu.py --cpu haswell

A child process runs `tests/golden.py` with every Warp CPU kernel compiled for `--cpu`
(warp.config.cpu_compiler_flags with `-target-cpu CPU` instead of `-march=native`: a separate
kernel cache, so the first run compiles everything), NumPy's AVX-512 code paths disabled
(NPY_DISABLE_CPU_FEATURES) and OpenBLAS on its Haswell kernels (OPENBLAS_CORETYPE), the code an
AVX2 machine such as an AMD EPYC takes. It prints the runs that differ from tests/golden.json
and exits 1 if any does (docs/method.md, Determinism). The chosen CPU must be one this machine
can run (an older one than its own).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHILD = """
import runpy, sys, warp
warp.config.cpu_compiler_flags = warp.config.cpu_compiler_flags.replace("-march=native", "-target-cpu {cpu}")
sys.argv = ["tests/golden.py"]
runpy.run_path("tests/golden.py", run_name="__main__")
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cpu", default="znver3", help="an LLVM CPU name (znver3, znver2, haswell, ...)")
    args = ap.parse_args(argv)
    env = {
        **os.environ,
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
        "OPENBLAS_CORETYPE": "Haswell",
    }
    out = subprocess.run([sys.executable, "-c", CHILD.format(cpu=args.cpu)], cwd=ROOT, env=env)
    return out.returncode


if __name__ == "__main__":
    sys.exit(main())
