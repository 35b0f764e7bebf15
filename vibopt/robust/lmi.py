"""The LMI route (cvxpy): bounded-real and H2 LMIs for norms and synthesis.

The only cvxpy importer of :mod:`vibopt.robust`. Clarabel is the default
solver, SCS selectable. Native cvxpy statuses map to :class:`~vibopt.status.Status`
through :data:`STATUS_MAP`; a solver exception becomes :class:`~vibopt.errors.SolverError`.
"""

from __future__ import annotations

import warnings
from typing import Any, Literal, NamedTuple

import cvxpy as cp
import numpy as np

from ..errors import InputError, SolverError
from ..status import Status
from ._plant import (
    Plant,
    check_assumptions,
    check_h2_feedthrough,
    normalise,
    partition,
    recover,
    unscale_time,
)
from ._ss import Matrix, Realization
from .result import IterationRecord, SynthesisResult, certify, failed

__all__ = ["STATUS_MAP", "hinf_norm_lmi", "h2_norm_lmi", "hinfsyn_lmi", "h2syn_lmi"]

STATUS_MAP: dict[str, Status] = {
    cp.OPTIMAL: Status.OPTIMAL,
    cp.OPTIMAL_INACCURATE: Status.SUBOPTIMAL,
    cp.INFEASIBLE: Status.INFEASIBLE,
    cp.INFEASIBLE_INACCURATE: Status.INFEASIBLE,
    cp.UNBOUNDED: Status.FAILED,
    cp.UNBOUNDED_INACCURATE: Status.FAILED,
    cp.USER_LIMIT: Status.SUBOPTIMAL,
    cp.SOLVER_ERROR: Status.FAILED,
}

_SOLVERS = {"clarabel": cp.CLARABEL, "scs": cp.SCS}
# SCS at its default 1e-4 leaves the reconstructed controller tens of percent above γ
_OPTIONS: dict[str, dict[str, Any]] = {
    "clarabel": {},
    "scs": {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 100_000},
}
_EPS = 1e-9


def _sym(block: Any) -> Any:
    """The symmetric part of a cvxpy matrix expression (so PSD constraints accept it)."""
    return 0.5 * (block + block.T)


def solve(problem: cp.Problem, solver: str) -> Status:
    """Solve `problem` with the named solver and return the mapped status.

    Raises
    ------
    InputError
        If `solver` is unknown.
    SolverError
        If cvxpy or the solver raises, naming the backend.
    """
    if solver not in _SOLVERS:
        raise InputError(f"solver must be one of {sorted(_SOLVERS)}, got {solver!r}")
    try:
        with warnings.catch_warnings():
            # cvxpy warns "Solution may be inaccurate"; the status (SUBOPTIMAL) says so.
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=_SOLVERS[solver], **_OPTIONS[solver])
    except cp.error.SolverError as exc:
        raise SolverError(f"cvxpy/{solver} failed: {exc}") from exc
    return STATUS_MAP.get(problem.status, Status.FAILED)


def _require(status: Status, what: str, problem: cp.Problem, solver: str) -> None:
    """Raise SolverError when an analysis LMI (always feasible for stable G) did not solve."""
    if not status.ok:
        raise SolverError(f"{what} LMI: cvxpy/{solver} returned status {problem.status!r}")


def hinf_norm_lmi(real: Realization, *, solver: Literal["clarabel", "scs"] = "clarabel") -> float:
    """H∞ norm by the bounded-real lemma (minimise γ over P ≻ 0).

    Parameters
    ----------
    real : Realization
        Stable, preferably scaled (A, B, C, D).
    solver : {"clarabel", "scs"}
        cvxpy solver.

    Returns
    -------
    float
        The minimal γ with [[AᵀP+PA, PB, Cᵀ], [BᵀP, −γI, Dᵀ], [C, D, −γI]] ≼ 0.

    Raises
    ------
    SolverError
        If the solver does not return an optimal (or inaccurate-optimal) point.
    """
    a, b, c, d = real
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    if n == 0:
        return float(np.linalg.norm(d, 2)) if d.size else 0.0
    x = cp.Variable((n, n), symmetric=True)
    gamma = cp.Variable()
    lmi = cp.bmat(
        [
            [a.T @ x + x @ a, x @ b, c.T],
            [b.T @ x, -gamma * np.eye(m), d.T],
            [c, d, -gamma * np.eye(p)],
        ]
    )
    cons = [x >> _EPS * np.eye(n), _sym(lmi) << 0]
    problem = cp.Problem(cp.Minimize(gamma), cons)
    _require(solve(problem, solver), "bounded-real", problem, solver)
    return float(gamma.value)


