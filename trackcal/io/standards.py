"""The shipped limits of track geometry standards (``data/standards/``): one loader per table.

Every reader of the NRV 7-3-5.5 limits (processing, the line map) and of the
EN 13848-5 limits of the longitudinal level goes through these functions, so
that one file is read one way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


from trackcal.errors import InputError
from trackcal.io.fields import check_keys, choice, require_mapping
from trackcal.io.shipped import DATA_DIR
from trackcal.io.documents import read_yaml
from trackcal.model.defects import LevelLimits, NrvLimits

__all__ = ["NRV_LIMITS_FILE", "LEVEL_LIMITS_FILE", "load_nrv_limits", "load_level_limits", "level_limits_for_speed"]

NRV_LIMITS_FILE = DATA_DIR / "standards" / "nrv_7-3-5-5.yaml"
LEVEL_LIMITS_FILE = DATA_DIR / "standards" / "en_13848-5_longitudinal_level.yaml"


def _document(path: Path) -> dict[str, Any]:
    return require_mapping(read_yaml(path, "the limits"), path, "")


def load_nrv_limits(path: str | Path = NRV_LIMITS_FILE) -> NrvLimits:
    """NRV 7-3-5.5 limits from a YAML file (its ``limits`` block; default: the shipped table)."""
    path = Path(path)
    document = _document(path)
    check_keys(document, None, path, "", required=("limits",))
    limits = require_mapping(document["limits"], path, "limits")
    try:
        return NrvLimits.from_dict(limits)
    except (TypeError, ValueError) as error:
        raise InputError(path, str(error), column="limits") from None


def load_level_limits(path: str | Path = LEVEL_LIMITS_FILE) -> tuple[list[tuple[float, LevelLimits]], str]:
    """The EN 13848-5 speed classes of a YAML file:
    ``[(up_to_km_per_h, LevelLimits), ...]`` in speed order, and the source.

    A range (``[low, high]``) is taken at the end named by ``range_choice`` (``low``, the strictest, or ``high``).
    """
    path = Path(path)
    document = _document(path)
    end = choice(document.get("range_choice", "low"), ("low", "high"), path, "range_choice")
    classes = document.get("speed_classes")
    if not isinstance(classes, list) or not classes:
        raise InputError(path, "no 'speed_classes' list", column="speed_classes")
    out: list[tuple[float, LevelLimits]] = []
    below = 0.0
    keys = ("up_to_km_per_h", "alert_limit_mm", "intervention_limit_mm", "immediate_action_limit_mm")
    for index, entry in enumerate(classes):
        where = f"speed_classes[{index}]"
        check_keys(require_mapping(entry, path, where), keys, path, where, required=keys)
        try:
            values = {key: _pick(entry[key], end) for key in keys[1:]}
            up_to = float(entry["up_to_km_per_h"])
            if not up_to > below:
                raise ValueError(f"up_to_km_per_h must grow from class to class, got {up_to} after {below}")
            label = f"{below:g} < V <= {up_to:g} km/h" if below > 0 else f"V <= {up_to:g} km/h"
            out.append((up_to, LevelLimits(**values, speed_class=label)))
            below = up_to
        except (TypeError, ValueError) as error:
            raise InputError(path, str(error), column=where) from None
    return out, " ".join(str(document.get("source", "")).split())


def _pick(value: Any, end: str) -> float:
    if isinstance(value, (list, tuple)):
        if len(value) != 2 or float(value[0]) > float(value[1]):
            raise ValueError(f"a range must be [low, high], got {value!r}")
        return float(value[0] if end == "low" else value[1])
    return float(value)


def level_limits_for_speed(line_speed_km_per_h: float, path: str | Path = LEVEL_LIMITS_FILE) -> LevelLimits:
    """The EN 13848-5 class of a line speed [km/h]: the first class whose ``up_to_km_per_h`` holds it."""
    classes, _ = load_level_limits(path)
    for up_to, limits in classes:
        if line_speed_km_per_h <= up_to:
            return limits
    raise InputError(
        Path(path),
        f"no speed class holds a line speed of {line_speed_km_per_h:g} km/h (the table ends at "
        f"{classes[-1][0]:g} km/h)",
        column="speed_classes",
    )
