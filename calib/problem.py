"""A calibration problem: one rail's model variant bound to its data.

The data of a stretch are the baseline-corrected axle-box displacement X1
and the trolley profile on one uniform milepost grid, and the speed. The
misfit is the mean square difference, on the misfit samples, between the
band-limited model profile ``z = IDFT[F(X1)]`` and the band-limited trolley
profile, in mm^2. Band-limiting is an ideal (brick-wall) filter on the bins
of the FFT window whose wavelength lies in ``band_m`` (default 3-70 m: the
D1+D2 range, which the trolley resolves and which the 0.5 Hz-class sensor
still sees at tram speeds).

The misfit's two forms (Parseval on the whole window, spatial on a part of
it), its priors and the passes' consistency are the error measure's:
:class:`trackcal.calib.error_measure.ErrorMeasure` turns a problem into
residuals, cost and RMS misfit. Several passes' problems are made one by
:mod:`trackcal.calib.pooling`; a stretch is split into calibration and test
parts by :mod:`trackcal.calib.splits`.

The GPS position offset ``position_offset_m`` (recorded minus true milepost
of the inertial data) is applied as the linear phase ``e^{+i k d}`` on the
model spectrum: exact for the circular window, cheap in both forms.

Resolution
----------
On a window of length ``T`` the bins are ``dk = 2 pi / T`` apart: 0.040
rad/m on the paper's 156.5 m. The band 3-70 m starts at 0.0898 rad/m, so
Table 2's kA = 0.040, kB = 0.042 and kC = 0.063 rad/m, and the gain L1
between them, act on no band bin at all (only through the smoothing tails);
they are frozen by default (:data:`trackcal.calib.variants.PAPER`). A longer window
(``window_margin_m``) resolves lower k but the band, set by what the trolley
and the sensor both see, still excludes them. See
:func:`trackcal.calib.identifiability.band_resolution`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from trackcal.calib.consistency import LineConsistency
from trackcal.calib.parameterisation import Parameterisation, ParameterSpec, Prior, check_bounds
from trackcal.model.names import unknown_name_message
from trackcal.calib.variants import DEFAULT_VARIANT, Variant, get_variant
from trackcal.calib.windows import (
    band_bins,
    stack_gridded,
    survey_band_fit,
    synthesis_band_m,
    synthesis_matrix,
    window_around,
    window_signals,
)
from trackcal.model.ops import NUMPY, Ops
from trackcal.model.parameters import VehicleParameters

__all__ = ["CalibrationProblem", "DEFAULT_BAND_M", "DEFAULT_STRETCH_LENGTH_M", "DEFAULT_SMOOTHING_WIDTH_RAD_PER_M"]

#: Wavelengths [m] both the trolley and the sensor see: EN 13848 D1 + D2.
DEFAULT_BAND_M = (3.0, 70.0)
#: The paper's calibration stretch [m].
DEFAULT_STRETCH_LENGTH_M = 156.5
#: Smoothing width of L(k) and P(k) [rad/m]: half a bin of the paper's 156.5 m
#: window (dk = 0.040 rad/m), so that the cost is smooth in the breakpoints and the
#: cut-off, while the gain differs from the exact one only within about 0.05 rad/m
#: of each breakpoint.
DEFAULT_SMOOTHING_WIDTH_RAD_PER_M = 0.02
#: Context [m] on each side of the stretch in the FFT window (clipped to the data).
#: Measured on simulated runs (truth not the fitted model, noise-free): with the
#: window equal to the 156.5 m stretch, edge effects alone leave 0.14-1.1 mm RMS of
#: misfit at the true parameters (signal 1.9 mm RMS); with 100-200 m of tapered
#: context 0.02-0.10 mm.
DEFAULT_WINDOW_MARGIN_M = 100.0
#: Assumed band-limited misfit noise for priors [mm].
DEFAULT_PRIOR_NOISE_MM = 0.3
OFFSET_NAME = "position_offset_m"
OFFSET_BOUND_M = 10.0


@dataclass(frozen=True)
class _Data:
    """The arrays a problem was cut from, kept so that it can be re-cut."""

    milepost_m: np.ndarray
    displacement_m: np.ndarray
    trolley_z_m: np.ndarray
    speed_m_per_s: np.ndarray
    segment_id: np.ndarray | None = None


@dataclass(frozen=True)
class CalibrationProblem:
    """One rail's model variant bound to one stretch of data.

    Build it with :meth:`from_arrays`; all attributes are derived.

    Attributes
    ----------
    rail
        ``left`` or ``right`` (free text for other layouts).
    variant
        The model variant.
    parameterisation
        Free/frozen parameters, bounds, priors.
    vehicle
        Quarter-bogie; k1, c2 are taken from the parameters.
    spacing_m
        Grid spacing [m].
    window_m, stretch_m
        FFT window and misfit stretch, ``(start, end)`` mileposts [m].
    band_m
        ``(shortest, longest)`` wavelength of the misfit [m].
    wavenumber_rad_per_m
        k of the band bins [rad/m].
    bin_weight
        One-sided weight of each band bin (2; 1 for the Nyquist bin).
    displacement_spectrum, trolley_spectrum
        rfft of X1 and of the trolley on the window, band bins [m * samples].
    speed_m_per_s
        Mean speed on the window [m/s] (omega = v k); per band bin for a pooled problem.
    window_size
        Samples N of the FFT window.
    mask
        (window_size,) bool: the window's samples that enter the misfit.
    form
        ``parseval`` or ``spatial``.
    synthesis
        Spatial form: the R factor of the partial inverse DFT on the misfit samples (block-diagonal for a
        pooled problem); None in the Parseval form.
    smoothing_width_rad_per_m
        Width of the smoothed L(k), P(k) [rad/m]; None for the exact model.
    prior_noise_mm
        Assumed band-limited misfit noise that scales the priors [mm].
    detrend, taper
        Whether the least-squares line was removed and the margins tapered (:meth:`from_arrays`).
    window_margin_m
        Context asked for on each side of the stretch [m].
    options
        Free-form notes (travel direction, channels, passes, ...).
    data
        The arrays the problem was cut from, for re-cutting; None for a pooled problem.
    bin_pass, pass_offset_names, pooled_residual_count, pooled_sample_count
        Pooled problems only (:func:`trackcal.calib.pooling.pooled`):
        the pass of each band bin, each pass's offset name, and the
        independent residuals and misfit samples of all passes; None (or empty) otherwise.
    consistency
        Joint problems only (:func:`trackcal.calib.pooling.joint`):
        the passes' :class:`~trackcal.calib.consistency.LineConsistency`.
    """

    rail: str
    variant: Variant
    parameterisation: Parameterisation
    vehicle: VehicleParameters
    spacing_m: float
    window_m: tuple[float, float]
    stretch_m: tuple[float, float]
    band_m: tuple[float, float]
    wavenumber_rad_per_m: np.ndarray
    bin_weight: np.ndarray
    displacement_spectrum: np.ndarray
    trolley_spectrum: np.ndarray
    speed_m_per_s: float
    window_size: int
    mask: np.ndarray
    form: str
    synthesis: np.ndarray | None
    smoothing_width_rad_per_m: float | None
    prior_noise_mm: float
    detrend: bool
    taper: bool
    window_margin_m: float
    options: dict = field(default_factory=dict)
    data: _Data | None = None
    #: Pooled problems only (:func:`trackcal.calib.pooling.pooled`):
    #: the pass of each band bin, its offset's name per pass, and
    #: the independent residuals of all passes.
    bin_pass: np.ndarray | None = None
    pass_offset_names: tuple[str, ...] = ()
    pooled_residual_count: float | None = None
    pooled_sample_count: int | None = None
    #: Joint problems only (:func:`trackcal.calib.pooling.joint`): the passes' mutual consistency over the line.
    consistency: "LineConsistency | None" = None

    # ----------------------------------------------------------------- build
    @classmethod
    def from_arrays(
        cls,
        milepost_m: np.ndarray,
        displacement_m: np.ndarray,
        trolley_z_m: np.ndarray,
        speed_m_per_s: float | np.ndarray,
        *,
        rail: str = "right",
        stretch_m: tuple[float, float] | None = None,
        window_margin_m: float = DEFAULT_WINDOW_MARGIN_M,
        band_m: tuple[float, float] = DEFAULT_BAND_M,
        variant: str | Variant = DEFAULT_VARIANT,
        vehicle: VehicleParameters | None = None,
        free: Sequence[str] | None = None,
        initial: Mapping[str, float] | None = None,
        bounds: Mapping[str, tuple[float, float]] | None = None,
        priors: Mapping[str, Prior] | None = None,
        fit_offset: bool | None = None,
        smoothing_width_rad_per_m: float | None = DEFAULT_SMOOTHING_WIDTH_RAD_PER_M,
        prior_noise_mm: float = DEFAULT_PRIOR_NOISE_MM,
        detrend: bool = False,
        taper: bool = True,
        mask: np.ndarray | None = None,
        segment_id: np.ndarray | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> "CalibrationProblem":
        """Bind a variant to arrays on one uniform milepost grid.

        Parameters
        ----------
        milepost_m
            Uniform, increasing grid [m].
        displacement_m
            Baseline-corrected axle-box displacement X1 on the grid [m].
        trolley_z_m
            Trolley profile of the same rail on the grid [m] (finite on the window).
        speed_m_per_s
            Scalar, or per sample (its mean over the window is used) [m/s].
        rail
            Rail name; selects Table 2's column for the paper variant's start.
        stretch_m
            ``(start, end)`` of the misfit stretch [m]; default the first
            156.5 m of the data.
        window_margin_m
            Context [m] added to the FFT window on both sides of the stretch
            (clipped to the data). 0: window = stretch (Parseval form).
        band_m
            ``(shortest, longest)`` wavelength of the misfit [m].
        variant
            ``sensor`` (default, :data:`trackcal.calib.variants.DEFAULT_VARIANT`) or
            ``paper`` (:mod:`trackcal.calib.variants`).
        vehicle
            Quarter-bogie (run.yaml's values, else Table 3); k1 and c2 are
            also the centres of their bounds.
        free
            Free parameters; default the variant's (the sensor variant's
            include ``position_offset_m``, the paper's do not).
        initial
            Start values by name (also the frozen values).
        bounds
            ``{name: (lower, upper)}`` replacing the variant's bounds.
        priors
            Gaussian priors by name (see :mod:`trackcal.calib.error_measure`).
        fit_offset
            ``True``: fit the constant GPS position offset as well;
            ``False``: do not; ``None``: as ``free`` says.
        smoothing_width_rad_per_m
            Width of the smoothed L(k), P(k) [rad/m]; ``None`` is the exact,
            non-differentiable model (numpy evaluation only).
        prior_noise_mm
            Assumed misfit noise that scales the priors [mm].
        detrend
            Remove the least-squares line from X1 and from the trolley over
            the window before the FFT, so that a trend's periodic extension
            (a saw-tooth, with a 1/k spectrum) does not leak into the band.
        taper
            Multiply X1 (and the trolley where it covers the whole window) by a raised cosine over the margins,
            1 on the stretch (:func:`trackcal.calib.windows.margin_taper`), so that the window's ends meet.
        mask
            Boolean over the window's samples: which enter the misfit
            (default: the stretch). Used by hold-out splits.
        segment_id
            Optional moving-segment number per sample (``-1``: none): the
            stretch must lie in one segment, and the window's context stops
            at its ends (each segment is integrated and baseline-corrected
            on its own, so X1 jumps between segments).
        options
            Free-form notes kept with the problem (e.g. the travel direction).

        Returns
        -------
        CalibrationProblem
            The problem on the FFT window around the stretch, in the Parseval form where the misfit covers the
            whole window and the survey is finite there, else the spatial form.
        """
        data, stretch_m = _checked_data(
            milepost_m, displacement_m, trolley_z_m, speed_m_per_s, band_m, stretch_m, window_margin_m, segment_id
        )
        variant = get_variant(variant)
        _check_vehicle(vehicle)
        parameterisation = _parameterisation(variant, rail, vehicle, free, initial, bounds, priors, fit_offset)
        return cls._cut(
            data,
            rail,
            variant,
            vehicle,
            parameterisation,
            (float(stretch_m[0]), float(stretch_m[1])),
            float(window_margin_m),
            (float(band_m[0]), float(band_m[1])),
            smoothing_width_rad_per_m,
            float(prior_noise_mm),
            bool(detrend),
            bool(taper),
            mask,
            dict(options or {}),
        )

    @classmethod
    def from_gridded(
        cls,
        gridded: Sequence[Any],
        trolley_milepost_m: np.ndarray,
        trolley_z_m: np.ndarray,
        *,
        stretch_m: tuple[float, float],
        direction: int | None = None,
        **options: Any,
    ) -> "CalibrationProblem":
        """Bind a rail's gridded axle-box displacement(s) and its trolley profile.

        Parameters
        ----------
        gridded
            The rail's channels as :class:`trackcal.model.chain_types.GriddedDisplacement`
            (duck-typed: ``milepost_m``, ``displacement_m``, ``speed_m_per_s``,
            ``segment_id``, ``grid_spacing_m``, ``segments``) on one grid;
            where several axles cover a point their X1 are averaged (same
            rail, same milepost: the correction is linear for the sensor
            variant, and the noise falls).
        trolley_milepost_m, trolley_z_m
            The trolley survey of that rail [m], any order; interpolated
            linearly onto the grid (NaN outside the survey).
        stretch_m
            ``(start, end)`` mileposts of the calibration stretch [m].
        direction
            +1 if mileposts grow along the travel, -1 if they fall; default
            from the gridded segments. With -1 the problem works in the
            travel coordinate ``-milepost`` (so that time and the FFT run
            the same way, as in :func:`trackcal.model.correction.spectral_windows`);
            ``options['travel_direction']`` records it and the position
            offset is then along the travel.
        **options
            Passed to :meth:`from_arrays`.

        Returns
        -------
        CalibrationProblem
            As :meth:`from_arrays`, on the stacked channels (in the travel coordinate for ``direction=-1``).
        """
        if not gridded:
            raise ValueError("no gridded channel for this rail")
        milepost, x1, speed, segment = stack_gridded(gridded)
        order = np.argsort(np.asarray(trolley_milepost_m, dtype=float))
        survey_m = np.asarray(trolley_milepost_m, dtype=float)[order]
        survey_z = np.asarray(trolley_z_m, dtype=float)[order]
        trolley = np.interp(milepost, survey_m, survey_z, left=np.nan, right=np.nan)
        if direction is None:
            directions = {int(s.direction) for g in gridded for s in getattr(g, "segments", ())}
            direction = directions.pop() if len(directions) == 1 else 1
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 or -1, got {direction}")
        notes = dict(options.pop("options", {}) or {})
        notes.update({"travel_direction": direction, "channels": len(gridded)})
        if direction == -1:
            return cls.from_arrays(
                -milepost[::-1],
                x1[::-1],
                trolley[::-1],
                speed[::-1],
                stretch_m=(-float(stretch_m[1]), -float(stretch_m[0])),
                segment_id=segment[::-1],
                options=notes,
                **options,
            )
        return cls.from_arrays(
            milepost, x1, trolley, speed, stretch_m=stretch_m, segment_id=segment, options=notes, **options
        )

    @classmethod
    def _cut(
        cls,
        data,
        rail,
        variant,
        vehicle,
        parameterisation,
        stretch_m,
        window_margin_m,
        band_m,
        width,
        prior_noise_mm,
        detrend,
        taper,
        mask,
        options=None,
    ):
        milepost = data.milepost_m
        spacing = float(milepost[1] - milepost[0])
        stretch_index, first, last = window_around(data, stretch_m, window_margin_m, spacing)
        n = last - first
        if mask is None:
            mask = np.zeros(n, dtype=bool)
            mask[stretch_index - first] = True
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (n,) or not mask.any():
            raise ValueError(f"mask must be a boolean array of the window's {n} samples with at least one True")
        mask = _trim_to_survey(mask, np.isfinite(data.trolley_z_m[first:last]), stretch_m)
        x1, trolley = window_signals(data, first, last, stretch_index, mask, detrend=detrend, taper=taper)
        surveyed_window = bool(np.isfinite(trolley).all())
        # where the survey is shorter than the window, the model is synthesised wider than the band: G sets the band
        bins, weight, k = band_bins(n, spacing, band_m if surveyed_window else synthesis_band_m(band_m))
        x1_spectrum = np.fft.rfft(x1)[bins]
        if surveyed_window:
            trolley_spectrum = np.fft.rfft(trolley)[bins]
            spatial = None if mask.all() else synthesis_matrix(n, bins, weight, mask)
        else:
            spatial, trolley_spectrum = survey_band_fit(n, bins, weight, mask, trolley[mask], spacing, band_m)
        if spatial is None:
            form, synthesis = "parseval", None
        else:
            form = "spatial"
            # ||A E||^2 = ||R E||^2 for A = Q R: the residual shrinks from n_mask to
            # at most 2 n_bins entries, exactly (same cost, same J^T J).
            synthesis = np.linalg.qr(spatial, mode="r")
        speed = float(np.mean(data.speed_m_per_s[first:last]))
        return cls(
            rail=rail,
            variant=variant,
            parameterisation=parameterisation,
            vehicle=vehicle,
            spacing_m=spacing,
            window_m=(float(milepost[first]), float(milepost[first]) + n * spacing),
            stretch_m=stretch_m,
            band_m=band_m,
            wavenumber_rad_per_m=k,
            bin_weight=weight,
            displacement_spectrum=x1_spectrum,
            trolley_spectrum=trolley_spectrum,
            speed_m_per_s=speed,
            window_size=n,
            mask=mask,
            form=form,
            synthesis=synthesis,
            smoothing_width_rad_per_m=width,
            prior_noise_mm=prior_noise_mm,
            detrend=detrend,
            taper=taper,
            window_margin_m=window_margin_m,
            options=dict(options or {}),
            data=data,
        )

    # --------------------------------------------------------------- re-cut
    def with_stretch(
        self, stretch_m: tuple[float, float], *, window_margin_m: float | None = None
    ) -> "CalibrationProblem":
        """The same model and settings on another stretch of the same data (validation).

        Parameters
        ----------
        stretch_m : tuple of float
            ``(start, end)`` of the new misfit stretch [m], in the problem's coordinate (``-milepost`` for a pass
            towards falling mileposts, :meth:`from_gridded` with ``direction=-1``).
        window_margin_m : float, optional
            Context on each side [m]; default the problem's.

        Returns
        -------
        CalibrationProblem
            The new problem; ``ValueError`` when this one keeps no data (a pooled problem).
        """
        self._need_data()
        return self._cut(
            self.data,
            self.rail,
            self.variant,
            self.vehicle,
            self.parameterisation,
            (float(stretch_m[0]), float(stretch_m[1])),
            self.window_margin_m if window_margin_m is None else float(window_margin_m),
            self.band_m,
            self.smoothing_width_rad_per_m,
            self.prior_noise_mm,
            self.detrend,
            self.taper,
            None,
            self.options,
        )

    def with_parameterisation(self, parameterisation: Parameterisation) -> "CalibrationProblem":
        """The same data with other free parameters, bounds or priors.

        Parameters
        ----------
        parameterisation : Parameterisation
            The new parameterisation (of the same variant's parameters).

        Returns
        -------
        CalibrationProblem
            A copy with it.
        """
        return replace(self, parameterisation=parameterisation)

    def with_free(self, free: Sequence[str], initial: Mapping[str, float] | None = None) -> "CalibrationProblem":
        """The same problem with another free set (and start/frozen values).

        Parameters
        ----------
        free : sequence of str
            Names of the parameters to fit; the others are frozen.
        initial : mapping of str to float, optional
            Start (or frozen) values by name replacing the current ones.

        Returns
        -------
        CalibrationProblem
            A copy with the new parameterisation (bounds, order and priors kept).
        """
        p = self.parameterisation
        start = p.initial_values()
        start.update(initial or {})
        specs = [replace(spec, initial=float(start[spec.name])) for spec in p.specs.values()]
        return self.with_parameterisation(Parameterisation(specs, free, p.ordered, p.priors))

    def with_mask(self, mask: np.ndarray) -> "CalibrationProblem":
        """The same window with another set of misfit samples.

        Parameters
        ----------
        mask : numpy.ndarray of bool
            (window_size,) samples of the window that enter the misfit (at least one).

        Returns
        -------
        CalibrationProblem
            The problem re-cut with it (spatial form unless it covers the whole window).
        """
        self._need_data()
        return self._cut(
            self.data,
            self.rail,
            self.variant,
            self.vehicle,
            self.parameterisation,
            self.stretch_m,
            self.window_margin_m,
            self.band_m,
            self.smoothing_width_rad_per_m,
            self.prior_noise_mm,
            self.detrend,
            self.taper,
            mask,
            self.options,
        )

    def _need_data(self) -> None:
        if self.data is None:
            raise ValueError("this problem keeps no data arrays to re-cut")

    # ---------------------------------------------------------------- sizes
    @property
    def misfit_sample_count(self) -> int:
        """Samples in the misfit (of all passes for a pooled problem)."""
        if self.pooled_sample_count is not None:
            return self.pooled_sample_count
        return int(self.mask.sum())

    @property
    def effective_residual_count(self) -> float:
        """Independent real residuals: 2 per bin of the misfit band, times the share of the window in the misfit."""
        if self.pooled_residual_count is not None:
            return self.pooled_residual_count
        misfit_bins = band_bins(self.window_size, self.spacing_m, self.band_m)[0].size
        return 2.0 * misfit_bins * self.misfit_sample_count / self.window_size

    @property
    def pass_count(self) -> int:
        """Passes behind the problem: 1, or those of :func:`trackcal.calib.pooling.pooled`."""
        return 1 if self.bin_pass is None else len(self.pass_offset_names)

    @property
    def free(self) -> tuple[str, ...]:
        """Names of the free parameters, in the order of the search vector u."""
        return self.parameterisation.free

    # ---------------------------------------------- the encoded vector (PINTS' split)
    # Optimisers work on u only; the problem encodes values into u and decodes them.
    def encode(self, values: Mapping[str, float] | None = None) -> np.ndarray:
        """The search vector u of physical ``values`` (names not given: their start values).

        Parameters
        ----------
        values : mapping of str to float, optional
            Physical values by name, in the units of their names.

        Returns
        -------
        numpy.ndarray
            (vector_size,) u.
        """
        return self.parameterisation.from_values(dict(values or {}))

    def decode(self, u: Any, ops: Ops = NUMPY) -> dict[str, Any]:
        """Every parameter's physical value at the search vector ``u`` (free and frozen).

        Parameters
        ----------
        u : array_like or CasADi expression
            (vector_size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        dict of str to float or CasADi expression
            Name -> physical value, in the unit of its name.
        """
        return self.parameterisation.to_values(u, ops)

    def vector_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of u.

        Returns
        -------
        lower, upper : numpy.ndarray
            (vector_size,) box bounds in the encoded coordinates.
        """
        return self.parameterisation.u_bounds()

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the ordering constraints g(u) (breakpoints increase).

        Returns
        -------
        lower, upper : numpy.ndarray
            Physical bounds of each free breakpoint [rad/m]; empty when none is free.
        """
        return self.parameterisation.constraint_bounds()

    def constraints(self, u: Any, ops: Ops = NUMPY) -> Any:
        """The ordering constraints g(u), within :meth:`constraint_bounds` for a valid u.

        Parameters
        ----------
        u : array_like or CasADi expression
            (vector_size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        list of float or CasADi expression
            Physical values of the free breakpoints [rad/m].
        """
        return self.parameterisation.constraint_values(u, ops)

    @property
    def vector_size(self) -> int:
        """Length of the search vector u."""
        return self.parameterisation.size

    def window_milepost_m(self) -> np.ndarray:
        """Milepost of every sample of the FFT window.

        Returns
        -------
        numpy.ndarray
            (window_size,) mileposts [m] in the problem's coordinate (``-milepost`` for a pass towards falling
            mileposts).
        """
        return self.window_m[0] + self.spacing_m * np.arange(self.window_size)

    # ------------------------------------------------------------- evaluate
    def model_spectrum_parts(self, values: Mapping[str, Any], ops: Ops = NUMPY, bins: Any = None) -> tuple[Any, Any]:
        """Model rail spectrum on the band bins (shift included), as (re, im); ``bins`` selects some (numpy).

        Parameters
        ----------
        values : mapping of str to float or CasADi expression
            Every parameter's physical value (as :meth:`decode` gives them), the position offset(s) [m] among them.
        ops : Ops
            Array backend.
        bins : array_like of int, optional
            Positions among the band bins to evaluate (numpy only); default all.

        Returns
        -------
        (real, imaginary)
            Parts of the model's rail profile spectrum [m * samples], one per band bin.
        """
        k, x_re, x_im, speed = self._constants(ops)
        if bins is not None:
            k, x_re, x_im = k[bins], x_re[bins], x_im[bins]
            speed = speed if self.bin_pass is None else speed[bins]
        re, im = self.variant.forward(x_re, x_im, k, speed, values, self.vehicle, self.smoothing_width_rad_per_m, ops)
        offset = values[OFFSET_NAME] if self.bin_pass is None else self._pass_offsets(values, ops, bins)
        if isinstance(offset, (int, float)) and offset == 0.0:
            return re, im
        c, s = ops.cos(k * offset), ops.sin(k * offset)
        return re * c - im * s, re * s + im * c

    def profiles(self, values: Mapping[str, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Band-limited (milepost [m], model profile [m], trolley profile [m]) on the misfit samples.

        Parameters
        ----------
        values : mapping of str to float, optional
            Physical values by name; names not given take the start values.

        Returns
        -------
        milepost_m, model_m, trolley_m : numpy.ndarray
            (misfit samples,) each; ``ValueError`` for a pooled problem.
        """
        if self.bin_pass is not None:
            raise ValueError("a pooled problem has no one profile: take the profiles of its passes' own problems")
        full = self.complete_values(values or {})
        re, im = self.model_spectrum_parts(full, NUMPY)
        model = self._synthesise(re + 1j * im)
        trolley = self._synthesise(self.trolley_spectrum)
        return self.window_milepost_m()[self.mask], model[self.mask], trolley[self.mask]

    def synthesis_matrix(self) -> np.ndarray:
        """The partial inverse DFT ``A`` (misfit samples x 2 band bins); the objective uses its R factor.

        Returns
        -------
        numpy.ndarray
            (mask.sum(), 2 n_bins) matrix from (re, im) of the band bins [m * samples] to the band-limited
            signal on the misfit samples [m] (:func:`trackcal.calib.windows.synthesis_matrix`).
        """
        bins = np.rint(self.wavenumber_rad_per_m * self.window_size * self.spacing_m / (2 * np.pi)).astype(int)
        return synthesis_matrix(self.window_size, bins, self.bin_weight, self.mask)

    def _synthesise(self, band_spectrum: np.ndarray) -> np.ndarray:
        full = np.zeros(self.window_size // 2 + 1, dtype=complex)
        bins = np.rint(self.wavenumber_rad_per_m * self.window_size * self.spacing_m / (2 * np.pi)).astype(int)
        full[bins] = band_spectrum
        return np.fft.irfft(full, n=self.window_size)

    def complete_values(self, values: Mapping[str, float]) -> dict[str, float]:
        """Every parameter's physical value: ``values`` over the start (and frozen) values.

        Parameters
        ----------
        values : mapping of str to float
            Physical values by name, in the units of their names (free and frozen parameters alike).

        Returns
        -------
        dict of str to float
            Name -> physical value of every parameter; ``ValueError`` naming an unknown name (with a suggestion).
        """
        full = self.parameterisation.initial_values()
        for name, value in values.items():
            if name not in full:
                raise ValueError(unknown_name_message(name, tuple(full), "parameter"))
            full[name] = float(value)
        return full

    def as_vector(self, values: Mapping[str, float] | np.ndarray | None = None) -> np.ndarray:
        """The search vector u of values given by name, of a search vector itself, or of the start.

        Parameters
        ----------
        values : mapping of str to float, numpy.ndarray or None
            Physical values by name (names not given: start values; names that are not parameters are ignored),
            a search vector u, or None for the start.

        Returns
        -------
        numpy.ndarray
            (vector_size,) u.
        """
        if values is None:
            return self.encode()
        if isinstance(values, Mapping):
            return self.encode({n: v for n, v in values.items() if n in self.parameterisation.specs})
        return np.asarray(values, dtype=float)

    def _constants(self, ops: Ops):
        """k, Re X1, Im X1 of the band bins and the speed (a scalar, or per bin when pooled), for ``ops``."""
        speed = self.speed_m_per_s
        if ops is NUMPY:
            return self.wavenumber_rad_per_m, self.displacement_spectrum.real, self.displacement_spectrum.imag, speed
        import casadi as ca

        return (
            ca.DM(self.wavenumber_rad_per_m),
            ca.DM(self.displacement_spectrum.real),
            ca.DM(self.displacement_spectrum.imag),
            speed if self.bin_pass is None else ca.DM(np.asarray(speed, dtype=float)),
        )

    def _pass_offsets(self, values: Mapping[str, Any], ops: Ops, bins: Any = None) -> Any:
        """The position offset of each band bin: its pass's [m]."""
        passes = self.bin_pass if bins is None else self.bin_pass[bins]
        total = 0.0
        for number, name in enumerate(self.pass_offset_names):
            indicator = (passes == number).astype(float)
            total = total + (indicator if ops is NUMPY else _casadi_dm(indicator)) * values[name]
        return total

    def describe(self) -> str:
        """One line on what the problem holds: rail, variant, stretch, window, band, form, speed, free parameters.

        Returns
        -------
        str
            The line (for a pooled or joint problem: survey length, passes and their speeds [km/h], blocks).
        """
        if self.bin_pass is not None:
            text = (
                f"{self.rail} rail, variant {self.variant.name}: "
                f"{self.misfit_sample_count * self.spacing_m:.1f} m of survey "
                f"in {self.wavenumber_rad_per_m.size} band bins over {self.pass_count} pass(es) "
                f"(mean speeds {', '.join(f'{3.6 * v:.0f}' for v in np.unique(np.round(self.speed_m_per_s, 3)))} km/h)"
            )
            if self.consistency is not None:
                c = self.consistency
                text += (
                    f", and the passes' consistency on {len(c.blocks)} blocks ({c.length_m:.0f} m of common track, "
                    f"{min(len(b.passes) for b in c.blocks)}-{max(len(b.passes) for b in c.blocks)} passes a block)"
                )
            return text + f", band {self.band_m[0]:g}-{self.band_m[1]:g} m, free: {', '.join(self.free)}"
        return (
            f"{self.rail} rail, variant {self.variant.name}, "
            f"stretch {self.stretch_m[0]:.1f}-{self.stretch_m[1]:.1f} m, "
            f"window {self.window_m[0]:.1f}-{self.window_m[1]:.1f} m ({self.window_size} samples, "
            f"dk {2 * np.pi / (self.window_size * self.spacing_m):.4f} rad/m), "
            f"band {self.band_m[0]:g}-{self.band_m[1]:g} m "
            f"({self.wavenumber_rad_per_m.size} bins), {self.form} form, speed {self.speed_m_per_s:.2f} m/s, "
            f"free: {', '.join(self.free)}"
        )


def _checked_data(
    milepost_m, displacement_m, trolley_z_m, speed_m_per_s, band_m, stretch_m, window_margin_m, segment_id
) -> tuple[_Data, tuple[float, float]]:
    """The arrays of :meth:`CalibrationProblem.from_arrays` checked and bound,
    and the stretch (default: the first 156.5 m).

    Raises
    ------
    ValueError
        Naming the argument that is not a uniform grid, does not match it,
        or is out of range.
    """
    milepost = np.asarray(milepost_m, dtype=float)
    displacement = np.asarray(displacement_m, dtype=float)
    trolley = np.asarray(trolley_z_m, dtype=float)
    if milepost.ndim != 1 or milepost.size < 16:
        raise ValueError("milepost_m must be a 1-D grid of at least 16 samples")
    if displacement.shape != milepost.shape or trolley.shape != milepost.shape:
        raise ValueError(
            f"displacement_m {displacement.shape} and trolley_z_m "
            f"{trolley.shape} must match milepost_m {milepost.shape}"
        )
    steps = np.diff(milepost)
    spacing = float(np.median(steps))
    if not spacing > 0 or np.max(np.abs(steps - spacing)) > 1e-6 * max(spacing, 1.0):
        raise ValueError("milepost_m must be uniform and increasing")
    speed = np.broadcast_to(np.asarray(speed_m_per_s, dtype=float), milepost.shape).copy()
    if not np.all(np.isfinite(speed)) or np.any(speed <= 0):
        raise ValueError("speed_m_per_s must be positive and finite")
    check_bounds("band_m", float(band_m[0]), float(band_m[1]))
    if band_m[0] <= 0:
        raise ValueError(f"band_m must be positive wavelengths, got {band_m}")
    if stretch_m is None:
        stretch_m = (float(milepost[0]), float(milepost[0]) + DEFAULT_STRETCH_LENGTH_M)
    check_bounds("stretch_m", float(stretch_m[0]), float(stretch_m[1]))
    if window_margin_m < 0:
        raise ValueError(f"window_margin_m must be >= 0, got {window_margin_m}")
    if segment_id is not None:
        segment_id = np.asarray(segment_id)
        if segment_id.shape != milepost.shape:
            raise ValueError(f"segment_id {segment_id.shape} must match milepost_m {milepost.shape}")
    return _Data(milepost, displacement, trolley, speed, segment_id), stretch_m


def _check_vehicle(vehicle: VehicleParameters | None) -> None:
    """ValueError when :meth:`CalibrationProblem.from_arrays` is given no quarter-bogie parameters."""
    if vehicle is None:
        raise ValueError(
            "vehicle: give the quarter-bogie parameters "
            "(the run's, or the paper's Table 3: trackcal.io.paramfile.table3_vehicle())"
        )


def _trim_to_survey(mask: np.ndarray, surveyed: np.ndarray, stretch_m: tuple[float, float]) -> np.ndarray:
    """The misfit samples less the unsurveyed ones at their ends.

    Where a stretch starts or ends a fraction of a metre beyond the survey's
    first or last row (the extent check allows half a metre), those samples
    have no trolley value: they leave the misfit, so that the check and the
    misfit agree to the sample. An unsurveyed sample inside stays an error
    (:func:`trackcal.calib.windows.window_signals` names it).
    """
    inside = np.flatnonzero(mask & surveyed)
    if inside.size == 0:
        raise ValueError(
            f"no sample of the stretch {stretch_m[0]:.2f}:{stretch_m[1]:.2f} m is surveyed (trolley_z_m is NaN there)"
        )
    trimmed = mask.copy()
    trimmed[: inside[0]] = False
    trimmed[inside[-1] + 1 :] = False
    return trimmed


def _casadi_dm(values: np.ndarray) -> Any:
    import casadi as ca  # CasADi only where the CasADi model is built

    return ca.DM(values)


def _parameterisation(variant, rail, vehicle, free, initial, bounds, priors, fit_offset) -> Parameterisation:
    initial = dict(initial or {})
    offset_initial = float(initial.pop(OFFSET_NAME, 0.0))
    specs = variant.specs(rail, vehicle, initial)
    specs.append(
        ParameterSpec(OFFSET_NAME, offset_initial, -OFFSET_BOUND_M, OFFSET_BOUND_M, "identity", "GPS position offset")
    )
    by_name = {spec.name: spec for spec in specs}
    for name, (lower, upper) in (bounds or {}).items():
        if name not in by_name:
            raise ValueError(unknown_name_message(name, tuple(by_name), "parameter of a bound"))
        check_bounds(name, float(lower), float(upper))
        by_name[name] = replace(by_name[name], lower=float(lower), upper=float(upper))
    free = list(variant.default_free if free is None else free)
    if fit_offset and OFFSET_NAME not in free:
        free.append(OFFSET_NAME)
    elif fit_offset is False and OFFSET_NAME in free:
        free.remove(OFFSET_NAME)
    return Parameterisation(list(by_name.values()), free, variant.ordered, priors)
