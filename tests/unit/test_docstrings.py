"""numpydoc on the public API of trackcal.model, trackcal.calib, trackcal.validation and trackcal.linemap.

Read from the source with :mod:`ast`, so nothing is imported. Public: a module-level function or class in the
module's ``__all__`` or whose name does not start with an underscore, and the methods of a public class whose names
do not start with one (with ``__init__`` and ``__call__``, which are its constructor and call). Every such function:

- has a docstring;
- with arguments other than ``self``/``cls``: a ``Parameters`` section naming each of them (keyword-only ones too,
  ``*args``/``**kwargs`` by their names ``args``/``kwargs``), and naming nothing that is not an argument;
- returning something (a return annotation other than ``None``, or a ``return value`` in its own body): a
  ``Returns`` section, or ``Yields`` for a generator.

A property needs a docstring only (its first line says what it is; no ``Returns``). A class's ``__init__`` may be
documented in the class docstring, as numpydoc allows. A public dataclass has no ``__init__`` of its own: its
docstring has an ``Attributes`` section naming every field (``ClassVar`` excepted). Every offender is reported at
once, with file:line.
"""

from __future__ import annotations

import ast
import inspect
import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {
    "trackcal.model": ROOT / "model",
    "trackcal.calib": ROOT / "calib",
    "trackcal.validation": ROOT / "trackcal" / "validation",
    "trackcal.linemap": ROOT / "trackcal" / "linemap",
}
PUBLIC_DUNDERS = {"__init__", "__call__"}
PROPERTY_DECORATORS = {"property", "cached_property"}
SECTION_UNDERLINE = re.compile(r"^-{3,}$")


@dataclass(frozen=True)
class Checked:
    """One public function, method or dataclass and what its docstring lacks.

    Attributes
    ----------
    where : str
        ``file:line`` of its ``def`` or ``class``.
    name : str
        Qualified name (``Class.method`` for a method, ``Class`` for a dataclass's fields).
    needs_sections : bool
        Whether it has arguments, fields or returns something (a function with neither needs a docstring only).
    problems : tuple of str
        What is missing; empty when the docstring is complete.
    """

    where: str
    name: str
    needs_sections: bool
    problems: tuple[str, ...]


def sections(docstring: str) -> dict[str, list[str]]:
    """The numpydoc sections of a docstring: title -> its lines (dedented), the title's underline excluded.

    Parameters
    ----------
    docstring : str
        The docstring as :func:`ast.get_docstring` gives it (not yet dedented).

    Returns
    -------
    dict of str to list of str
        Each section title (a line followed by a line of at least three dashes) with the lines up to the next title.
    """
    lines = inspect.cleandoc(docstring).splitlines()
    found: dict[str, list[str]] = {}
    current: list[str] | None = None
    index = 0
    while index < len(lines):
        line = lines[index]
        following = lines[index + 1].strip() if index + 1 < len(lines) else ""
        if line.strip() and not line.startswith(" ") and SECTION_UNDERLINE.match(following):
            current = found.setdefault(line.strip(), [])
            index += 2
            continue
        if current is not None:
            current.append(line)
        index += 1
    return found


def entry_names(section_lines: list[str]) -> list[str]:
    """The names a Parameters-like section documents: its unindented lines, ``a, b : type`` giving ``a`` and ``b``.

    Parameters
    ----------
    section_lines : list of str
        The lines of one section, as :func:`sections` returns them.

    Returns
    -------
    list of str
        The documented names, leading ``*``/``**`` removed, in order.
    """
    names = []
    for line in section_lines:
        if not line.strip() or line.startswith((" ", "\t")):
            continue
        head = line.split(" : ", 1)[0].rstrip(":").strip()
        names.extend(part.strip().lstrip("*") for part in head.split(",") if part.strip())
    return names


def _has_entry(section_lines: list[str] | None) -> bool:
    return bool(section_lines) and any(line.strip() and not line.startswith((" ", "\t")) for line in section_lines)


def _decorator_names(node: ast.FunctionDef | ast.AsyncFunctionDef) -> set[str]:
    names = set()
    for decorator in node.decorator_list:
        target = decorator.func if isinstance(decorator, ast.Call) else decorator
        if isinstance(target, ast.Attribute):
            names.add(target.attr)
        elif isinstance(target, ast.Name):
            names.add(target.id)
    return names


