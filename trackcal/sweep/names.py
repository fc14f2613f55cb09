"""Names an experiment file is checked against: parameters, model variants, shipped lines, runs.

The pydantic types :data:`ParameterName`, :data:`LineName` and :data:`RunName` validate a
name where the schema (:mod:`trackcal.sweep.schema`) uses one; an unknown
name suggests the close ones (:func:`name_suggestion`).
"""

from __future__ import annotations

import functools
import re
import typing
from typing import Annotated

from pydantic import AfterValidator

from trackcal.calib.problem import OFFSET_NAME
from trackcal.calib.variants import VARIANTS
from trackcal.io.paramfile import start_values, table3_vehicle
from trackcal.io.shipped import LINES_DIR
from trackcal.model.names import did_you_mean
from trackcal.model.parameters import FILTER_FIELDS, VEHICLE_FIELDS

__all__ = [
    "DEFAULT_LINE",
    "LineName",
    "ParameterName",
    "RunName",
    "check_known_name",
    "check_line_name",
    "check_parameter_name",
    "check_run_name",
    "known_lines",
    "known_model_variants",
    "known_parameter_names",
    "name_suggestion",
]

#: The embedded default line (issue 3), by name.
DEFAULT_LINE = "alicante-l1"
_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]*$")


def known_parameter_names() -> tuple[str, ...]:
    """Parameter names an experiment may free, freeze or put a prior on.

    The 11 filter parameters of :class:`trackcal.model.parameters.FilterParameters`,
    the vehicle parameters of :class:`trackcal.model.parameters.VehicleParameters`,
    and the parameters of the calibration's model variants
    (:data:`trackcal.calib.variants.VARIANTS`, and the fitted position offset).
    """
    names = list(FILTER_FIELDS) + list(VEHICLE_FIELDS)
    names += [name for name in _calibration_names()[0] if name not in names]
    return tuple(names)


def known_model_variants() -> tuple[str, ...]:
    """Model variants of the calibration (empty if it declares none)."""
    return _calibration_names()[1]


@functools.lru_cache(maxsize=1)
def _calibration_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(parameter names, variant names) that the calibration package declares."""
    names: list[str] = []
    for variant in VARIANTS.values():
        specs = variant.specs("right", table3_vehicle(), start_values(variant.name, "right"))
        names += [spec.name for spec in specs if spec.name not in names]
    names.append(OFFSET_NAME)
    return tuple(names), tuple(VARIANTS)


def known_lines() -> tuple[str, ...]:
    """Names of the shipped lines: folders of ``data/lines`` and the default line."""
    names = {DEFAULT_LINE}
    if LINES_DIR.is_dir():
        names.update(p.name for p in LINES_DIR.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))
    return tuple(sorted(names))


def name_suggestion(name: str, candidates: typing.Iterable[str], prefix: str = "") -> str:
    candidates = list(candidates)
    hint = did_you_mean(name, candidates, count=2, prefix=prefix)
    if hint:
        return hint
    if len(candidates) <= 30:
        return f" (known: {', '.join(candidates)})"
    return ""


def check_known_name(name: str, known: typing.Sequence[str], what: str) -> str:
    """``name`` if it is one of ``known``, else a ValueError that names it and suggests the close ones.

    Parameters
    ----------
    name : str
        The name to check.
    known : sequence of str
        The names allowed.
    what : str
        What the name names, for the message (``unknown {what} 'name'``, e.g. ``parameter``).

    Returns
    -------
    str
        ``name``, unchanged.

    Raises
    ------
    ValueError
        ``unknown {what} 'name'`` with :func:`name_suggestion`.
    """
    if name not in known:
        raise ValueError(f"unknown {what} {name!r}{name_suggestion(name, known)}")
    return name


def check_parameter_name(name: str) -> str:
    return check_known_name(name, known_parameter_names(), "parameter")


ParameterName = Annotated[str, AfterValidator(check_parameter_name)]


def check_line_name(name: str) -> str:
    return check_known_name(name, known_lines(), "line")


LineName = Annotated[str, AfterValidator(check_line_name)]


def check_run_name(name: str) -> str:
    if not _RUN_NAME.match(name):
        raise ValueError(f"run name {name!r} must be letters, digits, '-' or '_'")
    return name


RunName = Annotated[str, AfterValidator(check_run_name)]
