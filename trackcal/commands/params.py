"""``trackcal params show|diff|convert FILE...``: inspect, compare and export parameter files.

Examples::

    trackcal params show out/calibration/parameters.yaml
    trackcal params diff data/parameters/real_vibroengineering_table2_filter.yaml out/cal/parameters.yaml
    trackcal params convert out/cal/parameters.yaml --to json --out parameters.json

A parameter file holds the parameters of each rail (units in the names) and
where they come from. Read are: the toolkit's calibrated parameter files
(``format: trackcal-parameters/1``, checked by :mod:`trackcal.io.paramfile`),
the shipped parameter sets (``data/parameters``: filter sets per rail, and
the vehicle set, shown as the rail ``vehicle``), their JSON exports, and,
loosely, any file with a ``rails: {rail: {name: value}}`` mapping.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

DESCRIPTION = "inspect (show), compare (diff) and export (convert) parameter files"

# PyYAML (YAML 1.1) reads 1.55e7 (no dot, no exponent sign) as text.
_FLOAT_TEXT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)$")
# Keys whose mappings hold parameter values.
_RAIL_BLOCKS = ("rails",)
_VEHICLE_BLOCK = "vehicle"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "params", help=DESCRIPTION, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    actions = parser.add_subparsers(dest="action", required=True, metavar="ACTION")
    show = actions.add_parser("show", help="table of the parameters per rail, with provenance")
    show.add_argument("file", type=Path, metavar="FILE")
    show.set_defaults(func=_show)
    diff = actions.add_parser("diff", help="per parameter: a, b, b - a, (b - a) / |a|")
    diff.add_argument("a", type=Path, metavar="A")
    diff.add_argument("b", type=Path, metavar="B")
    diff.set_defaults(func=_diff)
    convert = actions.add_parser("convert", help="export a parameter file to JSON (or YAML)")
    convert.add_argument("file", type=Path, metavar="FILE")
    convert.add_argument("--to", choices=("json", "yaml"), default="json", help="format (default json)")
    convert.add_argument(
        "--out", type=Path, default=None, metavar="PATH", help="output file (default: standard output)"
    )
    convert.set_defaults(func=_convert)


# ---------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------


def read_document(path: Path) -> dict[str, Any]:
    """The parameter file as a mapping (:func:`trackcal.io.paramfile.read_document`), numeric text made numbers."""
    from trackcal.io.paramfile import read_document as read_parameter_document

    return _numbers(read_parameter_document(path))


def _numbers(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _numbers(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_numbers(item) for item in value]
    if isinstance(value, str) and _FLOAT_TEXT.match(value.strip()):
        return float(value)
    return value


def _leaf_values(block: Any, prefix: str = "") -> dict[str, Any]:
    """Parameter name -> value in a rail's block; nested groups flattened, ``{value: x, ...}`` unwrapped."""
    values: dict[str, Any] = {}
    if not isinstance(block, dict):
        return values
    for key, item in block.items():
        name = f"{prefix}{key}"
        if isinstance(item, dict) and "value" in item and not isinstance(item["value"], dict):
            values[name] = item["value"]
        elif isinstance(item, dict):
            for inner, value in _leaf_values(item).items():
                values[inner if inner not in values else f"{name}.{inner}"] = value
        else:
            values[name] = item
    return values


