"""The processing chain on a run folder: accelerations and GPS in, rail profiles,
defects and a processing log out.

This module binds the pure pieces together (positioning, :mod:`trackcal.model.chain`,
:mod:`trackcal.model.defects`); :func:`write_outputs` is the only place that writes.
"""

from __future__ import annotations

import json
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.model.rails import RAILS
from trackcal.model.chain import rail_profiles
from trackcal.model.chain_types import ChainOptions, ProfileResult
from trackcal.model.correction import SpectrumOperator, spectrum_operator
from trackcal.model.defects import Defect, NrvLimits, find_defects
from trackcal.model.parameters import VehicleParameters
from trackcal import __version__
from trackcal.io.atomic import atomic_output_dir
from trackcal.io.text import write_utf8
from trackcal.io.paramfile import CalibratedParameters, load_parameter_set, paper_parameters
from trackcal.io.standards import NRV_LIMITS_FILE, load_nrv_limits  # noqa: F401  (re-exported: the one loader)
from trackcal.positioning.samples import SamplePositions, locate_samples
from trackcal.io.run import Run
from trackcal.io.outputs import write_defects_csv, write_profile_csv
from trackcal.model.variants import apply_variant
from trackcal.model.local_speed import SPLIT_VARIANTS, split_correction
from trackcal.errors import InputError

__all__ = [
    "ProcessingOptions",
    "ProcessingResult",
    "process_run",
    "write_outputs",
    "load_nrv_limits",
    "resolve_parameters",
    "rail_corrections",
    "is_calibration_run",
    "system_delay",
]


@dataclass(frozen=True)
class ProcessingOptions:
    """Options of :func:`process_run`.

    Parameters
    ----------
    chain
        Options of the signal chain (grid, baseline degree, mode, fusion).
    delay_s
        System delay [s]: the GPS positions lag the accelerations by it
        (receiver latency minus the acquisition's filter and clock delays);
        the fixes are moved earlier by it, which moves the run by speed
        times delay along its travel. ``None`` (default): the parameter
        file's ``timing.delay_s``, 0 without one.
    gps_noise_m
        Standard deviation of the GPS noise assumed by the smoother [m].
    antenna_from_axle1_m
        The GPS antenna's place from axle 1 towards axle 2 [m] (run-format
        ``vehicle.antenna_from_axle1_m``; axle 1 leads in the direction of
        travel). ``None`` (default): run.yaml's, 0 where it has none.
    apply_position_offset
        Apply the parameter file's calibrated position offset; ``None``
        (default): only on the very run it was calibrated on.
    line_speed_km_per_h
        Line speed that selects the NRV variation limit [km/h]; ``None``
        takes the highest speed of the run.
    nrv_limits
        NRV 7-3-5.5 limits; ``None`` loads ``data/standards/nrv_7-3-5-5.yaml``.
    """

    chain: ChainOptions = field(default_factory=ChainOptions)
    delay_s: float | None = None
    gps_noise_m: float = 2.0
    antenna_from_axle1_m: float | None = None
    line_speed_km_per_h: float | None = None
    nrv_limits: NrvLimits | None = None
    apply_position_offset: bool | None = None


@dataclass
class ProcessingResult:
    """Everything :func:`process_run` found, ready to be written or inspected."""

    milepost_m: np.ndarray
    z_mm: dict[str, np.ndarray | None]
    defects: list[Defect]
    positions: SamplePositions
    profiles: ProfileResult
    parameters: CalibratedParameters
    vehicles: dict[str, VehicleParameters]
    parameter_source: str
    line_speed_km_per_h: float
    nrv_limits: NrvLimits
    notes: list[str]

    def log(self, run: Run) -> dict[str, Any]:
        """The processing log as a JSON-ready mapping."""
        speed = (
            self.positions.speed_m_per_s[self.positions.moving] if np.any(self.positions.moving) else np.array([0.0])
        )
        info = self.positions.transform_info
        return {
            "trackcal_version": __version__,
            "python": platform.python_version(),
            "run": {"name": run.metadata.name, "path": str(run.path) if run.path else None},
            "parameters": {
                "source": self.parameter_source,
                "variant": self.parameters.variant,
                "smoothing_width_rad_per_m": self.parameters.smoothing_width_rad_per_m,
                "rails": {rail: dict(p.values) for rail, p in self.parameters.rails.items()},
                "phase_convention": "paper (Table 2 convention; converted to numpy's internally)",
                "vehicle": {rail: v.as_dict() for rail, v in self.vehicles.items()},
                "vehicle_defaulted_from_table3": list(run.metadata.vehicle_defaulted),
                "provenance": self.parameters.provenance,
            },
            "timing": {
                "delay_s": self.positions.delay_s,
                "antenna_from_axle1_m": self.positions.antenna_from_axle1_m,
                "calibrated": None if self.parameters.timing is None else self.parameters.timing.to_document(),
            },
            "crs": {
                "survey_crs": run.metadata.survey_crs,
                "operation": getattr(info, "description", None),
                "stated_accuracy_m": getattr(info, "accuracy_m", None),
                "pipeline": getattr(info, "definition", None),
                "grid_used": getattr(info, "grid_used", None),
            },
            "gps_gaps": [
                {"start_s": float(g.start_s), "end_s": float(g.end_s), "duration_s": float(g.duration_s)}
                for g in self.positions.gaps
            ],
            "speed_m_per_s": {
                "min_moving": float(speed.min()),
                "max": float(speed.max()),
                "mean_moving": float(speed.mean()),
            },
            "milepost_range_m": [float(np.nanmin(self.milepost_m)), float(np.nanmax(self.milepost_m))],
            "line_speed_km_per_h": self.line_speed_km_per_h,
            "nrv_limits": self.nrv_limits.__dict__,
            "defect_count": {rail: sum(1 for d in self.defects if d.rail == rail) for rail in RAILS},
            "notes": list(self.notes),
        }


