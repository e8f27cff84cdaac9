"""The layers: no import cycle among the package's modules, counting imports inside functions
(a function-level import does not hide one), and no reference to a file outside the
repository."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PACKAGES = {"manip": ROOT / "manip", "manip.kernels": ROOT / "kernels"}


def _modules() -> dict[str, Path]:
    out = {}
    for package, folder in PACKAGES.items():
        for file in folder.glob("*.py"):
            out[package if file.stem == "__init__" else f"{package}.{file.stem}"] = file
    return out


def _imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package modules it imports anywhere in its file. `from manip import X`
    counts X where X is a module, and the package itself only for names other than the two it
    defines for the command line (METHOD_NAMES, __version__)."""
    graph = {name: set() for name in modules}
    for name, file in modules.items():
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                subs = {f"{node.module}.{a.name}" for a in node.names} & modules.keys()
                rest = [a.name for a in node.names if f"{node.module}.{a.name}" not in modules]
                if any(r not in ("METHOD_NAMES", "__version__") for r in rest) and node.module in modules:
                    subs.add(node.module)
            elif isinstance(node, ast.Import):
                subs = {a.name for a in node.names} & modules.keys()
            else:
                continue
            graph[name] |= subs - {name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle, as a list of modules, or None (depth-first search)."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(v):
        state[v] = 1
        path.append(v)
        for w in sorted(graph[v]):
            if state.get(w) == 1:
                return path[path.index(w) :] + [w]
            if w not in state:
                found = visit(w)
                if found:
                    return found
        state[v] = 2
        path.pop()
        return None

    for v in sorted(graph):
        if v not in state:
            found = visit(v)
            if found:
                return found
    return None


def test_no_import_cycle():
    cycle = _cycle(_imports(_modules()))
    assert cycle is None, " -> ".join(cycle)


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_no_reference_to_a_file_outside_the_repository():
    """The reading of the paper, the formats and the house style live in docs/."""
    pattern = re.compile(r"\b(SPEC|CONTRACT\.md|STYLE\.md|PEERS\.md)\b")
    files = [f for f in ROOT.rglob("*") if f.suffix in (".py", ".md", ".toml", ".cpp")]
    # the repository's own files: no hidden folder (.git, a .venv), no build output
    files = [
        f for f in files
        if not any(part.startswith(".") or part in ("build", "dist") for part in f.relative_to(ROOT).parts)
        and "site-packages" not in f.parts
    ]  # fmt: skip
    hits = [
        f"{f.relative_to(ROOT)}:{i}" for f in files for i, line in enumerate(f.read_text().splitlines(), 1)
        if pattern.search(line) and f.name != Path(__file__).name
    ]  # fmt: skip
    assert not hits, hits


def test_kernels_import_nothing_from_the_host_side():
    """kernels/ is Warp only: it imports manip.kernels.* and never manip's host modules."""
    modules = _modules()
    graph = _imports(modules)
    host = {name for name in modules if not name.startswith("manip.kernels")}
    bad = {k: sorted(v & host) for k, v in graph.items() if k.startswith("manip.kernels") and v & host}
    assert not bad, bad


LINE_LIMIT = 600
OVER_THE_LIMIT = {"kernels/verify.py"}
"""the modules allowed over LINE_LIMIT lines"""


def test_no_module_over_the_line_limit():
    lines = {str(f.relative_to(ROOT)): len(f.read_text().splitlines()) for f in _modules().values()}
    over = {name: n for name, n in lines.items() if n > LINE_LIMIT and name not in OVER_THE_LIMIT}
    assert not over, f"over {LINE_LIMIT} lines: {over}"
    assert OVER_THE_LIMIT <= lines.keys()

