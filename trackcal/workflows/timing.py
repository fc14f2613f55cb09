"""The acquisition system's delay, measured on passes over the surveyed stretch.

The delay between the accelerometer clock and the GPS positions (receiver
latency, minus the group delay of the anti-alias and acquisition filters
and any clock offset) belongs to the system, not to a run. It is measured
on the *calibrated* profile: each pass is processed with the parameter set
just calibrated (no delay, no position offset), and along the stretch, in
windows of ``window_m``, the shift that brings the band-passed profile of
both rails onto the trolley's is found by cross-correlation
(:func:`measure_lags`). :func:`trackcal.calib.timing.estimate_delay`
separates the delay [s] from each pass's GPS bias [m] (``lag = b_j + s_j
v tau``). :func:`calibrate_timing` does both and gives the parameter
file's ``timing`` block; the windows scored later by validation lie off
the stretch, so neither the delay nor a bias is fitted on a scored window.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from trackcal.calib.timing import DelayEstimate, estimate_delay
from trackcal.errors import ConfigError
from trackcal.io.atomic import run_sha256
from trackcal.io.paramfile import CalibratedParameters, SystemTiming
from trackcal.io.run import Run
from trackcal.model.bands import WavelengthBand, bandpass
from trackcal.model.chain_types import ChainOptions
from trackcal.model.rails import RAILS
from trackcal.workflows.checks import with_borrowed_survey
from trackcal.workflows.process import ProcessingOptions, process_run
from trackcal.workflows.validate import trolley_on_grid
from trackcal.workflows.calibration_options import CalibrationOptions

__all__ = ["PassLags", "TimingCalibration", "measure_lags", "calibrate_timing", "DEFAULT_BIAS_FLOOR_M"]

#: Smallest bias prior taken from a pass's survey tie [m] (the smoother's own along-track error).
DEFAULT_BIAS_FLOOR_M = 0.2
#: Bias prior of a pass without a survey tie [m].
UNTIED_BIAS_PRIOR_M = 1.0


@dataclass
class PassLags:
    """The lags of one pass over the stretch.

    Attributes
    ----------
    run_name, run_path, data_sha256
        The run.
    direction
        +1 if its mileposts grow with time, -1 if they fall.
    windows_m
        The windows compared [m].
    lag_m
        Per window, the shift to add to the run's mileposts [m].
    correlation
        Per window, the peak correlation (mean over the rails).
    speed_m_per_s
        Per window, the mean speed [m/s].
    time_s
        Per window, the mean time of its samples [s].
    along_track_std_m
        The positioning's along-track uncertainty on the survey tie [m] (None: not tied).
    gps_bias_rms_m
        The GPS bias per axis the survey tie estimated [m] (None: not tied).
    survey
        ``own`` or ``borrowed`` (from the first run).
    notes
        What was dropped and why.
    """

    run_name: str
    run_path: str | None
    data_sha256: str | None
    direction: int
    windows_m: list[tuple[float, float]]
    lag_m: np.ndarray
    correlation: np.ndarray
    speed_m_per_s: np.ndarray
    time_s: np.ndarray
    along_track_std_m: float | None
    gps_bias_rms_m: float | None = None
    survey: str = "own"
    notes: list[str] = field(default_factory=list)

    @property
    def travel(self) -> str:
        return "increasing" if self.direction > 0 else "decreasing"


@dataclass
class TimingCalibration:
    """The delay estimate and the passes it came from."""

    estimate: DelayEstimate
    passes: list[PassLags]
    delay_prior_s: float
    settings: dict[str, Any]

    def block(self) -> SystemTiming:
        """The parameter file's ``timing`` block."""
        estimate = self.estimate
        runs = []
        for index, lags in enumerate(self.passes):
            runs.append(
                {
                    "run": lags.run_path or lags.run_name,
                    "name": lags.run_name,
                    "data_sha256": lags.data_sha256,
                    "travel": lags.travel,
                    "survey": lags.survey,
                    "bias_m": estimate.bias_m[index],
                    "windows_m": [list(window) for window in lags.windows_m],
                    "lags_m": [float(v) for v in lags.lag_m],
                    "speed_m_per_s": [float(v) for v in lags.speed_m_per_s],
                    "time_s": [float(v) for v in lags.time_s],
                    "correlation": [float(v) for v in lags.correlation],
                    "along_track_std_m": lags.along_track_std_m,
                    "gps_bias_rms_m": lags.gps_bias_rms_m,
                }
            )
        diagnostics = {
            "within_delay_s": _finite(estimate.within_delay_s),
            "within_standard_error_s": _finite(estimate.within_standard_error_s),
            "within_condition_number": _finite(estimate.within_condition_number),
            "across_delay_s": estimate.across_delay_s,
            "across_standard_error_s": estimate.across_standard_error_s,
            "bias_zero_delay_s": estimate.bias_zero_delay_s,
            "noise_m": estimate.noise_m,
            "bias_prior_m": estimate.bias_prior_m,
            "signed_speed_spread_m_per_s": estimate.signed_speed_spread_m_per_s,
            "residual_rms_m": estimate.residual_rms_m,
            "delay_prior_s": self.delay_prior_s,
            **self.settings,
        }
        return SystemTiming(
            delay_s=estimate.delay_s,
            delay_standard_error_s=estimate.delay_standard_error_s,
            method=estimate.method,
            separable=estimate.separable,
            assumption=estimate.assumption,
            diagnostics=diagnostics,
            runs=runs,
        )

    def apply_to(self, parameters: CalibratedParameters) -> CalibratedParameters:
        """``parameters`` with this timing block; the chain run's position offsets keep only its GPS bias.

        The chain was calibrated on the first pass positioned with the prior
        delay, so a fitted position offset holds that pass's bias and
        ``s v (tau - prior)``; with the delay now applied on every run, the
        latter part moves out of the offset.
        """
        first = self.passes[0]
        moved = first.direction * float(np.mean(first.speed_m_per_s)) * (self.estimate.delay_s - self.delay_prior_s)
        rails = {}
        for rail, values in parameters.rails.items():
            offset = values.position_offset_m
            rails[rail] = dataclasses.replace(values, position_offset_m=offset + moved if offset else offset)
        return dataclasses.replace(parameters, rails=rails, timing=self.block())


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def measure_lags(
    run: Run,
    parameters: CalibratedParameters,
    stretch_m: tuple[float, float],
    *,
    window_m: float = 50.0,
    band_m: tuple[float, float] = (3.0, 25.0),
    max_shift_m: float = 6.0,
    spacing_m: float = 0.05,
    minimum_correlation: float = 0.3,
    antenna_from_axle1_m: float | None = None,
    grid_spacing_m: float = 0.25,
    delay_s: float = 0.0,
) -> PassLags:
    """Windowed lags of the calibrated profile of ``run`` against its trolley on the stretch.

    The run is processed with ``parameters`` at the system delay ``delay_s``
    and without any position offset; profile and trolley are band-passed to
    ``band_m`` each on its own extent; in each window (the stretch, less
    5 m from the survey's ends, cut into equal windows of about
    ``window_m``) the shift up to ``max_shift_m`` that maximises the
    correlation summed over both rails is refined by a parabola. A window
    whose peak lies on the search's edge, or correlates below
    ``minimum_correlation``, is dropped (and said so).

    Returns
    -------
    PassLags
    """
    if run.trolley is None:
        raise ConfigError(f"{run.metadata.name}: measuring the delay needs a trolley survey of the stretch")
    options = ProcessingOptions(
        chain=ChainOptions(
            grid_spacing_m=grid_spacing_m, smoothing_width_rad_per_m=parameters.smoothing_width_rad_per_m
        ),
        delay_s=delay_s,
        antenna_from_axle1_m=antenna_from_axle1_m,
        apply_position_offset=False,
    )
    processing = process_run(run, parameters, options)
    grid = processing.milepost_m
    trolley = trolley_on_grid(run, grid)
    band = band_m if isinstance(band_m, WavelengthBand) else WavelengthBand("lag", float(band_m[0]), float(band_m[1]))
    signals = {}
    for rail in RAILS:
        z = processing.z_mm.get(rail)
        if z is not None:
            signals[rail] = (
                _bandpassed(grid, z, grid_spacing_m, band, bandpass),
                _bandpassed(grid, trolley[rail], grid_spacing_m, band, bandpass),
            )
    if not signals:
        raise ConfigError(f"{run.metadata.name}: no rail gave a profile to compare with the trolley")
    edges = _window_edges(grid, trolley, stretch_m, window_m, max_shift_m, run.metadata.name)
    shifts = np.arange(-round(max_shift_m / spacing_m), round(max_shift_m / spacing_m) + 1) * spacing_m
    positions = processing.positions
    windows, lags, correlations, speeds, times, notes = [], [], [], [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        lag, score = _window_lag(grid, signals, a, b, shifts)
        moving = positions.moving & (positions.milepost_m >= a) & (positions.milepost_m <= b)
        if lag is None or score < minimum_correlation or not np.any(moving):
            notes.append(
                f"window {a:.1f}-{b:.1f} m dropped "
                f"(correlation {score:.2f}{', peak on the search edge' if lag is None else ''})"
            )
            continue
        windows.append((float(a), float(b)))
        lags.append(lag)
        correlations.append(score)
        speeds.append(float(np.mean(positions.speed_m_per_s[moving])))
        times.append(float(np.mean(positions.time_s[moving])))
    return PassLags(
        run_name=run.metadata.name,
        run_path=None if run.path is None else str(run.path),
        data_sha256=None if run.path is None else run_sha256(run.path),
        direction=1 if positions.direction == "increasing" else -1,
        windows_m=windows,
        lag_m=np.array(lags),
        correlation=np.array(correlations),
        speed_m_per_s=np.array(speeds),
        time_s=np.array(times),
        along_track_std_m=positions.along_track_std_m,
        gps_bias_rms_m=positions.gps_bias_rms_m,
        notes=notes,
    )


def _window_edges(grid, trolley, stretch_m, window_m: float, max_shift_m: float, name: str) -> np.ndarray:
    """Equal windows of about ``window_m`` over the stretch, 5 m inside the survey's ends."""
    surveyed = np.isfinite(trolley["left"]) | np.isfinite(trolley["right"])
    if not np.any(surveyed):
        raise ConfigError(f"{name}: the trolley survey does not meet the run's profile")
    first, last = max(stretch_m[0], grid[surveyed].min() + 5.0), min(stretch_m[1], grid[surveyed].max() - 5.0)
    if last - first < 2 * max_shift_m:
        raise ConfigError(
            f"{name}: the survey covers too little of the stretch ({last - first:.1f} m) to measure a lag"
        )
    count = max(1, int(np.floor((last - first) / window_m + 0.5)))
    return np.linspace(first, last, count + 1)


def _bandpassed(grid: np.ndarray, values: np.ndarray, spacing_m: float, band, bandpass) -> np.ndarray:
    """``values`` band-passed over their finite extent, NaN elsewhere."""
    out = np.full(grid.size, np.nan)
    finite = np.flatnonzero(np.isfinite(values))
    if finite.size < 8:
        return out
    part = slice(finite[0], finite[-1] + 1)
    piece = np.interp(grid[part], grid[finite], values[finite])  # fill any inner gap
    out[part] = bandpass(piece, spacing_m, band)
    return out


def _window_lag(grid, signals, a, b, shifts) -> tuple[float | None, float]:
    """The shift (added to the run's mileposts) that best aligns
    the run with the trolley on [a, b], and its correlation."""
    inside = (grid >= a) & (grid <= b)
    g = grid[inside]
    scores = np.zeros(shifts.size)
    used = 0
    for profile, trolley in signals.values():
        reference = trolley[inside]
        finite = np.isfinite(profile)
        if not np.all(np.isfinite(reference)) or np.count_nonzero(finite) < 8:
            continue
        reference = reference - reference.mean()
        for i, shift in enumerate(shifts):
            # the run's value at milepost (g - shift) belongs at g
            moved = np.interp(g - shift, grid[finite], profile[finite], left=np.nan, right=np.nan)
            if not np.all(np.isfinite(moved)):
                scores[i] = -np.inf
                continue
            moved = moved - moved.mean()
            scores[i] += float(moved @ reference / (np.linalg.norm(moved) * np.linalg.norm(reference) + 1e-300))
        used += 1
    if used == 0:
        return None, float("nan")
    scores /= used
    best = int(np.argmax(scores))
    if best == 0 or best == shifts.size - 1 or not np.all(np.isfinite(scores[best - 1 : best + 2])):
        return None, float(scores[best])
    left, centre, right = scores[best - 1 : best + 2]
    denominator = left - 2 * centre + right
    fraction = 0.5 * (left - right) / denominator if denominator < 0 else 0.0
    return float(shifts[best] + fraction * (shifts[1] - shifts[0])), float(centre)


def calibrate_timing(
    runs: Sequence[Run],
    parameters: CalibratedParameters,
    stretch_m: tuple[float, float],
    options: CalibrationOptions,
    *,
    say: Callable[[str], None] = print,
) -> TimingCalibration:
    """Measure the lags of every pass and estimate the system delay (see the module notes).

    Parameters
    ----------
    runs
        The passes; the first has trolley.csv, a later one without it is
        compared with the first one's survey (same line).
    parameters
        The parameter set calibrated on the first pass.
    stretch_m
        The surveyed calibration stretch [m].
    options
        A :class:`trackcal.workflows.calibration_options.CalibrationOptions`
        (timing_window_m, timing_band_m, bias_prior_m, delay_prior_s,
        max_delay_standard_error_s, antenna_from_axle1_m, grid_spacing_m).
    say
        Where report lines go.
    """
    survey = runs[0].trolley
    if survey is None:
        raise ConfigError(f"{runs[0].metadata.name}: the first run needs trolley.csv (the survey of the stretch)")
    undelayed = dataclasses.replace(parameters, timing=None)
    passes: list[PassLags] = []
    for run in runs:
        borrowed = run.trolley is None
        run = with_borrowed_survey(run, runs[0])
        lags = measure_lags(
            run,
            undelayed,
            stretch_m,
            window_m=options.timing_window_m,
            band_m=options.timing_band_m,
            antenna_from_axle1_m=options.antenna_from_axle1_m,
            grid_spacing_m=options.grid_spacing_m,
        )
        lags.survey = "borrowed" if borrowed else "own"
        if lags.lag_m.size == 0:
            raise ConfigError(f"{run.metadata.name}: no window of the stretch gave a lag ({'; '.join(lags.notes)})")
        say(
            f"pass {run.metadata.name}: {lags.travel}, {np.mean(lags.speed_m_per_s) * 3.6:.1f} km/h, lags "
            + ", ".join(f"{v:+.2f}" for v in lags.lag_m)
            + " m (correlation "
            + ", ".join(f"{c:.2f}" for c in lags.correlation)
            + ")"
            + ("; survey of the first run" if borrowed else "")
        )
        for note in lags.notes:
            say(f"  {note}")
        passes.append(lags)
    bias_prior = options.bias_prior_m
    if bias_prior is None:
        # the GPS bias each pass's survey tie saw, not the tie's posterior along the track: that posterior
        # is a smoother's statement about a correlated bias and proved too confident on simulated passes
        # (0.32 m stated, biases of 0.6-0.7 m found)
        priors = [
            UNTIED_BIAS_PRIOR_M if p.gps_bias_rms_m is None else max(p.gps_bias_rms_m, DEFAULT_BIAS_FLOOR_M)
            for p in passes
        ]
        bias_prior = float(np.sqrt(np.mean(np.square(priors))))
    estimate = estimate_delay(
        np.concatenate([p.lag_m for p in passes]),
        np.concatenate([p.speed_m_per_s for p in passes]),
        np.concatenate([np.full(p.lag_m.size, p.direction) for p in passes]),
        np.concatenate([np.full(p.lag_m.size, i) for i, p in enumerate(passes)]),
        bias_prior_m=bias_prior,
        delay_prior_s=options.delay_prior_s,
        max_standard_error_s=options.max_delay_standard_error_s,
        time_s=np.concatenate([p.time_s for p in passes]),
    )
    say(estimate.summary())
    settings = {
        "lag_band_m": [float(options.timing_band_m[0]), float(options.timing_band_m[1])],
        "lag_window_m": float(options.timing_window_m),
        "max_standard_error_s": float(options.max_delay_standard_error_s),
        "stretch_m": [float(stretch_m[0]), float(stretch_m[1])],
    }
    return TimingCalibration(estimate, passes, float(options.delay_prior_s), settings)
