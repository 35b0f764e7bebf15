"""Tests of the LSCF baseline fitter and its stabilisation diagram."""

from __future__ import annotations

import numpy as np
import pytest

from vibopt.errors import InputError
from vibopt.fit.baseline import fit_lscf, lscf_poles, stabilisation_diagram
from vibopt.modal import ModalModel
from vibopt.status import Status

TRUE = ModalModel(
    fn_hz=[42.0, 95.0, 160.0],
    zeta=[0.03, 0.012, 0.008],
    alpha=[-600.0, -4000.0, -9000.0],
    beta=[-0.8, 1.5, 3.0],
    direct=[2e-3],
    unit="m/s^2/N",
)
FREQ_HZ = np.arange(10.0, 200.0, 0.125)


def test_lscf_recovers_the_modes_of_a_noise_free_frf() -> None:
    fit = fit_lscf(TRUE.evaluate(FREQ_HZ), n_modes=3)
    assert fit.status is Status.OPTIMAL and fit.model.unit == "m/s^2/N"
    np.testing.assert_allclose(fit.model.fn_hz, TRUE.fn_hz, rtol=1e-4)
    np.testing.assert_allclose(fit.model.zeta, TRUE.zeta, rtol=1e-2)
    assert fit.rms_error < 1e-3 * np.max(np.abs(TRUE.evaluate(FREQ_HZ).resp))


def test_lscf_on_noisy_data_finds_the_modes() -> None:
    rng = np.random.default_rng(5)
    clean = TRUE.evaluate(FREQ_HZ)
    sigma = 5e-3
    noisy = type(clean)(FREQ_HZ, clean.resp + sigma / np.sqrt(2) * (rng.standard_normal(FREQ_HZ.size)
                        + 1j * rng.standard_normal(FREQ_HZ.size)), unit=clean.unit)  # fmt: skip
    fit = fit_lscf(noisy, n_modes=3)
    np.testing.assert_allclose(fit.model.fn_hz, TRUE.fn_hz, rtol=2e-3)
    np.testing.assert_allclose(fit.model.zeta, TRUE.zeta, rtol=0.2)


def test_stabilisation_diagram_marks_true_poles_stable() -> None:
    diagram = stabilisation_diagram(TRUE.evaluate(FREQ_HZ), 12)
    assert diagram.orders == (2, 4, 6, 8, 10, 12)
    stable_fn = diagram.fn_hz[-1][diagram.stable[-1]]
    for fn in TRUE.fn_hz:
        assert np.min(np.abs(stable_fn - fn)) / fn < 1e-4
    # The lowest order has nothing to compare with, so nothing is flagged stable there.
    assert not diagram.stable[0].any()


def test_lscf_poles_single_mode_and_errors() -> None:
    single = ModalModel(fn_hz=[50.0], zeta=[0.02], alpha=[1e3], beta=[0.0])
    # The z-domain model only approximates a continuous-time mode; at order 10 the bias is small.
    lam = lscf_poles(single.evaluate(np.linspace(20.0, 80.0, 601)), 10)
    physical = lam[(lam.imag > 0) & (lam.real < 0)]
    best = physical[np.argmin(np.abs(np.abs(physical) - 2 * np.pi * 50.0))]
    assert abs(best) / (2 * np.pi) == pytest.approx(50.0, rel=1e-4)
    assert -best.real / abs(best) == pytest.approx(0.02, rel=1e-2)
    with pytest.raises(InputError, match="too few for an LSCF model of order 8"):
        lscf_poles(single.evaluate([40.0, 50.0, 60.0]), 8)
    with pytest.raises(InputError, match="n_modes >= 1"):
        fit_lscf(single.evaluate([40.0, 50.0, 60.0]), n_modes=0)
