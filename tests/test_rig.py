"""Tests of vibopt.rig: the simulated loop against the continuous models, prediction vs measurement."""

from __future__ import annotations

import numpy as np
import pytest

from vibopt.controllers import DVFController
from vibopt.errors import InputError
from vibopt.frf import FRF
from vibopt.modal import ModalModel
from vibopt.problems import load_problem
from vibopt.rig import VirtualRig, compare_prediction
from vibopt.signals import Chirp, ImpactTrain, Sinestream

DVF_7_1 = DVFController(gain=-750.0, hpf_hz=29.0, lpf_hz=62.0)  # Table 7-1


@pytest.fixture(scope="module")
def flexure():
    return load_problem("flexure", snr_db=None)


@pytest.fixture(scope="module")
def rig(flexure):
    return VirtualRig.from_problem(flexure, sensor_noise_rms=0.01)


def _delayed_closed_loop(cfg, controller, freq_hz, sample_rate_hz):
    """G / (1 + P K e^{-jωT/2}): the continuous loop with the hold's half-sample delay."""
    loop = cfg.plant(freq_hz) * controller.evaluate(freq_hz)
    delay = np.exp(-1j * np.pi * freq_hz / sample_rate_hz)
    return cfg.model.evaluate(freq_hz).resp / (1.0 + loop * delay)


# ----------------------------------------------------------------------------- rig vs models
def test_open_loop_of_the_rig_is_the_model_within_the_foh_bound(flexure, rig):
    f = np.linspace(5.0, 400.0, 200)  # up to fs/10
    ratio = rig.expected_frf(f).resp / flexure.configurations[0].model.evaluate(f).resp
    omega_t = 2 * np.pi * f / rig.sample_rate_hz
    # sinc²(ωT/2) ≈ 1 − (ωT)²/12 with zero phase, plus the aliases of the flat high-frequency
    # acceleration, which matter only where the acceleration is small (1.7e-4 at 5 Hz)
    assert np.all(np.abs(ratio - 1) <= 1.2 * omega_t**2 / 12 + 2.5e-4)
    assert np.degrees(np.abs(np.angle(ratio))).max() < 0.05


@pytest.mark.parametrize("rate_hz, bound", [(4000.0, 0.01), (16000.0, 0.001)], ids=["4kHz", "16kHz"])
def test_closed_loop_of_the_rig_is_the_analytic_one_with_the_hold_delay(flexure, rate_hz, bound):
    # below fs/10 the rig's loop is the continuous one with the ZOH half-sample delay, up to
    # second-order effects (Tustin warping, FOH): 0.76 % at 4 kHz, 0.05 % at 16 kHz (∝ T²)
    cfg = flexure.configurations[0]
    r = VirtualRig.from_problem(flexure, sample_rate_hz=rate_hz)
    f = np.linspace(5.0, 250.0, 246)
    ratio = r.expected_frf(f, DVF_7_1).resp / _delayed_closed_loop(cfg, DVF_7_1, f, rate_hz)
    assert np.abs(ratio - 1).max() < bound


def test_closed_loop_of_the_rig_differs_from_the_continuous_one_by_the_stated_delay_bound(flexure, rig):
    # |ΔG_cl / G_cl| ≈ |T| ωT/2 (the hold delay in the loop) + second-order terms (< 1 %)
    cfg = flexure.configurations[0]
    f = np.linspace(5.0, 250.0, 246)
    loop = cfg.plant(f) * DVF_7_1.evaluate(f)
    cosens = np.abs(loop / (1 + loop))
    dev = np.abs(rig.expected_frf(f, DVF_7_1).resp / cfg.closed_loop(DVF_7_1, f).resp - 1)
    assert np.all(dev <= cosens * np.pi * f / rig.sample_rate_hz + 0.01)
    assert dev.max() > 0.05  # the delay is real: 8.9 % near 95 Hz at 4 kHz


@pytest.mark.parametrize(
    "name, rate_hz, bound",
    [("ram_machine", 4000.0, 0.02), ("counter_phase", 4000.0, 0.012), ("lab_box", 4000.0, 0.04)],
    ids=["ram_machine", "counter_phase", "lab_box"],
)
def test_closed_loop_with_k0_matches_the_delayed_analytic_loop_on_other_problems(name, rate_hz, bound):
    # observed: 1.6 %, 0.9 %, 3.3 % below fs/10 (lab_box: modes to 745 Hz, LPF at 600 Hz)
    p = load_problem(name, snr_db=None)
    cfg = p.configurations[0]
    r = VirtualRig.from_problem(p, sample_rate_hz=rate_hz)
    f = cfg.open_loop.freq_hz[::10]
    f = f[f < rate_hz / 10]
    ratio = r.expected_frf(f, p.initial_controller).resp / _delayed_closed_loop(cfg, p.initial_controller, f, rate_hz)
    assert np.abs(ratio - 1).max() < bound


