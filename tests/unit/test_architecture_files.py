"""docs/architecture.md: trackcal.io is the only package that reads or writes files, but for the modules it lists.

The tree (model/, calib/, trackcal/) is read with :mod:`ast`: a call that
opens, reads or writes a file (``open``, ``Path.read_text``/``write_text``/
``read_bytes``/``write_bytes``, pandas/pyarrow/numpy/json/pickle/yaml
readers and writers given a file, ``savefig``, ``sqlite3.connect``,
``shutil.copy*``, the logger libraries' writers) outside ``trackcal/io/``
fails unless its module is in the document's list. A call whose target is an
in-memory buffer (a name bound to ``io.BytesIO()`` or ``io.StringIO()`` in the
same function) touches no file.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ARCHITECTURE = ROOT / "docs" / "architecture.md"
SOURCE_ROOTS = {"trackcal.model": ROOT / "model", "trackcal.calib": ROOT / "calib", "trackcal": ROOT / "trackcal"}

METHODS = {
    "read_text",
    "write_text",
    "read_bytes",
    "write_bytes",
    "read_csv",
    "read_parquet",
    "read_table",
    "write_table",
    "savefig",
    "savez",
    "savez_compressed",
    "savetxt",
    "loadtxt",
    "genfromtxt",
    "fromfile",
    "tofile",
    "open_csv",
    "fdopen",
    "to_parquet",
    "to_csv",
    "to_json",
    "to_hdf",
    "to_feather",
}
NAMES = {"open", "ParquetWriter", "ParquetFile", "CSVWriter", "TdmsFile", "TdmsWriter", "MDF", "PdfPages"}
QUALIFIED = {
    ("np", "save"),
    ("np", "load"),
    ("numpy", "save"),
    ("numpy", "load"),
    ("json", "dump"),
    ("json", "load"),
    ("pickle", "dump"),
    ("pickle", "load"),
    ("sqlite3", "connect"),
    ("os", "open"),
    ("shutil", "copy"),
    ("shutil", "copy2"),
    ("shutil", "copyfile"),
    ("shutil", "copytree"),
}
#: Without a target these return text.
TEXT_WITHOUT_TARGET = {"to_csv", "to_json"}


def _base_name(node: ast.expr) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return ""


def _buffers(function: ast.AST) -> set[str]:
    """Names a function binds to an in-memory buffer:
    ``io.BytesIO()``/``io.StringIO()``, and ``with X(buffer) as name``."""
    names: set[str] = set()
    for node in ast.walk(function):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            if _base_name(node.value.func) in ("BytesIO", "StringIO"):
                names.update(target.id for target in node.targets if isinstance(target, ast.Name))
    for node in ast.walk(function):
        if isinstance(node, ast.With):
            for item in node.items:
                call = item.context_expr
                if (
                    isinstance(call, ast.Call)
                    and call.args
                    and isinstance(call.args[0], ast.Name)
                    and call.args[0].id in names
                    and isinstance(item.optional_vars, ast.Name)
                ):
                    names.add(item.optional_vars.id)
    return names


def _touches(call: ast.Call, buffers: set[str]) -> str | None:
    """What file-touching call this is, or None."""
    function = call.func
    first = call.args[0] if call.args else None
    if isinstance(first, ast.Name) and first.id in buffers:
        return None  # written to memory
    if isinstance(function, ast.Name):
        return function.id if function.id in NAMES else None
    if not isinstance(function, ast.Attribute):
        return None
    if isinstance(function.value, ast.Name) and function.value.id in buffers:
        return None  # a writer on a buffer
    base = _base_name(function.value)
    if (base, function.attr) in QUALIFIED:
        return f"{base}.{function.attr}"
    if base == "yaml" and function.attr in ("dump", "safe_dump"):
        streamed = len(call.args) >= 2 or any(keyword.arg == "stream" for keyword in call.keywords)
        return f"yaml.{function.attr} to a file" if streamed else None
    if (
        function.attr in TEXT_WITHOUT_TARGET
        and first is None
        and not any(k.arg == "path_or_buf" for k in call.keywords)
    ):
        return None
    if function.attr in METHODS or (function.attr in NAMES and base != "webbrowser"):
        return function.attr
    return None


class _Scan(ast.NodeVisitor):
    """Collects the file-touching calls of a module, with the buffers of the functions they stand in."""

    def __init__(self) -> None:
        self.stack: list[set[str]] = [set()]
        self.found: list[tuple[int, str]] = []

    def visit_FunctionDef(self, node: ast.AST) -> None:
        self.stack.append(self.stack[-1] | _buffers(node))
        self.generic_visit(node)
        self.stack.pop()

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_Call(self, node: ast.Call) -> None:
        what = _touches(node, self.stack[-1])
        if what:
            self.found.append((node.lineno, what))
        self.generic_visit(node)


@functools.lru_cache(maxsize=1)
def file_touches() -> dict[str, tuple[str, ...]]:
    """Dotted module -> ``file:line: call`` of every file-touching call outside trackcal.io."""
    found: dict[str, tuple[str, ...]] = {}
    for package, folder in SOURCE_ROOTS.items():
        for path in sorted(folder.rglob("*.py")):
            relative = path.relative_to(folder).with_suffix("")
            if package == "trackcal" and relative.parts[0] in ("io",):
                continue
            module = ".".join((package, *relative.parts)).removesuffix(".__init__")
            scan = _Scan()
            scan.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
            if scan.found:
                found[module] = tuple(f"{path.relative_to(ROOT)}:{line}: {what}" for line, what in scan.found)
    return found


def documented_exceptions() -> dict[str, str]:
    """The modules docs/architecture.md lists as touching files themselves, with the reason it gives."""
    lines = ARCHITECTURE.read_text(encoding="utf-8").splitlines()
    start = next(index for index, line in enumerate(lines) if "The modules below touch files themselves" in line)
    first = next(index for index in range(start, len(lines)) if re.match(r"\s+- `", lines[index]))
    listed: dict[str, str] = {}
    current = None
    for line in lines[first:]:
        match = re.match(r"\s+- `([\w.]+)`: (.+)", line)
        if match:
            current = match.group(1)
            listed[current] = match.group(2)
        elif current is not None and line.startswith("    ") and line.strip():
            listed[current] += " " + line.strip()
        else:
            break
    return listed


def test_the_document_lists_who_else_touches_files_and_why():
    listed = documented_exceptions()
    assert {"trackcal.linemap.store", "trackcal.sweep.driver"} <= set(listed)
    assert all(len(reason.split()) >= 5 for reason in listed.values()), "each exception says why"


def test_only_io_and_the_listed_modules_touch_files():
    outside = {module: calls for module, calls in file_touches().items() if module not in documented_exceptions()}
    assert outside == {}, (
        "file I/O outside trackcal.io: move it behind a trackcal.io function, or list the module "
        "in docs/architecture.md with its reason"
    )


def test_every_listed_module_does_touch_files():
    touching = file_touches()
    stale = [module for module in documented_exceptions() if module not in touching]
    assert stale == [], "listed in docs/architecture.md but touching no file: take them off the list"


def test_the_scan_sees_what_it_looks_for():
    # independent of the tree: a snippet with one call of each kind, and one to a buffer that is not
    source = (
        "import io, json, sqlite3\n"
        "def f(path, frame, fig):\n"
        "    open(path)\n    path.write_text('x')\n    frame.to_csv(path)\n    json.dump({}, path)\n"
        "    sqlite3.connect(path)\n    fig.savefig(path)\n"
        "    buffer = io.BytesIO()\n    fig.savefig(buffer)\n    frame.to_csv()\n"
    )
    scan = _Scan()
    scan.visit(ast.parse(source))
    found = [what for _, what in scan.found]
    assert found == ["open", "write_text", "to_csv", "json.dump", "sqlite3.connect", "savefig"]
