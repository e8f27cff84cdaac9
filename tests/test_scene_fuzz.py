"""Fuzz the scene loader: any mutation of a valid file gives a Scene or one SceneError."""

import math
import tomllib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from manip.scene.files import Scene, SceneError, packaged_scene_path, parse_scene

BASE = tomllib.loads(packaged_scene_path("example2").read_text())
BASE["wall"] = [{"points": [[10.0, 100.0], [100.0, 100.0]]}]

VALUES = st.one_of(
    st.dates(),
    st.booleans(),
    st.integers(-(10**15), 10**15),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, math.nan, math.inf, 0.5]),
    st.text(st.characters(codec="ascii", categories=["L", "N", "P"]), max_size=5),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.lists(st.lists(st.floats(-1e3, 1e3), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(doc, prefix=()):
    """Every key path into the document, lists included."""
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for key, value in items:
        yield (*prefix, key)
        if isinstance(value, dict | list):
            yield from _paths(value, (*prefix, key))


PATHS = list(_paths(BASE))


def _toml_value(v):
    if hasattr(v, "isoformat"):
        return v.isoformat()
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


def _dump(doc):
    lines = [
        f"{k} = {_toml_value(v)}"
        for k, v in doc.items()
        if not isinstance(v, dict | list)
        or (isinstance(v, list) and not all(isinstance(x, dict) for x in v))
        or (isinstance(v, list) and not v)
    ]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f'"{kk}" = {_toml_value(vv)}' for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for table in v:
                lines.append(f"[[{k}]]")
                lines += [f'"{kk}" = {_toml_value(vv)}' for kk, vv in table.items()]
    return "\n".join(lines) + "\n"


@st.composite
def mutated(draw):
    import copy

    doc = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            last = path[-1]
            action = draw(st.sampled_from(["drop", "rename", "replace"]))
            if action == "drop":
                del parent[last]
            elif action == "rename" and isinstance(parent, dict):
                parent[draw(st.text("abcdefxyz_", min_size=1, max_size=6))] = parent.pop(last)
            else:
                parent[last] = draw(VALUES)
        except (KeyError, IndexError, TypeError):
            pass
    return (
        _dump(doc)
        if draw(st.integers(0, 9))
        else draw(st.sampled_from([_dump(doc)[:-7], "[arm\n", "x = \n"]))
    )


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_files_give_a_scene_or_one_clear_error(text):
    try:
        scene = parse_scene(text, "fuzz.toml")
    except SceneError as err:
        message = str(err)
        assert message.startswith("fuzz.toml: ") and "\n" not in message
        return
    assert isinstance(scene, Scene)
    assert all(math.isfinite(x) for x in [*scene.envelope_size, *scene.base, *scene.goal, *scene.link_length])


def test_the_fuzzers_writer_round_trips_a_valid_scene():
    scene = parse_scene(_dump(BASE), "fuzz.toml")
    assert scene.nobstacle == 4 and scene.nwall == 1


@pytest.mark.slow
@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(mutated())
def test_mutated_files_through_the_command_line(tmp_path_factory, text):
    """`manip run` on a mutated file: a run and a record (exit 0 reached, 1 not), or exit 2 with
    one line naming the file, and nothing written. Never a traceback."""
    import contextlib
    import io

    import numpy as np

    from manip.cli import main

    folder = tmp_path_factory.mktemp("fuzz")
    scene, out = folder / "fuzz.toml", folder / "run.npz"
    scene.write_text(text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(scene), "--budget", "20", "--out", str(out)])
    message = err.getvalue().strip()
    if code == 2:
        assert message.startswith(f"manip: error: {scene}") and len(message.splitlines()) == 1, message
        assert not out.exists()
    else:
        assert code in (0, 1) and out.exists(), message
        with np.load(out) as d:
            assert np.isfinite(d["angles"]).all() and np.isfinite(d["joints"]).all()
            assert np.isfinite(d["min_clearance"]) and np.isfinite(d["tip_error"])
    assert sorted(p.name for p in folder.iterdir()) in (["fuzz.toml"], ["fuzz.toml", "run.npz"])
