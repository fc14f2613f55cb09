"""The system delay in seconds, separated from each pass's GPS position bias in metres.

Each pass j over a surveyed stretch gives lags: per window w, the shift
``lag_jw`` [m] that must be added to the run's mileposts to bring its
calibrated profile onto the trolley's (:mod:`trackcal.workflows.timing`
measures them). Where the GPS fixes are processed without the system's
delay ``tau`` [s] (GPS latency minus the acquisition's delays), the
mileposts of a pass running at speed ``v`` in direction ``s = +-1`` (+1:
mileposts grow along the travel) are late by ``v tau`` along the travel,
and the pass's GPS along-track bias adds a shift ``b_j`` that does not grow
with speed::

    lag_jw = b_j + s_j v_jw tau + e_jw.

A time shift of the fixes is what makes the sign follow the direction.

Two estimates, both linear least squares:

- **within passes** (fixed effects): ``tau`` and every ``b_j`` free
  (and, given the windows' times, a linear drift of each ``b_j``). Only
  the speed's variation inside each pass informs ``tau``: one pass at a
  near-constant speed, or one whose speed changes steadily while the
  bias may drift, leaves it undetermined (a huge standard error, a huge
  condition number of the scaled design).
- **across passes** (random effects): the passes' biases are independent
  draws with mean 0 and standard deviation ``bias_prior_m`` (other days,
  other satellites), so passes at other speeds and, above all, in the
  other direction separate ``tau`` from the biases: generalised least
  squares with ``Cov = sigma_e^2 I + sigma_b^2 Z Z^T``; the biases are then
  their best linear unbiased predictions. With three passes or more
  ``sigma_b`` is the larger of the prior and the spread of the passes'
  mean residuals (method of moments).

The noise ``sigma_e`` of one lag is estimated from the within-pass
residuals where there are enough of them, else ``noise_floor_m``. The
standard error of ``tau`` is that of the information matrix; ``tau`` is
called separable from the biases where its standard error is at most
``max_standard_error_s``: from the within-pass estimate alone with one
pass, from the across-pass estimate with two or more. Where it is not,
the estimate returned is ``delay_prior_s`` and the reason is stated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["DelayEstimate", "estimate_delay"]


@dataclass(frozen=True)
class DelayEstimate:
    """The system delay, the passes' biases and how well the data separate them.

    Attributes
    ----------
    delay_s, delay_standard_error_s
        The estimate used [s] and its standard error [s] (None where the
        delay is the prior's, the data not separating it).
    separable
        Whether the data separate the delay from the biases (see the module notes).
    method
        ``random_effects`` (across passes), ``within_passes`` (fixed
        effects), or ``prior`` (not separable: the prior delay).
    assumption
        What was assumed, in words (always said; also where separable).
    bias_m
        Per pass the bias [m] (BLUP under the chosen estimate).
    within_delay_s, within_standard_error_s, within_condition_number
        The fixed-effects estimate (inf where not determined) and the
        condition number of its column-scaled design.
    across_delay_s, across_standard_error_s
        The random-effects estimate (None with one pass).
    bias_zero_delay_s
        What the delay would be if every bias were 0 (the plain mean lag
        over the mean signed speed).
    noise_m, bias_prior_m
        The lag noise used [m] and the bias spread used [m] (the prior, or
        what three or more passes show where that is larger).
    signed_speed_spread_m_per_s
        Standard deviation of ``s v`` over all windows [m/s].
    speed_range_m_per_s
        Per pass the lowest and highest window speed [m/s].
    residual_rms_m
        rms of the lags about the chosen fit [m].
    extra
        Room for a caller's own entries; :func:`estimate_delay` leaves it empty.
    """

    delay_s: float
    delay_standard_error_s: float | None
    separable: bool
    method: str
    assumption: str
    bias_m: tuple[float, ...]
    within_delay_s: float
    within_standard_error_s: float
    within_condition_number: float
    across_delay_s: float | None
    across_standard_error_s: float | None
    bias_zero_delay_s: float
    noise_m: float
    bias_prior_m: float
    signed_speed_spread_m_per_s: float
    speed_range_m_per_s: tuple[tuple[float, float], ...]
    residual_rms_m: float
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """One paragraph saying what was found, in numbers.

        Returns
        -------
        str
            The delay [s] with its standard error, within- and across-pass estimates, the speed spread [m/s], the
            residual [m], each pass's bias [m] and the assumption made, one item per line.
        """
        delay = (
            _seconds(self.delay_s, self.delay_standard_error_s) if self.separable else f"{self.delay_s:+.4f} s (prior)"
        )
        lines = [
            f"system delay {delay} "
            f"({self.method}; "
            f"{'separable' if self.separable else 'NOT separable'} from the GPS biases)",
            f"  within passes: {_seconds(self.within_delay_s, self.within_standard_error_s)}, "
            f"condition number {self.within_condition_number:.3g}",
        ]
        if self.across_delay_s is not None:
            lines.append(
                f"  across passes: {_seconds(self.across_delay_s, self.across_standard_error_s)} "
                f"(bias prior {self.bias_prior_m:.2f} m)"
            )
        lines.append(
            f"  spread of the signed speed {self.signed_speed_spread_m_per_s:.2f} m/s; lag noise {self.noise_m:.3f} m; "
            f"residual {self.residual_rms_m:.3f} m rms; "
            f"with every bias 0 the delay would be {self.bias_zero_delay_s:+.4f} s"
        )
        lines.append("  passes' biases [m]: " + ", ".join(f"{b:+.2f}" for b in self.bias_m))
        lines.append(f"  assumption: {self.assumption}")
        return "\n".join(lines)


def _drift_columns(time_s: np.ndarray, pass_index: np.ndarray, passes: int) -> np.ndarray:
    """One column per pass with three windows or more: its windows' time about their mean, 0 elsewhere."""
    columns = []
    for p in range(passes):
        rows = pass_index == p
        if np.count_nonzero(rows) >= 3 and np.ptp(time_s[rows]) > 0:
            column = np.zeros(time_s.size)
            column[rows] = time_s[rows] - time_s[rows].mean()
            columns.append(column)
    return np.column_stack(columns) if columns else np.zeros((time_s.size, 0))


def _seconds(value: float, error: float | None) -> str:
    if error is None or not np.isfinite(error):
        return "not determined"
    return f"{value:+.4f} s +- {error:.4f} s"


def estimate_delay(
    lag_m: np.ndarray,
    speed_m_per_s: np.ndarray,
    direction: np.ndarray,
    pass_index: np.ndarray,
    *,
    bias_prior_m: float,
    delay_prior_s: float = 0.0,
    noise_floor_m: float = 0.05,
    max_standard_error_s: float = 0.05,
    time_s: np.ndarray | None = None,
) -> DelayEstimate:
    """Estimate the system delay from windowed lags of one or more passes (see the module notes).

    Parameters
    ----------
    lag_m
        Per window: the shift to add to the run's mileposts [m].
    speed_m_per_s
        Per window: the mean speed [m/s] (> 0).
    direction
        Per window: +1 if the pass's mileposts grow with time, -1 if they fall.
    pass_index
        Per window: which pass (0 .. J-1, every pass present).
    bias_prior_m
        Standard deviation of a pass's GPS along-track bias [m] (> 0).
    delay_prior_s
        The delay taken where the data do not separate it [s].
    noise_floor_m
        Smallest lag noise assumed [m] (and the noise where the residuals
        cannot tell).
    max_standard_error_s
        Largest standard error at which the delay counts as separable [s].
    time_s
        Per window: its time [s]. Given, the within-pass estimate lets each
        pass's bias drift linearly in time (passes with three windows or
        more): the GPS bias wanders by decimetres over the seconds of a
        stretch, and a pass that brakes or accelerates steadily changes its
        speed linearly in time too, so such a pass alone does not separate
        the delay from a drifting bias (measured: on the default line,
        braking 70 to 40 km/h over the stretch, a constant-bias model gave
        0.129 +- 0.011 s for a true 0.085 s).

    Returns
    -------
    DelayEstimate
    """
    y, v, s, j, passes = _checked(lag_m, speed_m_per_s, direction, pass_index, bias_prior_m)
    x = s * v
    Z = np.zeros((y.size, passes))
    Z[np.arange(y.size), j] = 1.0
    counts = Z.sum(axis=0)
    drift = None if time_s is None else _drift_columns(np.asarray(time_s, dtype=float), j, passes)
    within = _within_passes(x, y, Z if drift is None else np.column_stack([Z, drift]), noise_floor_m)
    across_delay, across_se, bias_used = _across_passes(x, y, Z, within.noise_m, float(bias_prior_m))
    bias_zero = float(np.sum(x * y) / np.sum(x * x))
    if passes >= 2 and across_se <= max_standard_error_s:
        delay, se, method, separable = across_delay, across_se, "random_effects", True
        assumption = (
            f"the {passes} passes' GPS biases are independent, mean 0, {bias_used:.2f} m rms "
            f"(prior {bias_prior_m:.2f} m{', raised to what the passes show' if bias_used > bias_prior_m else ''}); "
            "the delay is the same on every pass"
        )
    elif within.standard_error_s <= max_standard_error_s:
        delay, se, method, separable = within.delay_s, within.standard_error_s, "within_passes", True
        assumption = "the delay is the same on every pass; each pass's bias is " + (
            "constant over the stretch"
            if drift is None or drift.shape[1] == 0
            else "constant or drifting linearly in time over the stretch"
        )
    else:
        delay, se, method, separable = float(delay_prior_s), None, "prior", False
        across = "" if passes < 2 else f", across passes {across_se:.3f} s"
        assumption = (
            f"delay and bias NOT separable: {passes} pass(es), signed speed spread {float(np.std(x)):.2f} m/s; "
            f"standard error of the delay within passes "
            f"{within.standard_error_s:.3g} s{across} (> {max_standard_error_s:g} s), "
            f"condition number {within.condition_number:.3g}; "
            f"the delay is taken from the prior, {delay_prior_s:g} s, and each "
            f"pass's lag is left in its bias (with every bias 0 instead, the delay would be {bias_zero:+.4f} s)"
        )
    # the biases given the delay used: BLUP under the prior (shrunk towards 0 by the lag noise)
    mean_residual = (Z.T @ (y - delay * x)) / counts
    shrink = bias_used**2 / (bias_used**2 + within.noise_m**2 / counts)
    bias = shrink * mean_residual if method != "prior" else mean_residual
    fitted = delay * x + Z @ bias
    return DelayEstimate(
        delay_s=float(delay),
        delay_standard_error_s=None if se is None else float(se),
        separable=separable,
        method=method,
        assumption=assumption,
        bias_m=tuple(float(b) for b in bias),
        within_delay_s=within.delay_s,
        within_standard_error_s=float(within.standard_error_s),
        within_condition_number=within.condition_number,
        across_delay_s=across_delay if passes >= 2 else None,
        across_standard_error_s=across_se if passes >= 2 else None,
        bias_zero_delay_s=bias_zero,
        noise_m=float(within.noise_m),
        bias_prior_m=float(bias_used),
        signed_speed_spread_m_per_s=float(np.std(x)),
        speed_range_m_per_s=tuple((float(v[j == p].min()), float(v[j == p].max())) for p in range(passes)),
        residual_rms_m=float(np.sqrt(np.mean((y - fitted) ** 2))),
    )


def _checked(lag_m, speed_m_per_s, direction, pass_index, bias_prior_m):
    y = np.asarray(lag_m, dtype=float)
    v = np.asarray(speed_m_per_s, dtype=float)
    s = np.asarray(direction, dtype=float)
    j = np.asarray(pass_index, dtype=int)
    if not (y.shape == v.shape == s.shape == j.shape) or y.ndim != 1 or y.size == 0:
        raise ValueError("lag_m, speed_m_per_s, direction and pass_index must be 1-D arrays of one length (> 0)")
    if not np.all(np.isfinite(y)) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError("lags must be finite and speeds finite and positive")
    if not np.all(np.isin(s, (-1.0, 1.0))):
        raise ValueError("direction must be +1 or -1")
    passes = int(j.max()) + 1
    if j.min() < 0 or np.unique(j).size != passes:
        raise ValueError("pass_index must number the passes 0 .. J-1, each with at least one window")
    if not bias_prior_m > 0:
        raise ValueError("bias_prior_m must be > 0")
    return y, v, s, j, passes


@dataclass(frozen=True)
class _Within:
    delay_s: float
    standard_error_s: float
    noise_m: float
    condition_number: float


def _within_passes(x: np.ndarray, y: np.ndarray, nuisance: np.ndarray, noise_floor_m: float) -> _Within:
    """``y = x tau + nuisance c`` by least squares: tau, its standard error, the lag noise, the condition number."""
    design = np.column_stack([x, nuisance])
    scale = np.maximum(np.linalg.norm(design, axis=0), 1e-300)
    singular = np.linalg.svd(design / scale, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 1e-12 * singular[0] else float("inf")
    dof = y.size - int(np.linalg.matrix_rank(nuisance)) - 1
    centred_x = x - nuisance @ np.linalg.lstsq(nuisance, x, rcond=None)[0]
    centred_y = y - nuisance @ np.linalg.lstsq(nuisance, y, rcond=None)[0]
    information = float(centred_x @ centred_x)
    if information > 1e-6 * max(float(x @ x), 1e-300):
        delay = float(centred_x @ centred_y / information)
        residual = centred_y - delay * centred_x
        noise = max(float(np.sqrt(residual @ residual / dof)), noise_floor_m) if dof >= 2 else noise_floor_m
        return _Within(delay, noise / np.sqrt(information), noise, condition)
    noise = max(float(np.sqrt(centred_y @ centred_y / dof)), noise_floor_m) if dof >= 2 else noise_floor_m
    return _Within(float("nan"), float("inf"), noise, float("inf"))


def _across_passes(
    x: np.ndarray, y: np.ndarray, Z: np.ndarray, noise_m: float, bias_prior_m: float
) -> tuple[float, float, float]:
    """GLS with the passes' biases as random effects: tau, its standard error, the bias spread used.

    With three passes or more the bias spread is also estimated from the
    passes' mean residuals, and the larger of that and the prior is used (a
    prior that is too confident would understate the delay's standard error).
    """
    passes = Z.shape[1]
    counts = Z.sum(axis=0)
    bias_used = bias_prior_m
    for _ in range(3):
        V = noise_m**2 * np.eye(y.size) + bias_used**2 * (Z @ Z.T)
        Vinv_x = np.linalg.solve(V, x)
        information = float(x @ Vinv_x)
        delay = float(Vinv_x @ y / information)
        if passes < 3:
            break
        means = (Z.T @ (y - delay * x)) / counts
        moment = float(np.sum(means**2) / (passes - 1) - np.mean(noise_m**2 / counts))
        bias_used = max(bias_prior_m, float(np.sqrt(max(moment, 0.0))))
    return delay, float(1.0 / np.sqrt(information)), bias_used
