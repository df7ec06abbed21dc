"""Adaptive time steps (analysis.adaptive; solvers/step_control.py, solvers/dynamic.run_adaptive):
the local error estimate against an exact local error, the controller's order, the landing on
output times and load kinks, restart, ranks, the dt_min floor, TSALPHA2 with TSAdapt."""
import json

import numpy as np
import pytest

from ancf_petsc.solvers.dynamic import alpha_parameters
from ancf_petsc.solvers.step_control import StepController, local_error_coefficient
from conftest import read_history, run_cli
from test_dynamics import L, strip_scene
from test_joints import scene_text


def oscillator_local_errors(rho_inf, h, omega=1.0, steps=400):
    """Generalized-α (Arnold & Brüls) on q̈ = -ω² q from q = 1: for each step after the
    start-up transient, (the step's exact local error, the estimate c h² (a_{n+1} - a_n),
    the filtered estimate (k + β'm)⁻¹ β'm of it): the exact local error is the step's q_{n+1}
    against the exact solution from the step's own start (q_n, q̇_n)."""
    am, af, gamma, beta = alpha_parameters(rho_inf)
    c = local_error_coefficient(gamma, beta)
    bp = (1 - am) / (h * h * beta * (1 - af))
    q, v = 1.0, 0.0
    qdd = a = -omega**2 * q
    rows = []
    for k in range(steps):
        # q1 = q + h v + h²(½-β) a + h² β a1, a1 = ((1-α_f) q̈1 + α_f q̈ - α_m a)/(1-α_m), q̈1 = -ω² q1
        g = h * h * beta * (1 - af) / (1 - am)
        q1 = (q + h * v + h * h * (0.5 - beta) * a + h * h * beta * (af * qdd - am * a) / (1 - am)) / (1 + omega**2 * g)
        qdd1 = -omega**2 * q1
        a1 = ((1 - af) * qdd1 + af * qdd - am * a) / (1 - am)
        v1 = v + h * (1 - gamma) * a + h * gamma * a1
        exact = q * np.cos(omega * h) + v / omega * np.sin(omega * h)
        e = c * h * h * (a1 - a)
        if k >= steps // 4:
            rows.append((q1 - exact, e, bp / (omega**2 + bp) * e))
        q, v, qdd, a = q1, v1, qdd1, a1
    return np.array(rows)


@pytest.mark.parametrize("rho_inf", [0.0, 0.5, 0.8, 1.0])
def test_the_estimate_is_the_local_error_of_an_oscillator(rho_inf):
    """c h² (a_{n+1} - a_n), c = β - γ/2 + 1/12, and its filtered form against the exact
    local error of each step of a harmonic oscillator (ωh = 0.1 and 0.05, 20 and 40 steps
    per radian: resolved): both agree to first order in h (their relative difference
    halves with h; measured 0.06 / 0.03 at ρ∞ = 0.8), and are within 12 % at ωh = 0.1."""
    diffs = []
    for h in (0.1, 0.05):
        rows = oscillator_local_errors(rho_inf, h)
        true = np.abs(rows[:, 0]).max()
        diffs.append([np.abs(rows[:, 0] - rows[:, j]).max() / true for j in (1, 2)])
    diffs = np.array(diffs)
    assert np.all(diffs[0] < 0.12), diffs
    assert np.all(np.abs(diffs[1] / diffs[0] - 0.5) < 0.1), diffs


def test_the_filter_bounds_an_unresolved_mode():
    """At ωh = 50 (a stiff mode, damped by ρ∞ = 0.8 instead of resolved) the raw estimate
    exceeds the step's actual error ((ωh)² growth: measured 88 times), the filtered one
    does not (measured 0.14 of it): such a mode does not force the step down to resolve it,
    while a resolved one keeps its estimate (the test above)."""
    rows = oscillator_local_errors(0.8, 50.0, steps=40)
    true, raw, filtered = (np.abs(rows[:, j]).max() for j in range(3))
    assert raw > 50 * true
    assert filtered < true


