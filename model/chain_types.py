"""The signal chain's options and the data it passes between its stages (see :mod:`trackcal.model.chain`).

:class:`ChainOptions` configures every stage; :class:`GriddedDisplacement`
(one channel on the milepost grid, by :class:`GridSegment`) is what
:mod:`trackcal.model.gridding` returns; :class:`SpectralWindow` one FFT
window of :mod:`trackcal.model.correction`; :class:`ProfileResult` the
profiles of both rails.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal, Mapping, Protocol

import numpy as np

from trackcal.model.names import did_you_mean, reject_unknown

__all__ = ["ChainOptions", "ChannelLike", "GridSegment", "GriddedDisplacement", "SpectralWindow", "ProfileResult"]


Mode = Literal["auto", "spatial", "local_speed", "paper"]
InitialVelocity = Literal["auto", "always", "never"]
Resampling = Literal["average", "linear"]


@dataclass(frozen=True)
class ChainOptions:
    """Options of the signal chain.

    Attributes
    ----------
    baseline_degree
        Degree of the least-squares baselines on velocity and displacement;
        ``None`` disables them.
    grid_spacing_m
        Spacing of the output milepost grid [m].
    grid_origin_m
        Grid points are ``grid_origin_m + j * grid_spacing_m`` [m], so that
        all channels and runs share one grid.
    min_speed_m_per_s
        Samples at or below this speed are standstill [m/s].
    min_segment_length_m
        Moving segments shorter than this are dropped [m].
    mode
        ``'local_speed'``: what acts in time (sensor, acquisition, the
        quarter-bogie H1) is inverted in time, per moving segment, and what
        acts in space (L(k), P(k), the band limits in k) on the milepost
        grid; segments that meet at a standstill are joined there
        (:mod:`trackcal.model.local_speed`). ``'spatial'`` (FFT over the
        milepost grid, exact k, H1 and the sensor at the window's mean
        speed: the paper's constant-speed form) or ``'paper'`` (FFT in time,
        ``k = omega / v_mean``). ``'auto'`` (default): ``'local_speed'``
        where the run's speed varies (a start from rest, a stop, braking to
        rest, or a spread of speeds beyond ``speed_variation_limit``),
        ``'spatial'`` otherwise.
    fuse_axles
        Average the axles of a rail where both exist; otherwise the leading
        axle alone.
    smoothing_width_rad_per_m
        Smoothing width of L and P [rad/m]; ``None`` for the exact model.
    zero_initial_velocity
        ``'auto'``: impose v(t0) = 0 where a segment starts from rest (the
        sample before it is at standstill); ``'always'`` / ``'never'``.
    resampling
        ``'average'`` (cell mean, anti-aliased) or ``'linear'`` (point
        interpolation) from samples to the grid.
    window_length_m
        ``None``: one FFT per segment; else overlapping windows of this
        length [m] (50 % overlap), each with its own mean speed.
    padding_m
        Length of the raised-cosine bridge that closes each FFT window [m]
        (in ``'paper'`` and ``'local_speed'`` mode converted to time at the
        mean speed for the FFT in time).
    speed_variation_limit
        ``mode='auto'``: the run counts as varying in speed where the 5-95 %
        spread of its moving speeds exceeds this share of their median [-].
    local_speed_baseline_degree
        ``mode='local_speed'``: degree of the velocity and displacement
        baselines there (``baseline_degree`` is the paper's, for the other
        modes). 1 (default): with the velocity pinned to 0 at every
        standstill end, a line removes the unknowns (the integration
        constant and an accelerometer offset, a ramp in velocity); what else
        is slow in time is removed where it acts, by the correction's fade
        below ``lowest_frequency_hz`` in time and beyond the longest
        wavelength (or L(k) below kA) in space. A higher degree also removes
        signal that is slow in time because the train is slow: short waves
        near a stop. ``None``: no baselines.
    standstill_speed_m_per_s
        ``mode='local_speed'``: samples at or below this speed are standstill
        [m/s]. In time nothing needs a minimum speed (the positioning sets 0
        at standstills), so segments run down to the stop itself.
    """

    baseline_degree: int | None = 6
    grid_spacing_m: float = 0.25
    grid_origin_m: float = 0.0
    min_speed_m_per_s: float = 1.0
    min_segment_length_m: float = 50.0
    mode: Mode = "auto"
    fuse_axles: bool = True
    smoothing_width_rad_per_m: float | None = None
    zero_initial_velocity: InitialVelocity = "auto"
    resampling: Resampling = "average"
    window_length_m: float | None = None
    padding_m: float = 200.0
    speed_variation_limit: float = 0.2
    local_speed_baseline_degree: int | None = 1
    standstill_speed_m_per_s: float = 0.05

    def __post_init__(self) -> None:
        if self.baseline_degree is not None and int(self.baseline_degree) < 1:
            raise ValueError(f"baseline_degree must be >= 1 or None, got {self.baseline_degree}")
        if not self.grid_spacing_m > 0:
            raise ValueError(f"grid_spacing_m must be positive, got {self.grid_spacing_m}")
        if not self.min_speed_m_per_s >= 0:
            raise ValueError(f"min_speed_m_per_s must be >= 0, got {self.min_speed_m_per_s}")
        if not self.min_segment_length_m >= 0:
            raise ValueError(f"min_segment_length_m must be >= 0, got {self.min_segment_length_m}")
        _check_choice("mode", self.mode, ("auto", "spatial", "local_speed", "paper"))
        _check_choice("zero_initial_velocity", self.zero_initial_velocity, ("auto", "always", "never"))
        _check_choice("resampling", self.resampling, ("average", "linear"))
        if self.smoothing_width_rad_per_m is not None and not self.smoothing_width_rad_per_m > 0:
            raise ValueError(
                f"smoothing_width_rad_per_m must be positive or None, got {self.smoothing_width_rad_per_m}"
            )
        if self.window_length_m is not None and not self.window_length_m >= 4 * self.grid_spacing_m:
            raise ValueError(f"window_length_m must be None or at least 4 grid spacings, got {self.window_length_m}")
        if not self.padding_m >= 0:
            raise ValueError(f"padding_m must be >= 0, got {self.padding_m}")
        if self.local_speed_baseline_degree is not None and int(self.local_speed_baseline_degree) < 1:
            raise ValueError(
                f"local_speed_baseline_degree must be >= 1 or None, got {self.local_speed_baseline_degree}"
            )
        if not self.speed_variation_limit >= 0:
            raise ValueError(f"speed_variation_limit must be >= 0, got {self.speed_variation_limit}")
        if not self.standstill_speed_m_per_s >= 0:
            raise ValueError(f"standstill_speed_m_per_s must be >= 0, got {self.standstill_speed_m_per_s}")

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> "ChainOptions":
        """Build from a mapping; unknown keys are errors that suggest the right name.

        Parameters
        ----------
        values : mapping of str to object
            Option name -> value, in the units of the attributes; options not given keep their defaults.

        Returns
        -------
        ChainOptions
            The options, checked by ``__post_init__`` (``ValueError`` on an invalid value).
        """
        reject_unknown(values, tuple(f.name for f in fields(cls)), "chain option")
        return cls(**dict(values))


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}{did_you_mean(value, choices)}")


class ChannelLike(Protocol):
    """Anything with the ``name``, ``axle`` and ``rail`` of a channel (e.g. trackcal.io.run.ChannelSpec)."""

    name: str
    axle: int
    rail: str


@dataclass(frozen=True)
class GridSegment:
    """One moving segment of one channel on the milepost grid.

    Attributes
    ----------
    segment_id
        Number of the moving segment in the run (0, 1, ...).
    index
        Positions in the :class:`GriddedDisplacement` arrays, ordered in the
        direction of travel.
    direction
        +1 where mileposts grow along the travel, -1 where they fall.
    values
        The gridded quantity at ``index`` (travel order) [m].
    speed_m_per_s
        Speed at ``index`` (travel order) [m/s].
    start_time_s, end_time_s
        Time span of the segment [s].
    zero_initial_velocity
        Whether v(t0) = 0 was imposed.
    """

    segment_id: int
    index: np.ndarray
    direction: int
    values: np.ndarray
    speed_m_per_s: np.ndarray
    start_time_s: float
    end_time_s: float
    zero_initial_velocity: bool

    @property
    def mean_speed_m_per_s(self) -> float:
        """Mean of the segment's speeds on the grid [m/s]."""
        return float(np.mean(self.speed_m_per_s))