def resolve_parameters(run: Run, params: str | Path | None) -> CalibratedParameters:
    """The parameter set to process ``run`` with: a file, or the paper's Table 2 and 3."""
    if params is None:
        return paper_parameters()
    return load_parameter_set(params)


#: How far a parameter file's bogie may differ from the run's and still be the same vehicle type:
#: the wheelbase [m] (geometry) and the unsprung mass, as a fraction (the wheelset and axle-box;
#: the car body's share m2 changes with the load in service, so it is not compared).
SAME_WHEELBASE_M = 0.01
SAME_UNSPRUNG_MASS_FRACTION = 0.10


def _check_same_vehicle(parameters: CalibratedParameters, rail: str, run_vehicle: VehicleParameters) -> None:
    """A parameter file calibrated on another bogie (wheelbase, unsprung mass) is refused, never applied."""
    calibrated = parameters.vehicle_for(rail, None)
    if calibrated is None:
        return

    source = parameters.source or "parameters"
    if abs(float(calibrated.wheelbase_m) - float(run_vehicle.wheelbase_m)) > SAME_WHEELBASE_M:
        raise InputError(
            source,
            f"the {rail} rail was calibrated for a bogie of wheelbase "
            f"{float(calibrated.wheelbase_m):g} m and the run's "
            f"(run.yaml vehicle.wheelbase_m) is {float(run_vehicle.wheelbase_m):g} m: "
            f"another vehicle type; calibrate it on its own",
            column=f"rails.{rail}.vehicle.wheelbase_m",
        )
    if abs(float(calibrated.m1_kg) / float(run_vehicle.m1_kg) - 1.0) > SAME_UNSPRUNG_MASS_FRACTION:
        raise InputError(
            source,
            f"the {rail} rail was calibrated for an unsprung mass of {float(calibrated.m1_kg):g} kg and the run's "
            f"(run.yaml vehicle.m1_kg) is {float(run_vehicle.m1_kg):g} kg "
            f"(more than {100 * SAME_UNSPRUNG_MASS_FRACTION:.0f} % apart): "
            "another vehicle type; calibrate it on its own",
            column=f"rails.{rail}.vehicle.m1_kg",
        )


def rail_corrections(
    parameters: CalibratedParameters,
    rails: Sequence[str],
    run_vehicle: VehicleParameters,
    *,
    apply_position_offset: bool,
) -> tuple[dict[str, SpectrumOperator], dict[str, VehicleParameters], list[str]]:
    """Per rail: the spectrum operator, the vehicle it inverts, and notes.

    The vehicle of a rail is the parameter file's (calibrated k1, c2) where it
    has one, else the run's (run.yaml, Table 3 for what run.yaml leaves out);
    the bogie geometry (wheelbase) is always the run's. A calibrated GPS
    position offset is applied only with ``apply_position_offset`` (the very
    run it was calibrated on): it is that run's GPS bias, not a property of
    the line or the vehicle.
    """

    notes: list[str] = []
    operators: dict[str, SpectrumOperator] = {}
    vehicles: dict[str, VehicleParameters] = {}
    for rail in rails:
        if rail not in parameters.rails:
            raise InputError(
                parameters.source or "parameters",
                f"the parameter set ({parameters.kind}) has no block for the {rail} rail (it has: "
                f"{', '.join(parameters.rails) or 'none'}); "
                f"--params needs a filter or calibrated parameter file with a block per rail",
                column="rails",
            )
        rail_parameters = parameters.rails[rail]
        _check_same_vehicle(parameters, rail, run_vehicle)
        vehicle = (parameters.vehicle_for(rail, None) or run_vehicle).replace(wheelbase_m=run_vehicle.wheelbase_m)
        vehicles[rail] = vehicle
        offset = float(rail_parameters.position_offset_m) if apply_position_offset else 0.0
        if rail_parameters.position_offset_m and not apply_position_offset:
            notes.append(
                f"{rail} rail: calibrated position offset {rail_parameters.position_offset_m:+.2f} m not applied "
                "(it is the GPS bias of the calibration run, and this is another run)"
            )
        if parameters.variant == "paper" and offset == 0.0:
            combined = spectrum_operator(rail_parameters.filter, vehicle, parameters.smoothing_width_rad_per_m)
        else:
            combined = _variant_operator(apply_variant, parameters, rail_parameters.values, vehicle, offset)
        # the same correction split into what acts in time and what in space, for the
        # local-speed chain (mode 'auto' takes it where the speed varies); the other
        # modes call the combined operator exactly as before
        operators[rail] = (
            split_correction(
                parameters.variant,
                rail_parameters.values,
                vehicle,
                parameters.smoothing_width_rad_per_m,
                offset,
                combined=combined,
            )
            if parameters.variant in SPLIT_VARIANTS
            else combined
        )
    return operators, vehicles, notes


