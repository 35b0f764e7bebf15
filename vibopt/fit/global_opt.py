"""Global optimisation of the pole locations (thesis 5.3.5, Eqn. 5.20) by variable projection.

The poles (ωₖ, ζₖ of the complex modes, pᵣ of the real poles) are the outer
variables of :func:`scipy.optimize.least_squares`; for each pole set the
residues and direct terms are the inner linear LS (Eqn. 5.19), projected
out (Golub & Pereyra), with the exact Golub–Pereyra Jacobian.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import solve_triangular
from scipy.optimize import least_squares

from .._blas import limit_blas_threads
from .._validate import freq_grid
from ..errors import InputError
from ..modal import ModalModel
from ..status import Status
from .ls import mode_columns, power_columns, real_pole_columns

__all__ = ["GlobalOptFit", "optimise_poles"]

_ZETA_BOUNDS = (1e-7, 0.999)


@dataclass(frozen=True, slots=True)
class GlobalOptFit:
    """Result of the pole optimisation.

    Attributes
    ----------
    model : ModalModel
        The model with optimised poles and their LS residues.
    rms_before, rms_after : float
        RMS complex error over the lines before and after, in the FRF's unit.
    n_eval : int
        Objective evaluations used.
    status : Status
        OPTIMAL when a tolerance was met, SUBOPTIMAL at the evaluation limit.

    Examples
    --------
    >>> f = np.linspace(20.0, 80.0, 600)
    >>> m = ModalModel(fn_hz=[50.0], zeta=[0.02], alpha=[1e4], beta=[2.0])
    >>> fit = optimise_poles(f, m.evaluate(f).resp, m)
    >>> fit.rms_after < 1e-9, fit.status.value
    (True, 'optimal')
    """

    model: ModalModel
    rms_before: float
    rms_after: float
    n_eval: int
    status: Status


def _chol_qr(a: NDArray[np.float64], shift: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """One Cholesky QR pass: R = chol(AᵀA + shift·I), Q = A R⁻¹."""
    r = np.linalg.cholesky(a.T @ a + shift * np.eye(a.shape[1])).T
    return solve_triangular(r, a.T, trans="T").T, r


def _orthonormalise(a: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Thin QR of a tall matrix by Cholesky QR2, or shifted Cholesky QR3 when that breaks down.

    Only matrix products and small Cholesky factorisations touch the tall
    matrix, which stays fast on a loaded machine where LAPACK's threaded
    Householder QR does not. CholeskyQR2 is orthogonal to working precision
    for cond(a) < 1e7; beyond, the shifted first pass of Fukaya et al.
    (2020) makes the factorisation succeed up to cond(a) ≈ 1e15.
    """
    try:
        q, r = _chol_qr(a)
        passes = 1
    except np.linalg.LinAlgError:
        m, n = a.shape
        shift = 11.0 * (m * n + n * (n + 1)) * np.finfo(float).eps * float(np.sum(a * a))
        q, r = _chol_qr(a, shift)
        passes = 2
    for _ in range(passes):
        q, r2 = _chol_qr(q)
        r = r2 @ r
    return q, r


