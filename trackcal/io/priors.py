"""Calibration priors from a shipped or given file (the sensor's datasheet, the vehicle's widths).

A priors file (``data/sensors/pcb_354c02_datasheet.yaml`` is the default) holds

- ``source``: where the values come from (recorded in the parameter file);
- ``priors``: per parameter of the sensor variant ``{mean, sd}`` (plain
  width, for the gain) or ``{mean, log_sd}`` (natural-log width, for a
  positive parameter such as the corner);
- ``vehicle``: per vehicle parameter ``{log_sd}`` about run.yaml's value.

:func:`load_priors` checks it and returns plain numbers; the calibration
turns them into :class:`trackcal.calib.parameterisation.Prior`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


from trackcal.errors import InputError
from trackcal.io.shipped import SENSORS_DIR
from trackcal.io.documents import read_yaml
from trackcal.io.fields import check_keys, number, require_mapping

__all__ = ["PriorSet", "DEFAULT_PRIORS_FILE", "load_priors"]

#: The default priors of a calibration: the paper's accelerometer.
DEFAULT_PRIORS_FILE = SENSORS_DIR / "pcb_354c02_datasheet.yaml"
_TOP = ("source", "priors", "vehicle")
_VEHICLE = ("k1_N_per_m", "c2_N_s_per_m")


@dataclass(frozen=True)
class PriorSet:
    """Priors as read: ``priors[name] = (mean, sd, log)``; ``vehicle[name] = log_sd``."""

    path: str
    source: str
    priors: dict[str, tuple[float, float, bool]] = field(default_factory=dict)
    vehicle: dict[str, float] = field(default_factory=dict)


def load_priors(path: str | Path | None = None) -> PriorSet:
    """Read and check a priors file (default :data:`DEFAULT_PRIORS_FILE`); errors name the file and the key."""
    path = Path(path) if path is not None else DEFAULT_PRIORS_FILE
    document = require_mapping(read_yaml(path, "the priors file"), path, "")
    check_keys(document, _TOP, path, "")
    source = document.get("source")
    if not isinstance(source, str) or not source.strip():
        raise InputError(path, "source: say where the values come from (a datasheet, a paper)", column="source")
    priors = {}
    for name, entry in require_mapping(document.get("priors", {}), path, "priors").items():
        where = f"priors.{name}"
        entry = require_mapping(entry, path, where)
        check_keys(entry, ("mean", "sd", "log_sd"), path, where, required=("mean",))
        if ("sd" in entry) == ("log_sd" in entry):
            raise InputError(
                path, f"{where}: give either sd (plain) or log_sd (natural log), not both or neither", column=where
            )
        log = "log_sd" in entry
        mean = number(entry["mean"], path, f"{where}.mean", positive=log)
        width = number(entry["log_sd" if log else "sd"], path, f"{where}.{'log_sd' if log else 'sd'}", positive=True)
        priors[str(name)] = (mean, width, log)
    vehicle = {}
    vehicle_block = require_mapping(document.get("vehicle", {}), path, "vehicle")
    check_keys(vehicle_block, _VEHICLE, path, "vehicle")
    for name, entry in vehicle_block.items():
        entry = require_mapping(entry, path, f"vehicle.{name}")
        check_keys(entry, ("log_sd",), path, f"vehicle.{name}", required=("log_sd",))
        vehicle[str(name)] = number(entry["log_sd"], path, f"vehicle.{name}.log_sd", positive=True)
    return PriorSet(str(path), source.strip(), priors, vehicle)
