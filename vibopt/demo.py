"""``vibopt demo``: the main job on a built-in problem, end to end, with a report folder.

The demo takes a thesis problem (synthetic measurements from the thesis's own
model, see ``problems/``) through the commissioning engineer's job: the two
measurements, the model-free prediction (thesis 4.5–4.6), the tuned DVF
controller (4.4: the thesis's grid search, and the same problem as an NLP), its
certificate, and — because a problem carries its true
model — the closed loop that controller really gives, beside the prediction.
It computes every number it prints and writes the files and figures it names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from .controllers import write_controller
from .frf import FRF
from .io import write_csv
from .problems import export_problem, load_problem
from .report import bode_figure, save_figure
from .tune import TuningProblem, grid_search, nlp_solve

__all__ = ["run_demo"]


def run_demo(*, problem_name: str = "flexure", out_dir: Path, echo: Callable[[str], None] = print) -> int:
    """Run the demo and return the command's exit status (0 on success, 3 if tuning failed).

    Parameters
    ----------
    problem_name : str, optional
        A built-in problem (``vibopt problems`` lists them). Default ``"flexure"``.
    out_dir : Path
        Output folder; created if absent. Files of an earlier demo in it are replaced.
    echo : callable, optional
        Receives each line of the summary (``print`` on the command line).

    Returns
    -------
    int
        0 when every step succeeded, 3 when the tuner found no certified controller.
    """
    problem = load_problem(problem_name)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfg = problem.configurations[0]
    g_ol = cfg.open_loop
    noise = f"SNR {problem.snr_db:g} dB" if problem.snr_db is not None else "noise-free"
    echo(f"vibopt demo: problem {problem.name!r} — {problem.description}")
    echo(
        f"1. measurements: open loop and closed loop with K0 ({_describe(problem.initial_controller.params)}); "
        f"{g_ol.n_freq} lines, {g_ol.freq_hz[0]:g}–{g_ol.freq_hz[-1]:g} Hz, {g_ol.unit}, {noise}, "
        f"{len(problem.configurations)} configuration(s)"
    )
    tuning = TuningProblem.from_problem(problem)
    echo("2. tuning the DVF controller on the prediction (4.5–4.6), certified by Nyquist:")
    grid = grid_search(tuning)
    echo(
        f"   grid search (thesis 4.4, Figure 4-5): {grid.n_candidates} candidates, {grid.seconds:.2f} s, "
        f"status {grid.status.value}, area {grid.objective:.5g}"
    )
    result = nlp_solve(tuning)
    echo(
        f"   NLP (CasADi/IPOPT): {result.stats.get('n_starts')} starts, {result.stats.get('iterations')} "
        f"iterations, {result.seconds:.2f} s, status {result.status.value}, area {result.objective:.5g}"
    )
    if not result.ok:
        echo(f"   no certified controller: {result.message}")
        return 3
    echo(f"3. tuned controller: {_describe(result.params)}")
    echo(
        f"   area objective {result.objective:.4g} (open loop {result.open_loop_objective:.4g}, "
        f"{result.objective_kind} over {result.band_hz[0]:g}–{result.band_hz[1]:g} Hz); max |S| "
        f"{result.max_sensitivity:.2f}, max |T| {result.max_cosensitivity:.2f}; Nyquist: "
        + ("stable" if result.stable else "NOT stable")
    )
    _mode_table(result, cfg, echo)
    written = _write_outputs(problem, result, out_dir)
    echo("5. wrote " + ", ".join(str(p) for p in written))
    return 0


def _mode_table(result, cfg, echo: Callable[[str], None]) -> None:
    """Per-mode peaks, as thesis Table 7-2, and the prediction against the model's true closed loop."""
    per = result.evaluation.configurations[0]
    echo("4. per mode (Table 7-2 style), predicted from the measurements:")
    echo("   mode   f_open[Hz]   |G| open    f_tuned[Hz]  |G| tuned   reduction   shift[Hz]")
    for k in range(per.mode_hz.size):
        echo(
            f"   {k + 1:>4}  {per.mode_hz[k]:>10.2f}  {per.open_loop_peak[k]:>10.4g}  "
            f"{per.closed_loop_peak_hz[k]:>11.2f}  {per.closed_loop_peak[k]:>10.4g}  "
            f"{per.mode_reduction_pct[k]:>8.1f} %  {per.mode_shift_hz[k]:>+9.2f}"
        )
    effort = np.abs(per.responses.effort).max()
    echo(f"   max controller effort |K S| {effort:.4g} V per m/s")
    if cfg.model is not None:
        true = cfg.closed_loop(result.controller)
        lo, hi = result.band_hz
        sel = (true.freq_hz >= lo) & (true.freq_hz <= hi)
        pred = per.responses.g_cl.resp[sel]
        err_mag = np.abs(np.abs(pred) / np.abs(true.resp[sel]) - 1.0)
        err_deg = np.degrees(np.abs(np.angle(pred / true.resp[sel])))
        echo(
            f"   prediction vs the model's true closed loop over the band: magnitude error "
            f"rms {100 * np.sqrt(np.mean(err_mag**2)):.2f} % (max {100 * err_mag.max():.2f} %), "
            f"phase error rms {np.sqrt(np.mean(err_deg**2)):.2f} deg"
        )


def _write_outputs(problem, result, out_dir: Path) -> list[Path]:
    cfg = problem.configurations[0]
    per = result.evaluation.configurations[0]
    paths = [export_problem(problem, out_dir / "problem", overwrite=True)]
    ctrl = out_dir / "tuned_controller.toml"
    write_controller(result.controller, ctrl)
    predicted = FRF(cfg.open_loop.freq_hz, per.responses.g_cl.resp, unit=cfg.open_loop.unit)
    write_csv(predicted, out_dir / "predicted_closed_loop.csv")
    frfs = [cfg.open_loop, cfg.closed_loop_initial, predicted]
    labels = ["open loop (measured)", "closed loop with K0 (measured)", "tuned, predicted (4.5)"]
    if cfg.model is not None:
        frfs.append(cfg.closed_loop(result.controller))
        labels.append("tuned, true closed loop (model)")
    fig = bode_figure(frfs, labels=labels, title=f"{problem.name}: open loop and tuned DVF closed loop")
    png = save_figure(fig, out_dir / "bode_tuned.png")
    return paths + [ctrl, out_dir / "predicted_closed_loop.csv", png]


def _describe(params) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in params.items())
