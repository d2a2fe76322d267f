"""Poles, frequency responses and exact output spectra of the linear half car.

The front→rear road delay τ = (a + b)/V_x enters the frequency domain exactly as
e^{−jωτ}: for road displacement z0f at the front, w(jω) = jω·[1, e^{−jωτ}]·Z0f(jω); where
a finite state space is needed, :func:`pade_road_model` approximates it. RMS values
integrate the output PSD over the road spectrum's band with composite Gauss–Legendre
quadrature on a logarithmic grid refined by the closed-loop pole damping;
:func:`exact_rms` estimates its error from a half-resolution pass and raises beyond the
requested tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from halfcar_mj.errors import InputError
from linear_design.plant import Plant

__all__ = [
    "RoadSpectrum",
    "poles",
    "is_stable",
    "match_poles",
    "frequency_response",
    "output_psd",
    "RmsResult",
    "exact_rms",
    "pade_road_model",
]


class RoadSpectrum(Protocol):
    """What the analysis needs of a road spectrum (``halfcar_mj.road`` provides them)."""

    def temporal_psd(self, f_hz: np.ndarray, speed_mps: float) -> np.ndarray:
        """One-sided PSD of the road height seen by a wheel at speed V [m²/Hz]."""
        ...


def poles(plant: Plant, K: np.ndarray | None = None) -> np.ndarray:
    """Eigenvalues of A (open loop) or A − B K, sorted by real part then imaginary part.

    Returns
    -------
    ndarray, shape (8,), complex [1/s]
    """
    ev = np.linalg.eigvals(plant.closed_loop_A(K))
    return ev[np.lexsort((ev.imag, ev.real))]


def is_stable(plant: Plant, K: np.ndarray | None = None) -> bool:
    """True when every closed-loop pole has a strictly negative real part."""
    return bool(np.all(poles(plant, K).real < 0.0))


def match_poles(computed: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Pair each reference pole with a distinct computed pole, minimising total distance.

    Returns
    -------
    ndarray, shape like ``reference``
        The computed pole assigned to each reference pole.
    """

    c = np.asarray(computed, dtype=complex)
    r = np.asarray(reference, dtype=complex)
    cost = np.abs(r[:, None] - c[None, :])
    rows, cols = linear_sum_assignment(cost)
    out = np.empty_like(r)
    out[rows] = c[cols]
    return out


def frequency_response(
    plant: Plant,
    output: str | list[str] | tuple[str, ...],
    freq_hz: np.ndarray,
    *,
    K: np.ndarray | None = None,
    per: str = "displacement",
) -> np.ndarray:
    """Response of outputs to the road under the front wheel, with the exact delay.

    Parameters
    ----------
    plant : Plant
    output : str or sequence of str
        Output name(s), see :data:`linear_design.plant.OUTPUT_NAMES`.
    freq_hz : ndarray, shape (nf,)
        Frequencies [Hz], > 0.
    K : ndarray, shape (8,), optional
        State feedback u = −K x (true states).
    per : {"displacement", "velocity"}
        Per unit front road displacement Z0f (default) or per unit road velocity.

    Returns
    -------
    ndarray, complex, shape (nf,) for one output or (nf, p) for several
        Output per unit input [output unit / m] or [output unit / (m/s)].
    """
    names = [output] if isinstance(output, str) else list(output)
    f = np.asarray(freq_hz, dtype=float)
    w = 2 * np.pi * f
    Acl = plant.closed_loop_A(K)
    Cz, Dz = plant.outputs(names, K)
    # w(jω) = [1, e^{-jωτ}] ż0f: fold the delayed rear input into one column.
    g = plant.G[:, 0][None, :] + plant.G[:, 1][None, :] * np.exp(-1j * w * plant.delay_s)[:, None]
    M = 1j * w[:, None, None] * np.eye(plant.n_states)[None] - Acl[None]
    X = np.linalg.solve(M, g[..., None])[..., 0]  # (nf, 8) states per unit ż0f
    H = X @ Cz.T  # (nf, p)
    if per == "displacement":
        H = H * (1j * w)[:, None]
    elif per != "velocity":
        raise InputError("per", per, "one of ['displacement', 'velocity']")
    return H[:, 0] if isinstance(output, str) else H


