"""Grid search: screening vs per-candidate checks, the optimum, certification, chunks, memory."""

from __future__ import annotations

import dataclasses
import itertools
import tracemalloc

import numpy as np
import pytest

from vibopt import FRF, DVFController, InputError, SolverError, Status
from vibopt.predict import Predictor
from vibopt.problems import load_problem
from vibopt.stability import nyquist_check, winding_numbers
from vibopt.tune import REJECTION_RULES, Parameter, TuningProblem, grid_search, winding_for_gains
from vibopt.tune.result import JSON_KEYS


@pytest.fixture(scope="module")
def flexure():
    return load_problem("flexure", snr_db=None)


@pytest.fixture(scope="module")
def small(flexure):
    """The flexure with a 6 x 5 x 5 grid: small enough to check every candidate one by one."""
    grid = {
        "gain": {"low": -1500.0, "high": -100.0, "n": 6, "scale": "log"},
        "hpf_hz": {"low": 10.0, "high": 45.0, "n": 5},
        "lpf_hz": {"low": 40.0, "high": 120.0, "n": 5},
    }
    return TuningProblem.from_problem(flexure, grid=grid)


def all_candidates(problem):
    names = [p.name for p in problem.parameters]
    for values in itertools.product(*(p.values for p in problem.parameters)):
        yield dict(zip(names, map(float, values)))


def random_loops(rng, n_rows, freq_hz):
    """Smooth loops with several resonances and random phases: many real-axis crossings."""
    s = 2j * np.pi * freq_hz
    rows = []
    for _ in range(n_rows):
        fn = rng.uniform(20.0, 180.0, 4)
        zeta = rng.uniform(0.01, 0.1, 4)
        res = rng.normal(size=4) + 1j * rng.normal(size=4)
        w = 2 * np.pi * fn
        rows.append(sum(r * w * s / (s**2 + 2 * z * w * s + w**2) for r, w, z in zip(res, w, zeta)))
    return np.array(rows)


# --------------------------------------------------------------------------- the exact kernels
def test_crossing_count_equals_winding_numbers_per_candidate():
    rng = np.random.default_rng(11)
    f = np.linspace(5.0, 250.0, 700)
    unit = random_loops(rng, 12, f)
    gains = np.concatenate([rng.uniform(-20.0, 20.0, 40), [0.0]])
    counts = winding_for_gains(unit, gains)
    ref = winding_numbers(gains[None, :, None] * unit[:, None, :]).encirclements
    assert counts.shape == (12, gains.size)
    assert np.array_equal(counts, ref)
    assert np.count_nonzero(ref) > 100  # the batch really encircles −1, in both directions
    assert ref.min() < 0 < ref.max() or ref.max() >= 2


def test_crossing_count_equals_nyquist_check_without_refinement():
    rng = np.random.default_rng(5)
    f = np.linspace(5.0, 250.0, 500)
    unit = random_loops(rng, 3, f)
    gains = np.array([-8.0, -1.0, 0.5, 3.0, 12.0])
    counts = winding_for_gains(unit, gains)
    for i, j in itertools.product(range(3), range(gains.size)):
        cert = nyquist_check(
            f, gains[j] * unit[i], refine=False, max_rel_step=1.0, end_gain_bound=0.99
        )
        assert counts[i, j] == cert.encirclements


def test_winding_for_gains_checks_its_input():
    with pytest.raises(InputError, match="non-finite"):
        winding_for_gains([1.0, np.nan], [1.0])
    with pytest.raises(InputError, match="n_freq >= 2"):
        winding_for_gains([1.0 + 0j], [1.0])


def test_screening_counts_equal_per_candidate_checks(small):
    """Each candidate classified directly (end rule, winding_numbers, |S|, |T|) vs the grid."""
    f = small.freq_hz
    plant = small.predictors[0].plant
    counts = dict.fromkeys(REJECTION_RULES, 0)
    for params in all_candidates(small):
        loop = plant * small.controller(**params).evaluate(f)
        sens, cosens = np.abs(1 / (1 + loop)), np.abs(loop / (1 + loop))
        if max(abs(loop[0]), abs(loop[-1])) > small.end_gain_bound:
            counts["uncertain"] += 1
        elif winding_numbers(loop, end_gain_bound=small.end_gain_bound).encirclements != 0:
            counts["unstable"] += 1
        elif sens.max() > 3.0:
            counts["sensitivity"] += 1
        elif cosens.max() > 3.0:
            counts["cosensitivity"] += 1
    res = grid_search(small)
    assert (
        res.stats["n_certify_attempts"] == 1
    )  # so no certification failure was added to the counts
    assert dict(res.n_rejected) == counts
    assert res.stats["n_feasible_sampled"] == res.n_candidates - sum(counts.values())


