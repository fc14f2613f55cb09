"""Pydantic errors of an experiment or a case as one line per problem: dotted key, what is wrong, a suggestion."""

from __future__ import annotations

import types
import typing
from typing import Annotated, Any, Union

from pydantic import BaseModel, ValidationError

from trackcal.sweep.names import known_parameter_names, name_suggestion

__all__ = ["annotation_at", "dotted_location", "format_validation_error", "is_model", "short_repr", "unwrap_annotation"]


def unwrap_annotation(annotation: Any) -> Any:
    """Strip Annotated and Optional (X | None) from a type annotation."""
    while True:
        origin = typing.get_origin(annotation)
        if origin is Annotated:
            annotation = typing.get_args(annotation)[0]
            continue
        if origin in (Union, types.UnionType):
            members = [a for a in typing.get_args(annotation) if a is not type(None)]
            if len(members) == 1:
                annotation = members[0]
                continue
        return annotation


def is_model(annotation: Any) -> bool:
    return isinstance(annotation, type) and issubclass(annotation, BaseModel)


def annotation_at(root: type[BaseModel], parts: typing.Sequence[Any]) -> Any:
    """The annotation reached by walking ``parts`` (field names, keys, indices) from ``root``."""
    annotation: Any = root
    for part in parts:
        annotation = unwrap_annotation(annotation)
        if is_model(annotation):
            field = annotation.model_fields.get(part) if isinstance(part, str) else None
            if field is None:
                return None
            annotation = field.annotation
        elif typing.get_origin(annotation) is dict:
            annotation = typing.get_args(annotation)[1]
        elif typing.get_origin(annotation) is list:
            annotation = typing.get_args(annotation)[0]
        else:
            return None
    return unwrap_annotation(annotation)


def dotted_location(loc: typing.Sequence[Any]) -> str:
    text = ""
    for part in loc:
        if part == "[key]":
            continue
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += ("." if text else "") + str(part)
    return text or "(top level)"


def short_repr(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def format_validation_error(error: ValidationError, root: type[BaseModel], prefix: str = "") -> list[str]:
    """One line per problem of a pydantic error: dotted key, what is wrong, a suggestion.

    Parameters
    ----------
    error
        The pydantic error.
    root
        The model that was validated (to find the keys allowed where an
        unknown key was met).
    prefix
        Dotted key under which ``root`` sits (for nested reports).
    """
    lines = []
    for item in error.errors(include_url=False):
        loc = list(item["loc"])
        where = dotted_location(([prefix] if prefix else []) + loc)
        kind = item["type"]
        if kind == "extra_forbidden":
            parent = annotation_at(root, loc[:-1])
            known = list(parent.model_fields) if is_model(parent) else []
            parent_key = dotted_location(([prefix] if prefix else []) + loc[:-1])
            lead = "" if parent_key == "(top level)" else parent_key + "."
            lines.append(f"{where}: unknown key{name_suggestion(str(loc[-1]), known, lead)}")
        elif "[key]" in loc and str(item.get("msg", "")).startswith("Value error, unknown parameter"):
            parent_key = dotted_location(([prefix] if prefix else []) + loc[: loc.index("[key]") - 1])
            name = str(loc[loc.index("[key]") - 1])
            lines.append(
                f"{where}: unknown parameter{name_suggestion(name, known_parameter_names(), parent_key + '.')}"
            )
        elif kind == "missing":
            lines.append(f"{where}: required key is missing")
        else:
            message = item["msg"]
            if message.startswith("Value error, "):
                message = message[len("Value error, ") :]
            elif message.startswith("Assertion failed, "):
                message = message[len("Assertion failed, ") :]
            if kind not in ("value_error", "assertion_error") and "input" in item:
                message += f" (got {short_repr(item['input'])})"
            lines.append(f"{where}: {message}")
    return lines