@dataclass
class GriddedDisplacement:
    """One channel's baseline-corrected axle-box displacement on the milepost grid.

    Attributes
    ----------
    milepost_m
        Uniform, increasing grid [m].
    displacement_m
        Displacement at each grid point [m], NaN where there is no data.
        (From :func:`paper_profile` this holds the corrected rail profile.)
    speed_m_per_s
        Speed at each grid point [m/s], NaN where there is no data.
    segment_id
        Moving segment of each grid point, -1 where none.
    segments
        The per-segment pieces in travel order, which the correction works
        on (where segments overlap on the grid, the arrays above hold the
        later one).
    grid_spacing_m
        Grid spacing [m].
    notes
        What happened (segments dropped, constraints imposed, ...).
    """

    milepost_m: np.ndarray
    displacement_m: np.ndarray
    speed_m_per_s: np.ndarray
    segment_id: np.ndarray
    segments: tuple[GridSegment, ...] = ()
    grid_spacing_m: float = 0.25
    notes: list[str] = field(default_factory=list)

    def grid_start_index(self, origin_m: float = 0.0) -> int:
        """Integer j of the first grid point, ``milepost_m[0] = origin + j h``.

        Parameters
        ----------
        origin_m : float
            Grid origin [m] (``ChainOptions.grid_origin_m``).

        Returns
        -------
        int
            j, rounded to the nearest integer; 0 for an empty grid.
        """
        if self.milepost_m.size == 0:
            return 0
        return int(round((self.milepost_m[0] - origin_m) / self.grid_spacing_m))