def system_delay(parameters: CalibratedParameters, options: ProcessingOptions) -> tuple[float, str]:
    """The system delay to apply [s] and a note saying where it comes from.

    ``options.delay_s`` where given, else the parameter file's timing block,
    else 0.
    """
    if options.delay_s is not None:
        return float(options.delay_s), f"timing: system delay {options.delay_s:g} s (given)"
    timing = parameters.timing
    if timing is None:
        return 0.0, "timing: no system delay (the parameter set has no timing block)"
    error = "" if timing.delay_standard_error_s is None else f" +- {timing.delay_standard_error_s:.3f}"
    where = (
        "" if timing.separable else " (not separated from the calibration passes' GPS bias: " + timing.assumption + ")"
    )
    return float(
        timing.delay_s
    ), f"timing: system delay {timing.delay_s:.4f}{error} s from the parameter file ({timing.method}){where}"


def is_calibration_run(run: Run, parameters: CalibratedParameters) -> bool:
    """Whether ``parameters`` were calibrated on this very run (same data hash)."""
    calibrated_hash = parameters.provenance.get("data_sha256") if parameters.provenance else None
    return bool(calibrated_hash and run.path is not None and calibrated_hash == run.sha256)


def _variant_operator(apply_variant, parameters, values, vehicle, offset) -> SpectrumOperator:
    def operator(spectrum, k, speed):
        return apply_variant(
            spectrum, k, speed, parameters.variant, values, vehicle, parameters.smoothing_width_rad_per_m, offset
        )

    return operator


def process_run(
    run: Run,
    parameters: CalibratedParameters,
    options: ProcessingOptions | None = None,
) -> ProcessingResult:
    """Accelerations and GPS of a run to the vertical profile of each rail.

    Parameters
    ----------
    run
        A run read by :func:`trackcal.io.run_reader.read_run`.
    parameters
        Parameter set (:func:`resolve_parameters`): variant, per-rail values,
        vehicle, smoothing width.
    options
        Processing options.

    Returns
    -------
    ProcessingResult
    """
    options = options or ProcessingOptions()
    parameter_source = str(parameters.source) if parameters.source else f"{parameters.kind} parameters"
    if parameters.kind == "paper":
        parameter_source = "the paper's Table 2 (filter) and Table 3 (vehicle)"
    notes: list[str] = [f"parameters: {parameter_source}, variant {parameters.variant}"]
    if run.metadata.vehicle_defaulted:
        notes.append("run.yaml gives no " + ", ".join(run.metadata.vehicle_defaulted) + ": Table 3 values used")
    rails = sorted({c.rail for c in run.metadata.accelerometers.channels})
    apply_offset = (
        is_calibration_run(run, parameters) if options.apply_position_offset is None else options.apply_position_offset
    )
    operators, vehicles, correction_notes = rail_corrections(
        parameters, rails, run.metadata.vehicle, apply_position_offset=apply_offset
    )
    notes.extend(correction_notes)
    delay, delay_note = system_delay(parameters, options)
    notes.append(delay_note)
    positions = locate_samples(
        run, delay_s=delay, gps_noise_m=options.gps_noise_m, antenna_from_axle1_m=options.antenna_from_axle1_m
    )
    notes.extend(positions.notes)
    profiles = rail_profiles(
        run.accel.time_s,
        run.accel.channels,
        run.metadata.accelerometers.channels,
        positions.milepost_m,
        positions.speed_m_per_s,
        operators,
        run.metadata.vehicle,
        options.chain,
    )
    notes.extend(profiles.notes)
    if profiles.milepost_m.size == 0:
        dropped = [note for note in profiles.notes if "dropped" in note or "no moving segment" in note]
        raise InputError(
            Path(run.path or "run") / "accel.csv",
            "the run gives no profile: no moving segment is long enough to integrate"
            + (f" ({'; '.join(dropped)})" if dropped else "")
            + "; a run must hold at least one moving stretch of min_segment_length_m",
        )
    limits = options.nrv_limits or load_nrv_limits()
    line_speed = options.line_speed_km_per_h
    if line_speed is None:
        line_speed = float(np.max(positions.speed_m_per_s) * 3.6)
        notes.append(f"line speed for the NRV variation limit taken as the run's highest speed, {line_speed:.0f} km/h")
    z_mm: dict[str, np.ndarray | None] = {}
    defects: list[Defect] = []
    for rail in RAILS:
        z = profiles.z_m.get(rail)
        if z is None or not np.any(np.isfinite(z)):
            z_mm[rail] = None
            notes.append(f"{rail} rail: no channel gave a profile; its column is empty (NaN)")
            continue
        z_mm[rail] = 1000.0 * z
        defects.extend(find_defects(profiles.milepost_m, z_mm[rail], rail, limits, line_speed))
    return ProcessingResult(
        milepost_m=profiles.milepost_m,
        z_mm=z_mm,
        defects=defects,
        positions=positions,
        profiles=profiles,
        parameters=parameters,
        vehicles=vehicles,
        parameter_source=parameter_source,
        line_speed_km_per_h=line_speed,
        nrv_limits=limits,
        notes=notes,
    )


