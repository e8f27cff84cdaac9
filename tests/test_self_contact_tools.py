"""tools/same_runs.py (two trees' runs compared bit for bit) and tools/self_contact.py (runs
with self-contact counted) on a few scenes."""

import importlib.util
from pathlib import Path

from manip.method.methods import preset_control, solve
from manip.scene import geometry
from manip.scene.generate import random_scene

ROOT = Path(__file__).resolve().parents[1]


def _tool(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_same_runs_finds_every_difference_and_only_those():
    same_runs = _tool("same_runs")
    assert same_runs.seed_range("0-2,7") == [0, 1, 2, 7]
    mine = {"slide-fast": same_runs.digest("slide-fast", [0, 1, 2], chunk=2)}
    assert same_runs.compare(mine, {"slide-fast": same_runs.digest("slide-fast", [0, 1, 2], chunk=3)}) == []
    theirs = {"slide-fast": {k: dict(v) for k, v in mine["slide-fast"].items()}}
    theirs["slide-fast"]["random_00001"]["increments"] += 1
    theirs["slide-fast"]["random_00002"]["angles_sha256"] = "0" * 64
    del theirs["slide-fast"]["random_00000"]["status"]  # a key one tree lacks is not compared
    lines = same_runs.compare(mine, theirs)
    assert len(lines) == 2
    assert lines[0].startswith("slide-fast random_00001 increments: ")
    assert lines[1].startswith("slide-fast random_00002 angles_sha256: ")


def test_self_contact_counts_are_the_runs_own():
    """The tool's counts on four random fields from the "along" accordion (which crosses itself)
    and four from their own start (the "across" fold, clear), against the runs' own flags and
    NumPy."""
    import dataclasses

    from manip.control.controller import default_start

    tool = _tool("self_contact")
    scenes = []
    for seed in range(4):
        sc = random_scene(seed)
        scenes.append(dataclasses.replace(sc, initial=default_start(sc, sc.goal - sc.base, "along")))
    scenes += [random_scene(s) for s in (21, 26, 28, 35)]
    got = tool.count(scenes, "slide-fast", chunk=8)
    res = solve(scenes, preset_control("slide-fast"), keep=True).results
    start = [
        geometry.chain_self_contact(r.scene.base, r.scene.link_length, r.angles[0]) is not None for r in res
    ]
    end = [
        geometry.chain_self_contact(r.scene.base, r.scene.link_length, r.angles[-1]) is not None for r in res
    ]
    assert got["runs"] == 8 and got["reached"] == sum(r.reached for r in res)
    assert got["start"] == sum(start) == sum(r.self_collided_at == 0 for r in res) == 4
    assert got["anywhere"] == sum(r.self_collided for r in res)
    assert got["in motion"] == 4 + sum(r.self_collided_at > 0 for r in res)  # a crossing start still crosses
    assert got["end"] == sum(end)
    assert got["reached, touched"] == sum(r.reached and r.self_collided for r in res)
    clear = [
        not geometry.self_contact_pairs(r.scene.base, r.scene.link_length, r.angles).any(axis=(1, 2)).all()
        for r in res
    ]
    assert got["came clear"] == sum(s and c for s, c in zip(start, clear, strict=True))
    assert got["touched again"] <= got["came clear"]
    assert 0 < sum(r.self_collided_at > 0 for r in res) < 4  # some clear starts touch later, not all
