"""Dryden turbulence (MIL-F-8785C, MIL-HDBK-1797): the spectra and an exact sampler.

The spectra are defined in space (Omega, rad/m) and reach a vehicle at the
speed V at which the air moves past it (Taylor's frozen turbulence), so the
temporal frequency is omega = V Omega. A hovering vehicle has no airspeed of
its own: V is the mean wind speed.

Each component is white noise through a linear shaping filter with the
Dryden spectrum, written as a continuous state-space model
``dx = A x dt + B dW``, ``u = C x``. :class:`DrydenTurbulence` samples it
exactly for its step dt: ``x[k+1] = Phi x[k] + G n[k]`` with
``Phi = exp(A dt)``, ``G G^T = int_0^dt exp(A s) B B^T exp(A^T s) ds``
(Van Loan, IEEE TAC 23(3), 1978) and n standard normal. The samples then have
the continuous process's variance and autocorrelation at every step size; an
Euler-discretised filter (noise scaled by the wrong power of dt) gets a
variance that depends on dt. The first state is drawn from the stationary
distribution, so a sample is stationary from its first value.
"""

from __future__ import annotations

import math

import numpy as np

from perch_gym.params import TurbulenceParams
from perch_gym.util.jit import jit

COMPONENTS = ("u", "v", "w")  # along the mean wind, horizontal across it, vertical
FORMS = ("MIL-F-8785C", "MIL-HDBK-1797")
_STATES = (1, 2, 2)  # shaping-filter order of u, v, w


def dryden_psd(
    component: str,
    omega_rad_s: np.ndarray,
    sigma_m_s: float,
    length_m: float,
    speed_m_s: float,
    form: str = "MIL-F-8785C",
) -> np.ndarray:
    """One-sided Dryden spectrum of one component, (m/s)^2 per rad/s, at temporal frequencies omega.

    MIL-F-8785C (section 3.7): ``Phi_u = s^2 (2L/pi) / (1 + (L W)^2)`` and
    ``Phi_v = Phi_w = s^2 (L/pi) (1 + 3 (L W)^2) / (1 + (L W)^2)^2`` in the
    spatial frequency W = omega / V, divided by V for time. MIL-HDBK-1797
    writes the transverse spectra with half the length scale,
    ``s^2 (2L/pi) (1 + 12 (L W)^2) / (1 + 4 (L W)^2)^2``: the same spectrum
    when its L is half of 8785C's (as its low-altitude scales are).
    Each integrates to ``sigma_m_s^2`` over omega in [0, inf).
    """
    if component not in COMPONENTS:
        raise ValueError(f"component must be one of {COMPONENTS}, got {component!r}")
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    x = length_m * np.asarray(omega_rad_s, dtype=float) / speed_m_s  # L Omega
    scale = sigma_m_s**2 * length_m / (math.pi * speed_m_s)
    if component == "u":
        return scale * 2.0 / (1.0 + x**2)
    if form == "MIL-HDBK-1797":
        return scale * 2.0 * (1.0 + 12.0 * x**2) / (1.0 + 4.0 * x**2) ** 2
    return scale * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2


