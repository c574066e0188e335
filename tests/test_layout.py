"""The layout the code keeps (DESIGN.md, "The third stage"), read from the source by AST.

- the import graph of ``wmr_hil/`` and ``bridges/`` (installed as ``wmr_hil.bridges``) has
  no loop, counting every import (top level, inside functions, under TYPE_CHECKING);
- the control side (``wmr_hil.control``, ``wmr_hil.sensing``) imports neither the fault
  layer, a bridge, the run, the configuration, the CLI nor the campaigns;
- one import name: nothing in the repository imports or runs ``bridges`` by its folder name;
- no module over 400 lines;
- every package folder has an ``__init__.py`` with a docstring.
"""

from __future__ import annotations

import ast
import re
import subprocess
import tomllib
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# installed name -> folder of the repository
PACKAGES = {"wmr_hil": ROOT / "wmr_hil", "wmr_hil.bridges": ROOT / "bridges"}
MAX_LINES = 400


@cache
def modules() -> dict[str, Path]:
    """Every module of the code by its installed dotted name (a package by its __init__)."""
    out: dict[str, Path] = {}
    for pkg, folder in PACKAGES.items():
        for f in sorted(folder.rglob("*.py")):
            parts = f.relative_to(folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            name = ".".join((pkg, *parts))
            if pkg == "wmr_hil" and name.startswith("wmr_hil.bridges"):
                continue  # not a folder of wmr_hil/ (bridges/ is mapped in)
            out[name] = f
    return out


def _owner(name: str) -> str | None:
    """The module of ours that ``name`` (a module, or a module's attribute) resolves to."""
    mods = modules()
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def _imported_names(name: str, path: Path, node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    if node.level:  # relative: from the module's package, one level up per extra dot
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        base = package[: len(package) - (node.level - 1)]
        mod = ".".join(base + ([node.module] if node.module else []))
    else:
        mod = node.module or ""
    # `from pkg import sub` imports the module pkg.sub when there is one, else pkg itself
    return [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules() else mod for a in node.names]


@cache
def import_graph() -> dict[str, frozenset[str]]:
    """module -> the modules of ours it imports (anywhere in its source)."""
    graph = {}
    for name, path in modules().items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        targets = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for imported in _imported_names(name, path, node):
                    owner = _owner(imported)
                    if owner is not None and owner != name:
                        targets.add(owner)
        graph[name] = frozenset(targets)
    return graph


def _loops(graph: dict[str, frozenset[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    loops = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            for w in children:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        loops.append(sorted(comp))
    return loops


def _cycle_in(component: list[str], graph: dict[str, frozenset[str]]) -> list[str]:
    """One concrete import cycle inside a loop, for the failure message."""
    members = set(component)
    start = component[0]
    path, seen = [start], {start}
    while True:
        nxt = sorted(graph[path[-1]] & members)
        back = [w for w in nxt if w in seen]
        if back:
            return path[path.index(back[0]):] + [back[0]]
        path.append(nxt[0])
        seen.add(nxt[0])


def test_the_graph_helpers_find_a_loop_and_resolve_relative_imports():
    assert _loops({"a": frozenset("b"), "b": frozenset("c"), "c": frozenset("a"), "d": frozenset("a")}) \
        == [["a", "b", "c"]]
    assert _loops({"a": frozenset("b"), "b": frozenset()}) == []
    g = import_graph()
    assert "wmr_hil.bridges.can.link" in g and "wmr_hil.control.signals" in g
    # the graph sees something: the run imports the control side
    assert any(t.startswith("wmr_hil.control") for t in g["wmr_hil.run.loop"])


def test_the_import_graph_has_no_loop():
    graph = import_graph()
    loops = _loops(graph)
    msg = "\n".join(f"loop of {len(c)} modules: {' -> '.join(_cycle_in(c, graph))}" for c in loops)
    assert not loops, f"import loops in wmr_hil/ and bridges/:\n{msg}"


CONTROL_SIDE = ("wmr_hil.control", "wmr_hil.sensing")
NOT_FOR_THE_CONTROL_SIDE = ("wmr_hil.seam", "wmr_hil.bridges", "wmr_hil.run", "wmr_hil.config",
                            "wmr_hil.cli", "wmr_hil.campaign")


def _within(name: str, packages: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in packages)


def test_the_control_side_imports_no_fault_layer_bridge_run_config_cli_or_campaign():
    graph = import_graph()
    assert any(_within(m, CONTROL_SIDE) for m in graph)
    bad = sorted(f"{m} imports {t}" for m, ts in graph.items() if _within(m, CONTROL_SIDE)
                 for t in ts if _within(t, NOT_FOR_THE_CONTROL_SIDE))
    assert not bad, "\n".join(bad)


# the package by its folder name: `import bridges`, `from bridges.can import x`,
# `python -m bridges.zenoh`, ["-m", "bridges.can"], import_module("bridges.x"), "bridges.x:y"
SECOND_NAME = re.compile(
    r"^\s*(?:import|from)\s+bridges\b"
    r"|-m\s+bridges\b"
    r"|[\"']-m[\"']\s*,\s*[\"']bridges\b"
    r"|import_module\(\s*[\"']bridges\b"
    r"|(?<![\w./-])[\"']bridges\.\w",
    re.MULTILINE,
)


def _tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, text=True,
                             check=True, timeout=60).stdout
        names = [n for n in out.split("\0") if n]
    except (OSError, subprocess.SubprocessError):  # not a git checkout: every file
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file()
                 and not any(part.startswith(".") or part in ("build", "__pycache__")
                             for part in p.relative_to(ROOT).parts)]
    files = []
    for n in names:
        p = ROOT / n
        if p.is_file() and p.resolve() != Path(__file__).resolve():
            try:
                p.read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                continue  # binary
            files.append(p)
    return files


def test_second_name_pattern_catches_the_forms_it_names():
    for text in ("import bridges", "from bridges.can import link", "  import bridges.zenoh as z",
                 "python -m bridges.zenoh node", '[sys.executable, "-m", "bridges.can"]',
                 'importlib.import_module("bridges.fmu")', 'x = "bridges.can.link:CanLink"'):
        assert SECOND_NAME.search(text), text
    for text in ("from wmr_hil.bridges.can import link", "python -m wmr_hil.bridges.zenoh",
                 '"wmr_hil.bridges.can"', "see bridges/can/link.py", "the bridges package"):
        assert not SECOND_NAME.search(text), text


def test_one_import_name_nothing_imports_or_runs_bridges_by_its_folder_name():
    files = _tracked_text_files()
    assert any(p.name == "pyproject.toml" for p in files)
    hits = []
    for p in files:
        text = p.read_text(encoding="utf-8")
        for m in SECOND_NAME.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            hits.append(f"{p.relative_to(ROOT)}:{line}: {text.splitlines()[line - 1].strip()}")
    assert not hits, "use wmr_hil.bridges, the one import name:\n" + "\n".join(hits)


def test_no_module_over_400_lines():
    long = []
    for path in modules().values():
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES:
            long.append(f"{path.relative_to(ROOT)}: {n} lines")
    assert not long, f"modules over {MAX_LINES} lines:\n" + "\n".join(long)


def _package_folders() -> set[Path]:
    """Folders of wmr_hil/ and bridges/ that hold Python, and every folder pyproject installs."""
    folders = {f.parent for folder in PACKAGES.values() for f in folder.rglob("*.py")
               if "__pycache__" not in f.parts}
    setup = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]
    dirs = setup["package-dir"]
    for pkg in setup["packages"]:
        mapped = max((k for k in dirs if pkg == k or pkg.startswith(k + ".")), key=len)
        folders.add(ROOT / dirs[mapped] / Path(*pkg[len(mapped):].split(".")))
    return folders


def test_every_package_folder_has_an_init_with_a_docstring():
    folders = _package_folders()
    assert ROOT / "bridges" / "can" in folders and ROOT / "wmr_hil" / "control" in folders
    bad = []
    for d in sorted(folders):
        init = d / "__init__.py"
        if not init.is_file():
            bad.append(f"{d.relative_to(ROOT)}/: no __init__.py")
        elif not ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))):
            bad.append(f"{init.relative_to(ROOT)}: no docstring")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("pkg", sorted(PACKAGES))
def test_modules_are_found_by_their_installed_name(pkg):
    assert pkg in modules()
