"""Shared pieces of the benchmark scripts: the header, timing, peak memory and the table.

Every ``benchmarks/bench_<part>.py`` prints one table headed by
:func:`header` (package, solver and BLAS versions, CPU), times each
configuration N times with ``time.perf_counter`` (:func:`time_runs`: min and
median), and measures peak traced memory in a separate, untimed run
(:func:`peak_memory_mib`). Import it from a script in this folder with
``from _harness import ...`` (the script's folder is on ``sys.path``).
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import platform
import statistics
import time
import tracemalloc
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["header", "peak_memory_mib", "print_table", "time_runs"]

_PACKAGES = ("vibopt", "numpy", "scipy", "control", "casadi", "cvxpy", "clarabel", "slycot")


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "-"


def _blas() -> str:
    """BLAS name, version and build configuration as NumPy reports them."""
    try:
        cfg = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
    except (TypeError, KeyError):  # NumPy < 1.26 has no mode="dicts"
        return "unknown"
    build = cfg.get("openblas configuration", "").strip()
    return f"{cfg.get('name', '?')} {cfg.get('version', '?')} ({build})"


def _cpu() -> str:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            model = next(
                (ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), model
            )
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} logical CPUs"


def header(title: str) -> list[str]:
    """The header lines of a benchmark table.

    Parameters
    ----------
    title : str
        What the benchmark measures (one line).

    Returns
    -------
    list of str
        The title, Python and package versions, the BLAS NumPy uses and the CPU.
    """
    versions = ", ".join(f"{name} {_version(name)}" for name in _PACKAGES)
    threads = ", ".join(
        f"{k}={os.environ[k]}"
        for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
        if k in os.environ
    )
    return [
        title,
        f"python {platform.python_version()} ({platform.python_implementation()}); {versions}",
        f"BLAS: {_blas()}" + (f"; {threads}" if threads else ""),
        f"CPU: {_cpu()}",
    ]


def time_runs(fn: Callable[[], Any], repeat: int) -> tuple[float, float, Any]:
    """Run `fn` `repeat` times; return (min seconds, median seconds, the last result).

    Parameters
    ----------
    fn : callable
        The timed work, without arguments (set-up belongs outside it).
    repeat : int
        Number of runs, >= 1.

    Returns
    -------
    (float, float, object)
    """
    times, result = [], None
    for _ in range(max(1, int(repeat))):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), result


def peak_memory_mib(fn: Callable[[], Any]) -> tuple[float, Any]:
    """Peak memory traced by ``tracemalloc`` (NumPy arrays included) during one run of `fn`, in MiB.

    Parameters
    ----------
    fn : callable
        The work, without arguments. Run once, untimed (tracing slows it).

    Returns
    -------
    (float, object)
        Peak MiB above the memory in use before the run, and fn's result.
    """
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        result = fn()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return (peak - base) / 2**20, result


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "-" if math.isnan(value) else f"{value:.3g}"
    return str(value)


def print_table(
    lines: Sequence[str], columns: Sequence[str], rows: Sequence[Sequence[Any]]
) -> None:
    """Print the header lines and an aligned table.

    Parameters
    ----------
    lines : sequence of str
        From :func:`header` (and any notes).
    columns : sequence of str
        Column names.
    rows : sequence of sequences
        One value per column; floats are printed with 3 significant digits,
        NaN as ``-``, booleans as yes/no.
    """
    cells = [list(columns)] + [[_cell(v) for v in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    for line in lines:
        print(f"# {line}")
    for k, row in enumerate(cells):
        print("  ".join(c.rjust(w) for c, w in zip(row, widths)))
        if k == 0:
            print("  ".join("-" * w for w in widths))
