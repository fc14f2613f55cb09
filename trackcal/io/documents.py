"""What every YAML document trackcal reads shares:
a loader that rejects duplicate keys, the strict schema base and the dotted-key setter.

The simulator config (:mod:`trackcal.simulate.config`) and the experiment
files (:mod:`trackcal.sweep.schema`) are pydantic schemas on
:class:`StrictModel`, and both change a document by dotted keys
(``speed.max_km_per_h``, ``defects.2.depth_mm``) with :func:`set_path`.
The simulator's sections are immutable (:class:`FrozenStrictModel`).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any, Sequence

import yaml
from pydantic import BaseModel, ConfigDict

from trackcal.errors import InputError
from trackcal.io.text import read_utf8

__all__ = ["DuplicateKeyError", "load_yaml", "read_yaml", "StrictModel", "FrozenStrictModel", "set_path"]


class DuplicateKeyError(yaml.constructor.ConstructorError):
    """A mapping of the document has a key twice (``key``; ``line`` counts from 1)."""

    def __init__(self, key: Any, mark: Any):
        super().__init__(None, None, f"duplicate key {key!r}", mark)
        self.key = key
        self.line = mark.line + 1


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one)."""


def _construct_unique_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode) -> dict:
    loader.flatten_mapping(node)
    result: dict = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in result
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark
            ) from None
        if duplicate:
            raise DuplicateKeyError(key, key_node.start_mark)
        result[key] = loader.construct_object(value_node, deep=True)
    return result


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_unique_mapping)


def load_yaml(text: str) -> Any:
    """The YAML document in ``text`` (safe types only); a key given twice raises :class:`DuplicateKeyError`."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass


def read_yaml(path: Path, what: str) -> Any:
    """The YAML document of a file (:func:`load_yaml` of its UTF-8 text),
    every fault one :class:`InputError` naming the file.

    Parameters
    ----------
    path
        The file.
    what
        What the file is, for the message of a file that cannot be read ("the priors file").

    Returns
    -------
    Any
        The document (None for an empty file).
    """
    try:
        return load_yaml(read_utf8(path))
    except OSError as error:
        raise InputError(path, f"cannot read {what}: {error.strerror or error}") from None
    except DuplicateKeyError as error:
        raise InputError(path, f"key {error.key!r} appears twice (line {error.line})", column=str(error.key)) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise InputError(path, f"not valid YAML{where}: {getattr(error, 'problem', None) or error}") from None


class StrictModel(BaseModel):
    """A pydantic model that rejects unknown keys and validates its defaults too."""

    # .inf and .nan are no lengths, rates, masses or counts: a config value must be finite
    model_config = ConfigDict(extra="forbid", validate_default=True, allow_inf_nan=False)


class FrozenStrictModel(StrictModel):
    """A :class:`StrictModel` whose instances cannot be changed (and hash by value)."""

    model_config = ConfigDict(frozen=True)


def set_path(document: Any, parts: Sequence[str | int], value: Any, *, key: str) -> Any:
    """A deep copy of ``document`` with the value at ``parts`` set to (a deep copy of) ``value``.

    Parameters
    ----------
    document
        Nested mappings and lists (as read from YAML).
    parts
        The path: mapping keys, and list indices (int, or text of an int;
        negative counts from the end). Missing or null mappings on the way
        are created empty; list indices must exist.
    value
        The new value.
    key
        The dotted key as the user wrote it, for the messages.

    Raises
    ------
    ValueError
        When the path runs into a value that is neither a mapping nor a
        list, indexes a list with a name, or a list index is out of range.
    """
    result = copy.deepcopy(document)
    node: Any = result
    for position, part in enumerate(parts):
        last = position == len(parts) - 1
        where = ".".join(str(p) for p in parts[:position]) or "the document"
        if isinstance(node, list):
            if isinstance(part, str):
                if not part.lstrip("-").isdigit():
                    raise ValueError(f"{key!r}: {where} is a list; index it with a number")
                part = int(part)
            if not -len(node) <= part < len(node):
                raise ValueError(f"{key!r}: index {part} of {where} is out of range")
        elif not isinstance(node, dict):
            raise ValueError(f"{key!r}: {where} is not a mapping")
        elif not last and node.get(part) is None:
            node[part] = {}
        if last:
            node[part] = copy.deepcopy(value)
        else:
            node = node[part]
    return result
