"""Calibrate the ``flexure`` problem's actuator force model against thesis Table 7-2 and 7.3.3.

Run ``python tools/calibrate_flexure.py`` (under a minute): it prints the calibration table that
``problems/flexure/README.md`` ("Calibration") and the ``[actuator]`` comments of
``problems/flexure/case.toml`` quote. A tool of the repository, not part of the vibopt package.

Method
------
The noise-free model closed loop G/(1 + P K) (thesis Eqns. 4.5, 7.2; ``Configuration.closed_loop``)
with Table 7-1's DVF (gain -750 V per m/s, HPF 29 Hz, LPF 62 Hz, zeta 0.707 as in 4.3.1). Per mode,
the peak of |G_clp| is found by ``vibopt.frf.mode_peaks`` (each open-loop mode owns the region up to
the geometric midpoint of the two) on a 0.01 Hz grid over 20-150 Hz and refined by a parabola
through log|G_clp| at the three lines around it, so that the residuals are continuous in the
parameters. The reduction of mode i is 100 (1 - peak_cl / peak_ol). Unknowns: the actuator form
("shaker" k w_a^2/(s^2 + 2 zeta_a w_a s + w_a^2) or "inertial" k s^2/(...)), the signed force
constant k (N/V), f_a (Hz) and zeta_a. For each form and sign of k a coarse log-spaced scan seeds
``scipy.optimize.least_squares`` (multi-start, bounded, in log10 of |k|, f_a and zeta_a) on the
four weighted residuals; a closed loop with a pole in the closed right half-plane
(``vibopt.stability.pole_check`` on the state-space loop) gets a large constant residual.
Sensitivity: the singular values of the weighted Jacobian at the optimum, the range of each
parameter (others held) over which the cost rises by at most 1, and a profile along zeta_a.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable

import control
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq, least_squares

from vibopt.controllers import DVFController
from vibopt.frf import FRF, mode_peaks
from vibopt.problems import Configuration, actuator_force_model, load_problem, load_reference
from vibopt.stability import pole_check

TWO_PI = 2.0 * math.pi
FINE_HZ = np.round(np.arange(20.0, 150.0 + 1e-9, 0.01), 2)  # 0.01 Hz, 13 001 lines
DVF = DVFController(gain=-750.0, hpf_hz=29.0, hpf_zeta=0.707, lpf_hz=62.0, lpf_zeta=0.707)
# Residual weights: 0.5 % for the reductions (half the printed unit) and 0.5 Hz for the frequencies,
# the reading precision of 7.3.3 (it quotes 46 and 95.5 Hz for open-loop peaks at 45.6 and 95.8 Hz).
SIGMA = np.array([0.5, 0.5, 0.5, 0.5])
NAMES = ("mode 1 reduction %", "mode 2 reduction %", "mode 1 peak Hz", "mode 2 peak Hz")
LOWER = np.log10([1e-3, 2.0, 0.02])  # log10 bounds of |k| (N/V), f_a (Hz), zeta_a;
UPPER = np.log10([1e2, 2000.0, 0.98])  # zeta_a < 1: the forms have a complex pole pair
UNSTABLE = np.full(4, 1e3)  # residual of a candidate whose closed loop is unstable
PREVIOUS = ("shaker", -0.2, 200.0, 0.5)  # the uncalibrated assumption this replaced


def targets() -> dict[str, NDArray[np.float64]]:
    """Target vectors (reductions %, peaks Hz) from reference.toml, two readings of Table 7-2."""
    ref = {row.quantity: row.value for row in load_reference("flexure")}
    freqs = [ref["dvf mode 1 frequency after"], ref["dvf mode 2 frequency after"]]
    after = [ref[f"dvf mode {i} closed-loop magnitude"] for i in (1, 2)]
    before = [ref[f"mode {i} magnitude before"] for i in (1, 2)]
    from_mag = [100.0 * (1.0 - a / b) for a, b in zip(after, before)]
    printed = [ref["dvf mode 1 reduction"], ref["dvf mode 2 reduction"]]
    return {"printed %": np.array(printed + freqs), "magnitudes": np.array(from_mag + freqs)}


def refined_peaks(frf: FRF, mode_hz: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Per-mode peaks (Hz, magnitude) by mode_peaks, refined by a parabola in log|resp|."""
    peak_hz, _ = mode_peaks(frf, mode_hz)
    f, logm = frf.freq_hz, np.log(frf.mag)
    out_hz, out_mag = np.empty(peak_hz.size), np.empty(peak_hz.size)
    for m, hz in enumerate(peak_hz):
        i = int(np.clip(np.searchsorted(f, hz), 1, f.size - 2))
        y0, y1, y2 = logm[i - 1 : i + 2]
        curv = y0 - 2.0 * y1 + y2
        d = 0.0 if curv >= 0 else float(np.clip(0.5 * (y0 - y2) / curv, -0.5, 0.5))
        out_hz[m] = f[i] + d * (f[i + 1] - f[i])
        out_mag[m] = math.exp(y1 - 0.25 * (y0 - y2) * d)
    return out_hz, out_mag


