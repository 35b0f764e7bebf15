"""Mixed-sensitivity weights: the thesis's W1 = G_d/‖G_d‖·F and W2 = constant (Eqns 7.6–7.7).

The improvement factor of Table 7-1 maps to the control weight as
``W2 = improvement_factor · ‖P‖∞`` with P the actuated plant (m/s per V):
normalised like W1, so that ‖W2 K S‖ ≲ γ reads |P|max·|K S| ≲ γ/factor — a
bound on the loop gain, dimensionless and independent of the plant's units.
A smaller factor allows more control effort and buys more damping. This is
vibopt's reading, chosen because it reproduces the thesis's Table 7-2 pattern
on ``flexure`` (H2 with 0.01: about 75 % / 60 %; H∞ with 0.05: mode 1 damped
far more than mode 2); the thesis says only that W2 is "a constant value to
increase or decrease the control effort" set by the user (7.2.2, 7.3.1).
"""

from __future__ import annotations

import math
from typing import Literal

import control

from ..errors import InputError
from ..modal import ModalModel
from .norms import h2_norm, hinf_norm

__all__ = ["band_pass", "sensitivity_weight", "control_weight", "makeweight"]

_TWO_PI = 2.0 * math.pi


def _positive(value: float, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def band_pass(hp_hz: float, lp_hz: float, *, zeta: float = 1.0 / math.sqrt(2.0)) -> control.TransferFunction:
    """Second-order high-pass times second-order low-pass, F(s) of Eqn. 7.6.

    Parameters
    ----------
    hp_hz, lp_hz : float
        Corner frequencies in Hz (Table 7-1: 20 Hz and 120 Hz), 0 < hp_hz < lp_hz.
    zeta : float, optional
        Damping ratio of both sections, > 0. Default 1/√2 (Butterworth).

    Returns
    -------
    control.TransferFunction
        s²/(s² + 2ζω_h s + ω_h²) · ω_l²/(s² + 2ζω_l s + ω_l²), dimensionless.

    Raises
    ------
    InputError
        If a frequency or `zeta` is not positive, or hp_hz ≥ lp_hz.

    Examples
    --------
    >>> f = band_pass(20.0, 120.0)
    >>> round(float(abs(f(2j * 3.141592653589793 * 49.0))), 2)
    0.97
    """
    wh, wl = _TWO_PI * _positive(hp_hz, "hp_hz"), _TWO_PI * _positive(lp_hz, "lp_hz")
    z = _positive(zeta, "zeta")
    if wh >= wl:
        raise InputError(f"hp_hz ({hp_hz}) must be below lp_hz ({lp_hz}) for a band-pass")
    return control.tf([1.0, 0.0, 0.0], [1.0, 2 * z * wh, wh**2]) * control.tf(
        [wl**2], [1.0, 2 * z * wl, wl**2]
    )


def sensitivity_weight(
    disturbance: ModalModel,
    *,
    norm: Literal["inf", "2"],
    hp_hz: float = 20.0,
    lp_hz: float = 120.0,
    zeta: float = 1.0 / math.sqrt(2.0),
) -> control.StateSpace:
    """The thesis's sensitivity weight W1 = G_d / ‖G_d‖ · F (Eqn. 7.6).

    Parameters
    ----------
    disturbance : ModalModel
        G_d, the open-loop disturbance FRF model (the fitted structure), any unit.
    norm : {"inf", "2"}
        The norm the synthesis uses: ∞ for H∞, 2 for H2 (7.3.1).
    hp_hz, lp_hz, zeta : float, optional
        The band-pass F (:func:`band_pass`); Table 7-1: 20 and 120 Hz.

    Returns
    -------
    control.StateSpace
        W1, dimensionless (‖G_d/‖G_d‖‖ = 1), strictly proper.

    Raises
    ------
    InputError
        If `norm` is unknown, or the band-pass parameters are invalid.

    Examples
    --------
    >>> g = ModalModel(fn_hz=[50.0], zeta=[0.02], alpha=[1.0], beta=[0.0])
    >>> w1 = sensitivity_weight(g, norm="inf")
    >>> w1.nstates
    6
    """
    if norm not in ("inf", "2"):
        raise InputError(f"norm must be 'inf' (H-infinity) or '2' (H2), got {norm!r}")
    g = disturbance.to_statespace()
    size = hinf_norm(g) if norm == "inf" else h2_norm(g)
    return control.ss(control.series(control.ss(band_pass(hp_hz, lp_hz, zeta=zeta)), g * (1.0 / size)))


def control_weight(improvement_factor: float, plant: control.StateSpace) -> control.StateSpace:
    """The thesis's control weight W2 = constant (Eqn. 7.7), from the improvement factor.

    Parameters
    ----------
    improvement_factor : float
        Table 7-1: 0.05 (H∞), 0.01 (H2); > 0. See the module docstring for
        the mapping.
    plant : control.StateSpace
        The actuated plant P (stable), whose H∞ norm normalises the weight.

    Returns
    -------
    control.StateSpace
        The static gain W2 = `improvement_factor` · ‖P‖∞, in V per (m/s) per
        unit of P⁻¹ (so that W2·K is dimensionless).

    Raises
    ------
    InputError
        If the factor is not a finite positive number, or P is unstable.

    Examples
    --------
    >>> import control
    >>> control_weight(0.05, control.tf([2.0], [1.0, 1.0])).D
    array([[0.1]])
    """
    factor = _positive(improvement_factor, "improvement_factor")
    return control.ss([], [], [], [[factor * hinf_norm(plant)]])


def makeweight(dc_gain: float, crossover_hz: float, hf_gain: float, *, mag: float = 1.0) -> control.StateSpace:
    """First-order weight W = (hf·s + ω₀·dc)/(s + ω₀) with |W(j2π·crossover_hz)| = `mag`.

    Parameters
    ----------
    dc_gain, hf_gain : float
        Gains at 0 and ∞, > 0; `mag` must lie strictly between them.
    crossover_hz : float
        Frequency in Hz where |W| = `mag`, > 0.
    mag : float, optional
        Default 1 (MATLAB ``makeweight``'s usual use).

    Returns
    -------
    control.StateSpace
        First-order weight, stable (pole −ω₀).

    Raises
    ------
    InputError
        If a gain is not positive or `mag` is not between the two gains.

    Notes
    -----
    ω₀ = ω_c √((mag² − hf²)/(dc² − mag²)) solves |W(jω_c)| = mag.

    Examples
    --------
    >>> w = makeweight(100.0, 10.0, 0.5)
    >>> round(float(abs(w(2j * 3.141592653589793 * 10.0))), 6)
    1.0
    """
    dc, hf, m = (_positive(v, n) for v, n in ((dc_gain, "dc_gain"), (hf_gain, "hf_gain"), (mag, "mag")))
    if not min(dc, hf) < m < max(dc, hf):
        raise InputError(f"mag ({m}) must lie strictly between dc_gain ({dc}) and hf_gain ({hf})")
    wc = _TWO_PI * _positive(crossover_hz, "crossover_hz")
    w0 = wc * math.sqrt((m**2 - hf**2) / (dc**2 - m**2))
    return control.ss(control.tf([hf, w0 * dc], [1.0, w0]))