def test_controller_keeps_the_step_within_its_band_and_rejects_above_one():
    c = StepController(1e-6, 1e-9, 1.0)
    accepted, h = c.decide(1e-3, 0.5)          # 0.9·0.5^(-0.7/3) = 1.06: within [0.9, 1.5]: kept
    assert accepted and h == 1e-3
    accepted, h = c.decide(1e-3, 8.0)          # rejected: 0.9·8^(-1/3) = 0.45
    assert not accepted and abs(h / 1e-3 - 0.45) < 1e-12
    accepted, h = c.decide(h, 1e-4)            # right after a rejection: no growth
    assert accepted and h <= 0.45e-3 * (1 + 1e-12)
    assert c.accepted == 2 and c.rejected == 1
    floor = StepController(1e-6, 1e-3, 1.0)
    accepted, h = floor.decide(1e-3, 5.0)      # at dt_min: accepted, counted, told
    assert accepted and h == 1e-3 and floor.floor_steps == 1 and "dt_min" in floor.warning()


def adaptive_strip(tmp_path, name, tolerance, sets=(), ranks=1, every=None, tf="ramp(0.05)", t_end=0.05, **kw):
    args = strip_scene(tmp_path, name, q=2000.0, dt=1e-4, t_end=t_end, rho=0.8, tf=tf, **kw)
    sets = [*sets, *([f"analysis.adaptive.tolerance={tolerance}"] if tolerance else []),
            *([f"output.every={every}"] if every else [])]
    out = tmp_path / name
    run_cli(["run", *args, *[x for v in sets for x in ("--set", v)], "--out", out, "--quiet"], ranks=ranks)
    return read_history(out), json.loads((out / "run.json").read_text())


def test_error_and_steps_follow_the_tolerance(tmp_path):
    """The nonlinear ramp-loaded strip of tests/test_dynamics.py (w ≈ 0.035 L at 0.05 s)
    at tolerances 1e-5, 1e-6, 1e-7 against a fixed dt = 1e-5 run (its own error about 1e-9 L,
    Richardson's estimate from a dt = 2e-5 run (2.9e-9 L apart, second order): 2 % of the
    smallest error below, measured 0.53e-7 L): the number of steps grows by 10^(1/3) = 2.15 per decade (the
    estimate's order h³; asserted 1.7 ... 2.7), the error of w at 0.05 s falls with the
    tolerance (at least ×2.5 per decade: a global error of a local-error control falls as
    tol^(2/3) = ×4.6; measured ×12 and ×15: 68 / 170 / 413 steps, errors 0.94 / 0.78 /
    0.53 × tolerance · L), and stays below twice the tolerance times the strip's length
    (the global error of a stable second-order method under local error control is of the
    order of the local tolerance here, as the steps do not accumulate a secular drift on
    a ramp-loaded response; bound 2: round the measured ones)."""
    ref, _ = adaptive_strip(tmp_path, "ref", None, sets=["analysis.dt=1e-5"])
    steps, errors = [], []
    for k, tol in enumerate((1e-5, 1e-6, 1e-7)):
        h, record = adaptive_strip(tmp_path, f"a{k}", tol)
        assert h["time"][-1] == 0.05
        steps.append(len(h["time"]))
        errors.append(abs(h["w"][-1] - ref["w"][-1]))
        assert errors[-1] < 2 * tol * L, (tol, errors[-1])
        assert record["dynamic"]["adaptive"]["steps_accepted"] == steps[-1]
    ratios = np.array(steps[1:]) / steps[:-1]
    assert np.all((ratios > 1.7) & (ratios < 2.7)), steps
    assert errors[0] / errors[1] > 2.5 and errors[1] / errors[2] > 2.5, errors


def test_steps_land_on_output_times_and_load_kinks(tmp_path):
    """A pulse of 0.0123 s (a jump of the load: not on any step grid) on the strip, fields
    every 10·dt = 1e-3 s: a step ends at 0.0123 exactly (the impulse is the pulse's, not
    a step's more or less), fields are written at k·1e-3 s and at t_end, and at no other time."""
    h, _ = adaptive_strip(tmp_path, "p", 1e-6, every=10, tf="pulse(0.0123)", t_end=0.02)
    assert 0.0123 in h["time"]
    xdmf = (tmp_path / "p" / "fields.xdmf").read_text()
    times = np.array([float(x.split('"')[1]) for x in xdmf.split("<Time Value=")[1:]])
    assert np.allclose(times, np.arange(21) * 1e-3, rtol=0, atol=1e-12), times
    # more than one step between two output times: the steps are the controller's, not the grid's
    assert len(h["time"]) > 21


