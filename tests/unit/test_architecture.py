"""The rules of docs/architecture.md that the source itself keeps:
imports at the top, no private names imported, short functions.

Read with :mod:`ast` from the source of ``model/``, ``calib/`` and
``trackcal/`` (the installed ``trackcal`` tree), so that they hold whether or
not a module is imported at run time.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCE_FOLDERS = ("model", "calib", "trackcal")
#: The command modules load their workflow when the command runs, not when ``trackcal --help`` builds the parser.
COMMANDS = Path("trackcal") / "commands"

#: Libraries a function may import where it needs them, and why (docs/architecture.md, "Imports").
#: The import times are of ``import X`` after numpy, measured on the development machine.
LAZY_LIBRARIES = {
    "matplotlib": "plotting only consumes results: the figures load it (0.1-0.5 s) when they draw",
    "bokeh": "only the interactive line view needs it (bokeh.models 0.3 s)",
    "scipy": "its submodules cost 0.2-0.9 s each (scipy.signal 0.9 s): loaded by the function that uses one",
    "pandas": "0.35 s, for the sweep's results table and the report's table cells only",
    "optuna": "0.1 s and its samplers: the global search, the studies and their storage only",
    "casadi": "the symbolic model only where it is built: the numpy evaluation of the same physics never loads it",
    "sqlalchemy": "optional extra [postgres]: the sweep's storage in a database",
    "fcntl": "POSIX only: the file locks",
    "ctypes": "Linux only: renameat2 for the atomic exchange of folders",
}

#: Imports of trackcal inside functions outside trackcal/commands: (file, function, module) -> why. At most 5, each
#: for an optional dependency (issue 18); none is needed today.
LAZY_PROJECT_IMPORTS: dict[tuple[str, str, str], str] = {}

MAX_FUNCTION_LINES = 120


def _source_files() -> list[Path]:
    return [path for folder in SOURCE_FOLDERS for path in sorted((ROOT / folder).rglob("*.py"))]


def _functions(tree: ast.AST, prefix: str = ""):
    """Every function and method with its dotted name (nested ones too)."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield f"{prefix}{node.name}", node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def _imports_inside_functions() -> list[tuple[str, str, str, int]]:
    """(file, function, imported module, line) of every import statement inside a function body."""
    found = []
    for path in _source_files():
        relative = path.relative_to(ROOT)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        seen: set[int] = set()
        # innermost first (a nested function comes after its parent): a nested function's import is its own
        for name, function in reversed(list(_functions(tree))):
            for node in ast.walk(function):
                if id(node) in seen or not isinstance(node, (ast.Import, ast.ImportFrom)):
                    continue
                seen.add(id(node))
                if isinstance(node, ast.Import):
                    modules = [alias.name for alias in node.names]
                else:
                    modules = ["." * node.level + (node.module or "")]
                found.extend((relative.as_posix(), name, module, node.lineno) for module in modules)
    return found


def _is_project(module: str) -> bool:
    return module.startswith(".") or module == "trackcal" or module.startswith("trackcal.")


def test_the_scan_finds_imports_inside_functions():
    # what the checks below rely on: a lazy import the tree is known to have is found
    found = _imports_inside_functions()
    assert any(file == "trackcal/report/figures.py" and module.startswith("matplotlib") for file, _, module, _ in found)
    assert any(file.startswith("trackcal/commands/") and _is_project(module) for file, _, module, _ in found)


def test_imports_inside_functions_are_of_the_allowed_libraries_only():
    offenders = [
        f"{file}:{line} {function}: import {module}"
        for file, function, module, line in _imports_inside_functions()
        if not file.startswith(COMMANDS.as_posix() + "/")
        and not _is_project(module)
        and module.split(".")[0] not in LAZY_LIBRARIES
    ]
    assert not offenders, (
        "imports belong at the top of the module; a heavy or optional library may be imported where it is used "
        "if LAZY_LIBRARIES says why:\n" + "\n".join(offenders)
    )


