"""The package layout: every package is installed, one import root, and the imports point one way.

The import graph is read from the source with :mod:`ast` (every ``import``
statement, also those inside functions), so these checks hold whether or not
a module is imported at run time.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10: the dev extra installs tomli there
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGE_DIRS = PYPROJECT["tool"]["setuptools"]["package-dir"]
PACKAGES = PYPROJECT["tool"]["setuptools"]["packages"]


def _source_roots() -> dict[str, Path]:
    """Import name -> folder, for trackcal and the folders mapped into it (model/, calib/, data/)."""
    return {name: ROOT / folder for name, folder in PACKAGE_DIRS.items()}


def _package_folders() -> dict[str, Path]:
    """Dotted package name -> folder, for every folder with an ``__init__.py`` under the source roots."""
    found: dict[str, Path] = {}
    for name, folder in _source_roots().items():
        for init in folder.rglob("__init__.py"):
            relative = init.parent.relative_to(folder)
            dotted = ".".join((name, *relative.parts)) if relative.parts else name
            found[dotted] = init.parent
    return found


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the installed tree."""
    modules: dict[str, Path] = {}
    for package, folder in _package_folders().items():
        for path in folder.glob("*.py"):
            modules[package if path.name == "__init__.py" else f"{package}.{path.stem}"] = path
    return modules


MODULES = _modules()


def _imports(module: str, path: Path) -> list[tuple[str, int]]:
    """Every module name the file imports (absolute, relative imports resolved), with its line."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((alias.name, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((target, node.lineno))
            # ``from package import submodule`` imports the submodule too
            found.extend(
                (f"{target}.{alias.name}", node.lineno) for alias in node.names if f"{target}.{alias.name}" in MODULES
            )
    return found


def _graph() -> dict[str, set[str]]:
    """Module -> the trackcal modules it imports."""
    graph: dict[str, set[str]] = {}
    for module, path in MODULES.items():
        targets = set()
        for name, _line in _imports(module, path):
            # importing a.b.c imports the module a.b.c (or, for a name in it, its module)
            while name and name not in MODULES:
                name = name.rpartition(".")[0]
            if name and name != module:
                targets.add(name)
        graph[module] = targets
    return graph


GRAPH = _graph()


def test_every_package_folder_is_listed_in_pyproject():
    missing = sorted(set(_package_folders()) - set(PACKAGES))
    assert not missing, f"add to [tool.setuptools] packages in pyproject.toml: {missing}"
    stale = sorted(set(PACKAGES) - set(_package_folders()))
    assert not stale, f"listed in pyproject.toml but not a package folder: {stale}"


def test_the_modules_are_found():
    # the checks below are only as good as the module list: it holds every layer
    for module in (
        "trackcal.cli",
        "trackcal.model.chain",
        "trackcal.calib.problem",
        "trackcal.io.paramfile",
        "trackcal.sweep",
    ):
        assert module in MODULES
    assert "trackcal.model.chain" in GRAPH["trackcal.calib.problem"] or any(
        target.startswith("trackcal.model") for target in GRAPH["trackcal.calib.problem"]
    )


def test_nothing_imports_a_top_level_model_or_calib():
    offenders = [
        f"{path.relative_to(ROOT)}:{line} imports {name}"
        for module, path in MODULES.items()
        for name, line in _imports(module, path)
        if name.split(".")[0] in ("model", "calib", "data")
    ]
    assert not offenders, "\n".join(offenders)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []
    counter = [0]

    def visit(node: str) -> None:
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def test_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles():
    assert _cycles(GRAPH) == []


def test_no_circles_between_subpackages():
    # one level up: trackcal.io, trackcal.calib, ... (a module of one importing one of the other)
    def package(module: str) -> str:
        return ".".join(module.split(".")[:2])

    packages: dict[str, set[str]] = {}
    for module, targets in GRAPH.items():
        packages.setdefault(package(module), set()).update(
            package(target) for target in targets if package(target) != package(module) and target != "trackcal"
        )
    assert _cycles(packages) == []


def _violations(source: str, forbidden: tuple[str, ...], allowed: tuple[str, ...] = ()) -> list[str]:
    def inside(name: str, prefixes: tuple[str, ...]) -> bool:
        return any(name == prefix or name.startswith(prefix + ".") for prefix in prefixes)

    return sorted(
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        if inside(module, (source,))
        for target in targets
        if inside(target, forbidden) and not inside(target, allowed)
    )


def test_model_imports_nothing_outside_model():
    # trackcal.errors is a leaf (exception types only) that every layer may raise
    assert _violations("trackcal.model", ("trackcal",), ("trackcal.model", "trackcal.errors")) == []


def test_calib_imports_no_edge():
    edges = tuple(f"trackcal.{name}" for name in ("io", "workflows", "commands", "report", "sweep", "simulate", "cli"))
    assert _violations("trackcal.calib", edges) == []


def test_workflows_import_no_command():
    assert _violations("trackcal.workflows", ("trackcal.commands", "trackcal.cli")) == []


def test_the_default_line_ships_with_its_run_survey_and_truth():
    """A packaging fault is a failure, not a skip: the tests and the demo that use the line rely on this."""
    from trackcal.io.shipped import LINES_DIR

    line = LINES_DIR / "alicante-l1"
    for name in ("config.yaml", "run/run.yaml", "run/accel.csv", "run/gps.csv", "run/trolley.csv", "truth/profile.csv"):
        assert (line / name).is_file(), f"the shipped default line lacks {name} (package data in pyproject.toml)"


def test_no_module_imports_another_modules_underscore_names():
    """What is shared is public: ``from trackcal.x import _name`` is a private name leaking between rooms."""
    leaks = []
    for root in (ROOT / "model", ROOT / "calib", ROOT / "trackcal"):
        for path in sorted(root.rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("trackcal"):
                    private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                    if private:
                        leaks.append(f"{path.relative_to(ROOT)}:{node.lineno}: {', '.join(private)} from {node.module}")
    assert not leaks, "\n".join(leaks)
