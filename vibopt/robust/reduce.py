"""Controller reduction (square-root balanced truncation) and Tustin discretisation.

Thesis 7.3.2: "The model-based controllers are reduced to a 4th order
controller ... Balanced truncation method is used ... Sampling time is set to
be 4 kHz."
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from numpy.typing import NDArray

from ..errors import InputError
from .._validate import frozen
from ._ss import Realization, matrices, scaled, time_scale, to_statespace

__all__ = ["ReductionResult", "balanced_truncation", "discretize"]


@dataclass(frozen=True, slots=True)
class ReductionResult:
    """A reduced controller with its Hankel singular values and error bound.

    Parameters
    ----------
    system : control.StateSpace
        The reduced system (continuous time).
    hankel_sv : ndarray of float, shape (n_stable,)
        Hankel singular values of the stable part, descending, read-only.
    error_bound : float
        2 Σ of the discarded Hankel singular values: ‖G − G_r‖∞ ≤ error_bound.
    method : {"truncate", "matchdc"}
        The variant used.
    n_unstable : int
        Unstable poles kept unchanged (they are never truncated).
    """

    system: control.StateSpace
    hankel_sv: NDArray[np.float64]
    error_bound: float
    method: Literal["truncate", "matchdc"]
    n_unstable: int


def _split(real: Realization) -> tuple[Realization, Realization]:
    """Additive decomposition G = G_stable + G_unstable (ordered Schur form + Sylvester)."""
    a, b, c, d = real
    t, z, n_s = la.schur(a, output="real", sort="lhp")
    b_t, c_t = z.T @ b, c @ z
    a11, a12, a22 = t[:n_s, :n_s], t[:n_s, n_s:], t[n_s:, n_s:]
    x = la.solve_sylvester(a11, -a22, -a12)  # decouples: [[I, X], [0, I]]
    b1 = b_t[:n_s] - x @ b_t[n_s:]
    c2 = c_t[:, n_s:] + c_t[:, :n_s] @ x
    return Realization(a11, b1, c_t[:, :n_s], d), Realization(a22, b_t[n_s:], c2, np.zeros_like(d))


def _psd_factor(gram: NDArray[np.float64]) -> NDArray[np.float64]:
    w, v = la.eigh(0.5 * (gram + gram.T))
    return v * np.sqrt(np.clip(w, 0.0, None))[None, :]


def _balanced_stable(real: Realization, order: int, method: str) -> tuple[Realization, NDArray[np.float64]]:
    """Square-root balanced truncation (or singular perturbation) of a stable realisation."""
    a, b, c, d = real
    lc = _psd_factor(la.solve_continuous_lyapunov(a, -b @ b.T))
    lo = _psd_factor(la.solve_continuous_lyapunov(a.T, -c.T @ c))
    u, hsv, vt = la.svd(lo.T @ lc)
    keep = order if method == "truncate" else int(np.count_nonzero(hsv > 1e-14 * hsv[0]))
    s_half = 1.0 / np.sqrt(hsv[:keep])
    t = lc @ vt[:keep].T * s_half[None, :]
    ti = (s_half[:, None] * u[:, :keep].T) @ lo.T
    ab, bb, cb = ti @ a @ t, ti @ b, c @ t
    if method == "truncate":
        return Realization(ab, bb, cb, d), hsv
    # match DC: residualise the states order..keep (singular perturbation)
    a11, a12, a21, a22 = ab[:order, :order], ab[:order, order:], ab[order:, :order], ab[order:, order:]
    a22i_a21, a22i_b2 = np.linalg.solve(a22, a21), np.linalg.solve(a22, bb[order:])
    return (
        Realization(
            a11 - a12 @ a22i_a21,
            bb[:order] - a12 @ a22i_b2,
            cb[:, :order] - cb[:, order:] @ a22i_a21,
            d - cb[:, order:] @ a22i_b2,
        ),
        hsv,
    )


def balanced_truncation(
    sys: Any, order: int, *, method: Literal["truncate", "matchdc"] = "truncate"
) -> ReductionResult:
    """Reduce a system to `order` states by square-root balanced truncation.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous-time system (e.g. a synthesised controller); unstable poles
        are kept and only the stable part is reduced.
    order : int
        Number of states to keep, ≥ the number of unstable poles and ≤ the order.
    method : {"truncate", "matchdc"}, optional
        ``"truncate"`` (default, python-control's ``balred`` default): drop the
        weak balanced states, exact at ω = ∞. ``"matchdc"`` (MATLAB
        ``balred``'s default): singular perturbation, exact at DC.

    Returns
    -------
    ReductionResult

    Raises
    ------
    InputError
        If `order` is out of range, `method` is unknown, or `sys` is invalid.

    Notes
    -----
    Gramians from SciPy's Lyapunov solver on a time-scaled, balanced
    realisation (Hankel singular values are invariant under time scaling);
    T = L_c V₁ Σ₁^(−½), T⁻¹ = Σ₁^(−½) U₁ᵀ L_oᵀ from the SVD L_oᵀL_c = UΣVᵀ.
    Error bound ‖G − G_r‖∞ ≤ 2 Σ_{i>r} σ_i for both variants (thesis 7.3.2, [34]).

    Examples
    --------
    >>> import control
    >>> g = control.ss(control.tf([1.0], [1.0, 1.0]) * control.tf([1.0], [0.01, 1.0]))
    >>> r = balanced_truncation(g, 1)
    >>> r.system.nstates, bool(r.error_bound < 0.05)
    (1, True)
    """
    if method not in ("truncate", "matchdc"):
        raise InputError(f"method must be 'truncate' or 'matchdc', got {method!r}")
    real = matrices(sys)
    omega0 = time_scale(real.a)
    stable, unstable = _split(scaled(real, omega0))
    n_u = unstable.a.shape[0]
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not n_u <= order <= real.a.shape[0]:
        raise InputError(
            f"order must be an integer in [{n_u}, {real.a.shape[0]}] (the unstable poles are kept), "
            f"got {order!r}"
        )
    red, hsv = _balanced_stable(stable, int(order) - n_u, method)
    a = la.block_diag(red.a, unstable.a) * omega0
    b = np.vstack([red.b, unstable.b]) * omega0
    c = np.hstack([red.c, unstable.c])
    bound = 2.0 * float(np.sum(hsv[int(order) - n_u :]))
    return ReductionResult(to_statespace(Realization(a, b, c, red.d)), frozen(hsv.copy()), bound, method, n_u)


def discretize(sys: Any, sample_rate_hz: float, *, prewarp_hz: float | None = None) -> control.StateSpace:
    """Tustin (bilinear) discretisation with optional pre-warping.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous-time system.
    sample_rate_hz : float
        Sample rate in Hz (thesis 7.3.2: 4000), > 0.
    prewarp_hz : float, optional
        Frequency in Hz where the discrete response equals the continuous
        one exactly; below the Nyquist frequency. Default: none (plain Tustin).

    Returns
    -------
    control.StateSpace
        Discrete system with ``dt = 1/sample_rate_hz``.

    Raises
    ------
    InputError
        If a rate or frequency is invalid.

    Notes
    -----
    s = c (z − 1)/(z + 1) with c = 2/T, or c = ω_p / tan(ω_p T/2) when
    pre-warped: the same as plain Tustin with the effective step 2/c.

    Examples
    --------
    >>> import cmath, control
    >>> kd = discretize(control.tf([100.0], [1.0, 100.0]), 4000.0, prewarp_hz=50.0)
    >>> w = 2 * cmath.pi * 50.0
    >>> bool(abs(kd(cmath.exp(1j * w / 4000.0)) - 100 / (1j * w + 100)) < 1e-12)
    True
    """
    fs = float(sample_rate_hz)
    if not math.isfinite(fs) or fs <= 0.0:
        raise InputError(f"sample_rate_hz must be a finite number > 0, got {sample_rate_hz!r}")
    dt = 1.0 / fs
    c = 2.0 / dt
    if prewarp_hz is not None:
        fp = float(prewarp_hz)
        if not 0.0 < fp < fs / 2.0:
            raise InputError(f"prewarp_hz must be in (0, {fs / 2.0}) Hz (below Nyquist), got {prewarp_hz!r}")
        wp = 2.0 * math.pi * fp
        c = wp / math.tan(wp * dt / 2.0)
    real = matrices(sys)
    ad, bd, cd, dd, _ = sig.cont2discrete(tuple(real), 2.0 / c, method="bilinear")
    return control.ss(ad, bd, cd, dd, dt)