# ----------------------------------------------------------------------------- simulation vs response
def test_sinestream_measurement_without_noise_is_the_discrete_loop_response(flexure):
    r = VirtualRig.from_problem(flexure)
    f = np.linspace(20.0, 150.0, 14)
    for k in (None, DVF_7_1):
        exc = Sinestream(f, sample_rate_hz=r.sample_rate_hz, min_settle_s=r.settle_s(k))
        m = r.measure(exc, controller=k)
        # the transient left after settle_s is 1e-3 of its size: observed 6e-4
        np.testing.assert_allclose(m.frf.resp, r.expected_frf(f, k).resp, rtol=2e-3)
        assert m.frf.unit == "m/N" and m.closed_loop is (k is not None) and not m.saturated


@pytest.mark.parametrize("method", ["chirp", "hammer"])
def test_noisy_chirp_and_hammer_measurements_agree_with_the_loop_response(rig, method):
    if method == "chirp":
        exc = Chirp((10.0, 250.0), period_s=2.0, sample_rate_hz=rig.sample_rate_hz, n_periods=3)
    else:
        exc = ImpactTrain(sample_rate_hz=rig.sample_rate_hz, n_hits=5, record_s=2.0, amplitude=100.0)
    m = rig.measure(exc, controller=DVF_7_1, band_hz=(20.0, 150.0))
    dev = np.abs(m.frf.resp / rig.expected_frf(m.frf.freq_hz, DVF_7_1).resp - 1)
    # accelerometer noise 0.01 m/s² rms: observed median 0.13 % / 0.07 %, max 2.4 % / 2.1 %
    assert np.median(dev) < 0.005 and dev.max() < 0.05
    assert m.method == method and m.frf.coherence is not None


def test_settle_time_is_that_of_the_slowest_mode(rig, flexure):
    model = flexure.configurations[0].model
    tau = 1.0 / (model.zeta * model.omega_rad_s).min()
    assert rig.settle_s() == pytest.approx(np.log(1e3) * tau, rel=1e-3)
    assert rig.settle_s(DVF_7_1) < 0.5 * rig.settle_s()  # the DVF adds damping


# ----------------------------------------------------------------------------- prediction vs measurement
def test_prediction_from_two_rig_measurements_matches_the_rig_measured_closed_loop(flexure, rig):
    exc = Sinestream(np.linspace(20.0, 150.0, 66), sample_rate_hz=rig.sample_rate_hz, min_settle_s=1.0)
    check = rig.check_prediction(DVF_7_1, flexure.initial_controller, exc, band_hz=(20.0, 150.0))
    # observed: magnitude rms 0.29 %, max 1.1 %; phase rms 0.20°, max 0.75°
    assert check.rms_mag_error < 0.01 and check.max_mag_error < 0.03
    assert check.max_phase_error_deg < 2.0
    truth = flexure.configurations[0].closed_loop(DVF_7_1, check.measured.freq_hz)
    peak = np.abs(check.measured.resp).max()
    assert peak < 0.5 * np.abs(check.open_loop.resp).max()  # the tuned DVF damps the modes
    assert peak == pytest.approx(np.abs(truth.resp).max(), rel=0.1)