class Flexure:
    """The flexure's noise-free configuration, with the actuator replaced per candidate."""

    def __init__(self) -> None:
        self.problem = load_problem("flexure", snr_db=None)
        self.cfg: Configuration = self.problem.configurations[0]
        self.mode_hz = np.asarray(self.cfg.model.fn_hz, dtype=float)
        self.plant_ss = self.cfg.model.to_statespace()
        _, self.open_mag = refined_peaks(self.cfg.model.evaluate(FINE_HZ), self.mode_hz)
        self.dvf_tf = DVF.to_tf() * control.tf([1.0, 0.0], [1.0])  # s K(s): K reads velocity

    def outcome(self, form: str, k: float, fn_hz: float, zeta: float) -> tuple[NDArray, bool]:
        """([reduction 1 %, reduction 2 %, peak 1 Hz, peak 2 Hz], stable by the loop's poles)."""
        act = actuator_force_model(form=form, k_n_per_v=k, fn_hz=fn_hz, zeta=zeta)
        cfg = dataclasses.replace(self.cfg, actuator_model=act)
        stable = pole_check(self.plant_ss, act.to_tf() * self.dvf_tf).stable
        hz, mag = refined_peaks(cfg.closed_loop(DVF, FINE_HZ), self.mode_hz)
        return np.concatenate([100.0 * (1.0 - mag / self.open_mag), hz]), stable

    def residual_fn(self, form: str, sign: float, target: NDArray) -> Callable[[NDArray], NDArray]:
        """Weighted residuals as a function of x = log10 [|k|, f_a, zeta_a]."""

        def residual(x: NDArray) -> NDArray:
            k, fn_hz, zeta = 10.0 ** np.asarray(x)
            values, stable = self.outcome(form, sign * k, fn_hz, zeta)
            return (values - target) / SIGMA if stable else UNSTABLE

        return residual


def fit(flex: Flexure, form: str, sign: float, target: NDArray, n_starts: int = 6) -> dict:
    """Best fit of one form and sign: a coarse scan, then least_squares from its best points."""
    residual = flex.residual_fn(form, sign, target)
    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(LOWER, UPPER, (11, 9, 5))]
    scan = sorted((float(np.sum(residual(np.array(x)) ** 2)), x) for x in itertools.product(*axes))
    sols = [
        least_squares(residual, np.array(x0), bounds=(LOWER, UPPER), x_scale=0.1, diff_step=1e-4)
        for _, x0 in scan[:n_starts]
    ]
    best = min(sols, key=lambda sol: sol.cost)
    k, fn_hz, zeta = 10.0**best.x
    return {
        "form": form, "k": sign * k, "fn_hz": fn_hz, "zeta": zeta, "x": best.x,
        "cost": 2.0 * best.cost, "jac": best.jac, "residual": residual,
    }  # fmt: skip


def one_sigma_ranges(best: dict) -> list[tuple[float, float]]:
    """Per parameter (|k|, f_a, zeta_a), others held: the range where the cost rises by <= 1.

    Each edge is the root of cost(x) - cost_min - 1 along the axis (``brentq``), or the search
    bound when the cost stays below that up to it.
    """

    def excess(j: int, v: float) -> float:
        x = best["x"].copy()
        x[j] = v
        return float(np.sum(best["residual"](x) ** 2)) - best["cost"] - 1.0

    out = []
    for j in range(3):
        edges = [
            b if excess(j, b) <= 0 else brentq(lambda v: excess(j, v), best["x"][j], b, xtol=1e-6)
            for b in (LOWER[j], UPPER[j])
        ]
        out.append((10.0 ** edges[0], 10.0 ** edges[1]))
    return out


def zeta_profile(flex: Flexure, best: dict, target: NDArray) -> None:
    """Print the fit of |k| and f_a with zeta_a held at several values (flatness along zeta_a)."""
    residual = flex.residual_fn(best["form"], math.copysign(1.0, best["k"]), target)
    print("  profile, zeta_a held: zeta_a -> k N/V, f_a Hz, cost, 2 zeta_a / w_a (ms)")
    for zeta in (0.3, 0.5, 0.7, 0.9, 0.98):
        sol = least_squares(
            lambda x: residual(np.array([x[0], x[1], math.log10(zeta)])), best["x"][:2],
            bounds=(LOWER[:2], UPPER[:2]), x_scale=0.1, diff_step=1e-4,
        )  # fmt: skip
        k, fn_hz = 10.0**sol.x
        lag_ms = 1e3 * 2.0 * zeta / (TWO_PI * fn_hz)
        k_signed = math.copysign(k, best["k"])
        print(f"    {zeta:<5} -> {k_signed:+.4g}, {fn_hz:.4g}, {2.0 * sol.cost:.2f}, {lag_ms:.3f}")


