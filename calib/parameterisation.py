"""Free parameters of a calibration: bounds, frozen subsets, order, priors.

A calibration searches over the *free* parameters of a model variant; the
others stay frozen at their initial values. The free ones are mapped to an
unconstrained-by-order vector ``u`` in which

* ``identity`` parameters are themselves (gains, phase, offsets: all O(1)),
* ``log`` parameters are ``log(value)`` (stiffness, damping, corner
  frequencies: positive, spread over decades),
* ``ordered`` parameters (the breakpoints kA < kB < kC < kD < kE of L(k))
  are encoded so that *any* ``u`` gives a strictly increasing sequence:
  within a run of free breakpoints that is open above, each one is the
  previous plus ``exp(u_i)``; within a run closed above by a frozen
  breakpoint ``B`` (and below by ``A``, a frozen one or 0), the gaps are the
  softmax shares ``(B - A) exp(u_i) / (1 + sum exp(u))``. The order is thus
  enforced by the parameterisation, not by constraints, and the map is
  smooth (exact Hessians in CasADi).

Physical bounds of free breakpoints are kept by IPOPT as general
constraints (:meth:`Parameterisation.constraint_values`), the others as box
bounds on ``u``. The global (Optuna) stage samples a *unit* encoding that
respects bounds and order by construction: each breakpoint is drawn as a
fraction of the interval left between its lower bound (or the previous
breakpoint) and its upper bound (or what the following ones need).

Priors are Gaussian in the *prior coordinate* of each parameter: the value
itself for ``identity``, ``log(value)`` for ``log`` and ``ordered``; their
standard deviations are in that coordinate (so 0.7 on a log parameter is a
factor of about 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterator, Literal, Mapping, Sequence

import numpy as np

from trackcal.model.names import unknown_name_message
from trackcal.model.ops import NUMPY, Ops

__all__ = ["ParameterSpec", "Prior", "Parameterisation", "check_bounds"]

Transform = Literal["identity", "log", "ordered"]

#: Smallest gap between successive breakpoints left by the unit encoding [rad/m]:
#: below it the ramp slopes (L2 - L1) / (kC - kB) blow up.
MINIMUM_BREAKPOINT_GAP_RAD_PER_M = 1e-3
_LOG_GAP_BOUNDS = (math.log(1e-4), math.log(10.0))
_SOFTMAX_BOUNDS = (-12.0, 12.0)


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a model variant.

    Attributes
    ----------
    name
        Name with its unit, e.g. ``k1_N_per_m``.
    initial
        Start of the search, and the value kept when frozen.
    lower, upper
        Bounds of the search (``lower < upper``).
    transform
        ``identity``, ``log`` or ``ordered`` (see the module docstring).
    description
        Plain words, for reports.
    """

    name: str
    initial: float
    lower: float
    upper: float
    transform: Transform = "identity"
    description: str = ""


@dataclass(frozen=True)
class Prior:
    """Gaussian prior in the parameter's prior coordinate.

    Attributes
    ----------
    mean
        Mean, as a *physical* value (converted to the prior coordinate).
    sd
        Standard deviation in the prior coordinate: physical units for
        ``identity`` parameters, natural-log units for ``log``/``ordered``.
    """

    mean: float
    sd: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sd) and self.sd > 0):
            raise ValueError(f"prior sd must be positive, got {self.sd}")


