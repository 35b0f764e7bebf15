"""The ``vibopt`` command.

Every sub-command prints its result on stdout (one JSON object with
``--json``), and reports bad input as one line on stderr with a non-zero exit
status, never a traceback. Exit status: 0 success, 2 bad input (as argparse),
3 a solver or result that is not OK, 1 an unexpected backend failure.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from . import __version__
from .errors import InputError, VibOptError
from .frf import FRF, find_peaks

__all__ = ["main"]

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_INPUT = 2
EXIT_NOT_OK = 3


def _emit_json(obj: dict[str, Any]) -> None:
    print(json.dumps(obj, indent=None, allow_nan=False, default=_json_default))


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# --------------------------------------------------------------------------- frf
def _frf_summary(frf: FRF, n_peaks: int) -> dict[str, Any]:
    channel = frf if frf.resp.ndim == 1 else FRF(frf.freq_hz, frf.resp.reshape(-1, frf.n_freq)[0])
    peaks = find_peaks(channel, n_peaks)
    return {
        "n_lines": frf.n_freq,
        "freq_min_hz": float(frf.freq_hz[0]),
        "freq_max_hz": float(frf.freq_hz[-1]),
        "unit": frf.unit,
        "peaks_hz": [round(float(p), 6) for p in peaks],
    }


def _cmd_frf_info(args: argparse.Namespace) -> int:
    from .io import read_frf

    frf = read_frf(args.path, unit=args.unit)
    info = _frf_summary(frf, args.peaks)
    if args.json:
        _emit_json(info)
        return EXIT_OK
    print(f"file        {args.path}")
    print(f"lines       {info['n_lines']}")
    print(f"range       {info['freq_min_hz']:g} – {info['freq_max_hz']:g} Hz")
    print(f"unit        {info['unit']} ({frf.quantity})")
    if frf.resp.ndim > 1:
        print(f"channels    {frf.resp.shape[:-1]} (peaks from the first)")
    idx = np.searchsorted(frf.freq_hz, info["peaks_hz"])
    idx = np.clip(idx, 0, frf.n_freq - 1)
    mags = np.abs(frf.resp.reshape(-1, frf.n_freq)[0][idx])
    print("peaks       " + ", ".join(f"{p:.3f} Hz ({m:.4g})" for p, m in zip(info["peaks_hz"], mags)))
    return EXIT_OK


# ---------------------------------------------------------------------- problems
def _cmd_problems(args: argparse.Namespace) -> int:
    from .problems import export_problem, list_problems, load_problem

    if args.action is None:
        rows = list_problems()
        width = max(len(name) for name, _ in rows)
        for name, desc in rows:
            print(f"{name:<{width}}  {desc}")
        return EXIT_OK
    if args.action == "export":
        if not args.name or not args.dir:
            raise InputError("usage: vibopt problems export NAME DIR")
        problem = load_problem(args.name)
        path = export_problem(problem, args.dir, overwrite=args.overwrite)
        print(f"wrote problem {problem.name!r} to {path}")
        return EXIT_OK
    raise InputError(f"unknown action {args.action!r}; use 'vibopt problems' or 'vibopt problems export'")


# -------------------------------------------------------------------------- demo
def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    return run_demo(problem_name=args.problem, out_dir=Path(args.out), echo=print)


# ------------------------------------------------------------------------ parser
def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vibopt",
        description="Commission active vibration damping from measured FRFs (thesis method and beyond).",
    )
    parser.add_argument("--version", action="version", version=f"vibopt {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("problems", help="list the built-in thesis problems, or export one to files")
    p.add_argument("action", nargs="?", choices=["export"], help="export NAME DIR")
    p.add_argument("name", nargs="?", help="problem name (see 'vibopt problems')")
    p.add_argument("dir", nargs="?", help="target folder (must be empty or absent)")
    p.add_argument("--overwrite", action="store_true", help="allow a non-empty target folder")
    p.set_defaults(func=_cmd_problems)

    p = sub.add_parser("frf", help="inspect FRF files")
    frf_sub = p.add_subparsers(dest="frf_command", metavar="ACTION", required=True)
    q = frf_sub.add_parser("info", help="lines, range, unit and main peaks of an FRF file")
    q.add_argument("path", help="CSV, NPZ or UFF58 file")
    q.add_argument("--unit", help="unit to assume when the file does not record one (e.g. m/N)")
    q.add_argument("--peaks", type=int, default=5, help="number of peaks to list (default 5)")
    q.add_argument("--json", action="store_true", help="print one JSON object")
    q.set_defaults(func=_cmd_frf_info)

    p = sub.add_parser("demo", help="run the main job on a built-in problem and write a report folder")
    p.add_argument("--problem", default="flexure", help="problem name (default flexure)")
    p.add_argument("--out", default="vibopt-demo", help="output folder (default ./vibopt-demo)")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``vibopt`` command line; return the exit status."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_OK
    try:
        return func(args)
    except InputError as exc:
        print(f"vibopt: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except VibOptError as exc:
        print(f"vibopt: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
