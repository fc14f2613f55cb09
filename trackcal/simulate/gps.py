"""GPS fixes: the antenna's true path plus latency, white noise, a wandering bias and dropouts.

A fix stamped ``t`` (on the accelerometer clock) reports the antenna
position at ``t - latency`` plus, per horizontal axis of the survey CRS, a
first-order Gauss-Markov bias (standard deviation ``bias_m``, time
constant ``bias_time_constant_s``) and white noise (``noise_m``); the
altitude likewise with its own figures. Noise is added in the projected
CRS, where metres are metres (grid scale 1.0004 and convergence 1.7 deg
on ED50 / UTM 30N near Alicante change nothing at the metre level), and
then converted to WGS84 with :func:`trackcal.positioning.geodesy.survey_to_wgs84`, the
same transformation (IGN grid) that the processing chain inverts.

Dropouts: outages start as a Poisson process (``dropout_rate_per_s``) and
last an exponentially distributed time (mean ``dropout_mean_s``); fixes
inside an outage, or while the antenna is inside a configured gap, are
not written.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from trackcal.positioning.geodesy import survey_to_wgs84
from trackcal.io.run import GpsFixes
from trackcal.simulate.alignment import Alignment
from trackcal.simulate.config import Gps
from trackcal.simulate.motion import Motion

__all__ = ["GpsTruth", "simulate_gps", "gauss_markov"]


@dataclass
class GpsTruth:
    """Per written fix: true antenna position and the errors added [m], survey CRS."""

    time_s: np.ndarray
    true_x_m: np.ndarray
    true_y_m: np.ndarray
    true_height_m: np.ndarray  # ellipsoidal
    bias_x_m: np.ndarray
    bias_y_m: np.ndarray
    noise_x_m: np.ndarray
    noise_y_m: np.ndarray
    altitude_error_m: np.ndarray
    transform: str  # the transformation used (TransformInfo.summary())
    fixes_expected: int
    antenna_milepost_m: np.ndarray | None = None  # where the antenna truly was
    bias_along_m: np.ndarray | None = None  # the bias along the direction of growing mileposts


def gauss_markov(
    count: int, step_s: float, sigma: float, time_constant_s: float, rng: np.random.Generator
) -> np.ndarray:
    """A stationary first-order Gauss-Markov sequence:
    ``b[i+1] = r b[i] + sigma sqrt(1 - r^2) n[i]``, ``r = e^{-dt/T}``."""
    r = np.exp(-step_s / time_constant_s)
    draws = rng.normal(0.0, 1.0, size=count)
    out = np.empty(count)
    if count == 0:
        return out
    out[0] = sigma * draws[0]
    scale = sigma * np.sqrt(1.0 - r * r)
    for i in range(1, count):
        out[i] = r * out[i - 1] + scale * draws[i]
    return out


def simulate_gps(
    spec: Gps,
    motion: Motion,
    alignment: Alignment,
    crs: str,
    height_of: Callable[[np.ndarray], np.ndarray],
    rng: np.random.Generator,
) -> tuple[GpsFixes, GpsTruth]:
    """GPS fixes of the recording (times from 0 to the recorded duration)."""
    step = 1.0 / spec.rate_hz
    phase = rng.uniform(0.0, step)  # the receiver's clock is not aligned with the acquisition's
    # stamps as written (0.1 ms); the true position is taken at the written stamp
    times = np.round(np.arange(phase, motion.duration_s, step), 4)
    count = times.size
    milepost, _ = motion.state(motion.recording_start_s + times - spec.latency_s)
    # the antenna trails the leading axle by antenna_offset_m along the travel
    antenna = np.clip(
        milepost - motion.direction * spec.antenna_offset_m, alignment.start_milepost_m, alignment.end_milepost_m
    )
    x, y = alignment.position(antenna)
    height = height_of(antenna) + spec.antenna_height_m + spec.geoid_undulation_m
    bias_x = gauss_markov(count, step, spec.bias_m, spec.bias_time_constant_s, rng)
    bias_y = gauss_markov(count, step, spec.bias_m, spec.bias_time_constant_s, rng)
    bias_z = gauss_markov(count, step, spec.altitude_bias_m, spec.bias_time_constant_s, rng)
    noise_x = rng.normal(0.0, spec.noise_m, size=count)
    noise_y = rng.normal(0.0, spec.noise_m, size=count)
    noise_z = rng.normal(0.0, spec.altitude_noise_m, size=count)
    keep = np.ones(count, dtype=bool)
    # random outages
    if spec.dropout_rate_per_s > 0:
        expected = spec.dropout_rate_per_s * motion.duration_s
        starts = np.sort(rng.uniform(0.0, motion.duration_s, size=rng.poisson(expected)))
        lengths = rng.exponential(spec.dropout_mean_s, size=starts.size)
        for start, length in zip(starts, lengths):
            keep &= ~((times >= start) & (times < start + length))
    for gap in spec.gaps:
        keep &= ~((antenna >= gap.from_m) & (antenna <= gap.to_m))
    measured_x = x + bias_x + noise_x
    measured_y = y + bias_y + noise_y
    lon, lat, info = survey_to_wgs84(measured_x[keep], measured_y[keep], crs)
    altitude = height + bias_z + noise_z
    fixes = GpsFixes(
        time_s=times[keep],
        latitude_deg=np.round(lat, spec.lat_lon_decimals),
        longitude_deg=np.round(lon, spec.lat_lon_decimals),
        altitude_m=np.round(altitude[keep], spec.altitude_decimals),
    )
    truth = GpsTruth(
        time_s=fixes.time_s,
        true_x_m=x[keep],
        true_y_m=y[keep],
        true_height_m=height[keep],
        bias_x_m=bias_x[keep],
        bias_y_m=bias_y[keep],
        noise_x_m=noise_x[keep],
        noise_y_m=noise_y[keep],
        altitude_error_m=(bias_z + noise_z)[keep],
        transform=info.summary(),
        fixes_expected=count,
        antenna_milepost_m=antenna[keep],
        bias_along_m=_along(alignment, antenna[keep], bias_x[keep], bias_y[keep]),
    )
    return fixes, truth


def _along(alignment: Alignment, milepost_m: np.ndarray, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
    """The component of (east, north) along the direction of growing mileposts at ``milepost_m``."""
    heading = alignment.heading_rad(milepost_m)
    return east_m * np.cos(heading) + north_m * np.sin(heading)
