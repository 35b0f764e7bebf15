"""Modal curve fitting (thesis chapter 5): the pipeline, its steps and a baseline fitter.

:func:`fit_modal` runs the whole pipeline; each step is also a function of
its own (:func:`select_peaks`, :func:`select_bands`, :func:`pole_ls`,
:func:`residue_ls`, :func:`fit_remainder`, :func:`optimise_poles`); :func:`fit_lscf`
is the LSCF baseline with its stabilisation diagram. The ``vibopt fit`` command lives in
:mod:`vibopt.fit.command`.
"""

from __future__ import annotations

from .bands import BandSelection, circle_fit, select_bands
from .baseline import BaselineFit, StabilisationDiagram, fit_lscf, lscf_poles, stabilisation_diagram
from .global_opt import GlobalOptFit, optimise_poles
from .ls import LinearFit, PoleEstimate, ResidueFit, pole_ls, residue_ls, solve_real_ls
from .peaks import PeakSelection, select_peaks
from .pipeline import FitResult, StageError, fit_modal, stage_error
from .remainder import RemainderFit, fit_remainder, poles_to_modal

__all__ = [
    "fit_modal",
    "FitResult",
    "StageError",
    "stage_error",
    "select_peaks",
    "PeakSelection",
    "select_bands",
    "BandSelection",
    "circle_fit",
    "pole_ls",
    "PoleEstimate",
    "residue_ls",
    "ResidueFit",
    "solve_real_ls",
    "LinearFit",
    "fit_remainder",
    "RemainderFit",
    "poles_to_modal",
    "optimise_poles",
    "GlobalOptFit",
    "fit_lscf",
    "BaselineFit",
    "lscf_poles",
    "stabilisation_diagram",
    "StabilisationDiagram",
]