def test_restart_continues_the_controller(tmp_path):
    """The elasto-plastic pendulum of the restart tests (its corner yields) with adaptive
    steps, run to 0.02 s in one go and to 0.01 s then continued with --restart: the same
    history to round-off (the controller's state — last error, rejection flag, counts —
    and the next step come back with the checkpoint; the matrix is renewed at the output
    times in both)."""
    kw = dict(n=4, dt=2e-4, tol=1e-10, model="j2", layers=3, joint="clamp", sy=2e5, every=10)
    whole, part = tmp_path / "whole.toml", tmp_path / "part.toml"
    whole.write_text(scene_text(t_end=0.02, **kw))
    part.write_text(scene_text(t_end=0.01, **kw))
    adapt = ["--set", "analysis.adaptive.tolerance=1e-6"]
    run_cli(["run", whole, "--out", tmp_path / "whole", "--quiet", *adapt])
    run_cli(["run", part, "--out", tmp_path / "part", "--quiet", *adapt])
    run_cli(["run", part, "--restart", tmp_path / "part", "--set", "analysis.t_end=0.02", "--quiet", *adapt])
    a, b = read_history(tmp_path / "whole", start=True), read_history(tmp_path / "part", start=True)
    assert len(a["time"]) == len(b["time"]) and a["wp"][-1] > 0
    for k in a:
        assert np.abs(a[k] - b[k]).max() <= 1e-12 * max(np.abs(a[k]).max(), 1e-300), k
    r = json.loads((tmp_path / "part" / "run.json").read_text())["dynamic"]["adaptive"]
    assert r["steps_accepted"] == len(a["time"]) - 1


@pytest.mark.mpi
def test_one_and_two_ranks_take_the_same_steps(tmp_path):
    a, _ = adaptive_strip(tmp_path, "n1", 1e-6)
    b, _ = adaptive_strip(tmp_path, "n2", 1e-6, ranks=2)
    assert np.array_equal(a["time"], b["time"])
    assert np.abs(a["w"] - b["w"]).max() <= 1e-10 * np.abs(a["w"]).max()


def test_a_step_floor_above_the_need_is_told(tmp_path):
    """tolerance 1e-12 with dt_min = dt = 1e-4: every step is over the tolerance at the
    floor; the run finishes, and its reason and run.json say how many and how far."""
    _, record = adaptive_strip(tmp_path, "f", 1e-12, sets=["analysis.adaptive.dt_min=1e-4"], t_end=0.005)
    ad = record["dynamic"]["adaptive"]
    assert ad["steps_at_dt_min_over_tolerance"] == ad["steps_accepted"] == 50
    assert ad["largest_error_at_dt_min"] > 1
    assert "warning" in record["reason"] and "dt_min" in record["reason"]


def test_alpha2_with_tsadapt(tmp_path):
    """integrator = "alpha2" with analysis.adaptive: PETSc's TSAdapt ('basic', TSALPHA2's
    own error estimate, our tolerance as absolute tolerances on the coordinates, max norm)
    on the same strip over its first 3 ms: it lands on t_end, agrees with the fixed
    dt = 1e-5 reference within the tolerance times the length, and reports its adaptor and
    rejections.  (TSALPHA2's estimate is not filtered: the strip's stiff modes hold its steps
    near 1e-6 s, where ours takes 1e-4 ... 4e-4 s at the same tolerance; docs/theory/dynamics.md.)"""
    ref, _ = adaptive_strip(tmp_path, "ref", None, sets=["analysis.dt=1e-5"], t_end=0.003)
    h, record = adaptive_strip(tmp_path, "a2", 1e-6, integrator="alpha2", t_end=0.003)
    assert abs(h["time"][-1] - 0.003) < 1e-12
    assert abs(h["w"][-1] - ref["w"][-1]) < 1e-6 * L
    assert record["dynamic"]["adaptive"]["adaptor"] == "basic"
    assert record["dynamic"]["adaptive"]["steps_rejected"] > 0
    # its steps are its adaptor's, not the fixed dt's (30)
    assert len(h["time"]) > 30
