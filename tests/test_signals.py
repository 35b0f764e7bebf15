"""Tests of vibopt.signals: estimators on the plate's real records and on known discrete systems."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from vibopt.errors import InputError
from vibopt.frf import find_peaks
from vibopt.signals import Chirp, ImpactTrain, Sinestream, impact_frf, sinestream_frf, welch_frf

PLATE = Path(__file__).parent / "data" / "mssp_plate_sweep" / "plate_sweep_signals.npz"
FS = 1000.0


@pytest.fixture(scope="module")
def plate():
    with np.load(PLATE, allow_pickle=False) as z:
        return z["force_N"], z["acc_ms2"], float(z["sample_rate"])


@pytest.fixture(scope="module")
def plate_h1(plate):
    force, acc, fs = plate
    return welch_frf(
        force, acc, sample_rate_hz=fs, nperseg=force.shape[1], window="boxcar",
        band_hz=(60.0, 500.0), unit="m/s^2/N",
    )  # fmt: skip


def _resonator(fn_hz: float = 100.0, zeta: float = 0.05) -> np.ndarray:
    """A known discrete system: Tustin of ω²/(s² + 2ζωs + ω²) at FS, as sections."""
    w = 2 * np.pi * fn_hz
    return signal.tf2sos(*signal.bilinear([w**2], [1.0, 2 * zeta * w, w**2], fs=FS))


def _truth(sos: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    return signal.sosfreqz(sos, worN=freq_hz, fs=FS)[1]


# ----------------------------------------------------------------------------- the plate
def test_plate_whole_record_h1_equals_numpy_fft_ratio_of_summed_spectra(plate, plate_h1):
    force, acc, fs = plate
    big_f = np.fft.rfft(force - force.mean(axis=1, keepdims=True))
    big_a = np.fft.rfft(acc - acc.mean(axis=1, keepdims=True))
    freq = np.fft.rfftfreq(force.shape[1], 1 / fs)
    sel = (freq >= 60.0) & (freq <= 500.0)
    h1 = (np.conj(big_f) * big_a).sum(axis=0) / (np.abs(big_f) ** 2).sum(axis=0)
    np.testing.assert_allclose(plate_h1.freq_hz, freq[sel])
    np.testing.assert_allclose(plate_h1.resp, h1[sel], rtol=1e-10)


def test_plate_h1_matches_mean_of_per_record_ratios_within_coherence_bound(plate, plate_h1):
    # independent estimate: the plain FFT ratio A/F of each record, averaged over the 5 records.
    # Bound: the random error of H1, sqrt(1 - γ²) / (|γ| sqrt(2 n_d)) with n_d = 5 (Bendat &
    # Piersol); every line within 3 of those (observed max 2.5, median 1.0).
    force, acc, fs = plate
    big_f, big_a = np.fft.rfft(force), np.fft.rfft(acc)
    freq = np.fft.rfftfreq(force.shape[1], 1 / fs)
    ratio = (big_a / big_f).mean(axis=0)[(freq >= 60.0) & (freq <= 500.0)]
    coh = plate_h1.coherence
    eps = np.sqrt((1 - coh) / (2 * 5 * coh))
    dev = np.abs(ratio - plate_h1.resp) / np.abs(plate_h1.resp)
    assert np.max(dev / eps) < 3.0
    assert 0.98 < coh.mean() < 1.0  # README: mean 0.992, minimum 0.77 at the resonances
    assert 0.7 < coh.min() < 0.85


def test_plate_h1_shows_the_documented_modes(plate_h1):
    peaks = find_peaks(plate_h1, 6)
    assert np.any(np.abs(peaks - 126.5) < 1.5)
    assert np.any((peaks > 212.0) & (peaks < 223.0))
    assert np.any((peaks > 344.0) & (peaks < 354.0))


def test_plate_hann_welch_h1_agrees_with_whole_record_h1_and_h1_over_h2_is_coherence(plate, plate_h1):
    force, acc, fs = plate
    hann = welch_frf(force, acc, sample_rate_hz=fs, nperseg=25600, band_hz=(60.0, 500.0))
    h2 = welch_frf(force, acc, sample_rate_hz=fs, nperseg=25600, band_hz=(60.0, 500.0), estimator="H2")
    np.testing.assert_allclose(hann.resp / h2.resp, hann.coherence, atol=1e-12)
    ref = plate_h1.interpolate(hann.freq_hz).resp
    dev = np.abs(hann.resp - ref) / np.abs(ref)
    assert np.median(dev) < 0.12  # 1 Hz lines with Hann leakage on a fast sweep: observed 0.084
    assert np.any(np.abs(find_peaks(hann, 3) - 126.0) < 1.5)


# ----------------------------------------------------------------------------- known systems
def test_welch_h1_recovers_a_known_system_within_the_noise_bound():
    # white force (σ_f = 1) and white output noise (σ_n = 0.05): the noise part of the H1 error
    # has an rms of sqrt(S_nn / (2 n_d S_ff)) = (σ_n/σ_f) / sqrt(2 n_d) at every line, whatever
    # |H| is (observed 1.04 σ, max 2.6 σ). The rest is the bias of Hann-windowed random data,
    # of order Δf/B (here 0.05): observed up to 1.3 % of |H| at the resonance.
    rng = np.random.default_rng(1)
    sos, n, nperseg = _resonator(), 2**17, 2048
    force = rng.normal(size=n)
    clean = signal.sosfilt(sos, force)
    kw = dict(sample_rate_hz=FS, nperseg=nperseg, band_hz=(20.0, 400.0))
    h = welch_frf(force, clean + 0.05 * rng.normal(size=n), **kw)
    h_clean = welch_frf(force, clean, **kw)
    sigma = 0.05 / np.sqrt(2 * (n // nperseg))
    noise_err = np.abs(h.resp - h_clean.resp)
    assert 0.8 * sigma < np.sqrt(np.mean(noise_err**2)) < 1.25 * sigma
    assert noise_err.max() < 4.5 * sigma
    truth = _truth(sos, h.freq_hz)
    assert np.all(np.abs(h.resp - truth) <= 4.5 * sigma + 0.02 * np.abs(truth))


def test_sinestream_recovers_a_known_system_exactly_without_noise_and_within_sqrt2_over_n():
    sos = _resonator()
    exc = Sinestream(np.linspace(30.0, 300.0, 10), sample_rate_hz=FS, min_settle_s=0.5)
    clean = signal.sosfilt(sos, exc.samples)
    h = sinestream_frf(exc, exc.samples, clean)
    np.testing.assert_allclose(h.resp, _truth(sos, exc.freq_hz), rtol=1e-6)
    np.testing.assert_allclose(h.coherence, 1.0, atol=1e-9)
    rng = np.random.default_rng(2)
    sigma = 0.02
    noisy = sinestream_frf(exc, exc.samples, clean + sigma * rng.normal(size=clean.size))
    n_meas = exc.steps[:, 2] - exc.steps[:, 1]
    bound = 4.0 * sigma * np.sqrt(2.0 / n_meas)  # amplitude 1: σ sqrt(2/N) per step
    assert np.all(np.abs(noisy.resp - _truth(sos, exc.freq_hz)) < bound)
    assert np.all(noisy.coherence < 1.0)


def test_periodic_chirp_is_exact_on_its_lines_without_noise():
    sos = _resonator()
    exc = Chirp((20.0, 400.0), period_s=1.0, sample_rate_hz=FS, n_periods=3)
    h = exc.estimate(exc.samples, signal.sosfilt(sos, exc.samples))
    assert h.freq_hz[0] == 20.0 and h.freq_hz[-1] == 400.0 and h.n_freq == 381
    np.testing.assert_allclose(h.resp, _truth(sos, h.freq_hz), rtol=1e-8)


def test_impact_recovers_the_system_and_the_exponential_window_maps_z_to_z_exp_t_over_tau():
    sos = _resonator()
    hits = ImpactTrain(sample_rate_hz=FS, n_hits=3, record_s=2.0, pulse_s=0.004, amplitude=50.0)
    resp = signal.sosfilt(sos, hits.samples)
    h = hits.estimate(hits.samples, resp, band_hz=(10.0, 300.0))
    np.testing.assert_allclose(h.resp, _truth(sos, h.freq_hz), rtol=1e-8)
    tau = 0.2
    hw = hits.estimate(hits.samples, resp, band_hz=(10.0, 300.0), exp_decay_s=tau)
    z = np.exp(2j * np.pi * h.freq_hz / FS) * np.exp(1 / (FS * tau))
    b, a = signal.sos2tf(sos)
    expected = np.polyval(b, z) / np.polyval(a, z)
    np.testing.assert_allclose(hw.resp, expected, rtol=1e-6)
    assert not np.allclose(hw.resp, h.resp, rtol=1e-2)  # the window does change the estimate


def test_impact_frf_with_force_window_removes_force_noise_between_hits():
    rng = np.random.default_rng(3)
    sos = _resonator()
    hits = ImpactTrain(sample_rate_hz=FS, n_hits=4, record_s=2.0, pulse_s=0.004, amplitude=50.0)
    resp = signal.sosfilt(sos, hits.samples).reshape(4, -1)
    noisy_force = hits.samples.reshape(4, -1) + 0.2 * rng.normal(size=resp.shape)
    kw = dict(sample_rate_hz=FS, band_hz=(10.0, 200.0))
    plain = impact_frf(noisy_force, resp, **kw)
    windowed = impact_frf(noisy_force, resp, force_window_s=0.008, **kw)
    truth = _truth(sos, plain.freq_hz)
    err_plain = np.median(np.abs(plain.resp / truth - 1))
    err_windowed = np.median(np.abs(windowed.resp / truth - 1))
    assert err_windowed < 0.25 * err_plain


# ----------------------------------------------------------------------------- errors
def test_estimator_inputs_are_checked():
    x = np.ones(64)
    with pytest.raises(InputError, match="one shape"):
        welch_frf(x, np.ones(63), sample_rate_hz=FS, nperseg=32)
    with pytest.raises(InputError, match="unknown window"):
        welch_frf(x, x, sample_rate_hz=FS, nperseg=32, window="nope")
    with pytest.raises(InputError, match="estimator must be"):
        welch_frf(np.random.default_rng(0).normal(size=64), x, sample_rate_hz=FS, nperseg=32, estimator="H3")
    with pytest.raises(InputError, match="exceeds the record length"):
        welch_frf(x, x, sample_rate_hz=FS, nperseg=128)
    with pytest.raises(InputError, match="Nyquist"):
        welch_frf(x, x, sample_rate_hz=FS, nperseg=32, band_hz=(10.0, 600.0))
    with pytest.raises(InputError, match="no power"):
        welch_frf(np.zeros(64), x, sample_rate_hz=FS, nperseg=32)
    with pytest.raises(InputError, match="non-finite"):
        welch_frf(np.full(64, np.nan), x, sample_rate_hz=FS, nperseg=32)


def test_excitation_inputs_are_checked():
    with pytest.raises(InputError, match=r"freq_hz must be a 1-D array in \(0, 500\)"):
        Sinestream([100.0, 600.0], sample_rate_hz=FS)
    with pytest.raises(InputError, match="strictly increasing"):
        Sinestream([100.0, 50.0], sample_rate_hz=FS)
    with pytest.raises(InputError, match="measure_periods must be an integer >= 1"):
        Sinestream([100.0], sample_rate_hz=FS, measure_periods=0)
    with pytest.raises(InputError, match="method must be"):
        Chirp((10.0, 100.0), period_s=1.0, sample_rate_hz=FS, method="cubic")
    with pytest.raises(InputError, match="n_periods must be an integer >= 2"):
        Chirp((10.0, 100.0), period_s=1.0, sample_rate_hz=FS, n_periods=1)
    with pytest.raises(InputError, match="not shorter than record_s"):
        ImpactTrain(sample_rate_hz=FS, record_s=0.001, pulse_s=0.002)
    exc = Sinestream([100.0], sample_rate_hz=FS)
    with pytest.raises(InputError, match="excitation's"):
        sinestream_frf(exc, np.ones(10), np.ones(10))


def test_excitations_are_read_only_and_sinestream_steps_follow_the_documented_lengths():
    exc = Sinestream([50.0, 200.0], sample_rate_hz=FS, settle_periods=3, measure_periods=5, min_settle_s=0.1)
    # step 1: settle max(3/50, 0.1) s = 100 samples, measure 5/50 s = 100; step 2: 100 + 25
    assert exc.steps.tolist() == [[0, 100, 200], [200, 300, 325]]
    with pytest.raises(ValueError):
        exc.samples[0] = 1.0
    np.testing.assert_allclose(exc.samples[200:205], np.sin(2 * np.pi * 200.0 * np.arange(5) / FS))
