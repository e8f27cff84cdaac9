"""Run a script with `manip` imported from another checkout: two versions of the code timed in turn.

    git worktree add /tmp/other COMMIT        # any commit of this repository
    python tools/with_tree.py /tmp/other tools/bench_batch.py --sizes 1000 --set stages=fast --repeat 4
    python tools/bench_batch.py --sizes 1000 --set stages=fast --repeat 4     # this tree

The package is installed in editable mode from one tree; this puts a finder first on
sys.meta_path that maps `manip`, `manip.kernels` and `manip.scenes` to ROOT's manip/, kernels/
and scenes/ (the layout pyproject.toml maps), then runs SCRIPT as __main__ with the remaining
arguments. Warp caches each tree's kernels apart (their source differs).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import runpy
import sys

PACKAGES = {"manip": "manip", "manip.kernels": "kernels", "manip.scenes": "scenes"}


class _TreeFinder(importlib.abc.MetaPathFinder):
    def __init__(self, root: str):
        self.dirs = {name: os.path.join(root, sub) for name, sub in PACKAGES.items()}

    def find_spec(self, name, path=None, target=None):
        if name in self.dirs:
            d = self.dirs[name]
            return importlib.util.spec_from_file_location(
                name, os.path.join(d, "__init__.py"), submodule_search_locations=[d]
            )
        parent, _, leaf = name.rpartition(".")
        if parent in self.dirs:
            file = os.path.join(self.dirs[parent], leaf + ".py")
            if os.path.exists(file):
                return importlib.util.spec_from_file_location(name, file)
        return None


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    root, script = os.path.abspath(argv[0]), argv[1]
    if not os.path.isfile(os.path.join(root, "manip", "__init__.py")):
        print(
            f"with_tree: {root}: no manip/__init__.py there (not a checkout of this project)", file=sys.stderr
        )
        return 2
    if not os.path.isfile(script):
        print(f"with_tree: {script}: no such script", file=sys.stderr)
        return 2
    sys.meta_path.insert(0, _TreeFinder(root))
    sys.argv = argv[1:]
    runpy.run_path(script, run_name="__main__")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