def h2_norm_lmi(real: Realization, *, solver: Literal["clarabel", "scs"] = "clarabel") -> float:
    """H2 norm by min trace Z s.t. AX + XAᵀ + BBᵀ ≼ 0 and [[Z, CX], [XCᵀ, X]] ≽ 0 (D = 0).

    Parameters
    ----------
    real : Realization
        Stable, strictly proper, preferably scaled.
    solver : {"clarabel", "scs"}
        cvxpy solver.

    Returns
    -------
    float
        √(min trace Z).

    Raises
    ------
    SolverError
        If the solver does not return an optimal (or inaccurate-optimal) point.
    """
    a, b, c, _ = real
    n, p = a.shape[0], c.shape[0]
    x = cp.Variable((n, n), symmetric=True)
    z = cp.Variable((p, p), symmetric=True)
    cons = [
        _sym(a @ x + x @ a.T + b @ b.T) << 0,
        _sym(cp.bmat([[z, c @ x], [x @ c.T, x]])) >> 0,
    ]
    problem = cp.Problem(cp.Minimize(cp.trace(z)), cons)
    _require(solve(problem, solver), "H2", problem, solver)
    return float(np.sqrt(max(float(problem.value), 0.0)))


class _Vars(NamedTuple):
    """Scherer–Gahinet–Chilali (1997) change-of-variables unknowns."""

    x: Any
    y: Any
    ah: Any
    bh: Any
    ch: Any
    dh: Any


def _new_vars(n: int, nmeas: int, ncon: int) -> _Vars:
    return _Vars(
        cp.Variable((n, n), symmetric=True),
        cp.Variable((n, n), symmetric=True),
        cp.Variable((n, n)),
        cp.Variable((n, nmeas)),
        cp.Variable((ncon, n)),
        cp.Variable((ncon, nmeas)),
    )


def _closed_loop_blocks(plant: Plant, v: _Vars) -> tuple[Any, Any, Any, Any]:
    """The closed-loop (𝒜, ℬ, 𝒞, 𝒟) after the change of variables (linear in the unknowns; D22 = 0)."""
    a, b1, b2, c1, c2, d11, d12, d21, _ = plant.blocks()
    acl = cp.bmat([[a @ v.x + b2 @ v.ch, a + b2 @ v.dh @ c2], [v.ah, v.y @ a + v.bh @ c2]])
    bcl = cp.vstack([b1 + b2 @ v.dh @ d21, v.y @ b1 + v.bh @ d21])
    ccl = cp.hstack([c1 @ v.x + d12 @ v.ch, c1 + d12 @ v.dh @ c2])
    dcl = d11 + d12 @ v.dh @ d21
    return acl, bcl, ccl, dcl


def _coupling(v: _Vars, n: int) -> Any:
    """[[X, I], [I, Y]] ≻ 0 (with a margin)."""
    return _sym(cp.bmat([[v.x, np.eye(n)], [np.eye(n), v.y]])) >> _EPS * np.eye(2 * n)


def _reconstruct(plant: Plant, x: Matrix, y: Matrix, ah: Matrix, bh: Matrix, ch: Matrix, dh: Matrix) -> Realization:
    """Controller from the change of variables with M = I, N = I − YX (so M Nᵀ = I − XY)."""
    a, _, b2, _, c2, _, _, _, _ = plant.blocks()
    n_mat = np.eye(a.shape[0]) - y @ x
    dk = dh
    ck = ch - dk @ c2 @ x
    bk = np.linalg.solve(n_mat, bh - y @ b2 @ dk)
    ak = np.linalg.solve(n_mat, ah - n_mat @ bk @ c2 @ x - y @ b2 @ ck - y @ (a + b2 @ dk @ c2) @ x)
    return Realization(ak, bk, ck, dk)