@dataclass(frozen=True, slots=True)
class _Problem:
    """The fixed data of one variable-projection problem (ω in rad/s)."""

    omega: NDArray[np.float64]
    y: NDArray[np.float64]  # weighted, real-stacked measurement
    weights: NDArray[np.float64]
    n_modes: int
    n_direct: int
    x_start: NDArray[np.float64]  # all pole variables; those not in `free` stay here
    free: NDArray[np.bool_]
    cache: dict = dataclasses.field(default_factory=dict)  # last x → inner() (residual, then jacobian)

    def columns(self, x: NDArray[np.float64]) -> NDArray[np.complex128]:
        k = self.n_modes
        wn, zeta, p = np.exp(x[:k]), x[k : 2 * k], np.exp(x[2 * k :])
        return np.hstack([mode_columns(self.omega, wn, zeta), real_pole_columns(self.omega, p),
                          power_columns(self.omega, tuple(range(self.n_direct)))])  # fmt: skip

    def stack(self, z: NDArray[np.complex128]) -> NDArray[np.float64]:
        zw = self.weights.reshape((-1,) + (1,) * (z.ndim - 1)) * z
        return np.concatenate([zw.real, zw.imag])

    def inner(self, x: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Return (Q, R, coefficients, column scales) of the inner LS at x (cached for the last x)."""
        key = x.tobytes()
        if key not in self.cache:
            self.cache.clear()
            self.cache[key] = self._inner(x)
        return self.cache[key]

    def _inner(self, x: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        a = self.stack(self.columns(x))
        col = np.linalg.norm(a, axis=0)
        col[col == 0] = 1.0
        q, r = _orthonormalise(a / col)
        return q, r, solve_triangular(r, q.T @ self.y) / col, col

    def expand(self, x_free: NDArray[np.float64]) -> NDArray[np.float64]:
        x = self.x_start.copy()
        x[self.free] = x_free
        return x

    def residual(self, x_free: NDArray[np.float64]) -> NDArray[np.float64]:
        q = self.inner(self.expand(x_free))[0]
        return self.y - q @ (q.T @ self.y)

    def jacobian(self, x_free: NDArray[np.float64]) -> NDArray[np.float64]:
        """Golub–Pereyra VarPro Jacobian −P⊥ (∂Φ/∂x) c − (Φ⁺)ᵀ (∂Φ/∂x)ᵀ r over the free variables."""
        x = self.expand(x_free)
        q, r_tri, c, col = self.inner(x)
        k = self.n_modes
        wn, zeta, p = np.exp(x[:k]), x[k : 2 * k], np.exp(x[2 * k :])
        w, s = self.omega[:, None], 1j * self.omega[:, None]
        g_d = mode_columns(self.omega, wn, zeta)[:, 0::2]
        dg = np.hstack([-(g_d**2) * wn * (2 * wn + 2j * zeta * w), -(g_d**2) * 2j * wn * w])
        dp = -p / (s + p) ** 2
        num = np.tile(c[0 : 2 * k : 2] + c[1 : 2 * k : 2] * s, 2)
        d = self.stack(np.hstack([num * dg, c[2 * k : 2 * k + p.size] * dp])[:, self.free])
        res = self.y - q @ (q.T @ self.y)
        n = self.omega.size
        res_w = self.weights * (res[:n] - 1j * res[n:])  # conj of the complex residual, weighted
        e = np.zeros((c.size, 2 * k + p.size))
        idx = np.arange(2 * k)
        e[2 * (idx % k), idx] = (res_w @ dg).real
        e[2 * (idx % k) + 1, idx] = (res_w @ (s * dg)).real
        e[2 * k + np.arange(p.size), 2 * k + np.arange(p.size)] = (res_w @ dp).real
        proj = q.T @ d - solve_triangular(r_tri, e[:, self.free] / col[:, None], trans="T")
        return q @ proj - d


def _start(model: ModalModel) -> tuple[NDArray, NDArray, NDArray]:
    x0 = np.concatenate([np.log(model.omega_rad_s), model.zeta, np.log(2 * np.pi * model.real_pole_hz)])
    k = model.n_modes
    lo = np.concatenate([x0[:k] - np.log(1.5), np.full(k, _ZETA_BOUNDS[0]), x0[2 * k :] - np.log(10.0)])
    hi = np.concatenate([x0[:k] + np.log(1.5), np.full(k, _ZETA_BOUNDS[1]), x0[2 * k :] + np.log(10.0)])
    return np.clip(x0, lo, hi), lo, hi


def optimise_poles(
    freq_hz: ArrayLike,
    resp: ArrayLike,
    model: ModalModel,
    *,
    weights: ArrayLike | None = None,
    max_nfev: int = 100,
    max_free_zeta: float = 0.5,
    ftol: float = 1e-4,
) -> GlobalOptFit:
    """Move all poles of `model` to minimise the RMS error, residues solved inside (Eqn. 5.20).

    Parameters
    ----------
    freq_hz : array_like of float, shape (n_freq,)
        Lines in Hz.
    resp : array_like of complex, shape (n_freq,)
        Measured FRF on those lines, in ``model.unit``.
    model : ModalModel
        Start model; its poles are moved (ωₖ within a factor 1.5, ζₖ in
        (0, 1), pᵣ within a factor 10) and its residues and direct terms
        (at least δ₀) re-solved.
    weights : array_like of float, shape (n_freq,), optional
        Weight per line. Default 1.
    max_nfev : int, optional
        Evaluation limit of the outer solver. Default 100.
    max_free_zeta : float, optional
        Modes damped more than this keep their poles (their residues are
        still re-solved): heavily damped remainder terms only shape the
        background and, being nearly collinear, slow the search. Default 0.5.
    ftol : float, optional
        Stop when a step lowers the sum of squares by less than this
        fraction. Default 1e-4: on noisy data the sum of squares of n_freq
        lines fluctuates by sqrt(1/n_freq) relative (1e-2 for 6400 lines),
        so smaller decreases only fit the noise; on exact data the cost
        falls by large fractions until `xtol`/`gtol` (1e-8, 1e-10) stop it.

    Returns
    -------
    GlobalOptFit
        The optimised model and the RMS before and after.

    Raises
    ------
    InputError
        If the shapes disagree, `ftol` is not in (0, 1), or there are fewer
        real equations than unknowns.

    Notes
    -----
    The outer variables are log ωₖ, ζₖ and log pᵣ; the residual is the
    projection of the weighted measurement off the span of the model's
    columns (variable projection), so only the poles are iterated. BLAS
    runs single-threaded inside (threadpoolctl).

    Examples
    --------
    >>> f = np.linspace(20.0, 80.0, 600)
    >>> true = ModalModel(fn_hz=[50.0], zeta=[0.02], alpha=[1e4], beta=[2.0], direct=[0.01])
    >>> start = ModalModel(fn_hz=[50.5], zeta=[0.03], alpha=[1e4], beta=[2.0])
    >>> fit = optimise_poles(f, true.evaluate(f).resp, start)
    >>> round(float(fit.model.fn_hz[0]), 9), round(float(fit.model.zeta[0]), 9)
    (50.0, 0.02)
    """
    f = freq_grid(freq_hz)
    h = np.asarray(resp, dtype=np.complex128)
    if h.shape != f.shape:
        raise InputError(f"resp has shape {h.shape} but freq_hz has {f.shape}")
    n_direct = max(model.direct.size, 1)
    w = np.ones(f.size) if weights is None else np.asarray(weights, dtype=np.float64)
    if 2 * f.size < 2 * model.n_modes * 2 + model.n_real * 2 + n_direct:
        raise InputError(f"{f.size} lines are too few to optimise {model.n_states} poles")
    x0, lo, hi = _start(model)
    free = np.concatenate([np.tile(model.zeta <= max_free_zeta, 2), np.ones(model.n_real, dtype=bool)])
    y = np.concatenate([(w * h).real, (w * h).imag])
    prob = _Problem(2 * np.pi * f, y, w, model.n_modes, n_direct, x0, free)
    rms0 = float(np.linalg.norm(prob.residual(x0[free])) / np.sqrt(f.size))
    if not 0.0 < ftol < 1.0:
        raise InputError(f"ftol must lie in (0, 1), got {ftol!r}")
    with limit_blas_threads():
        sol = least_squares(prob.residual, x0[free], jac=prob.jacobian, bounds=(lo[free], hi[free]),
                            x_scale="jac", ftol=ftol, xtol=1e-8, gtol=1e-10, max_nfev=max_nfev)  # fmt: skip
    x = prob.expand(sol.x)
    c = prob.inner(x)[2]
    k = model.n_modes
    out = dataclasses.replace(
        model,
        fn_hz=np.exp(x[:k]) / (2 * np.pi),
        zeta=x[k : 2 * k],
        alpha=c[0 : 2 * k : 2],
        beta=c[1 : 2 * k : 2],
        real_pole_hz=np.exp(x[2 * k :]) / (2 * np.pi),
        real_residue=c[2 * k : 2 * k + model.n_real],
        direct=c[2 * k + model.n_real :],
    )
    rms1 = float(np.linalg.norm(sol.fun) / np.sqrt(f.size))
    status = Status.OPTIMAL if sol.status > 0 else Status.SUBOPTIMAL
    return GlobalOptFit(out, rms0, rms1, int(sol.nfev), status)