@dataclass(frozen=True)
class SpectralWindow:
    """One FFT window of a gridded channel, as the correction sees it.

    Attributes
    ----------
    segment_id
        Moving segment the window belongs to.
    index
        Positions in the :class:`GriddedDisplacement` arrays, in travel order;
        the window's data are ``gridded.displacement_m[index]``.
    direction
        +1 / -1: mileposts grow / fall along the travel.
    speed_m_per_s
        Mean speed of the window, used for ``omega = v k`` in H1 [m/s].
    wavenumber_rad_per_m
        k of each rfft bin [rad/m], for a distance that grows along the travel.
    spectrum
        ``numpy.fft.rfft`` of the window's data followed by the closing
        bridge, ``sample_count`` samples [m * samples].
    sample_count
        FFT length (data plus bridge).
    synthesis_weight
        Weight of each value in the assembly (sums to 1 over the windows of
        a segment at every grid point).
    """

    segment_id: int
    index: np.ndarray
    direction: int
    speed_m_per_s: float
    wavenumber_rad_per_m: np.ndarray
    spectrum: np.ndarray
    sample_count: int
    synthesis_weight: np.ndarray


@dataclass
class ProfileResult:
    """Rail profiles on one milepost grid.

    Attributes
    ----------
    milepost_m
        Uniform, increasing grid [m].
    z_m
        Rail profile per rail [m], positive up, NaN where there is no data.
    notes
        What was done and what was missing, in words.
    per_channel
        Corrected profile of each channel on the same grid [m] (before fusion).
    axle_count
        Per rail, how many axles contributed at each grid point.
    gridded
        Per channel, the gridded axle-box displacement X1 (spatial mode).
    speed_m_per_s
        Speed at each grid point [m/s] (mean over the channels), NaN where
        there is no data: where it is low, the time-domain baseline has
        removed short wavelengths too (see :mod:`trackcal.model.chain`).
    """

    milepost_m: np.ndarray
    z_m: dict[str, np.ndarray]
    notes: list[str]
    per_channel: dict[str, np.ndarray]
    axle_count: dict[str, np.ndarray] = field(default_factory=dict)
    gridded: dict[str, GriddedDisplacement] = field(default_factory=dict)
    speed_m_per_s: np.ndarray | None = None