def write_outputs(result: ProcessingResult, run: Run, out_dir: str | Path) -> dict[str, Path]:
    """Write profile.csv, defects.csv and the processing log, all or nothing.

    Returns
    -------
    dict
        Paths of the files written, by name.
    """
    out_dir = Path(out_dir)
    log = result.log(run)
    names = {
        "profile": "profile.csv",
        "defects": "defects.csv",
        "log_json": "processing-log.json",
        "log_text": "processing-log.txt",
    }
    with atomic_output_dir(out_dir) as staging:
        write_profile_csv(staging / names["profile"], result.milepost_m, result.z_mm["left"], result.z_mm["right"])
        write_defects_csv(staging / names["defects"], result.defects)
        write_utf8(staging / names["log_json"], json.dumps(log, indent=2) + "\n")
        write_utf8(staging / names["log_text"], processing_log_text(log))
    return {key: out_dir / name for key, name in names.items()}


def processing_log_text(log: Mapping[str, Any]) -> str:
    lines = [
        f"trackcal {log['trackcal_version']} processing log",
        f"run: {log['run']['name']} ({log['run']['path']})",
        f"parameters: {log['parameters']['source']}",
        f"model variant: {log['parameters']['variant']} "
        f"(smoothing width {log['parameters']['smoothing_width_rad_per_m']} rad/m)",
    ]
    for rail, vehicle in log["parameters"]["vehicle"].items():
        lines.append(f"vehicle ({rail} rail): " + ", ".join(f"{k}={v:g}" for k, v in vehicle.items()))
    if log["parameters"]["vehicle_defaulted_from_table3"]:
        lines.append(
            "vehicle entries missing from run.yaml, Table 3 used: "
            + ", ".join(log["parameters"]["vehicle_defaulted_from_table3"])
        )
    crs = log["crs"]
    lines.append(
        f"CRS: {crs['survey_crs']} via {crs['operation']} "
        f"(stated accuracy {crs['stated_accuracy_m']} m, grid used: {crs['grid_used']})"
    )
    lines.append(f"CRS pipeline: {crs['pipeline']}")
    gaps = log["gps_gaps"]
    lines.append(
        f"GPS gaps bridged: {len(gaps)}"
        + "".join(f"\n  {g['start_s']:.2f}-{g['end_s']:.2f} s ({g['duration_s']:.2f} s)" for g in gaps)
    )
    speed = log["speed_m_per_s"]
    lines.append(
        f"speed: {speed['min_moving'] * 3.6:.1f}-{speed['max'] * 3.6:.1f} km/h "
        f"while moving (mean {speed['mean_moving'] * 3.6:.1f} km/h)"
    )
    lines.append(f"milepost range: {log['milepost_range_m'][0]:.1f} to {log['milepost_range_m'][1]:.1f} m")
    lines.append(
        f"defects (NRV 7-3-5.5, line speed {log['line_speed_km_per_h']:.0f} km/h): "
        f"left {log['defect_count']['left']}, right {log['defect_count']['right']}"
    )
    lines.append("notes:")
    lines.extend(f"  - {note}" for note in log["notes"])
    return "\n".join(lines) + "\n"