def check_bounds(name: str, lower: float, upper: float) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``lower < upper`` (both finite).

    Parameters
    ----------
    name : str
        What the bounds belong to, for the message.
    lower, upper : float
        The bounds, in the unit of the quantity.
    """
    if not (math.isfinite(lower) and math.isfinite(upper)):
        raise ValueError(f"bounds of {name} must be finite, got [{lower}, {upper}]")
    if not lower < upper:
        raise ValueError(f"bounds of {name}: lower {lower} must be below upper {upper}")


@dataclass(frozen=True)
class _Slot:
    """Where one free parameter sits in ``u``."""

    name: str
    transform: Transform
    index: int


class Parameterisation:
    """The map between free parameters ``u`` and physical values.

    Parameters
    ----------
    specs
        All parameters of the variant (free and frozen).
    free
        Names of the free parameters; the others are frozen at ``initial``.
    ordered
        Groups of names that must be strictly increasing (e.g. the five
        breakpoints), each listed in order. Their specs must have
        ``transform='ordered'``.
    priors
        Optional Gaussian priors by name (free parameters only; priors on
        frozen ones are ignored).

    Raises
    ------
    ValueError
        Unknown names (with a suggestion), bounds with ``lower >= upper``,
        an initial value outside the bounds, ``log`` bounds not positive,
        breakpoints that cannot be ordered within their bounds.
    """

    def __init__(
        self,
        specs: Sequence[ParameterSpec],
        free: Sequence[str],
        ordered: Sequence[Sequence[str]] = (),
        priors: Mapping[str, Prior] | None = None,
    ) -> None:
        self.specs: dict[str, ParameterSpec] = {}
        for spec in specs:
            if spec.name in self.specs:
                raise ValueError(f"parameter {spec.name} defined twice")
            self.specs[spec.name] = spec
        names = tuple(self.specs)
        free = tuple(dict.fromkeys(free))
        for name in free:
            if name not in self.specs:
                raise ValueError(unknown_name_message(name, names, "parameter"))
        for spec in self.specs.values():
            check_bounds(spec.name, spec.lower, spec.upper)
            if spec.transform == "log" and spec.lower <= 0:
                raise ValueError(f"bounds of {spec.name} must be positive (log-parameterised), got lower {spec.lower}")
            if spec.name in free and not spec.lower <= spec.initial <= spec.upper:
                raise ValueError(
                    f"initial value of {spec.name} ({spec.initial}) "
                    f"lies outside its bounds [{spec.lower}, {spec.upper}]"
                )
        self.ordered = tuple(tuple(group) for group in ordered)
        in_groups = {name for group in self.ordered for name in group}
        for group in self.ordered:
            for name in group:
                if name not in self.specs:
                    raise ValueError(unknown_name_message(name, names, "parameter"))
                if self.specs[name].transform != "ordered":
                    raise ValueError(
                        f"{name} is in an ordered group but its transform is {self.specs[name].transform!r}"
                    )
        for spec in self.specs.values():
            if spec.transform == "ordered" and spec.name not in in_groups:
                raise ValueError(f"{spec.name} has transform 'ordered' but belongs to no ordered group")
        # Free parameters in a canonical order: the spec order of the variant.
        self.free: tuple[str, ...] = tuple(name for name in names if name in free)
        self.frozen: dict[str, float] = {
            name: float(spec.initial) for name, spec in self.specs.items() if name not in self.free
        }
        self._slots = {name: _Slot(name, self.specs[name].transform, i) for i, name in enumerate(self.free)}
        self._check_order_feasible()
        self.priors: dict[str, Prior] = {}
        for name, prior in (priors or {}).items():
            if name not in self.specs:
                raise ValueError(unknown_name_message(name, names, "parameter of a prior"))
            if name in self.free:
                if self.specs[name].transform != "identity" and prior.mean <= 0:
                    raise ValueError(f"prior mean of {name} must be positive (log coordinate), got {prior.mean}")
                self.priors[name] = prior

    # ------------------------------------------------------------------ sizes
    @property
    def size(self) -> int:
        """Number of free parameters."""
        return len(self.free)

    @property
    def names(self) -> tuple[str, ...]:
        """Every parameter's name (free and frozen), in the variant's order."""
        return tuple(self.specs)

    def initial_values(self) -> dict[str, float]:
        """Every parameter's start value (the value kept when frozen).

        Returns
        -------
        dict of str to float
            Name -> initial value, in the unit of its name.
        """
        return {name: float(spec.initial) for name, spec in self.specs.items()}

    # ---------------------------------------------------------- u <-> values
    def to_values(self, u: Any, ops: Ops = NUMPY) -> dict[str, Any]:
        """Physical values of all parameters (frozen as floats) from ``u``.

        Parameters
        ----------
        u : array_like or CasADi expression
            (size,) search vector of the free parameters, in their encoded coordinates (``log`` parameters as
            natural logs, breakpoints as log-gaps or softmax logits).
        ops : Ops
            Array backend.

        Returns
        -------
        dict of str to float or CasADi expression
            Name -> physical value in the unit of its name; breakpoints strictly increasing for any ``u``.
        """
        values: dict[str, Any] = dict(self.frozen)
        for name in self.free:
            slot = self._slots[name]
            if slot.transform == "identity":
                values[name] = u[slot.index]
            elif slot.transform == "log":
                values[name] = ops.exp(u[slot.index])
        for group in self.ordered:
            for run in self._free_runs(group):
                self._decode_run(group, run, u, values, ops)
        return values

    def from_values(self, values: Mapping[str, float]) -> np.ndarray:
        """``u`` of the free parameters from physical values (missing names: initial).

        Parameters
        ----------
        values : mapping of str to float
            Name -> physical value, in the unit of its name; an unknown name is an error suggesting the closest.

        Returns
        -------
        numpy.ndarray
            (size,) search vector; ``ValueError`` for a non-positive ``log`` value or breakpoints out of order.
        """
        full = self.initial_values()
        for name, value in values.items():
            if name not in self.specs:
                raise ValueError(unknown_name_message(name, self.names, "parameter"))
            full[name] = float(value)
        u = np.zeros(self.size)
        for name in self.free:
            slot = self._slots[name]
            if slot.transform == "identity":
                u[slot.index] = full[name]
            elif slot.transform == "log":
                if not full[name] > 0:
                    raise ValueError(f"{name} must be positive, got {full[name]}")
                u[slot.index] = math.log(full[name])
        for group in self.ordered:
            sequence = [full[name] for name in group]
            if any(not low < high for low, high in zip(sequence[:-1], sequence[1:])) or sequence[0] <= 0:
                raise ValueError(f"{', '.join(group)} must be positive and strictly increasing, got {sequence}")
            for run in self._free_runs(group):
                lower_anchor, upper_anchor = self._anchors(group, run, full)
                points = [full[group[i]] for i in run]
                if upper_anchor is None:
                    previous = lower_anchor
                    for i, point in zip(run, points):
                        u[self._slots[group[i]].index] = math.log(point - previous)
                        previous = point
                else:
                    last_gap = upper_anchor - points[-1]
                    previous = lower_anchor
                    for i, point in zip(run, points):
                        u[self._slots[group[i]].index] = math.log((point - previous) / last_gap)
                        previous = point
        return u

    def u_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Box bounds on ``u`` (IPOPT ``lbx``/``ubx``).

        Returns
        -------
        lower, upper : numpy.ndarray
            (size,) bounds in the encoded coordinates: the physical bounds for ``identity``, their logs for
            ``log``, fixed boxes for breakpoints (whose physical bounds are constraints instead).
        """
        lower = np.empty(self.size)
        upper = np.empty(self.size)
        for name in self.free:
            spec, slot = self.specs[name], self._slots[name]
            if slot.transform == "identity":
                lower[slot.index], upper[slot.index] = spec.lower, spec.upper
            elif slot.transform == "log":
                lower[slot.index], upper[slot.index] = math.log(spec.lower), math.log(spec.upper)
        for group in self.ordered:
            for run in self._free_runs(group):
                _, upper_anchor = self._anchors(group, run, self.initial_values())
                box = _LOG_GAP_BOUNDS if upper_anchor is None else _SOFTMAX_BOUNDS
                for i in run:
                    index = self._slots[group[i]].index
                    lower[index], upper[index] = box
        return lower, upper

    def constrained_names(self) -> tuple[str, ...]:
        """Free ordered parameters, whose physical bounds are general constraints.

        Returns
        -------
        tuple of str
            Their names, group by group in order.
        """
        return tuple(name for group in self.ordered for name in group if name in self.free)

    def constraint_values(self, u: Any, ops: Ops = NUMPY) -> list[Any]:
        """Physical values of :meth:`constrained_names` (IPOPT ``g``).

        Parameters
        ----------
        u : array_like or CasADi expression
            (size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        list of float or CasADi expression
            The constrained breakpoints [rad/m], in the order of :meth:`constrained_names`.
        """
        values = self.to_values(u, ops)
        return [values[name] for name in self.constrained_names()]

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Physical bounds of :meth:`constrained_names` (IPOPT ``lbg``/``ubg``).

        Returns
        -------
        lower, upper : numpy.ndarray
            One entry per constrained breakpoint [rad/m]; empty when no breakpoint is free.
        """
        names = self.constrained_names()
        return (
            np.array([self.specs[name].lower for name in names], dtype=float),
            np.array([self.specs[name].upper for name in names], dtype=float),
        )

    # ------------------------------------------------------------------ priors
    def prior_coordinate(self, name: str, value: Any, ops: Ops = NUMPY) -> Any:
        """The coordinate a prior on ``name`` is Gaussian in.

        Parameters
        ----------
        name : str
            Name of the parameter the prior is on.
        value : float or CasADi expression
            Its physical value, in the unit of its name.
        ops : Ops
            Array backend.

        Returns
        -------
        float or CasADi expression
            ``value`` for ``identity`` parameters, ``log(value)`` for ``log`` and ``ordered`` ones.
        """
        if self.specs[name].transform == "identity":
            return value
        return ops.log(value) if hasattr(ops, "log") else _log(value, ops)

    def prior_terms(self, u: Any, ops: Ops = NUMPY) -> list[Any]:
        """Standardised prior residuals ``(coordinate - mean) / sd`` of the free parameters.

        Parameters
        ----------
        u : array_like or CasADi expression
            (size,) search vector.
        ops : Ops
            Array backend.

        Returns
        -------
        list of float or CasADi expression
            One dimensionless term per prior, in the order of ``priors``; empty without priors.
        """
        if not self.priors:
            return []
        values = self.to_values(u, ops)
        terms = []
        for name, prior in self.priors.items():
            mean = prior.mean if self.specs[name].transform == "identity" else math.log(prior.mean)
            terms.append((self.prior_coordinate(name, values[name], ops) - mean) / prior.sd)
        return terms

    # ------------------------------------------------------------ unit cube
    def unit_to_values(self, unit: Mapping[str, float]) -> dict[str, float]:
        """Physical values from the unit encoding (each free parameter in [0, 1]).

        ``identity`` parameters map linearly onto their bounds, ``log``
        geometrically, ``ordered`` ones onto the interval that bounds and
        order leave them (see the module docstring). Any point of the cube
        gives values inside the bounds and in order.

        Parameters
        ----------
        unit : mapping of str to float
            Free parameter name -> coordinate in [0, 1] (clipped); every free parameter is needed.

        Returns
        -------
        dict of str to float
            Every parameter's physical value (frozen ones at their initial values).
        """
        values = self.initial_values()
        for name in self.free:
            spec, t = self.specs[name], min(max(float(unit[name]), 0.0), 1.0)
            if spec.transform == "identity":
                values[name] = spec.lower + t * (spec.upper - spec.lower)
            elif spec.transform == "log":
                values[name] = math.exp(math.log(spec.lower) + t * (math.log(spec.upper) - math.log(spec.lower)))
        for name, low, high in self._ordered_intervals(values):
            values[name] = low + min(max(float(unit[name]), 0.0), 1.0) * (high - low)
        return values

    def values_to_unit(self, values: Mapping[str, float]) -> dict[str, float]:
        """Inverse of :meth:`unit_to_values` (clipped to [0, 1]).

        Parameters
        ----------
        values : mapping of str to float
            Physical values by name; names not given take their initial values.

        Returns
        -------
        dict of str to float
            Free parameter name -> unit coordinate in [0, 1].
        """
        full = self.initial_values()
        full.update({name: float(value) for name, value in values.items()})
        unit: dict[str, float] = {}
        for name in self.free:
            spec = self.specs[name]
            if spec.transform == "identity":
                unit[name] = (full[name] - spec.lower) / (spec.upper - spec.lower)
            elif spec.transform == "log":
                unit[name] = (math.log(full[name]) - math.log(spec.lower)) / (
                    math.log(spec.upper) - math.log(spec.lower)
                )
        for name, low, high in self._ordered_intervals(full):
            unit[name] = (full[name] - low) / (high - low)
        return {name: min(max(value, 0.0), 1.0) for name, value in unit.items()}

    # ------------------------------------------------------------- internals
    def _ordered_intervals(self, values: dict[str, float]) -> Iterator[tuple[str, float, float]]:
        """``(name, low, high)`` of each free ordered parameter, group by group, in order.

        The interval of a parameter depends on the value of the one before it,
        which is read from ``values`` when the next is asked for: the caller may
        set each value as it goes (:meth:`unit_to_values`) or give them all (:meth:`values_to_unit`).
        """
        for group in self.ordered:
            ceilings = self._ceilings(group)
            previous = 0.0
            for position, name in enumerate(group):
                if name in self.free:
                    low, high = self._interval(group, position, previous, ceilings)
                    yield name, low, high
                previous = values[name]

    def _free_runs(self, group: tuple[str, ...]) -> list[list[int]]:
        runs: list[list[int]] = []
        current: list[int] = []
        for i, name in enumerate(group):
            if name in self.free:
                current.append(i)
            elif current:
                runs.append(current)
                current = []
        if current:
            runs.append(current)
        return runs

    @staticmethod
    def _anchors(group: tuple[str, ...], run: list[int], values: Mapping[str, Any]) -> tuple[float, float | None]:
        lower = float(values[group[run[0] - 1]]) if run[0] > 0 else 0.0
        upper = float(values[group[run[-1] + 1]]) if run[-1] + 1 < len(group) else None
        return lower, upper

    def _decode_run(self, group, run, u, values, ops) -> None:
        # Runs are maximal, so their neighbours are frozen floats (or absent).
        lower_anchor = self.frozen[group[run[0] - 1]] if run[0] > 0 else 0.0
        upper_anchor = self.frozen[group[run[-1] + 1]] if run[-1] + 1 < len(group) else None
        indices = [self._slots[group[i]].index for i in run]
        if upper_anchor is None:
            previous = lower_anchor
            for i, index in zip(run, indices):
                previous = previous + ops.exp(u[index])
                values[group[i]] = previous
        else:
            exponentials = [ops.exp(u[index]) for index in indices]
            total = 1.0
            for e in exponentials:
                total = total + e
            span = upper_anchor - lower_anchor
            cumulative = 0.0
            for i, e in zip(run, exponentials):
                cumulative = cumulative + e
                values[group[i]] = lower_anchor + span * cumulative / total

    def _ceilings(self, group: tuple[str, ...]) -> list[float]:
        """Highest value each breakpoint may take so that the following ones still fit."""
        ceilings = [math.inf] * len(group)
        following = math.inf
        for position in range(len(group) - 1, -1, -1):
            name = group[position]
            if name in self.free:
                ceiling = min(self.specs[name].upper, following - MINIMUM_BREAKPOINT_GAP_RAD_PER_M)
            else:
                ceiling = self.frozen[name]
            ceilings[position] = ceiling
            following = ceiling
        return ceilings

    def _interval(self, group, position, previous, ceilings) -> tuple[float, float]:
        """Interval a free breakpoint may take after ``previous`` (0 for the first)."""
        low = max(self.specs[group[position]].lower, previous + MINIMUM_BREAKPOINT_GAP_RAD_PER_M)
        return low, ceilings[position]

    def _check_order_feasible(self) -> None:
        for group in self.ordered:
            frozen_sequence = [(name, self.frozen[name]) for name in group if name not in self.free]
            for (name_a, a), (name_b, b) in zip(frozen_sequence[:-1], frozen_sequence[1:]):
                if not a < b:
                    raise ValueError(f"frozen breakpoints out of order: {name_a}={a} >= {name_b}={b}")
            initial = [self.specs[name].initial for name in group]
            if initial[0] <= 0 or any(not a < b for a, b in zip(initial[:-1], initial[1:])):
                raise ValueError(
                    f"initial values of {', '.join(group)} must be positive and strictly increasing, got {initial}"
                )
            ceilings = self._ceilings(group)
            previous = 0.0
            for position, name in enumerate(group):
                if name in self.free:
                    low, high = self._interval(group, position, previous, ceilings)
                    if not low < high:
                        raise ValueError(
                            f"bounds of {name} [{self.specs[name].lower}, {self.specs[name].upper}] leave no room "
                            f"between its neighbours in {', '.join(group)} (interval [{low:.4g}, {high:.4g}])"
                        )
                    previous = low
                else:
                    previous = self.frozen[name]


def _log(value: Any, ops: Ops) -> Any:
    if ops is NUMPY:
        return np.log(value)
    import casadi as ca

    return ca.log(value)
