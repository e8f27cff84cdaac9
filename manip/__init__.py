"""manip: highly redundant planar manipulators through clutter (Conkur & Buckingham).

The Python API (manip/api.py), loaded on first use so that `import manip` stays light:
- `load_scene(path_or_name)`, `random_scenes(n, seed)`;
- `run(scene, method="default", settings=None)`: one scene, a RunResult with the record's
  fields; `save_record(result, path)` writes its run record;
- `evaluate(scenes, method="default", settings=None, out=None)`: many scenes, one row each
  (`Rows.to_arrow()` where pyarrow is installed);
- `check_path(scene, angles)`: the exact verifier on any path (collisions and self-contact);
- `run_variant(scenes, control, grow, grid, converge)`: one controller in one kind of field;
- `manip.io.record.load_record(path)` reads a record back; `manip.io.viewer.RunViewer` writes Rerun
  recordings.
"""

__version__ = "0.1.0"

METHOD_NAMES = ("default", "paper", "settle")
"""The methods of `--method` (manip/method/methods.py); `default` is what a bare command uses. Named
here, where the command line's parser reads it without loading Warp."""

__all__ = ["check_path", "evaluate", "load_scene", "random_scenes", "run", "run_variant", "save_record"]


def __getattr__(name):
    if name in __all__:
        from manip import api

        return getattr(api, name)
    raise AttributeError(f"module 'manip' has no attribute {name!r}")
