"""Linear mechanical systems in the time domain: state space, exact discretisation, simulation.

A mechanical system ``M q'' + C q' + K q = E u`` (inputs ``u``: rail heights
under the wheels) becomes the state space ``x' = A x + B u`` with
``x = (q, q')``. Outputs are rows of ``q`` and ``q''``:
``q'' = M^-1 (E u - C q' - K q)``, which has a direct feed-through of u.

Discretisation is exact for inputs that are linear between samples
(first-order hold): over one step ``h``,
``x[k+1] = Phi x[k] + Gamma_a u[k] + Gamma_b u[k+1]`` with ``Phi``,
``Gamma_a``, ``Gamma_b`` from one matrix exponential of the augmented
system ``[[A h, B h, 0], [0, 0, I], [0, 0, 0]]`` (Franklin, Powell &
Workman, *Digital Control of Dynamic Systems*, 3rd ed., sec. 6.3.2).
The only error left is that of representing the input by straight
segments between samples, which at 2 kHz and for content below 200 Hz is
below 0.4 % in amplitude and zero in phase.

Systems may switch between time steps (a track stiffness that changes
along the line): :func:`simulate_switched` takes one discrete system per
step index.

References
----------
.. [1] G. F. Franklin, J. D. Powell, M. L. Workman, Digital Control of
   Dynamic Systems, 3rd ed., Addison-Wesley 1998, sec. 6.3 (hold
   equivalents).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "SecondOrderSystem",
    "StateSpace",
    "DiscreteSystem",
    "discretise_foh",
    "simulate_switched",
    "frequency_response",
]


def _linalg():
    """scipy.linalg, loaded when a system is first solved (0.2 s: model.vehicle uses this module, and
    ``trackcal --help`` must not pay for it)."""
    from scipy import linalg

    return linalg


@dataclass(frozen=True)
class SecondOrderSystem:
    """``M q'' + C q' + K q = E u`` with outputs ``Sd q + Sa q''``.

    Attributes
    ----------
    mass, damping, stiffness
        (n, n) matrices [kg or kg m^2], [N s/m ...], [N/m ...].
    input_matrix
        (n, m) ``E`` [N/m]: generalised force per unit input height.
    displacement_outputs, acceleration_outputs
        (p, n) selections ``Sd`` and ``Sa``: output = Sd q + Sa q''.
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    input_matrix: np.ndarray
    displacement_outputs: np.ndarray
    acceleration_outputs: np.ndarray

    def state_space(self) -> "StateSpace":
        """``x' = A x + B u``, ``y = C x + D u`` with ``x = (q, q')``.

        Returns
        -------
        StateSpace
            ``A`` (2n, 2n) [1/s, 1/s^2], ``B`` (2n, m), ``C`` (p, 2n), ``D`` (p, m); ``D`` is the direct
            feed-through of the acceleration outputs.
        """
        n = self.mass.shape[0]
        m_inv_k = _linalg().solve(self.mass, self.stiffness, assume_a="sym")
        m_inv_c = _linalg().solve(self.mass, self.damping, assume_a="sym")
        m_inv_e = _linalg().solve(self.mass, self.input_matrix, assume_a="sym")
        a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv_k, -m_inv_c]])
        b = np.vstack([np.zeros_like(m_inv_e), m_inv_e])
        sd, sa = self.displacement_outputs, self.acceleration_outputs
        c = np.hstack([sd - sa @ m_inv_k, -sa @ m_inv_c])
        d = sa @ m_inv_e
        return StateSpace(a, b, c, d)

    def static_response(self, inputs: np.ndarray) -> np.ndarray:
        """Equilibrium ``q = K^-1 E u`` for constant inputs [m].

        Parameters
        ----------
        inputs : array_like
            (m,) constant input heights [m] (or (m, k) for k cases at once).

        Returns
        -------
        numpy.ndarray
            (n,) (or (n, k)) static generalised displacements [m or rad].
        """
        return _linalg().solve(self.stiffness, self.input_matrix @ np.asarray(inputs, dtype=float))

    def receptance(self, omega_rad_per_s: float) -> np.ndarray:
        """``Q / U = (K - w^2 M + i w C)^-1 E`` at one frequency, numpy's convention (d/dt -> +i w).

        Parameters
        ----------
        omega_rad_per_s : float
            Angular frequency [rad/s].

        Returns
        -------
        numpy.ndarray of complex
            (n, m) generalised displacement per unit input height [m/m, or rad/m for rotations].
        """
        w = float(omega_rad_per_s)
        dynamic = self.stiffness - w * w * self.mass + 1j * w * self.damping
        return _linalg().solve(dynamic, self.input_matrix.astype(complex))

    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies [Hz], ascending (generalised eigenproblem K v = w^2 M v).

        Returns
        -------
        numpy.ndarray
            (n,) frequencies [Hz]; rigid-body modes (eigenvalues <= 0) give 0.
        """
        eigenvalues = _linalg().eigh(self.stiffness, self.mass, eigvals_only=True)
        return np.sqrt(np.clip(eigenvalues, 0.0, None)) / (2 * np.pi)


@dataclass(frozen=True)
class StateSpace:
    """Continuous ``x' = A x + B u``, ``y = C x + D u``.

    Attributes
    ----------
    a : numpy.ndarray
        (n, n) state matrix.
    b : numpy.ndarray
        (n, m) input matrix.
    c : numpy.ndarray
        (p, n) output matrix.
    d : numpy.ndarray
        (p, m) feed-through matrix.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray


@dataclass(frozen=True)
class DiscreteSystem:
    """``x[k+1] = Phi x[k] + Gamma_a u[k] + Gamma_b u[k+1]``, ``y[k] = C x[k] + D u[k]``.

    Attributes
    ----------
    phi : numpy.ndarray
        (n, n) state transition over one step.
    gamma_a, gamma_b : numpy.ndarray
        (n, m) weights of the inputs at the start and the end of the step.
    c, d : numpy.ndarray
        (p, n) output and (p, m) feed-through matrices, as in the continuous system.
    step_s : float
        Time step h [s].
    """

    phi: np.ndarray
    gamma_a: np.ndarray
    gamma_b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    step_s: float


def discretise_foh(system: StateSpace, step_s: float, *, method: str = "expm") -> DiscreteSystem:
    """Exact discretisation for inputs linear between samples (first-order hold).

    ``Phi = e^{A h}``, ``F12 = phi1(A h) B h``, ``F13 = phi2(A h) B h`` with
    ``phi1(z) = (e^z - 1)/z`` and ``phi2(z) = (e^z - 1 - z)/z^2``; then
    ``Gamma_a = F12 - F13`` and ``Gamma_b = F13``.

    Parameters
    ----------
    system
        Continuous state space.
    step_s
        Time step h [s].
    method
        'expm' (default): one matrix exponential of the augmented matrix
        (Pade with scaling and squaring; robust; ~0.5 ms for the 26 states
        of the bogie at 2 kHz); 'modal': through the eigen-decomposition of
        A, refused when the eigenvector matrix is ill conditioned
        (cond > 1e6); 'auto': modal where it is accepted, else expm. They
        agree to ~1e-12 relative (``tests/unit/test_lti.py``).

    Returns
    -------
    DiscreteSystem
        ``Phi``, ``Gamma_a``, ``Gamma_b`` for the step, with the system's ``C`` and ``D``.
    """
    if not step_s > 0:
        raise ValueError(f"step_s must be positive, got {step_s}")
    if method not in ("auto", "expm", "modal"):
        raise ValueError(f"method must be 'auto', 'expm' or 'modal', got {method!r}")
    if method in ("auto", "modal"):
        result = _discretise_modal(system, step_s, required=method == "modal")
        if result is not None:
            return result
    n, m = system.b.shape
    augmented = np.zeros((n + 2 * m, n + 2 * m))
    augmented[:n, :n] = system.a * step_s
    augmented[:n, n : n + m] = system.b * step_s
    augmented[n : n + m, n + m :] = np.eye(m)
    exponential = _linalg().expm(augmented)
    phi = exponential[:n, :n]
    f12 = exponential[:n, n : n + m]
    f13 = exponential[:n, n + m :]
    # z(sigma) = [x; u; du] over sigma in [0, 1]: x[k+1] = F11 x + F12 u[k] + F13 (u[k+1] - u[k])
    return DiscreteSystem(phi, f12 - f13, f13, system.c, system.d, float(step_s))


_CONDITION_LIMIT = 1e6


