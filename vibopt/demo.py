"""``vibopt demo``: the main job on a built-in problem, end to end, with a report folder.

The demo loads a thesis problem (synthetic measurements from the thesis's own
model, see ``problems/``), reports what the two measurements show (modes,
peaks, the initial controller's effect), and writes the problem's files and
Bode figures into the output folder. It computes every number it prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from .frf import mode_peaks
from .problems import export_problem, load_problem
from .report import bode_figure, save_figure

__all__ = ["run_demo"]


def run_demo(*, problem_name: str = "flexure", out_dir: Path, echo: Callable[[str], None] = print) -> int:
    """Run the demo and return the command's exit status (0 on success).

    Parameters
    ----------
    problem_name : str, optional
        A built-in problem (``vibopt problems`` lists them). Default ``"flexure"``.
    out_dir : Path
        Output folder; created if absent. Existing demo files in it are replaced.
    echo : callable, optional
        Receives each line of the summary (``print`` on the command line).

    Returns
    -------
    int
        0 when every step succeeded.
    """
    problem = load_problem(problem_name)
    out_dir = Path(out_dir)
    echo(f"vibopt demo: problem {problem.name!r} — {problem.description}")
    cfg = problem.configurations[0]
    g_ol, g_cl0 = cfg.open_loop, cfg.closed_loop_initial
    echo(
        f"1. measured open loop and initial closed loop: {g_ol.n_freq} lines, "
        f"{g_ol.freq_hz[0]:g}–{g_ol.freq_hz[-1]:g} Hz, unit {g_ol.unit}"
        + (f", SNR {problem.snr_db:g} dB" if problem.snr_db is not None else ", noise-free")
    )
    band = tuple(problem.tuning.get("band_hz", (g_ol.freq_hz[0], g_ol.freq_hz[-1])))
    modes_hz = np.sort(cfg.model.fn_hz[(cfg.model.fn_hz >= band[0]) & (cfg.model.fn_hz <= band[1])])
    before_hz, before = mode_peaks(g_ol, modes_hz, band_hz=band)
    after_hz, after = mode_peaks(g_cl0, modes_hz, band_hz=band)
    k0 = problem.initial_controller
    echo(f"2. initial controller K0: {_describe(k0.params)}")
    echo(f"   mode   f_open[Hz]  |G| open      f_K0[Hz]   |G| with K0   reduction")
    for k, fn in enumerate(modes_hz):
        red = 100.0 * (1.0 - after[k] / before[k])
        echo(
            f"   {k + 1:>4}  {before_hz[k]:>10.2f}  {before[k]:>11.4g}  {after_hz[k]:>10.2f}"
            f"  {after[k]:>12.4g}  {red:>8.1f} %"
        )
    files = export_problem(problem, out_dir / "problem", overwrite=True)
    echo(f"3. wrote the problem's files (FRF CSVs, controller and problem TOML) to {files}")
    fig = bode_figure(
        [g_ol, g_cl0],
        labels=["open loop (measured)", "closed loop with K0 (measured)"],
        title=f"{problem.name}: open loop and initial closed loop",
    )
    png = save_figure(fig, out_dir / "bode_open_closed.png")
    echo(f"4. wrote the Bode plot {png}")
    return 0


def _describe(params: dict[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items())
