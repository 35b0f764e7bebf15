"""BLAS thread limits around the small dense solves vibopt does (threadpoolctl)."""

from __future__ import annotations

from threadpoolctl import threadpool_limits

__all__ = ["limit_blas_threads"]


def limit_blas_threads() -> threadpool_limits:
    """Return a context manager that runs BLAS/LAPACK on one thread inside it.

    Returns
    -------
    threadpoolctl.threadpool_limits
        ``threadpool_limits(limits=1, user_api="blas")``.

    Notes
    -----
    vibopt's products are small or tall and thin (n_lines × a few hundred
    columns): threaded BLAS gains little on them and, on a loaded 2-core
    machine, loses several-fold (the pole optimisation of production_box took
    71 s with two OpenBLAS threads on a shared 2-core box, 12 s with one).

    Examples
    --------
    >>> import numpy as np
    >>> with limit_blas_threads():
    ...     float(np.ones((3, 2)).T @ np.ones(3) @ np.ones(2))
    6.0
    """
    return threadpool_limits(limits=1, user_api="blas")