def test_compare_prediction_reports_magnitude_and_phase_errors():
    f = [10.0, 20.0, 30.0]
    measured = FRF(f, [1.0, 1.0j, -1.0], unit="m/N")
    predicted = FRF(f, [1.1, 1.0j * np.exp(0.1j), -1.0], unit="m/N")
    check = compare_prediction(predicted, measured, band_hz=(5.0, 25.0))
    np.testing.assert_allclose(check.mag_error, [0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(check.phase_error_deg, [0.0, np.degrees(0.1)], atol=1e-12)
    with pytest.raises(InputError, match="different grids"):
        compare_prediction(FRF([10.0, 21.0, 30.0], [1, 1, 1], unit="m/N"), measured, band_hz=(5.0, 35.0))


# ----------------------------------------------------------------------------- saturation and errors
def test_saturation_is_detected_and_reported_when_the_gain_exceeds_the_force_limit(flexure):
    hits = ImpactTrain(sample_rate_hz=4000.0, n_hits=2, record_s=1.0, amplitude=100.0)
    free = VirtualRig.from_problem(flexure)
    linear = free.measure(hits, controller=DVF_7_1, band_hz=(20.0, 150.0))
    assert not linear.saturated and linear.saturation_fraction == 0.0
    limit = 0.5 * linear.max_force_n
    limited = VirtualRig.from_problem(flexure, force_limit_n=limit)
    assert limited.voltage_limit_v == pytest.approx(limit / 0.209)  # shaker: flat gain k at DC
    sat = limited.measure(hits, controller=DVF_7_1, band_hz=(20.0, 150.0))
    assert sat.saturated and 0.0 < sat.saturation_fraction < 1.0
    assert not np.allclose(sat.frf.resp, linear.frf.resp, rtol=0.01)
    # below the limit the clipped simulation is not needed and the result is the linear one
    ok = VirtualRig.from_problem(flexure, force_limit_n=2.0 * linear.max_force_n)
    again = ok.measure(hits, controller=DVF_7_1, band_hz=(20.0, 150.0))
    assert not again.saturated
    np.testing.assert_allclose(again.frf.resp, linear.frf.resp)


def test_rig_refuses_bad_inputs(flexure, rig):
    with pytest.raises(InputError, match="unstable"):
        rig.measure(Sinestream([50.0], sample_rate_hz=4000.0), controller=DVF_7_1.with_params(gain=7500.0))
    with pytest.raises(InputError, match="sampled at 1000 Hz but the rig runs at 4000 Hz"):
        rig.measure(Sinestream([50.0], sample_rate_hz=1000.0))
    with pytest.raises(InputError, match="gives no sample_rate_hz"):
        VirtualRig.from_problem(load_problem("lab_box", snr_db=None))
    improper = ModalModel(fn_hz=[50.0], zeta=[0.02], alpha=[-1e3], beta=[5.0])
    cfg = flexure.configurations[0]
    with pytest.raises(InputError, match="improper"):
        VirtualRig(improper, improper, cfg.actuator_model, sample_rate_hz=4000.0)
    with pytest.raises(InputError, match="below Nyquist"):
        rig.expected_frf([100.0, 2500.0])


def _chirp_for(problem, rig, noise_rms):
    """A chirp over the measured band whose peak response is 1000 times the accelerometer noise (60 dB),
    as an engineer sets the shaker level."""
    g = problem.open_loop
    peak_accelerance = np.abs((g if g.unit == "m/s^2/N" else g.to_accelerance()).resp).max()
    f = g.freq_hz
    return Chirp((f[0], f[-1]), period_s=2.0, sample_rate_hz=rig.sample_rate_hz, n_periods=4,
                 amplitude=1000.0 * noise_rms / peak_accelerance)


@pytest.mark.parametrize("name", ["flexure", "lab_box", "production_box", "ram_machine", "counter_phase"])
def test_prediction_matches_the_rig_measurement_on_every_problem(name):
    """Figure 7-6 on every problem: K = 2 K0 predicted from two noisy rig measurements vs measured with it.

    Bound: 5 % rms in magnitude and 3 deg rms in phase over the tuning band (observed 0.5–3.2 % and
    0.3–2.1 deg): three independent noisy measurements (0.01 m/s² accelerometer noise) enter the comparison,
    and (4.6) amplifies the noise where K0's loop gain is small.
    """
    p = load_problem(name, snr_db=None)
    r = VirtualRig.from_problem(p, sample_rate_hz=p.sample_rate_hz or 4000.0, sensor_noise_rms=0.01)
    k = p.initial_controller.with_params(gain=2.0 * p.initial_controller.gain)
    check = r.check_prediction(k, p.initial_controller, _chirp_for(p, r, 0.01), band_hz=tuple(p.tuning["band_hz"]))
    assert check.rms_mag_error < 0.05 and check.rms_phase_error_deg < 3.0, (
        check.rms_mag_error, check.rms_phase_error_deg)
    # and the measured closed loop differs from the open loop: the comparison is not trivially met
    assert np.abs(check.measured.resp / check.open_loop.resp - 1).max() > 0.1
