"""The golden set (tests/golden.py): every result of its runs, timing aside, equals the committed
tests/golden.json, here and with NumPy's AVX-512 code paths disabled. After a change that is
meant to change results: `python tests/golden.py --update` prints the runs that changed, and
the commit says why."""

import json
import os
import subprocess
import sys
from pathlib import Path

import golden
import pytest

HERE = Path(__file__).parent


@pytest.mark.slow
def test_golden_runs_equal_the_committed_results():
    want = json.loads(golden.GOLDEN.read_text())
    now = golden.golden_runs()
    lines = golden.changes(want["runs"], now["runs"])
    assert not lines, "runs differ from tests/golden.json:\n" + "\n".join(lines)
    assert now["digest"] == want["digest"] == golden.digest(want["runs"])


@pytest.mark.slow
def test_golden_runs_are_the_same_without_avx512():
    """NPY_DISABLE_CPU_FEATURES stands in for a CPU without AVX-512 (an AVX2 machine takes
    NumPy's other code paths for some float64 functions)."""
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
    out = subprocess.run([sys.executable, str(HERE / "golden.py")], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
