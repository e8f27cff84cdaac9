"""The layers: no import cycle among the package's modules, counting imports inside functions
(a function-level import does not hide one), no reference to a file outside the repository, no
module over LINE_LIMIT lines, and the public API (manip/public.py, docs/api.md) the one that
tools/ imports from."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).parent.parent
PACKAGES = {"manip": ROOT / "manip", "manip.kernels": ROOT / "kernels"}


def _modules() -> dict[str, Path]:
    """Module name -> file, for manip (its subpackages included) and manip.kernels."""
    out = {}
    for package, folder in PACKAGES.items():
        for file in folder.rglob("*.py"):
            parts = file.relative_to(folder).with_suffix("").parts
            if package == "manip" and parts[0] == "kernels":
                continue
            name = ".".join((package, *parts))
            out[name.removesuffix(".__init__")] = file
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


def test_no_module_over_the_line_limit():
    lines = {str(f.relative_to(ROOT)): len(f.read_text().splitlines()) for f in _modules().values()}
    over = {name: n for name, n in lines.items() if n > LINE_LIMIT}
    assert not over, f"over {LINE_LIMIT} lines: {over}"


def _api_page() -> dict[str, tuple[str, ...]]:
    """docs/api.md's modules (`## `module``) and names (a table row's first cell, `name`)."""
    out: dict[str, list[str]] = {}
    module = None
    for line in (ROOT / "docs" / "api.md").read_text().splitlines():
        if m := re.fullmatch(r"## `([\w.]+)`", line):
            module = m.group(1)
            out[module] = []
        elif module and (m := re.match(r"\| `(\w+)` \|", line)):
            out[module].append(m.group(1))
    return {k: tuple(v) for k, v in out.items()}


def test_the_api_page_lists_the_public_names():
    from manip.public import PUBLIC

    page = _api_page()
    assert list(page) == list(PUBLIC)
    assert {k: sorted(v) for k, v in page.items()} == {k: sorted(v) for k, v in PUBLIC.items()}


def test_every_public_name_exists():
    import importlib

    from manip.public import PUBLIC

    missing = [
        f"{module}.{name}"
        for module, names in PUBLIC.items()
        for name in names
        if not hasattr(importlib.import_module(module), name)
    ]
    assert not missing, missing


def _private_uses(tree: ast.AST, public: dict[str, tuple[str, ...]]) -> list[str]:
    """The manip imports of a parsed file that are not public: a module not in `public`, a
    name not listed for its module, and an attribute of a public module bound by an import
    (`geometry.x` after `from manip import geometry`) that is not listed for it."""
    bad: list[str] = []
    bound: dict[str, str] = {}  # local name -> the public module it names

    def check(module: str, name: str) -> None:
        if f"{module}.{name}" in public:
            return
        if module not in public or name not in public[module]:
            bad.append(f"{module}.{name}")

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "manip":
            if node.level:
                bad.append(node.module)
                continue
            if node.module not in public:  # a subpackage: only its public modules
                names = [f"{node.module}.{a.name}" for a in node.names]
                bad += [name for name in names if name not in public]
                for a in node.names:
                    bound[a.asname or a.name] = f"{node.module}.{a.name}"
                continue
            for a in node.names:
                check(node.module, a.name)
                if f"{node.module}.{a.name}" in public:
                    bound[a.asname or a.name] = f"{node.module}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] != "manip":
                    continue
                if a.name not in public:
                    bad.append(a.name)
                elif a.asname:
                    bound[a.asname] = a.name
                else:  # `import manip.x` binds manip
                    bound["manip"] = "manip"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound:
            check(bound[node.value.id], node.attr)
    return bad


def test_tools_use_the_public_api_only():
    from manip.public import PUBLIC

    bad = {}
    for file in sorted((ROOT / "tools").rglob("*.py")):
        found = _private_uses(ast.parse(file.read_text()), PUBLIC)
        if found:
            bad[str(file.relative_to(ROOT))] = sorted(set(found))
    assert not bad, bad


def test_the_public_api_check_finds_private_uses():
    public = {"manip": ("run",), "manip.scene.geometry": ("chain_joints",)}
    source = """
import manip
import manip.kernels.verify
from manip.scene import geometry
from manip.method import stages
from manip.scene.geometry import _inside, chain_joints
from manip.kernels import verify
geometry.chain_joints(0)
geometry._private(0)
manip.run(0)
manip.internal(0)
"""
    assert sorted(_private_uses(ast.parse(source), public)) == [
        "manip.internal", "manip.kernels.verify", "manip.kernels.verify", "manip.method.stages",
        "manip.scene.geometry._inside", "manip.scene.geometry._private",
    ]  # fmt: skip


FUNCTION_LIMIT = 100


def test_no_kernel_or_device_function_over_the_function_limit():
    """Every @wp.kernel and @wp.func, nested ones included, fits on a screen or two."""
    long = {}
    for name, file in _modules().items():
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.FunctionDef) and any(_is_warp(d) for d in node.decorator_list):
                count = node.end_lineno - node.lineno + 1
                if count > FUNCTION_LIMIT:
                    long[f"{name}.{node.name}"] = count
    assert not long, f"over {FUNCTION_LIMIT} lines: {long}"


def _is_warp(decorator: ast.expr) -> bool:
    """Whether a decorator is wp.kernel or wp.func (called with options or not)."""
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    return isinstance(target, ast.Attribute) and target.attr in ("kernel", "func")