def parameters_by_rail(document: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Rail -> parameter name -> value, from any of the parameter-file layouts."""
    rails: dict[str, dict[str, Any]] = {}
    for block in _RAIL_BLOCKS:
        if isinstance(document.get(block), dict):
            for rail, values in document[block].items():
                rails[str(rail)] = _leaf_values(values)
    if isinstance(document.get(_VEHICLE_BLOCK), dict):
        rails.setdefault(_VEHICLE_BLOCK, {}).update(_leaf_values(document[_VEHICLE_BLOCK]))
    return rails


def provenance(document: dict[str, Any]) -> dict[str, Any]:
    """Everything in the file that is not a parameter value, flattened to dotted keys."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict):
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            flat[prefix] = value

    for key, value in document.items():
        if key in _RAIL_BLOCKS or key == _VEHICLE_BLOCK:
            continue
        walk("" if key == "provenance" else str(key), value)
    return flat


def _strict_rails(path: Path, document: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Rails of a trackcal parameter file (or shipped set), read and checked by :mod:`trackcal.io.paramfile`."""
    from trackcal.io.paramfile import load_parameter_set

    parameters = load_parameter_set(path)
    rails: dict[str, dict[str, Any]] = {}
    for rail, values in parameters.rails.items():
        row = dict(values.values)
        if values.vehicle is not None:
            row.update(values.vehicle.as_dict())
        block = (document.get("rails") or {}).get(rail)
        if isinstance(block, dict) and "position_offset_m" in block:  # not a default the set does not state
            row["position_offset_m"] = values.position_offset_m
        rails[rail] = row
    if parameters.vehicle is not None and not parameters.rails:
        rails[_VEHICLE_BLOCK] = parameters.vehicle.as_dict()
    return rails


def _load(path: Path) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    from trackcal.errors import InputError

    document = read_document(path)
    try:
        from trackcal.io.paramfile import FORMAT
    except ImportError:  # pragma: no cover - paramfile is part of the package
        FORMAT = None
    if FORMAT is not None and (
        document.get("format") == FORMAT or document.get("kind") in ("filter", "vehicle", "calibrated")
    ):
        return document, _strict_rails(path, document)
    # other layouts (a sweep's stand-in runners, exports of other tools): read loosely
    rails = parameters_by_rail(document)
    if not rails:
        raise InputError(path, "no parameters found (expected a 'rails' mapping, or a 'vehicle' block)", column="rails")
    return document, rails


# ---------------------------------------------------------------------------
# Formatting
# ---------------------------------------------------------------------------


def _number(value: Any) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "-" if value is None else str(value)
    return f"{value:.6g}"


def _table(header: list[str], rows: list[list[str]], text_columns: int = 1) -> str:
    """Plain-text table: the first ``text_columns`` left-aligned, numbers right-aligned."""
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]

    def line(cells: list[str]) -> str:
        return "  ".join(
            cell.ljust(width) if i < text_columns else cell.rjust(width)
            for i, (cell, width) in enumerate(zip(cells, widths))
        ).rstrip()

    return "\n".join([line(header), line(["-" * width for width in widths]), *(line(row) for row in rows)])


def _ordered_names(rails: dict[str, dict[str, Any]]) -> list[str]:
    from trackcal.model.parameters import FILTER_FIELDS, VEHICLE_FIELDS

    present = []
    for values in rails.values():
        present += [name for name in values if name not in present]
    order = list(FILTER_FIELDS) + list(VEHICLE_FIELDS)
    return [n for n in order if n in present] + [n for n in present if n not in order]


def _rail_order(rails: list[str]) -> list[str]:
    preferred = ["left", "right", _VEHICLE_BLOCK]
    return [r for r in preferred if r in rails] + sorted(r for r in rails if r not in preferred)


def show_text(path: Path) -> str:
    """What ``trackcal params show`` prints."""
    document, rails = _load(path)
    rail_names = _rail_order(list(rails))
    rows = [[name] + [_number(rails[rail].get(name)) for rail in rail_names] for name in _ordered_names(rails)]
    lines = [str(path), "", _table(["parameter", *rail_names], rows)]
    extra = provenance(document)
    if extra:
        lines += ["", "provenance"]
        width = max(len(key) for key in extra)
        for key, value in extra.items():
            text = " ".join(str(value).split()) if not isinstance(value, list) else json.dumps(value)
            lines.append(f"  {key.ljust(width)}  {text}")
    return "\n".join(lines)


def diff_rows(a: Path, b: Path) -> list[dict[str, Any]]:
    """Per rail and parameter: ``a``, ``b``, ``difference`` (b - a), ``relative`` ((b - a) / |a|)."""
    _, rails_a = _load(a)
    _, rails_b = _load(b)
    rows = []
    for rail in _rail_order(sorted(set(rails_a) | set(rails_b))):
        values_a, values_b = rails_a.get(rail, {}), rails_b.get(rail, {})
        for name in _ordered_names({"a": values_a, "b": values_b}):
            value_a, value_b = values_a.get(name), values_b.get(name)
            difference = relative = None
            if _numeric(value_a) and _numeric(value_b):
                difference = float(value_b) - float(value_a)
                relative = difference / abs(float(value_a)) if float(value_a) != 0 else None
            rows.append(
                {
                    "rail": rail,
                    "parameter": name,
                    "a": value_a,
                    "b": value_b,
                    "difference": difference,
                    "relative": relative,
                }
            )
    return rows


def _numeric(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def diff_text(a: Path, b: Path) -> str:
    """What ``trackcal params diff`` prints."""
    rows = diff_rows(a, b)
    table = []
    for row in rows:
        relative = "-" if row["relative"] is None else f"{100 * row['relative']:+.3g} %"
        missing_a = "(absent)" if row["a"] is None else _number(row["a"])
        missing_b = "(absent)" if row["b"] is None else _number(row["b"])
        table.append([row["rail"], row["parameter"], missing_a, missing_b, _number(row["difference"]), relative])
    changed = sum(1 for row in rows if row["difference"] not in (0.0, None) or row["a"] is None or row["b"] is None)
    return "\n".join(
        [
            f"a: {a}",
            f"b: {b}",
            "",
            _table(["rail", "parameter", "a", "b", "b - a", "relative"], table, text_columns=2),
            "",
            f"{changed} of {len(rows)} differ",
        ]
    )


# ---------------------------------------------------------------------------
# Commands
# ---------------------------------------------------------------------------


def _show(args: argparse.Namespace) -> int:
    print(show_text(args.file))
    return 0


def _diff(args: argparse.Namespace) -> int:
    print(diff_text(args.a, args.b))
    return 0


def convert_text(path: Path, to: str = "json") -> str:
    """The whole parameter file in another format (numeric text made numbers)."""
    import yaml

    document, _ = _load(path)
    if to == "json":
        return json.dumps(document, indent=2, allow_nan=False) + "\n"
    return yaml.safe_dump(document, sort_keys=False, allow_unicode=True)


def _convert(args: argparse.Namespace) -> int:
    from trackcal.io.atomic import atomic_write_text

    text = convert_text(args.file, args.to)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(args.out, text)
        print(f"wrote {args.out}")
    return 0