def _phi_functions(z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``e^z``, ``(e^z - 1)/z`` and ``(e^z - 1 - z)/z^2``, accurate for small |z| too."""
    small = np.abs(z) < 1e-2
    safe = np.where(small, 1.0, z)
    em1 = np.expm1(safe)
    phi1 = np.where(small, 1 + z / 2 + z**2 / 6 + z**3 / 24 + z**4 / 120 + z**5 / 720, em1 / safe)
    phi2 = np.where(small, 0.5 + z / 6 + z**2 / 24 + z**3 / 120 + z**4 / 720 + z**5 / 5040, (em1 - safe) / safe**2)
    return np.exp(z), phi1, phi2


def _discretise_modal(system: StateSpace, step_s: float, *, required: bool) -> DiscreteSystem | None:
    eigenvalues, vectors = _linalg().eig(system.a)
    condition = np.linalg.cond(vectors)
    if not np.isfinite(condition) or condition > _CONDITION_LIMIT:
        if required:
            raise ValueError(f"modal discretisation: eigenvector matrix condition {condition:.3g} is too large")
        return None
    inverse = _linalg().inv(vectors)
    exp_z, phi1, phi2 = _phi_functions(eigenvalues * step_s)
    projected_b = inverse @ system.b.astype(complex)
    phi = (vectors * exp_z[None, :]) @ inverse
    f12 = (vectors * (phi1 * step_s)[None, :]) @ projected_b
    f13 = (vectors * (phi2 * step_s)[None, :]) @ projected_b
    return DiscreteSystem(phi.real.copy(), (f12 - f13).real.copy(), f13.real.copy(), system.c, system.d, float(step_s))


def simulate_switched(
    systems: list[DiscreteSystem],
    system_index: np.ndarray,
    inputs: np.ndarray,
    initial_state: np.ndarray,
    *,
    chunk_steps: int = 16384,
    output_stride: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Run a (possibly switching) discrete system over sampled inputs.

    Parameters
    ----------
    systems
        Discrete systems of equal state, input and output sizes.
    system_index
        (N - 1,) integer: which system holds over step k -> k + 1 (and gives
        the output at sample k; the last output uses the last index).
    inputs
        (N, m) input samples.
    initial_state
        (n,) state at sample 0.
    chunk_steps
        Steps processed per block (bounds the memory to a block of states).
    output_stride
        Compute the outputs at samples 0, stride, 2 stride, ... only
        (sampling at a lower rate than the simulation).

    Returns
    -------
    outputs, final_state
        (ceil(N / stride), p) outputs and the (n,) state at the last sample.
    """
    inputs = np.asarray(inputs, dtype=float)
    count = inputs.shape[0]
    if count < 1:
        raise ValueError("need at least one input sample")
    index = np.asarray(system_index, dtype=np.intp)
    if index.shape != (count - 1,):
        raise ValueError(f"system_index must have {count - 1} entries, got {index.shape}")
    n = systems[0].phi.shape[0]
    phi_t = [np.ascontiguousarray(system.phi.T) for system in systems]
    output_index = np.concatenate([index, index[-1:]]) if count > 1 else np.zeros(1, dtype=np.intp)
    if output_stride < 1:
        raise ValueError(f"output_stride must be >= 1, got {output_stride}")
    outputs = np.empty(((count - 1) // output_stride + 1, systems[0].c.shape[0]))
    x = np.array(initial_state, dtype=float)
    for begin in range(0, count, chunk_steps):
        stop = min(begin + chunk_steps + 1, count)  # the chunk's states: samples begin .. stop - 1
        states = np.empty((stop - begin, n))
        states[0] = x
        steps = np.arange(begin, stop - 1)
        local = index[steps]
        # pre-fill each next state with its forced part; the loop adds Phi x
        for number, system in enumerate(systems):
            mine = np.flatnonzero(local == number)
            if mine.size:
                k = steps[mine]
                states[mine + 1] = inputs[k] @ system.gamma_a.T + inputs[k + 1] @ system.gamma_b.T
        rows = list(states)
        boundaries = np.flatnonzero(np.diff(local)) + 1
        for run_start, run_end in zip(np.concatenate([[0], boundaries]), np.concatenate([boundaries, [steps.size]])):
            if run_end <= run_start:
                continue
            transition = phi_t[local[run_start]]
            previous = rows[run_start]
            for row in rows[run_start + 1 : run_end + 1]:
                row += previous @ transition
                previous = row
        first = -(-begin // output_stride) * output_stride  # first output sample in this chunk
        wanted = np.arange(first, stop, output_stride)
        for number, system in enumerate(systems):
            samples = wanted[output_index[wanted] == number]
            if samples.size:
                outputs[samples // output_stride] = states[samples - begin] @ system.c.T + inputs[samples] @ system.d.T
        x = states[-1].copy()
        if stop == count:
            break
        # the next chunk starts at sample stop - 1 (state x); its output there is recomputed identically
    return outputs, x


def frequency_response(system: StateSpace, omega_rad_per_s: np.ndarray) -> np.ndarray:
    """``Y/U(i w) = C (i w I - A)^-1 B + D`` for each frequency: (len(w), p, m) complex.

    Parameters
    ----------
    system : StateSpace
        Continuous state space.
    omega_rad_per_s : array_like
        Angular frequencies [rad/s], scalar or 1-D.

    Returns
    -------
    numpy.ndarray of complex
        (len(omega_rad_per_s), p, m) output per unit input, numpy's convention (d/dt -> +i w).
    """
    omega = np.atleast_1d(np.asarray(omega_rad_per_s, dtype=float))
    n = system.a.shape[0]
    result = np.empty((omega.size, system.c.shape[0], system.b.shape[1]), dtype=complex)
    for i, w in enumerate(omega):
        result[i] = system.c @ _linalg().solve(1j * w * np.eye(n) - system.a, system.b.astype(complex)) + system.d
    return result
