"""A small, exact trajectory and GPS generator for the positioning tests.

Independent of trackcal.model.positioning: the alignment is built from curvature
(straights, clothoids, arcs), integrated on a 5 cm grid; the speed profile
from piecewise-constant accelerations smoothed to a finite jerk, integrated
on a 1 ms grid. GPS fixes at 5 Hz carry white noise, a first-order
Gauss-Markov bias per axis, a latency and dropouts. Everything is seeded.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# Around the paper's stretch of Alicante line 1, ED50 / UTM 30N [m].
ORIGIN_XY = (747000.0, 4270000.0)
START_HEADING_RAD = np.radians(35.0)

# (kind, length_m, curvature at the end [1/m]); clothoids ramp linearly.
DEFAULT_ALIGNMENT = [
    ("straight", 250.0, 0.0),
    ("clothoid", 60.0, 1 / 400),
    ("arc", 200.0, 1 / 400),
    ("clothoid", 60.0, 0.0),
    ("straight", 300.0, 0.0),
    ("clothoid", 50.0, -1 / 300),
    ("arc", 250.0, -1 / 300),
    ("clothoid", 50.0, 0.0),
    ("straight", 400.0, 0.0),
    ("clothoid", 40.0, 1 / 250),
    ("arc", 150.0, 1 / 250),
    ("clothoid", 40.0, 0.0),
    ("straight", 400.0, 0.0),
]

# (duration_s, acceleration_m_per_s2): rest, 50 km/h, 66 km/h, 40 km/h, stop, 50 km/h.
_KMH = 1 / 3.6
DEFAULT_SPEED_PHASES = [
    (5.0, 0.0),
    (50 * _KMH / 1.0, 1.0),
    (40.0, 0.0),
    (16 * _KMH / 0.6, 0.6),
    (30.0, 0.0),
    (26 * _KMH / 1.0, -1.0),
    (20.0, 0.0),
    (40 * _KMH / 1.2, -1.2),
    (20.0, 0.0),
    (50 * _KMH / 1.1, 1.1),
    (200.0, 0.0),
]


@dataclass
class Alignment:
    s_m: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    curvature_per_m: np.ndarray

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    def point(self, s_m):
        s_m = np.asarray(s_m, dtype=float)
        return np.interp(s_m, self.s_m, self.x_m), np.interp(s_m, self.s_m, self.y_m)

    def heading(self, s_m):
        return np.interp(s_m, self.s_m, self.heading_rad)


def build_alignment(segments=DEFAULT_ALIGNMENT, step_m: float = 0.05) -> Alignment:
    curvature_knots_s = [0.0]
    curvature_knots = [0.0]
    for kind, length, end_curvature in segments:
        start = curvature_knots[-1]
        if kind == "arc":
            # An arc holds the curvature reached by the clothoid before it.
            assert abs(start - end_curvature) < 1e-12, "arc curvature must continue the clothoid"
        if kind == "straight":
            # exact: a straight's curvature is written as the literal 0.0
            assert start == 0.0 and end_curvature == 0.0
        curvature_knots_s.append(curvature_knots_s[-1] + length)
        curvature_knots.append(end_curvature)
    total = curvature_knots_s[-1]
    s = np.arange(0.0, total + 0.5 * step_m, step_m)
    kappa = np.interp(s, curvature_knots_s, curvature_knots)
    # Heading: exact integral of a piecewise-linear curvature (trapezoid).
    heading = START_HEADING_RAD + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * step_m)])
    # Position: each 5 cm chord along the mean heading of its step (error
    # ~ step^3 kappa^2 / 24, below 1e-9 m per step).
    mid = 0.5 * (heading[1:] + heading[:-1])
    x = ORIGIN_XY[0] + np.concatenate([[0.0], np.cumsum(np.cos(mid) * step_m)])
    y = ORIGIN_XY[1] + np.concatenate([[0.0], np.cumsum(np.sin(mid) * step_m)])
    return Alignment(s, x, y, heading, kappa)


@dataclass
class SpeedProfile:
    t_s: np.ndarray
    distance_m: np.ndarray
    speed_m_per_s: np.ndarray


def build_speed_profile(
    phases=DEFAULT_SPEED_PHASES, *, total_distance_m: float, jerk_time_s: float = 1.5, dt_s: float = 1e-3
) -> SpeedProfile:
    """Speed from piecewise-constant accelerations, smoothed by a boxcar of ``jerk_time_s``.

    The boxcar keeps each speed change's size and makes the jerk finite
    (a / jerk_time_s). Ends when ``total_distance_m`` is reached.
    """
    durations = np.array([p[0] for p in phases])
    accelerations = np.array([p[1] for p in phases])
    t = np.arange(0.0, durations.sum(), dt_s)
    phase = np.minimum(np.searchsorted(np.cumsum(durations), t, side="right"), len(phases) - 1)
    a = accelerations[phase]
    v_raw = np.maximum(np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * dt_s)]), 0.0)
    width = int(round(jerk_time_s / dt_s))
    kernel = np.ones(width) / width
    v = np.convolve(np.pad(v_raw, (width, width), mode="edge"), kernel, mode="same")[width:-width]
    v = np.maximum(v, 0.0)
    distance = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt_s)])
    end = int(np.searchsorted(distance, total_distance_m))
    if end >= t.size:
        raise ValueError("speed phases too short for the alignment")
    return SpeedProfile(t[: end + 1], distance[: end + 1], v[: end + 1])


@dataclass
class SimulatedRun:
    alignment: Alignment
    sample_time_s: np.ndarray
    true_path_s_m: np.ndarray  # position of the vehicle on the alignment
    true_x_m: np.ndarray
    true_y_m: np.ndarray
    true_speed_m_per_s: np.ndarray
    true_milepost_m: np.ndarray
    true_distance_m: np.ndarray
    fix_time_s: np.ndarray
    fix_x_m: np.ndarray
    fix_y_m: np.ndarray
    fix_bias_m: np.ndarray  # (n, 2) bias of each kept fix
    fix_true_x_m: np.ndarray
    fix_true_y_m: np.ndarray
    reference_x_m: float
    reference_y_m: float
    reference_milepost_m: float
    travel: str
    milepost_at_alignment_start_m: float
    seed: int

    def milepost_of_path(self, s_m):
        return self.milepost_at_alignment_start_m + np.asarray(s_m, dtype=float)

    def survey(self, first_m: float, last_m: float, spacing_m: float = 0.5, seed: int = 0, noise_m: float = 0.005):
        """Trolley centreline rows from alignment chainage first_m to last_m (rows in growing milepost)."""
        rng = np.random.default_rng(seed)
        s = np.arange(first_m, last_m, spacing_m)
        # Rows roughly every 0.5 m, not uniform.
        s = np.sort(np.clip(s + rng.uniform(-0.1, 0.1, s.size), first_m, last_m))
        x, y = self.alignment.point(s)
        x = x + noise_m * rng.standard_normal(s.size)
        y = y + noise_m * rng.standard_normal(s.size)
        return x, y, self.milepost_of_path(s)


@lru_cache(maxsize=1)
def _default_geometry_and_motion() -> tuple[Alignment, SpeedProfile]:
    # Shared read-only by every default run (the tests build dozens).
    alignment = build_alignment()
    return alignment, build_speed_profile(DEFAULT_SPEED_PHASES, total_distance_m=alignment.length_m - 1.0)


def gauss_markov(rng, n: int, dt_s: float, sigma: float, tau_s: float) -> np.ndarray:
    """Stationary first-order Gauss-Markov sequence, shape (n, 2)."""
    phi = np.exp(-dt_s / tau_s)
    drive = sigma * np.sqrt(1 - phi * phi)
    b = np.empty((n, 2))
    b[0] = sigma * rng.standard_normal(2)
    w = rng.standard_normal((n, 2))
    for k in range(1, n):
        b[k] = phi * b[k - 1] + drive * w[k]
    return b


def simulate_run(
    seed: int = 1,
    *,
    noise_m: float = 1.5,
    bias_m: float = 1.0,
    bias_tau_s: float = 100.0,
    latency_s: float = 0.0,
    fix_rate_hz: float = 5.0,
    sample_rate_hz: float = 100.0,
    dropouts=((31.0, 3.0), (78.0, 6.0), (140.0, 1.6)),
    reverse: bool = False,
    reference_path_s_m: float = 1200.0,
    reference_milepost_m: float = 40038.0,
    phases=DEFAULT_SPEED_PHASES,
    alignment: Alignment | None = None,
) -> SimulatedRun:
    """A seeded run over the default alignment.

    ``reverse`` runs the alignment backwards: mileposts (which grow along the
    alignment) then fall along the travel. ``bias_m`` is the rms of the bias
    per axis.
    """
    rng = np.random.default_rng(seed)
    if alignment is None and phases is DEFAULT_SPEED_PHASES:
        alignment, profile = _default_geometry_and_motion()
    else:
        alignment = build_alignment() if alignment is None else alignment
        profile = build_speed_profile(phases, total_distance_m=alignment.length_m - 1.0)
    duration = profile.t_s[-1]
    sample_time = np.arange(0.0, duration, 1.0 / sample_rate_hz)

    def path_s(time_s):
        travelled = np.interp(time_s, profile.t_s, profile.distance_m)
        return alignment.length_m - 0.5 - travelled if reverse else 0.5 + travelled

    s_samples = path_s(sample_time)
    x_true, y_true = alignment.point(s_samples)
    speed_true = np.interp(sample_time, profile.t_s, profile.speed_m_per_s)
    milepost_start = reference_milepost_m - reference_path_s_m
    fix_time = np.arange(0.0, duration, 1.0 / fix_rate_hz)
    bias = (
        gauss_markov(rng, fix_time.size, 1.0 / fix_rate_hz, bias_m, bias_tau_s)
        if bias_m > 0
        else np.zeros((fix_time.size, 2))
    )
    white = noise_m * rng.standard_normal((fix_time.size, 2))
    # A fix reported at t shows where the antenna was at t - latency.
    fx_true, fy_true = alignment.point(path_s(np.maximum(fix_time - latency_s, 0.0)))
    keep = np.ones(fix_time.size, dtype=bool)
    for start, length in dropouts:
        keep &= ~((fix_time > start) & (fix_time < start + length))
    ref_x, ref_y = alignment.point(reference_path_s_m)
    return SimulatedRun(
        alignment=alignment,
        sample_time_s=sample_time,
        true_path_s_m=s_samples,
        true_x_m=x_true,
        true_y_m=y_true,
        true_speed_m_per_s=speed_true,
        true_milepost_m=milepost_start + s_samples,
        true_distance_m=np.interp(sample_time, profile.t_s, profile.distance_m),
        fix_time_s=fix_time[keep],
        fix_x_m=(fx_true + bias[:, 0] + white[:, 0])[keep],
        fix_y_m=(fy_true + bias[:, 1] + white[:, 1])[keep],
        fix_bias_m=bias[keep],
        fix_true_x_m=fx_true[keep],
        fix_true_y_m=fy_true[keep],
        reference_x_m=float(ref_x),
        reference_y_m=float(ref_y),
        reference_milepost_m=reference_milepost_m,
        travel="decreasing" if reverse else "increasing",
        milepost_at_alignment_start_m=milepost_start,
        seed=seed,
    )