def _own_body_nodes(node: ast.AST):
    """Every node in a function's body, without descending into nested functions, lambdas or classes."""
    stack = list(ast.iter_child_nodes(node))
    while stack:
        child = stack.pop()
        yield child
        if not isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            stack.extend(ast.iter_child_nodes(child))


def _returns_value(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    annotation = node.returns
    if annotation is not None:
        is_none = isinstance(annotation, ast.Constant) and annotation.value in (None, "None")
        return not is_none
    return any(
        isinstance(child, ast.Return)
        and child.value is not None
        and not (isinstance(child.value, ast.Constant) and child.value.value is None)
        for child in _own_body_nodes(node)
    )


def _is_generator(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any(isinstance(child, (ast.Yield, ast.YieldFrom)) for child in _own_body_nodes(node))


def _argument_names(node: ast.FunctionDef | ast.AsyncFunctionDef, in_class: bool) -> list[str]:
    arguments = node.args
    positional = [argument.arg for argument in (*arguments.posonlyargs, *arguments.args)]
    if in_class and "staticmethod" not in _decorator_names(node) and positional and positional[0] in ("self", "cls"):
        positional = positional[1:]
    names = positional + [argument.arg for argument in arguments.kwonlyargs]
    if arguments.vararg is not None:
        names.append(arguments.vararg.arg)
    if arguments.kwarg is not None:
        names.append(arguments.kwarg.arg)
    return names


def check_function(
    node: ast.FunctionDef | ast.AsyncFunctionDef, where: str, qualified_name: str, class_docstring: str | None = None
) -> Checked:
    """What one function's docstring lacks.

    Parameters
    ----------
    node : ast.FunctionDef or ast.AsyncFunctionDef
        The function.
    where : str
        ``file:line`` to report it by.
    qualified_name : str
        Its name, with its class for a method.
    class_docstring : str or None
        For a method, its class's docstring (where ``__init__``'s parameters may be documented instead).

    Returns
    -------
    Checked
        The function, whether it needs sections at all, and its problems (empty when complete).
    """
    in_class = class_docstring is not None or "." in qualified_name
    docstring = ast.get_docstring(node, clean=False)
    if _decorator_names(node) & PROPERTY_DECORATORS:
        return Checked(where, qualified_name, False, () if docstring else ("no docstring",))
    if "setter" in _decorator_names(node) or "deleter" in _decorator_names(node):
        return Checked(where, qualified_name, False, ())
    arguments = _argument_names(node, in_class)
    returns = _returns_value(node)
    generator = _is_generator(node)
    needs_sections = bool(arguments) or returns or generator
    if node.name == "__init__" and not (docstring and "Parameters" in sections(docstring)) and class_docstring:
        docstring = class_docstring
    if not docstring:
        return Checked(where, qualified_name, needs_sections, ("no docstring",))
    found = sections(docstring)
    problems = []
    if arguments:
        parameters = found.get("Parameters")
        if parameters is None:
            problems.append("no Parameters section")
        else:
            documented = entry_names(parameters) + entry_names(found.get("Other Parameters", []))
            missing = [name for name in arguments if name not in documented]
            extra = [name for name in documented if name not in arguments]
            if missing:
                problems.append("Parameters does not name " + ", ".join(missing))
            if extra:
                problems.append("Parameters names what is not an argument: " + ", ".join(extra))
    elif "Parameters" in found and node.name != "__init__":
        extra = entry_names(found["Parameters"])
        if extra:
            problems.append("Parameters names what is not an argument: " + ", ".join(extra))
    if generator:
        if not _has_entry(found.get("Yields")):
            problems.append("a generator without a Yields section")
    elif returns and not _has_entry(found.get("Returns")):
        problems.append("returns a value but has no Returns section")
    return Checked(where, qualified_name, needs_sections, tuple(problems))


def _public_names(tree: ast.Module) -> set[str]:
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets):
            try:
                return set(ast.literal_eval(node.value))
            except ValueError:
                return set()
    return set()


def _is_public(name: str, listed: set[str]) -> bool:
    return name in listed or not name.startswith("_")


def _is_dataclass(node: ast.ClassDef) -> bool:
    return any(
        (target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")) == "dataclass"
        for target in (d.func if isinstance(d, ast.Call) else d for d in node.decorator_list)
    )


def _field_names(node: ast.ClassDef) -> list[str]:
    names = []
    for statement in node.body:
        if isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name):
            annotation = ast.unparse(statement.annotation)
            if not annotation.startswith(("ClassVar", "typing.ClassVar")):
                names.append(statement.target.id)
    return names


def check_dataclass_fields(node: ast.ClassDef, where: str, qualified_name: str) -> Checked:
    """What a dataclass's docstring lacks: an ``Attributes`` section naming every field.

    Parameters
    ----------
    node : ast.ClassDef
        The dataclass.
    where : str
        ``file:line`` to report it by.
    qualified_name : str
        Its name, with its enclosing classes.

    Returns
    -------
    Checked
        The class and its problems (empty when every field is named).
    """
    fields = _field_names(node)
    docstring = ast.get_docstring(node, clean=False)
    if not docstring:
        return Checked(where, qualified_name, bool(fields), ("no docstring",))
    if not fields:
        return Checked(where, qualified_name, False, ())
    attributes = sections(docstring).get("Attributes")
    if attributes is None:
        return Checked(where, qualified_name, True, ("a dataclass without an Attributes section",))
    documented = entry_names(attributes)
    problems = []
    missing = [name for name in fields if name not in documented]
    extra = [name for name in documented if name not in fields]
    if missing:
        problems.append("Attributes does not name " + ", ".join(missing))
    if extra:
        problems.append("Attributes names what is not a field: " + ", ".join(extra))
    return Checked(where, qualified_name, True, tuple(problems))


def check_class(node: ast.ClassDef, path_text: str, prefix: str = "") -> list[Checked]:
    """Every public method of one public class (and of its public nested classes), checked; a dataclass's fields too.

    Parameters
    ----------
    node : ast.ClassDef
        The class.
    path_text : str
        The file, as reported (the line is appended).
    prefix : str
        The qualified names of the enclosing classes with a trailing dot, empty at module level.

    Returns
    -------
    list of Checked
        One for the fields of a dataclass, then one for each public method.
    """
    name = f"{prefix}{node.name}"
    class_docstring = ast.get_docstring(node, clean=False) or ""
    found = [check_dataclass_fields(node, f"{path_text}:{node.lineno}", name)] if _is_dataclass(node) else []
    for child in node.body:
        if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if child.name.startswith("_") and child.name not in PUBLIC_DUNDERS:
                continue
            if "overload" in _decorator_names(child):
                continue
            found.append(check_function(child, f"{path_text}:{child.lineno}", f"{name}.{child.name}", class_docstring))
        elif isinstance(child, ast.ClassDef) and not child.name.startswith("_"):
            found.extend(check_class(child, path_text, f"{name}."))
    return found


def check_source(source: str, path_text: str) -> list[Checked]:
    """Every public function and method of one module, checked.

    Parameters
    ----------
    source : str
        The module's Python source.
    path_text : str
        The file, as reported (the line is appended).

    Returns
    -------
    list of Checked
        One for each public function or method, in the order of the source.
    """
    tree = ast.parse(source, filename=path_text)
    listed = _public_names(tree)
    found = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _is_public(node.name, listed):
            if "overload" in _decorator_names(node):
                continue
            found.append(check_function(node, f"{path_text}:{node.lineno}", node.name))
        elif isinstance(node, ast.ClassDef) and _is_public(node.name, listed):
            found.extend(check_class(node, path_text))
    return found


def check_packages() -> dict[str, list[Checked]]:
    """Every public function and method of the four packages, checked.

    Returns
    -------
    dict of str to list of Checked
        Package name -> the checks of its modules (files under its folder, in sorted order).
    """
    checked: dict[str, list[Checked]] = {}
    for package, folder in PACKAGES.items():
        checked[package] = []
        for path in sorted(folder.rglob("*.py")):
            relative = path.relative_to(ROOT).as_posix()
            checked[package].extend(check_source(path.read_text(encoding="utf-8"), relative))
    return checked


SYNTHETIC = '''
__all__ = ["good", "_listed"]


def good(speed_m_per_s, *samples, window_m=10.0, **options) -> float:
    """Mean over a window.

    Parameters
    ----------
    speed_m_per_s : float
        Vehicle speed [m/s].
    *samples : float
        Accelerations [m/s^2].
    window_m : float
        Window length [m].
    **options
        Passed on.

    Returns
    -------
    float
        Mean [m/s^2].
    """
    return 0.0


def bad(position_m, speed_m_per_s, *, rail):
    """No sections in the right form.

    Parameters
    ----------
    position_m, delay_s : float
        Distance [m] and a delay that is not an argument [s].
    """
    return position_m


def _listed(x):
    return x


def _hidden(x):
    return x


def stream(n):
    """Counts up.

    Parameters
    ----------
    n : int
        How many.

    Returns
    -------
    int
        Not what a generator gives.
    """
    yield from range(n)


def nothing() -> None:
    """Needs a docstring only."""


class Track:
    """A track.

    Parameters
    ----------
    length_m : float
        Length [m].
    """

    def __init__(self, length_m):
        self.length_m = length_m

    @property
    def length_km(self):
        """Length [km]."""
        return self.length_m / 1000

    @staticmethod
    def scaled(self, factor):
        """A static method whose first argument is named self.

        Parameters
        ----------
        factor : float
            Scale [-].

        Returns
        -------
        float
            Scaled length [m].
        """
        return factor

    def _private(self, x):
        return x

    def area(self):
        return 1.0


@dataclass
class Run:
    """A run.

    Attributes
    ----------
    length_m : float
        Length [m].
    speed_m_per_s, duration_s : float
        Speed [m/s] and duration [s].
    """

    length_m: float
    speed_m_per_s: float
    duration_s: float
    UNIT: ClassVar[str] = "m"


@dataclasses.dataclass(frozen=True)
class Stop:
    """A stop, its fields undocumented.

    Attributes
    ----------
    start_s : float
        Start [s].
    end_m : float
        Not a field.
    """

    start_s: float
    end_s: float
'''


def test_the_checker_finds_exactly_what_the_synthetic_module_lacks():
    found = {checked.name: checked for checked in check_source(SYNTHETIC, "synthetic.py")}
    # _listed is public through __all__; _hidden and Track._private are not; the property needs a docstring only
    assert set(found) == {
        "good",
        "bad",
        "_listed",
        "stream",
        "nothing",
        "Track.__init__",
        "Track.length_km",
        "Track.scaled",
        "Track.area",
        "Run",
        "Stop",
    }
    problems = {name: checked.problems for name, checked in found.items() if checked.problems}
    assert problems == {
        "bad": (
            "Parameters does not name speed_m_per_s, rail",
            "Parameters names what is not an argument: delay_s",
            "returns a value but has no Returns section",
        ),
        "_listed": ("no docstring",),
        "stream": ("a generator without a Yields section",),
        # a staticmethod's first argument is an argument whatever its name
        "Track.scaled": ("Parameters does not name self",),
        "Track.area": ("no docstring",),
        # a ClassVar is no field; combined names count one by one
        "Stop": ("Attributes does not name end_s", "Attributes names what is not a field: end_m"),
    }
    assert found["bad"].where == "synthetic.py:27"
    assert not found["nothing"].needs_sections and not found["Track.length_km"].needs_sections
    assert found["Track.__init__"].needs_sections


def test_section_parsing_splits_combined_names_and_ignores_descriptions():
    docstring = """Summary.

        Parameters
        ----------
        wheel_radius_m, rail_radius_m : float
            Radii [m]. A line: with a colon.
        ops
            Array backend.

        Returns
        -------
        float
            Stiffness [N/m].
        """
    found = sections(docstring)
    assert list(found) == ["Parameters", "Returns"]
    assert entry_names(found["Parameters"]) == ["wheel_radius_m", "rail_radius_m", "ops"]
    assert entry_names(found["Returns"]) == ["float"]


def test_public_functions_of_the_four_packages_have_numpydoc_parameters_and_returns():
    offenders = [
        f"{checked.where}: {checked.name}: {'; '.join(checked.problems)}"
        for checks in check_packages().values()
        for checked in checks
        if checked.problems
    ]
    heading = f"{len(offenders)} public functions or dataclasses lack numpydoc sections:\n"
    assert not offenders, heading + "\n".join(offenders)