def report(flex: Flexure, label: str, best: dict, all_targets: dict[str, NDArray]) -> None:
    """Print a fit rounded to 3 digits: residuals against both target sets, and sensitivity."""
    r = {key: float(f"{best[key]:.3g}") for key in ("k", "fn_hz", "zeta")}
    values, stable = flex.outcome(best["form"], r["k"], r["fn_hz"], r["zeta"])
    print(
        f"\n== calibrated to {label}: form {best['form']!r}, k = {r['k']:.3g} N/V, "
        f"f_a = {r['fn_hz']:.3g} Hz, zeta_a = {r['zeta']:.3g}; stable (poles): {stable}"
    )
    print(f"{'(these rounded values)':<22}{'model':>7}" + "".join(f"{n:>16}" for n in all_targets))
    for i, name in enumerate(NAMES):
        row = "".join(f"{t[i]:>8.2f} ({values[i] - t[i]:+5.2f})" for t in all_targets.values())
        print(f"{name:<22}{values[i]:>7.2f}{row}")
    for name, t in all_targets.items():
        print(f"weighted cost against {name}: {np.sum(((values - t) / SIGMA) ** 2):.2f}")
    _, sv, vt = np.linalg.svd(best["jac"], full_matrices=False)
    print(
        "singular values of the weighted Jacobian (per decade of |k|, f_a, zeta_a): "
        f"{', '.join(f'{s:.3g}' for s in sv)}; flattest direction {vt[-1].round(3).tolist()}"
    )
    for name, (lo, hi) in zip(("|k| N/V", "f_a Hz", "zeta_a"), one_sigma_ranges(best)):
        print(f"  cost <= min + 1 for {name} in [{lo:.4g}, {hi:.4g}] (others held)")


def case_check(flex: Flexure) -> None:
    """Print what case.toml's [actuator] gives on the case's 0.1 Hz grid (as the tests see it)."""
    ref = {row.quantity: row.value for row in load_reference("flexure")}
    g = flex.problem.open_loop
    g_cl = flex.cfg.closed_loop(DVF)
    loop = flex.cfg.plant() * DVF.evaluate(g.freq_hz)
    _, mag_ol = mode_peaks(g, flex.mode_hz)
    hz, mag = mode_peaks(g_cl, flex.mode_hz)
    act = flex.cfg.actuator_model
    stable = pole_check(flex.plant_ss, act.to_tf() * flex.dvf_tf).stable
    print(f"\n-- case.toml [actuator] on the case grid (0.1 Hz); stable (poles): {stable}")
    for i in (0, 1):
        thesis = ref[f"dvf mode {i + 1} closed-loop magnitude"]
        print(
            f"  mode {i + 1}: peak {hz[i]:.1f} Hz, {mag[i]:.4g} m/N (Table 7-2: {thesis:.4g}), "
            f"reduction {100.0 * (1.0 - mag[i] / mag_ol[i]):.2f} %"
        )
    peaks = [np.abs(x).max() for x in (loop, 1.0 / (1.0 + loop), loop / (1.0 + loop))]
    print("  max |L| {:.3f}, max |S| {:.3f}, max |T| {:.3f}".format(*peaks))


def main() -> None:
    """Calibrate against both readings of Table 7-2 and print the tables."""
    flex = Flexure()
    all_targets = targets()
    print("flexure actuator calibration: Table 7-1 DVF (-750 V per m/s, HPF 29 Hz, LPF 62 Hz)")
    print(f"open-loop peaks (refined): {', '.join(f'{m:.4e}' for m in flex.open_mag)} m/N")
    for name, t in all_targets.items():
        print(f"targets '{name}' (reductions %, peaks Hz): {t.round(2).tolist()}, sigma {SIGMA}")
    previous = flex.outcome(*PREVIOUS)[0]
    cost = np.sum(((previous - all_targets["printed %"]) / SIGMA) ** 2)
    print(f"previous assumption {PREVIOUS}: {previous.round(2).tolist()}, cost {cost:.1f}")
    for label, target in all_targets.items():
        forms = itertools.product(("shaker", "inertial"), (-1.0, 1.0))
        fits = [fit(flex, form, sign, target) for form, sign in forms]
        print(f"\n-- best per form and sign, calibrated to {label}")
        for f in fits:
            print(
                f"  {f['form']:<9} k = {f['k']:+.4g} N/V, f_a = {f['fn_hz']:.4g} Hz, "
                f"zeta_a = {f['zeta']:.4g}: weighted cost {f['cost']:.3f}"
            )
        best = min(fits, key=lambda f: f["cost"])
        report(flex, label, best, all_targets)
        zeta_profile(flex, best, target)
    case_check(flex)


if __name__ == "__main__":
    main()