# --------------------------------------------------------------------------- the optimum
GRIDS = {
    "gain-hpf-lpf": None,  # the `small` fixture's grid
    "zetas": {
        "gain": {"low": -1500.0, "high": -200.0, "n": 4},
        "hpf_zeta": {"low": 0.3, "high": 1.0, "n": 3},
        "lpf_hz": {"low": 45.0, "high": 90.0, "n": 3},
        "lpf_zeta": {"low": 0.3, "high": 1.0, "n": 3},
    },
    "fixed-gain": {"hpf_hz": {"low": 10.0, "high": 45.0, "n": 8}},
}


@pytest.mark.parametrize("spec", GRIDS, ids=list(GRIDS))
def test_grid_finds_the_brute_force_optimum(flexure, small, spec):
    tp = small if GRIDS[spec] is None else TuningProblem.from_problem(flexure, grid=GRIDS[spec])
    best = None
    for params in all_candidates(tp):
        ev = tp.evaluate(tp.controller(**params))
        if ev.feasible and (best is None or ev.objective < best[0]):
            best = (ev.objective, params)
    res = grid_search(tp)
    assert res.status is Status.OPTIMAL and res.ok
    assert {k: res.params[k] for k in best[1]} == pytest.approx(best[1], rel=1e-12)
    assert res.objective == pytest.approx(best[0], rel=1e-12)
    assert res.n_candidates == tp.n_candidates


def test_returned_objective_is_recomputed_from_the_params(flexure, small):
    res = grid_search(small)
    k = DVFController.from_dict({"type": "dvf", **res.params})
    cfg = flexure.configurations[0]
    f, g, gcl0 = cfg.open_loop.freq_hz, cfg.open_loop.resp, cfg.closed_loop_initial.resp
    plant = (g - gcl0) / (flexure.initial_controller.evaluate(f) * gcl0)  # Eqn. 4.6
    g_cl = g / (1 + plant * k.evaluate(f))  # Eqn. 4.5
    band = (f >= 20.0) & (f <= 150.0)
    assert res.objective == pytest.approx(np.trapezoid(np.abs(g_cl[band]), f[band]), rel=1e-12)
    assert res.open_loop_objective == pytest.approx(
        np.trapezoid(np.abs(g[band]), f[band]), rel=1e-12
    )
    assert res.max_sensitivity <= 3.0 and res.stable
    assert res.objective < res.open_loop_objective


@pytest.mark.parametrize("objective", ["peak", "mode_peaks"])
def test_other_objectives_match_brute_force(flexure, objective):
    tp = TuningProblem.from_problem(flexure, objective=objective).with_grid_size(
        {"gain": 5, "hpf_hz": 4, "lpf_hz": 4}
    )
    objs = [
        (ev.objective, p)
        for p in all_candidates(tp)
        if (ev := tp.evaluate(tp.controller(**p))).feasible
    ]
    best = min(objs, key=lambda x: x[0])
    res = grid_search(tp)
    assert res.objective == pytest.approx(best[0], rel=1e-12)
    assert res.params["gain"] == best[1]["gain"]