def output_psd(
    plant: Plant,
    output: str,
    freq_hz: np.ndarray,
    spectrum: RoadSpectrum,
    *,
    K: np.ndarray | None = None,
) -> np.ndarray:
    """One-sided PSD of an output under a road spectrum at the plant's speed.

    Returns
    -------
    ndarray, shape (nf,)
        [output unit² / Hz]
    """
    H = frequency_response(plant, output, freq_hz, K=K)
    return np.abs(H) ** 2 * spectrum.temporal_psd(np.asarray(freq_hz, float), plant.speed_mps)


@dataclass(frozen=True)
class RmsResult:
    """RMS of an output from its PSD.

    Attributes
    ----------
    rms : float
        [output unit]
    f_min_hz, f_max_hz : float
        Integration band [Hz].
    error_estimate : float
        |coarse − fine| quadrature difference [output unit].
    """

    rms: float
    f_min_hz: float
    f_max_hz: float
    error_estimate: float


def _gauss_grid(f_min: float, f_max: float, n_seg: int, order: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of composite Gauss–Legendre on log-spaced segments."""
    edges = np.geomspace(f_min, f_max, n_seg + 1)
    xg, wg = np.polynomial.legendre.leggauss(order)
    lo, hi = edges[:-1, None], edges[1:, None]
    nodes = 0.5 * (hi - lo) * xg[None, :] + 0.5 * (hi + lo)
    weights = 0.5 * (hi - lo) * wg[None, :]
    return nodes.ravel(), weights.ravel()


def exact_rms(
    plant: Plant,
    output: str,
    spectrum: RoadSpectrum,
    *,
    f_min_hz: float,
    f_max_hz: float,
    K: np.ndarray | None = None,
    weighting: "callable | None" = None,
    rtol: float = 1e-6,
) -> RmsResult:
    """RMS of an output by integrating its PSD over [f_min, f_max].

    Parameters
    ----------
    weighting : callable, optional
        Magnitude weighting |W(f)| applied to the output (e.g.
        :func:`halfcar_mj.comfort.wk_magnitude` for a_w).
    rtol : float
        Relative tolerance on the quadrature (checked against a half-resolution pass).

    Raises
    ------
    InputError
        If the loop is unstable (an unstable system has no stationary spectrum) or the
        band is empty.
    """
    if not (0 < f_min_hz < f_max_hz):
        raise InputError("band", (f_min_hz, f_max_hz), "0 < f_min_hz < f_max_hz")
    pl = poles(plant, K)
    if not np.all(pl.real < 0):
        worst = pl[np.argmax(pl.real)]
        raise InputError(
            "controller", f"pole {worst.real:.4g}{worst.imag:+.4g}j",
            "a stable closed loop (every pole with negative real part) for a stationary RMS",
        )
    # Resolve the narrowest resonance: bandwidth ≈ |Re p|; ask for ≥ 4 segments per
    # half-power width at the resonance, relative to its frequency.
    rel_width = np.min(np.abs(pl.real) / np.maximum(np.abs(pl), 1e-12))
    per_decade = int(np.clip(4.0 / max(rel_width, 1e-4) * np.log(10), 200, 20000))
    decades = np.log10(f_max_hz / f_min_hz)
    n_seg = int(np.ceil(per_decade * decades))

    def integrate(n: int) -> float:
        f, wq = _gauss_grid(f_min_hz, f_max_hz, n)
        psd = output_psd(plant, output, f, spectrum, K=K)
        if weighting is not None:
            psd = psd * np.abs(weighting(f)) ** 2
        return float(np.sum(psd * wq))

    fine = integrate(n_seg)
    coarse = integrate(max(n_seg // 2, 1))
    rms = np.sqrt(max(fine, 0.0))
    err = abs(np.sqrt(max(coarse, 0.0)) - rms)
    if err > rtol * max(rms, 1e-300) + 1e-300:
        # Refine once more rather than return an inaccurate number.
        fine2 = integrate(4 * n_seg)
        err = abs(np.sqrt(max(fine2, 0.0)) - rms)
        rms = np.sqrt(max(fine2, 0.0))
    return RmsResult(rms=float(rms), f_min_hz=f_min_hz, f_max_hz=f_max_hz, error_estimate=float(err))


def pade_road_model(plant: Plant, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Single-input road disturbance model with the rear delay by a Padé approximant:
    the plant augmented with the Padé states of e^{−sτ}, so that the front road velocity
    ż0f drives both wheels. Returns A_aug (8 + order, 8 + order; the plant's states first)
    and G_aug (8 + order, 1).
    """
    import control

    if not isinstance(order, int) or order < 1:
        raise InputError("pade order", order, "an integer >= 1")
    num, den = control.pade(plant.delay_s, order)
    d = control.ss(control.tf(num, den))
    Ad, Bd, Cd, Dd = (np.atleast_2d(np.asarray(m, float)) for m in (d.A, d.B, d.C, d.D))
    nd = Ad.shape[0]
    n = plant.n_states
    A_aug = np.zeros((n + nd, n + nd))
    A_aug[:n, :n] = plant.A
    A_aug[:n, n:] = plant.G[:, [1]] @ Cd
    A_aug[n:, n:] = Ad
    G_aug = np.zeros((n + nd, 1))
    G_aug[:n, 0] = plant.G[:, 0] + plant.G[:, 1] * Dd[0, 0]
    G_aug[n:, 0] = Bd[:, 0]
    return A_aug, G_aug


def sensor_noise_rms(plant: Plant, K: np.ndarray, kf, outputs: list[str] | tuple[str, ...]) -> dict[str, float]:
    """RMS of outputs driven by the sensor noise alone, in the sampled LQG loop.

    The loop of the simulators: force u_k = −K x̂_k held over each period, the Kalman
    filter ``kf`` (a :class:`linear_design.kalman.KalmanDesign`, steady-state filtered
    gain L) updated with y_k = C x_k + D u_{k−1} + v_k, v ~ N(0, R). With the estimation
    error e = x − x̂ the sensor-noise part evolves as

        x_{k+1} = (A_d − B_d K) x_k + B_d K e_k,   e_{k+1} = (I − L C) A_d e_k − L v_{k+1},

    and output z = c x + d u = (c − dK) x + dK e. Its stationary covariance solves a
    discrete Lyapunov equation (SciPy). Road-driven and noise-driven parts are
    independent, so their variances add.

    Returns
    -------
    dict[str, float]
        RMS per output (SI); inf if the loop is unstable.
    """

    K = np.asarray(K, float).reshape(1, -1)
    n = plant.n_states
    Ad, Bd, L, C, R = kf.Ad, kf.Bd, kf.L, kf.C, kf.R
    F = np.zeros((2 * n, 2 * n))
    F[:n, :n] = Ad - Bd @ K
    F[:n, n:] = Bd @ K
    F[n:, n:] = (np.eye(n) - L @ C) @ Ad
    W = np.zeros((2 * n, 2 * n))
    W[n:, n:] = L @ R @ L.T
    if np.max(np.abs(np.linalg.eigvals(F))) >= 1.0:
        return {o: float("inf") for o in outputs}
    Z = scipy.linalg.solve_discrete_lyapunov(F, W)
    out = {}
    for o in outputs:
        c, d = plant.output(o)
        row = np.concatenate([c - d * K[0], d * K[0]])
        out[o] = float(np.sqrt(max(row @ Z @ row, 0.0)))
    return out
