"""Peak selection for the modal fit (thesis 5.3.1): the user's frequencies or the N strongest peaks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import median_filter
from scipy.signal import peak_prominences
from numpy.typing import ArrayLike, NDArray

from .._validate import freq_grid, frozen
from ..errors import InputError
from ..frf import FRF, find_peaks

__all__ = ["PeakSelection", "select_peaks"]

#: Lines of the running median that estimates the local noise level for automatic picking.
_NOISE_WINDOW = 101


@dataclass(frozen=True, slots=True)
class PeakSelection:
    """The modes chosen for fitting.

    Attributes
    ----------
    freq_hz : ndarray of float, shape (n_modes,)
        Peak frequencies in Hz, increasing (read-only).
    line : ndarray of int, shape (n_modes,)
        Index of each peak's line in the FRF searched (the largest
        magnitude within ±`snap` of the requested frequency).
    source : {"user", "auto"}
        Whether the frequencies were given or picked.

    Examples
    --------
    >>> f = np.linspace(10.0, 100.0, 901)
    >>> h = FRF(f, 1 / (40.0**2 - f**2 + 2j * 0.02 * 40.0 * f), unit="m/N")
    >>> sel = select_peaks(h, peaks_hz=[40.2])
    >>> sel.n_modes, sel.source, round(float(f[sel.line[0]]), 1)
    (1, 'user', 40.0)
    """

    freq_hz: NDArray[np.float64]
    line: NDArray[np.int64]
    source: str

    @property
    def n_modes(self) -> int:
        """Number of selected modes."""
        return int(self.freq_hz.size)


def _snap(frf: FRF, peaks_hz: NDArray[np.float64], snap: float) -> NDArray[np.int64]:
    """Line of the largest |resp| within ±snap·f of each peak and between its neighbours."""
    f, mag = frf.freq_hz, frf.mag
    mids = np.sqrt(peaks_hz[1:] * peaks_hz[:-1])
    lo = np.maximum(peaks_hz * (1.0 - snap), np.concatenate([[f[0]], mids]))
    hi = np.minimum(peaks_hz * (1.0 + snap), np.concatenate([mids, [f[-1]]]))
    lines = []
    for a, b, p in zip(lo, hi, peaks_hz):
        sel = np.flatnonzero((f >= a) & (f <= b))
        lines.append(sel[np.argmax(mag[sel])] if sel.size else int(np.argmin(np.abs(f - p))))
    return frozen(np.asarray(lines, dtype=np.int64))


def _above_noise(frf: FRF, peaks_hz: NDArray[np.float64], factor: float) -> NDArray[np.float64]:
    """Keep the peaks (strongest first) whose prominence in |resp| exceeds `factor` × the local noise."""
    mag = frf.mag
    if peaks_hz.size == 0 or frf.n_freq < 3:
        return peaks_hz
    d2 = np.abs(np.diff(frf.resp, 2))
    d2 = np.concatenate([d2[:1], d2, d2[-1:]])
    window = min(_NOISE_WINDOW, frf.n_freq)
    sigma = 1.4826 * median_filter(d2, size=window, mode="nearest") / np.sqrt(6.0)
    idx = np.clip(np.searchsorted(frf.freq_hz, peaks_hz), 0, frf.n_freq - 1)
    idx = np.array([i - 1 if i > 0 and mag[i - 1] > mag[i] else i for i in idx.tolist()], dtype=np.int64)
    prominence = peak_prominences(mag, idx)[0]
    return frozen(np.asarray(peaks_hz)[prominence > factor * sigma[idx]].copy())


def select_peaks(
    frf: FRF,
    *,
    n_modes: int | None = None,
    peaks_hz: ArrayLike | None = None,
    snap: float = 0.01,
    min_prominence_db: float = 3.0,
    noise_factor: float = 4.0,
) -> PeakSelection:
    """Choose the modes to fit: the user's peak frequencies, or the `n_modes` strongest peaks.

    Parameters
    ----------
    frf : FRF
        Single-channel FRF already restricted to the fit band.
    n_modes : int, optional
        Pick this many peaks automatically (strongest first, by
        :func:`vibopt.frf.find_peaks`). Give exactly one of `n_modes` and
        `peaks_hz`.
    peaks_hz : array_like of float, shape (n_modes,), optional
        The user's peak frequencies in Hz, each inside the FRF's range.
    snap : float, optional
        Relative window (default 1 %) in which a given frequency is moved to
        the largest magnitude, so an approximate pick lands on the peak.
    min_prominence_db : float, optional
        Prominence a peak needs to be picked automatically. Default 3 dB.
    noise_factor : float, optional
        An automatically picked peak must also stand out of the noise: its
        prominence in |resp| must exceed `noise_factor` × the local noise
        level estimated from the second differences of the response.
        Default 4.

    Returns
    -------
    PeakSelection
        The peaks in increasing frequency.

    Raises
    ------
    InputError
        If both or neither of `n_modes` and `peaks_hz` are given, a peak is
        outside the band, two peaks are equal, or the band holds fewer than
        `n_modes` resonance peaks.

    Notes
    -----
    The thesis picked peaks by hand (5.3.1, 5.4.3); automatic picking is
    vibopt's addition. The local noise level is σ̂ = 1.4826 · median|Δ²H| / √6
    over a running window of 101 lines (a smooth FRF has small second
    differences; white noise of rms σ gives rms √6 σ, and the window
    follows noise that grows with |H|), so noise spikes are not mistaken
    for modes.

    Examples
    --------
    >>> f = np.linspace(10.0, 100.0, 901)
    >>> h = FRF(f, 1 / (40.0**2 - f**2 + 2j * 0.02 * 40.0 * f), unit="m/N")
    >>> [round(float(p), 1) for p in select_peaks(h, n_modes=1).freq_hz]
    [40.0]
    """
    if (n_modes is None) == (peaks_hz is None):
        raise InputError("give exactly one of n_modes (pick peaks) and peaks_hz (your peaks)")
    lo, hi = float(frf.freq_hz[0]), float(frf.freq_hz[-1])
    if peaks_hz is not None:
        req = np.sort(np.atleast_1d(np.asarray(peaks_hz, dtype=np.float64)))
        out = req[(req < lo) | (req > hi)]
        if out.size:
            raise InputError(
                f"requested peak {out[0]:g} Hz lies outside the fit band {lo:g}–{hi:g} Hz; "
                "widen band_hz or drop the peak"
            )
        peaks = freq_grid(req, name="peaks_hz")
        return PeakSelection(peaks, _snap(frf, peaks, snap), "user")
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise InputError(f"n_modes must be a positive integer, got {n_modes!r}")
    found = _above_noise(frf, find_peaks(frf, None, min_prominence_db=min_prominence_db), noise_factor)
    found = found[: int(n_modes)]
    if found.size < n_modes:
        raise InputError(
            f"the band {lo:g}–{hi:g} Hz holds {found.size} resonance peak(s) with "
            f"{min_prominence_db:g} dB prominence above {noise_factor:g}x the noise, fewer than n_modes = {n_modes}; "
            "ask for fewer modes, widen the band or give peaks_hz"
        )
    peaks = np.sort(found)
    return PeakSelection(frozen(peaks), _snap(frf, peaks, snap), "auto")