def shaping_filter(
    component: str, sigma_m_s: float, length_m: float, speed_m_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of unit white noise through MIL-F-8785C's Dryden filter for one component.

    With T = L / V: ``H_u(s) = sigma sqrt(2T) / (1 + T s)`` and
    ``H_v(s) = H_w(s) = sigma sqrt(T) (1 + sqrt(3) T s) / (1 + T s)^2``,
    whose one-sided spectra ``|H(i omega)|^2 / pi`` are :func:`dryden_psd`'s.
    The second-order filter is in controllable form (states: y, y').
    """
    if component not in COMPONENTS:
        raise ValueError(f"component must be one of {COMPONENTS}, got {component!r}")
    a = speed_m_s / length_m  # 1/T, rad/s
    if component == "u":
        return np.array([[-a]]), np.array([[sigma_m_s * math.sqrt(2.0 * a)]]), np.array([[1.0]])
    # H(s) = sigma sqrt(T) a^2 (1 + sqrt(3) s / a) / (s + a)^2
    gain = sigma_m_s * a**1.5
    a_matrix = np.array([[0.0, 1.0], [-(a**2), -2.0 * a]])
    b_matrix = np.array([[0.0], [1.0]])
    c_matrix = np.array([[gain, gain * math.sqrt(3.0) / a]])
    return a_matrix, b_matrix, c_matrix


def exact_discretisation(
    a_matrix: np.ndarray, b_matrix: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, G) of ``dx = A x dt + B dW`` over dt: ``x' = Phi x + G n`` with n standard normal.

    Van Loan's block exponential gives Phi and the noise covariance Q; G is
    Q's symmetric square root (Q may be near-singular for a small dt, where a
    Cholesky factor could fail).
    """
    import scipy.linalg  # here, not at the top: the default env (no turbulence) never pays its import

    n = a_matrix.shape[0]
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n] = -a_matrix
    block[:n, n:] = b_matrix @ b_matrix.T
    block[n:, n:] = a_matrix.T
    exponential = scipy.linalg.expm(block * dt_s)
    phi = exponential[n:, n:].T
    covariance = phi @ exponential[:n, n:]
    return phi, _square_root(0.5 * (covariance + covariance.T))


def stationary_covariance(a_matrix: np.ndarray, b_matrix: np.ndarray) -> np.ndarray:
    """P with ``A P + P A^T + B B^T = 0``: the state covariance of the stationary process."""
    import scipy.linalg

    p = scipy.linalg.solve_continuous_lyapunov(a_matrix, -b_matrix @ b_matrix.T)
    return 0.5 * (p + p.T)


def _square_root(covariance: np.ndarray) -> np.ndarray:
    """A matrix S with ``S S^T = covariance`` (symmetric, positive semi-definite)."""
    values, vectors = np.linalg.eigh(covariance)
    return vectors * np.sqrt(np.clip(values, 0.0, None))


class DrydenTurbulence:
    """The three Dryden components sampled exactly every ``dt_s`` (see the module docstring).

    Args:
        params: intensity (sigma_u / V), length scale L_u and the v, w ratios.
        speed_m_s: V, the mean wind speed that carries the turbulence past the vehicle, > 0.
        dt_s: the sample step, s, > 0.

    The components are in wind axes (u along the mean wind, v horizontal
    across it, w vertical), with ``sigma_m_s`` and ``length_m`` per component.

    """

    def __init__(self, params: TurbulenceParams, speed_m_s: float, dt_s: float) -> None:
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            raise ValueError(
                f"speed_m_s must be > 0 (the mean wind carries the turbulence), got {speed_m_s!r}"
            )
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be > 0, got {dt_s!r}")
        sigma_u = params.intensity * speed_m_s
        self.sigma_m_s = sigma_u * np.array([1.0, params.lateral_sigma_ratio, params.vertical_sigma_ratio])
        self.length_m = params.length_m * np.array(
            [1.0, params.lateral_length_ratio, params.vertical_length_ratio]
        )
        if not np.all(self.length_m > 0.0):
            raise ValueError(f"length scales must be > 0, got {self.length_m.tolist()}")
        self.speed_m_s, self.dt_s = float(speed_m_s), float(dt_s)
        import scipy.linalg

        filters = [
            shaping_filter(c, s, length, speed_m_s)
            for c, s, length in zip(COMPONENTS, self.sigma_m_s, self.length_m)
        ]
        a_matrix = scipy.linalg.block_diag(*(f[0] for f in filters))
        b_matrix = scipy.linalg.block_diag(*(f[1] for f in filters))
        self._output = scipy.linalg.block_diag(*(f[2] for f in filters))  # (3, 5)
        self._phi, self._noise = exact_discretisation(a_matrix, b_matrix, dt_s)
        self._stationary = _square_root(stationary_covariance(a_matrix, b_matrix))
        self.n_states = sum(_STATES)

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """A filter state drawn from the stationary distribution."""
        return self._stationary @ rng.standard_normal(self.n_states)

    def sample(self, n_steps: int, rng: np.random.Generator, state: np.ndarray) -> np.ndarray:
        """``n_steps`` values (n, 3) m/s in wind axes, one per step from ``state``; ``state`` advances."""
        noise = rng.standard_normal((n_steps, self.n_states))
        out = np.empty((n_steps, 3))
        _run_filter(self._phi, self._noise, self._output, state, noise, out)
        return out


@jit
def _run_filter(phi, noise_gain, output, state, noise, out):
    """``out[k] = output @ x[k]``, ``x[k+1] = phi @ x[k] + noise_gain @ noise[k]``; ``state`` ends at x[n]."""
    n_states = state.shape[0]
    scratch = np.empty(n_states)
    for k in range(noise.shape[0]):
        for i in range(output.shape[0]):
            total = 0.0
            for j in range(n_states):
                total += output[i, j] * state[j]
            out[k, i] = total
        for i in range(n_states):
            total = 0.0
            for j in range(n_states):
                total += phi[i, j] * state[j] + noise_gain[i, j] * noise[k, j]
            scratch[i] = total
        for i in range(n_states):
            state[i] = scratch[i]