# ------------------------------------------------------------------ infeasible and certification
def test_infeasible_problem_reports_the_least_violating_candidate(small):
    tight = dataclasses.replace(small, constraints=({"max_sensitivity": 1.0001}))
    res = grid_search(tight)
    assert res.status is Status.INFEASIBLE and not res.ok
    assert res.controller is None and res.least_violating is not None
    assert res.binding_constraint == "max_sensitivity"
    assert res.constraint_values["max_sensitivity"] > 1.0001
    assert sum(res.n_rejected.values()) == res.n_candidates
    assert res.params == res.least_violating.params
    with pytest.raises(SolverError, match="infeasible; binding: max_sensitivity"):
        res.raise_for_status()
    # least violating: no sampled-stable candidate has a smaller max |S| on the lines
    f, plant = small.freq_hz, small.predictors[0].plant
    smallest = min(
        np.max(1 / np.abs(1 + loop))
        for p in all_candidates(small)
        if winding_numbers(loop := plant * small.controller(**p).evaluate(f)).encirclements == 0
        and max(abs(loop[0]), abs(loop[-1])) <= 0.5
    )
    assert res.evaluation.configurations[0].max_sensitivity == pytest.approx(smallest, rel=1e-6)


def hidden_loop_problem():
    """A passive plant and a very sharp low-pass (ζ = 0.002) resonating between two 1 Hz lines.

    For gains with resonance-circle diameter g|P|/(2ζ) between 1 and about 7, the true Nyquist
    curve encircles −1 between the lines 100 and 101 Hz while the sampled polygon's chord crosses
    the real axis right of −1: sampled counts call these loops stable.
    """
    f = np.arange(1.0, 201.0)
    s = 2j * np.pi * f
    wn = 2 * np.pi * 30.0
    plant = 50.0 * s / (s**2 + 2 * 0.02 * wn * s + wn**2)
    k0 = DVFController(gain=1.0, hpf_hz=2.0, lpf_hz=150.0)
    g = FRF(f, plant / 50.0, unit="m/s/N")
    gcl0 = FRF(f, g.resp / (1 + plant * k0.evaluate(f)), unit="m/s/N")
    base = DVFController(gain=1.0, hpf_hz=5.0, lpf_hz=100.5, lpf_zeta=0.002)
    return TuningProblem(
        predictors=[Predictor.from_measurements(g, gcl0, k0)], base_controller=base,
        parameters=[Parameter("gain", 0.01, 0.3, n=8, scale="log")], band_hz=(10.0, 60.0),
        constraints={"max_sensitivity": 3.0},
    )  # fmt: skip


def test_certification_catches_a_loop_between_lines():
    tp = hidden_loop_problem()
    unit = tp.predictors[0].plant * tp.base_controller.evaluate(tp.freq_hz)
    gains = tp.parameters[0].values
    assert np.all(winding_for_gains(unit, gains) == 0)  # every candidate looks stable on the lines
    truly_unstable = [g for g in gains if not tp.evaluate(tp.controller(gain=float(g))).stable]
    assert len(truly_unstable) >= 3
    res = grid_search(tp)
    assert res.status is Status.OPTIMAL and res.stable
    assert res.params["gain"] < min(truly_unstable)
    assert res.n_rejected["unstable"] == len(truly_unstable)  # all rejected by certification
    assert res.stats["n_certify_attempts"] > len(truly_unstable)
    assert res.certificates[0].refined_hz.size > 0


def test_uncertified_when_the_certification_budget_runs_out():
    res = grid_search(hidden_loop_problem(), max_certify=2)
    assert res.status is Status.UNCERTIFIED and res.controller is None
    assert res.binding_constraint == "stability" and res.least_violating is not None


# ------------------------------------------------------------------ chunks, memory, options
def test_chunking_gives_the_same_result(flexure):
    tp = TuningProblem.from_problem(flexure).with_grid_size(
        {"gain": 12, "hpf_hz": 15, "lpf_hz": 20}
    )
    one = grid_search(tp, chunk_bytes=1 << 30)
    many = grid_search(tp, chunk_bytes=1 << 20)
    assert one.stats["n_chunks"] == 1 < many.stats["n_chunks"]
    assert one.params == many.params and one.objective == many.objective
    assert one.n_rejected == many.n_rejected


def test_memory_stays_bounded_by_the_chunk_budget(flexure):
    tp = TuningProblem.from_problem(flexure).with_grid_size(
        {"gain": 10, "hpf_hz": 20, "lpf_hz": 30}
    )
    dense_bytes = (
        tp.n_candidates * tp.freq_hz.size * 16
    )  # one complex loop per candidate and line: 235 MB
    budget = 4 << 20
    tracemalloc.start()
    try:
        res = grid_search(tp, chunk_bytes=budget)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert res.ok and res.stats["n_chunks"] > 10
    assert peak < 2 * budget
    assert dense_bytes > 25 * peak


