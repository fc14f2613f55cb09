"""Dotted keys of a case (``calibration.length_m``, ``priors.k1_N_per_m.mean``): checked, read and set.

A key is walked along the schema of :class:`trackcal.sweep.schema.CaseConfig`,
so an unknown key suggests the whole dotted key that was meant.
"""

from __future__ import annotations

import typing
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel

from trackcal.io.documents import set_path
from trackcal.model.names import close_names
from trackcal.sweep.schema import CaseConfig
from trackcal.sweep.schema_errors import is_model, unwrap_annotation

__all__ = ["check_dotted_key", "get_dotted", "key_segments", "set_dotted"]


def key_segments(key: str, root: type[BaseModel] = CaseConfig) -> tuple[list[Any], str | None]:
    """Split a dotted key into the segments of the case dict, or say why it is invalid.

    A free-form mapping (``simulate.overrides``) takes the rest of the key as
    one (dotted) key of its own. The reason, if any, does not repeat the key.
    """
    if not isinstance(key, str) or not key:
        return [], "not a dotted key"
    parts = key.split(".")
    segments: list[Any] = []
    annotation: Any = root
    index = 0
    while index < len(parts):
        part = parts[index]
        annotation = unwrap_annotation(annotation)
        here = ".".join(parts[:index])
        if is_model(annotation):
            fields = annotation.model_fields
            if part not in fields:
                return [], "unknown key" + _key_suggestion(parts, index, list(fields), root)
            segments.append(part)
            annotation = fields[part].annotation
        elif typing.get_origin(annotation) is dict:
            key_type, value_type = typing.get_args(annotation)
            if unwrap_annotation(value_type) is Any:  # free-form: the rest is one key
                segments.append(".".join(parts[index:]))
                return segments, None
            if typing.get_origin(key_type) is Annotated:
                try:
                    for validator in typing.get_args(key_type)[1:]:
                        if isinstance(validator, AfterValidator):
                            validator.func(part)
                except ValueError as problem:
                    return [], str(problem)
            segments.append(part)
            annotation = value_type
        elif typing.get_origin(annotation) is list:
            if not part.isdigit():
                return [], f"{here} is a list, so {part!r} must be an index"
            segments.append(int(part))
            annotation = typing.get_args(annotation)[0]
        else:
            return [], f"{here} is a value, not a block of keys"
        index += 1
    return segments, None


def _key_suggestion(parts: list[str], index: int, fields: list[str], root: type[BaseModel]) -> str:
    """Suggest whole dotted keys: the close field names, with the rest of the key if it then fits."""
    suggestions = []
    for candidate in close_names(parts[index], fields, count=2):
        whole = ".".join(parts[:index] + [candidate] + parts[index + 1 :])
        if key_segments(whole, root)[1] is None:
            suggestions.append(whole)
        else:
            suggestions.append(".".join(parts[:index] + [candidate]))
    if suggestions:
        return "; did you mean " + " or ".join(repr(s) for s in suggestions) + "?"
    lead = ".".join(parts[:index])
    return f" (known{' in ' + lead if lead else ''}: {', '.join(fields)})"


def check_dotted_key(key: str) -> str | None:
    """Return why ``key`` is not a dotted key of a case, or None if it is.

    >>> check_dotted_key("calibration.lenght_m")
    "unknown key 'calibration.lenght_m'; did you mean 'calibration.length_m'?"
    """
    problem = key_segments(key)[1]
    if problem is None:
        return None
    if problem.startswith("unknown key"):
        return f"unknown key {key!r}" + problem[len("unknown key") :]
    return f"{key!r}: {problem}"


def get_dotted(data: dict[str, Any], key: str) -> Any:
    """Value of a dotted key in a case dict (KeyError if absent)."""
    segments, problem = key_segments(key)
    if problem:
        raise KeyError(check_dotted_key(key))
    value: Any = data
    for segment in segments:
        value = value[segment]
    return value


def set_dotted(data: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``data`` with the dotted ``key`` set to ``value``.

    Missing blocks on the way are created as empty mappings; list indices
    must exist.
    """
    segments, problem = key_segments(key)
    if problem:
        raise KeyError(check_dotted_key(key))
    return set_path(data, segments, value, key=key)