def _hinf_constraints(plant: Plant, v: _Vars, gamma: Any) -> list[Any]:
    acl, bcl, ccl, dcl = _closed_loop_blocks(plant, v)
    nw, nz = plant.nw, plant.nz
    big = cp.bmat(
        [
            [acl + acl.T, bcl, ccl.T],
            [bcl.T, -gamma * np.eye(nw), dcl.T],
            [ccl, dcl, -gamma * np.eye(nz)],
        ]
    )
    return [_coupling(v, plant.real.a.shape[0]), _sym(big) << -_EPS * np.eye(big.shape[0])]


def _values(v: _Vars) -> tuple[Matrix, ...]:
    return tuple(np.asarray(m.value, dtype=np.float64) for m in v)


def hinfsyn_lmi(
    p_sys: Any, nmeas: int, ncon: int, *, solver: Literal["clarabel", "scs"] = "clarabel"
) -> SynthesisResult:
    """H∞ synthesis by the bounded-real LMIs: minimise γ, reconstruct K (see :func:`vibopt.robust.hinfsyn`)."""
    plant = partition(p_sys, nmeas, ncon)
    check_assumptions(plant, orthogonal_d=True)
    norm = normalise(plant)
    v = _new_vars(plant.real.a.shape[0], nmeas, ncon)
    gamma = cp.Variable()
    problem = cp.Problem(cp.Minimize(gamma), _hinf_constraints(norm.plant, v, gamma))
    status = solve(problem, solver)
    level = float(gamma.value) if status.ok else float("nan")
    rows = (IterationRecord(level, status.ok, problem.status),)
    if not status.ok:
        return failed(p_sys, plant, method="hinf", route="lmi", iterations=rows)
    k = unscale_time(recover(norm, _reconstruct(norm.plant, *_values(v))), plant.omega0)
    return certify(
        p_sys, plant, k, method="hinf", route="lmi", iterations=rows, bound=level, status=status
    )


def h2syn_lmi(
    p_sys: Any, nmeas: int, ncon: int, *, solver: Literal["clarabel", "scs"] = "clarabel"
) -> SynthesisResult:
    """H2 synthesis by the SGC (1997) H2 LMIs (see :func:`vibopt.robust.h2syn`)."""
    plant = partition(p_sys, nmeas, ncon)
    check_assumptions(plant, orthogonal_d=False)
    check_h2_feedthrough(plant)
    norm = normalise(plant)
    n, nz = plant.real.a.shape[0], plant.nz
    v = _new_vars(n, nmeas, ncon)
    z = cp.Variable((nz, nz), symmetric=True)
    acl, bcl, ccl, _ = _closed_loop_blocks(norm.plant, v)
    lyap = cp.bmat([[acl + acl.T, bcl], [bcl.T, -np.eye(plant.nw)]])
    energy = cp.bmat([[v.x, np.eye(n), ccl[:, :n].T], [np.eye(n), v.y, ccl[:, n:].T], [ccl[:, :n], ccl[:, n:], z]])
    cons = [_sym(lyap) << -_EPS * np.eye(lyap.shape[0]), _sym(energy) >> _EPS * np.eye(energy.shape[0]), v.dh == 0]  # D11 = 0, so 𝒟 = 0 ⇔ D̂ = 0
    problem = cp.Problem(cp.Minimize(cp.trace(z)), cons)
    status = solve(problem, solver)
    # the LMI lives in scaled time s̃ = s/ω₀, where ‖G̃‖₂ = ‖G‖₂/√ω₀
    level = float(np.sqrt(max(problem.value, 0.0) * plant.omega0)) if status.ok else float("nan")
    rows = (IterationRecord(level, status.ok, problem.status),)
    if not status.ok:
        return failed(p_sys, plant, method="h2", route="lmi", iterations=rows)
    x, y, ah, bh, ch, dh = _values(v)
    k0 = _reconstruct(norm.plant, x, y, ah, bh, ch, np.zeros_like(dh))  # exact D̂ = 0
    k = unscale_time(recover(norm, k0), plant.omega0)
    return certify(
        p_sys, plant, k, method="h2", route="lmi", iterations=rows, bound=rows[0].gamma, status=status
    )
