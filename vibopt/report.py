"""Figures drawn from vibopt's values (matplotlib, Agg backend, no new numbers computed).

Figure functions take values (FRFs, results) and return the matplotlib
``Figure``; :func:`save_figure` writes it atomically.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Sequence

from .errors import InputError
from .frf import FRF

__all__ = ["bode_figure", "save_figure"]


def bode_figure(frfs: Sequence[FRF], *, labels: Sequence[str] | None = None, title: str = ""):
    """Draw magnitude (log scale) and phase (degrees) of one or more FRFs.

    Parameters
    ----------
    frfs : sequence of FRF
        Single-channel FRFs; all must share one unit.
    labels : sequence of str, optional
        Legend entries (default: each FRF's label).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: magnitude in the FRF's unit, and phase in degrees, against Hz.

    Raises
    ------
    InputError
        If no FRF is given, the units differ or a label list has the wrong length.
    """
    from matplotlib.figure import Figure

    frfs = list(frfs)
    if not frfs:
        raise InputError("bode_figure needs at least one FRF")
    units = {h.unit for h in frfs}
    if len(units) > 1:
        raise InputError(f"bode_figure draws FRFs of one unit, got {sorted(units)}")
    labels = [h.label for h in frfs] if labels is None else list(labels)
    if len(labels) != len(frfs):
        raise InputError(f"got {len(labels)} labels for {len(frfs)} FRFs")
    fig = Figure(figsize=(8, 6), layout="constrained")
    ax_mag, ax_ph = fig.subplots(2, 1, sharex=True)
    for h, label in zip(frfs, labels):
        ax_mag.semilogy(h.freq_hz, h.mag, label=label or None)
        ax_ph.plot(h.freq_hz, h.phase_deg, label=label or None)
    ax_mag.set_ylabel(f"|G| [{frfs[0].unit}]")
    ax_ph.set_ylabel("phase [deg]")
    ax_ph.set_xlabel("frequency [Hz]")
    ax_ph.set_yticks([-180, -90, 0, 90, 180])
    for ax in (ax_mag, ax_ph):
        ax.grid(True, which="both", alpha=0.3)
    if any(labels):
        ax_mag.legend()
    if title:
        ax_mag.set_title(title)
    return fig


def save_figure(fig, path: str | os.PathLike[str], *, dpi: int = 120) -> Path:
    """Write a figure as PNG atomically (temporary file, then rename) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
