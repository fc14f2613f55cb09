"""The handful of elementary operations the physics is written in.

The formulas in :mod:`trackcal.model.spectral` and :mod:`trackcal.model.vehicle` are written
once against an ``Ops`` namespace, so that the same definition evaluates on
numpy arrays (processing) and on CasADi symbols (calibration: gradients and
exact Hessians). CasADi has no complex type, so complex quantities are
carried as ``(real, imaginary)`` pairs; numpy callers get complex arrays
from thin wrappers.

``NUMPY`` is defined here. The CasADi namespace is built by
:func:`casadi_ops`, which imports CasADi only when called, so :mod:`model`
itself never needs the optimiser.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["Ops", "NUMPY", "casadi_ops", "softplus", "sigmoid"]


@dataclass(frozen=True)
class Ops:
    """Elementary functions of one array backend.

    Attributes
    ----------
    name : str
        ``"numpy"`` or ``"casadi"``.
    exp, log1p, sqrt, tanh, cos, sin, fabs : callable
        Element-wise functions of one argument.
    fmax : callable
        Element-wise maximum of two arguments.
    if_else : callable
        ``if_else(condition, a, b)``: ``a`` where ``condition`` holds, else ``b``.
    """

    name: str
    exp: Callable[[Any], Any]
    log1p: Callable[[Any], Any]
    sqrt: Callable[[Any], Any]
    tanh: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    fabs: Callable[[Any], Any]
    fmax: Callable[[Any, Any], Any]
    if_else: Callable[[Any, Any, Any], Any]


NUMPY = Ops(
    name="numpy",
    exp=np.exp,
    log1p=np.log1p,
    sqrt=np.sqrt,
    tanh=np.tanh,
    cos=np.cos,
    sin=np.sin,
    fabs=np.abs,
    fmax=np.maximum,
    if_else=lambda condition, a, b: np.where(condition, a, b),
)


def casadi_ops() -> Ops:
    """The same namespace over CasADi SX/MX expressions.

    Returns
    -------
    Ops
        CasADi's functions under the names of :data:`NUMPY`'s.
    """
    import casadi as ca

    return Ops(
        name="casadi",
        exp=ca.exp,
        log1p=ca.log1p,
        sqrt=ca.sqrt,
        tanh=ca.tanh,
        cos=ca.cos,
        sin=ca.sin,
        fabs=ca.fabs,
        fmax=ca.fmax,
        if_else=ca.if_else,
    )


def softplus(x: Any, width: Any, ops: Ops = NUMPY) -> Any:
    """Smooth ramp ``width * log(1 + exp(x / width))``, -> ``max(x, 0)`` as width -> 0.

    Written as ``max(x, 0) + width * log1p(exp(-|x| / width))`` so it neither
    overflows nor loses precision for large ``|x| / width``.

    Parameters
    ----------
    x : array_like or CasADi expression
        Argument, in any unit.
    width : float or CasADi expression
        Smoothing width, same unit as ``x`` (> 0).
    ops : Ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        The smooth ramp, same unit and shape as ``x``.
    """
    return ops.fmax(x, 0.0) + width * ops.log1p(ops.exp(-ops.fabs(x) / width))


def sigmoid(x: Any, width: Any, ops: Ops = NUMPY) -> Any:
    """Smooth step ``1 / (1 + exp(-x / width))``, -> Heaviside(x) as width -> 0.

    Parameters
    ----------
    x : array_like or CasADi expression
        Argument, in any unit.
    width : float or CasADi expression
        Smoothing width, same unit as ``x`` (> 0).
    ops : Ops
        Array backend.

    Returns
    -------
    array_like or CasADi expression
        The step in (0, 1) [-], same shape as ``x``.
    """
    return 0.5 * (1.0 + ops.tanh(0.5 * x / width))