def test_progress_is_reported_up_to_one(small):
    seen = []
    grid_search(small, progress=seen.append, chunk_bytes=1 << 20)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 1


def test_explicit_grid_values(small):
    res = grid_search(small, grid={"gain": [-750.0, -500.0], "hpf_hz": [29.0]})
    assert res.n_candidates == 2 * 1 * 5
    assert res.params["hpf_hz"] == 29.0 and res.params["gain"] in (-750.0, -500.0)
    with pytest.raises(InputError, match=r"grid names \['lpf_zeta'\], which are not free"):
        grid_search(small, grid={"lpf_zeta": [0.5]})
    with pytest.raises(InputError, match="values > 0"):
        grid_search(small, grid={"hpf_hz": [-1.0]})
    with pytest.raises(InputError, match="chunk_bytes must be an integer >= 1048576"):
        grid_search(small, chunk_bytes=1000)


def test_several_configurations_hold_each_constraint():
    tp = TuningProblem.from_problem(load_problem("ram_machine", snr_db=None)).with_grid_size(4)
    res = grid_search(tp)
    assert res.ok and len(res.certificates) == 4
    for cfg in res.evaluation.configurations:
        assert cfg.certificate.stable
        assert (
            cfg.constraint_values["max_sensitivity"] <= 2.0
            and cfg.constraint_values["max_cosensitivity"] <= 2.0
        )
    assert res.objective == max(c.objective for c in res.evaluation.configurations)
    mean = grid_search(dataclasses.replace(tp, aggregate="mean"))
    assert mean.objective == pytest.approx(
        np.mean([c.objective for c in mean.evaluation.configurations])
    )


def test_to_json_has_exactly_the_cli_keys(small):
    out = grid_search(small).to_json()
    assert tuple(out) == JSON_KEYS + ("depth_of_cut_improvement",)
    assert out["status"] == "optimal" and out["solver"] == "grid" and out["stable"] is True
    assert len(out["mode_reduction_pct"]) == 2 and out["band_hz"] == [20.0, 150.0]


def test_trials_are_the_next_best_closed_loops_recomputed(flexure, small):
    """stats["trials"]: |G/(1 + PK)| of the best sampled-feasible candidates after the winner."""
    res = grid_search(small)
    trials, f_band, params = (res.stats[k] for k in ("trials", "trials_freq_hz", "trials_params"))
    band = small.band_index
    assert trials.dtype == np.float64 and not trials.flags.writeable and not f_band.flags.writeable
    assert trials.shape == (min(30, res.stats["n_feasible_sampled"] - 1), band.stop - band.start)
    assert trials.shape[0] == len(params) > 10
    np.testing.assert_array_equal(f_band, small.freq_hz[band])
    cfg = flexure.configurations[0]
    g, gcl0 = cfg.open_loop.resp, cfg.closed_loop_initial.resp
    plant = (g - gcl0) / (flexure.initial_controller.evaluate(cfg.open_loop.freq_hz) * gcl0)  # 4.6
    objectives = []
    for row, p in zip(trials, params):
        k = small.controller(**p)
        expected = np.abs(g / (1 + plant * k.evaluate(cfg.open_loop.freq_hz)))[band]  # 4.5
        np.testing.assert_allclose(row, expected, rtol=1e-9)
        assert np.max(np.abs(1 / (1 + plant * k.evaluate(cfg.open_loop.freq_hz)))) <= 3.0
        objectives.append(small.objective_of(row))
    assert all(any(p[n] != res.params[n] for n in p) for p in params)  # the winner is not there
    assert res.objective <= objectives[0]  # ranked after the winner, best first
    assert np.all(np.diff(objectives) >= -1e-12 * objectives[0])
    assert tuple(res.to_json()) == JSON_KEYS + ("depth_of_cut_improvement",)


def test_no_trials_without_a_certified_winner(small):
    res = grid_search(dataclasses.replace(small, constraints=({"max_sensitivity": 1.0001})))
    assert res.status is Status.INFEASIBLE
    assert res.stats["trials"].shape == (0, small.band_index.stop - small.band_index.start)
    assert res.stats["trials_params"] == ()