def test_project_imports_inside_functions_only_where_allowed():
    found = [
        (file, function, module, line)
        for file, function, module, line in _imports_inside_functions()
        if not file.startswith(COMMANDS.as_posix() + "/") and _is_project(module)
    ]
    offenders = [
        f"{file}:{line} {function}: import {module}"
        for file, function, module, line in found
        if (file, function, module) not in LAZY_PROJECT_IMPORTS
    ]
    assert not offenders, (
        "trackcal modules are imported at the top of the module (only trackcal/commands loads its "
        "workflow lazily):\n" + "\n".join(offenders)
    )
    assert len(LAZY_PROJECT_IMPORTS) <= 5


def test_the_allowed_libraries_are_all_still_imported_lazily():
    # an entry nobody uses any more is a stale promise in the allow-list (the optional extras dask and psycopg2 are
    # loaded by trackcal.sweep.storage.require_extra, by name, with an error naming the extra where absent)
    used = {module.split(".")[0] for file, _, module, _ in _imports_inside_functions() if not _is_project(module)}
    stale = sorted(set(LAZY_LIBRARIES) - used)
    assert not stale, f"no function imports these any more: remove them from LAZY_LIBRARIES: {stale}"


def _underscore_imports(tree: ast.AST) -> list[tuple[int, str, str]]:
    """(line, module, name) of every ``from <trackcal module> import _name`` (a relative import counts as one)."""
    return [
        (node.lineno, "." * node.level + (node.module or ""), alias.name)
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and _is_project("." * node.level + (node.module or ""))
        for alias in node.names
        if alias.name.startswith("_") and not alias.name.startswith("__")
    ]


def test_no_module_imports_another_modules_underscore_names():
    """A name that two modules need is public (documented) in the lower-level one; tests may look inside."""
    found = []
    for path in _source_files():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        found.extend(
            f"{path.relative_to(ROOT)}:{line} from {module} import {name}"
            for line, module, name in _underscore_imports(tree)
        )
    assert not found, "imports of another module's private names (make them public where they belong):\n" + "\n".join(
        found
    )


def test_the_underscore_scan_sees_what_it_looks_for():
    source = (
        "from trackcal.calib.problem import _Data, CalibrationProblem\nfrom numpy import _core\nfrom . import _x as y\n"
    )
    assert _underscore_imports(ast.parse(source)) == [(1, "trackcal.calib.problem", "_Data"), (3, ".", "_x")]


def test_no_function_is_longer_than_120_lines():
    """From ``def`` (decorators apart) to the last line of the body, docstring included."""
    long = []
    for path in _source_files():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name, function in _functions(tree):
            lines = function.end_lineno - function.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                long.append(f"{path.relative_to(ROOT)}:{function.lineno} {name}: {lines} lines")
    assert not long, f"functions over {MAX_FUNCTION_LINES} lines (split them by job):\n" + "\n".join(long)


def test_the_length_scan_counts_from_def_to_the_last_line():
    source = (
        "class A:\n    def f(self):\n        x = 1\n\n        return x\n"
        "\n\ndef g():\n    def h():\n        pass\n    return h\n"
    )
    counted = {name: node.end_lineno - node.lineno + 1 for name, node in _functions(ast.parse(source))}
    assert counted == {"A.f": 4, "g": 4, "g.h": 2}


def test_the_command_line_loads_no_workflow_to_build_its_parser():
    # `trackcal --help` stays fast because each command loads
    # its workflow when it runs (benchmarks/bench_cli_startup.py)
    code = (
        "import sys; from trackcal.cli import build_parser; build_parser(); "
        "print(' '.join(sorted(m for m in sys.modules if m.startswith(('trackcal.workflows', 'trackcal.sweep', "
        "'trackcal.report', 'trackcal.linemap', 'trackcal.simulate', 'matplotlib', 'scipy', 'pandas', 'bokeh')))))"
    )
    loaded = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=ROOT
    ).stdout.split()
    assert loaded == []
