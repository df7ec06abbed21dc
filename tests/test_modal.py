"""Natural frequencies (analysis.type = "modal", solvers/eigen.py) against closed forms and
tables: the simply supported plate (Kirchhoff), the cantilever plate (Leissa 1969), the §5.3
cantilever's in-plane bending against the period its dynamic run measures, a free-floating
plate's six zero modes, a free rigid body (1 and 2 ranks: tests/test_sequences.py's modes)."""
import csv
import json
import math

import numpy as np
import pytest

from conftest import RUNS, run_cli
from helpers import rectangle_toml  # noqa: F401  (the shared scene writer)

PLATE = RUNS / "plate_modes_simply_supported.toml"


def read_table(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def kirchhoff_ss(a, b, h, E, nu, rho, count):
    """ω_mn = π²(m²/a² + n²/b²)√(D/ρh), the lowest `count` (m, n ≥ 1)."""
    D = E * h ** 3 / (12 * (1 - nu ** 2))
    w = sorted(math.pi ** 2 * (m * m / a ** 2 + n * n / b ** 2) * math.sqrt(D / (rho * h))
               for m in range(1, 12) for n in range(1, 12))
    return np.array(w[:count])


def test_simply_supported_plate_frequencies_converge_at_second_order(tmp_path):
    """8, 16, 32 elements a side: the error of each of the first ten ω falls by 4 per halving
    (second order: the gradient-deficient element's bending, without the twist r_uv, is
    complete to the quadratic terms only): from 16 to 32 the measured orders are 1.88-1.99
    (mean 1.95; the higher modes, fewer elements a wave, still approaching 2); from 8 to 16 the
    6th/7th modes (ω 2334 and 2363 exactly, 1.2 % apart) come in swapped order on 8 x 8, so
    that pair is not compared there.  At 32 x 32 (the scene's mesh) the ten are within 0.5 %
    of the closed form (the issue's bound; measured 0.05-0.36 %, all below), the modes' tables
    complete: generalized mass > 0, no zero modes, every residual below 1e-8."""
    exact = kirchhoff_ss(1.0, 0.8, 0.01, 2.1e11, 0.3, 7800.0, 10)
    errors = []
    for n in (8, 16, 32):
        out = tmp_path / f"n{n}"
        run_cli(["run", PLATE, "--out", out, "--quiet", "--set", f"body.plate.divisions=[{n},{n}]"])
        errors.append(np.abs(read_table(out / "modes.csv")["omega"] - exact) / exact)
    orders = np.log2(errors[0] / errors[1]), np.log2(errors[1] / errors[2])
    assert np.all((orders[1] > 1.8) & (orders[1] < 2.1)) and orders[1].mean() > 1.9, orders
    assert np.all(orders[0][:5] > 1.7), orders
    assert errors[2].max() < 5e-3, errors[2]
    t = read_table(tmp_path / "n32" / "modes.csv")
    assert np.all(t["generalized_mass"] > 0) and not t["zero_mode"].any()
    run = json.loads((tmp_path / "n32" / "run.json").read_text())
    assert run["exit_status"] == 0 and run["modal"]["converged"] >= 10
    assert max(run["modal"]["relative_errors"]) < 1e-8


def _square_plate(tmp_path, fix, modes, n=16, extra=""):
    text = ('title = "square plate"\n' + rectangle_toml("plate", [1.0, 1.0], [n, n], 0.01, 2.1e11, 0.3, 7800.0)
            + fix + f'\n[analysis]\ntype = "modal"\nmodes = {modes}\n' + extra)
    scene = tmp_path / "plate.toml"
    scene.write_text(text)
    return scene


def _parameter(omega):
    """λ² = ω a² √(ρh/D) of the square plate above."""
    D = 2.1e11 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    return omega * math.sqrt(7800.0 * 0.01 / D)


def test_cantilever_plate_against_leissa(tmp_path):
    """CFFF square plate, 16 x 16: the first five frequency parameters within 1 % of Leissa's
    (tests/data/refs/leissa_plates.md): measured 0.2-0.6 % below them, the bound leaving the
    16 x 16 mesh's second-order error (test above: 0.2-1.4 % on the simply supported plate's
    first ten at this mesh) its room."""
    fix = '\n[[fix]]\nat = ["plate:u=0"]\ncoords = ["r", "r_u", "r_v"]\n'
    out = tmp_path / "o"
    run_cli(["run", _square_plate(tmp_path, fix, 5), "--out", out, "--quiet"])
    lam = _parameter(read_table(out / "modes.csv")["omega"])
    leissa = np.array([3.492, 8.525, 21.43, 27.33, 31.11])
    assert np.all(np.abs(lam - leissa) / leissa < 1e-2), (lam, leissa)


def test_free_plate_has_six_zero_modes_then_leissas(tmp_path):
    """Nothing held: the six rigid motions come first as zero modes (ω² round-off, flagged
    zero_mode), then the elastic ones against the FFFF values within 2 % (measured 0.1-1.0 %
    below them; the reference is Barton's approximation, about 1 % above Ritz solutions with
    more terms: tests/data/refs/leissa_plates.md)."""
    out = tmp_path / "o"
    run_cli(["run", _square_plate(tmp_path, "", 10), "--out", out, "--quiet"])
    t = read_table(out / "modes.csv")
    assert t["zero_mode"][:6].all() and not t["zero_mode"][6:].any(), t["zero_mode"]
    assert np.all(t["omega"][:6] == 0.0)
    lam = _parameter(t["omega"][6:])
    ref = np.array([13.49, 19.79, 24.43, 35.02])
    assert np.all(np.abs(lam - ref) / ref < 2e-2), (lam, ref)
    # the zero modes carry the plate's whole mass in translation: Σ effective mass = ρ h a²
    total = 7800.0 * 0.01 * 1.0
    for axis in "xyz":
        assert abs(t[f"effective_mass_{axis}"][:6].sum() - total) < 1e-6 * total, axis


def test_li_5_3_cantilever_first_frequency_is_the_period_its_dynamic_run_measures(tmp_path):
    """§5.3's elastic cantilever (in-plane, 12 x 6): the tip load applied suddenly makes the
    tip swing about its static deflection at the first in-plane bending mode's frequency.
    The dynamic run's ω (the least-squares fit of c + a cos ωt + b sin ωt to the tip
    displacement over its 0.1 s, 2.6 periods, ω by a grid search refined to 1e-4 rad/s)
    against ω₁ of the modal analysis of the same mesh: within 1e-3 (measured 2.2e-5 at dt = 2e-4,
    7e-5 at the scene's 1e-4: generalized-α's period error at ω dt = 0.033 is ~1e-4, the second
    mode, ~6 ω₁ and a few
    percent of the amplitude, nearly averages out of the fit; the times between maxima would
    not do: the second mode shifts each maximum by up to ~2 % of the period)."""
    import tomllib

    import tomli_w
    from conftest import read_history
    raw = tomllib.loads((RUNS / "li2021_5_3_cantilever_elastic.toml").read_text())
    raw["body"][0]["divisions"] = [12, 6]
    raw["analysis"]["dt"] = 2e-4
    raw["output"] = {"every": 1000}
    dynamic = tmp_path / "dynamic.toml"
    dynamic.write_text(tomli_w.dumps(raw))
    run_cli(["run", dynamic, "--out", tmp_path / "d", "--quiet"])
    h = read_history(tmp_path / "d")
    t, u = np.asarray(h["time"]), np.asarray(h["vA"])

    def misfit(w):
        A = np.stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)], axis=1)
        return float(np.sum((A @ np.linalg.lstsq(A, u, rcond=None)[0] - u) ** 2))
    grid = np.arange(50.0, 400.0, 0.05)
    w0 = grid[int(np.argmin([misfit(w) for w in grid]))]
    fine = np.arange(w0 - 0.05, w0 + 0.05, 1e-4)
    measured = fine[int(np.argmin([misfit(w) for w in fine]))]
    raw["analysis"] = {"type": "modal", "modes": 1}
    raw["probe"] = [p for p in raw["probe"] if p["name"] == "vA"]
    raw.pop("output")
    modal = tmp_path / "modal.toml"
    modal.write_text(tomli_w.dumps(raw))
    run_cli(["run", modal, "--out", tmp_path / "m", "--quiet"])
    omega = read_table(tmp_path / "m" / "modes.csv")["omega"][0]
    assert abs(omega - measured) < 1e-3 * omega, (omega, measured)
    run = json.loads((tmp_path / "m" / "run.json").read_text())
    assert run["modal"]["notes"] and "load" in run["modal"]["notes"][0]     # (the tip load does not enter)


def test_a_free_rigid_body_has_six_zero_modes(tmp_path):
    """A rigid body alone (natural coordinates: 12 coordinates, 6 normality equations in the
    saddle point): its 6 degrees of freedom are rigid motions, all zero modes; their
    effective masses in translation sum to the body's mass along each axis."""
    import tomllib

    import tomli_w
    from conftest import FREE_BODY
    raw = tomllib.loads(FREE_BODY.read_text())
    raw["analysis"] = {"type": "modal", "modes": 6}
    raw.pop("output", None)
    raw["probe"] = []
    raw["body"][0].pop("angular_velocity", None)
    scene = tmp_path / "body.toml"
    scene.write_text(tomli_w.dumps(raw))
    run_cli(["run", scene, "--out", tmp_path / "o", "--quiet"])
    t = read_table(tmp_path / "o" / "modes.csv")
    assert t["zero_mode"].all(), t["eigenvalue"]
    mass = raw["body"][0]["mass"]
    for axis in "xyz":
        assert abs(t[f"effective_mass_{axis}"].sum() - mass) < 1e-8 * mass, axis


def test_a_dynamic_run_notes_its_time_step_against_the_highest_frequency(tmp_path):
    """run.json's dynamic.time_step: ω_max·dt from the element bound (Irons & Treharne:
    ω_max ≤ max_e ω_e), against the highest frequency of a small model (a 4 x 1 cantilever
    strip; its highest mode: the modal analysis' mode nearest target_hz = 1e9, above them
    all): the bound is at or above it (an upper bound) and within a factor 2.5 of it
    (measured 1.0007 times it), and the resolved
    frequency is 1/(20 dt) (20 steps a period: generalized-α's period error below 1 %)."""
    strip = ('title = "strip"\n' + rectangle_toml("strip", [1.0, 0.1], [4, 1], 0.01, 2.1e11, 0.3, 7800.0)
             + '\n[[fix]]\nat = ["strip:u=0"]\ncoords = ["r", "r_u", "r_v"]\n')
    dyn = tmp_path / "dyn.toml"
    dyn.write_text(strip + '\n[analysis]\ntype = "dynamic"\ndt = 1e-5\nt_end = 1e-4\n')
    run_cli(["run", dyn, "--out", tmp_path / "d", "--quiet"])
    note = json.loads((tmp_path / "d" / "run.json").read_text())["dynamic"]["time_step"]
    modal = tmp_path / "modal.toml"
    modal.write_text(strip + '\n[analysis]\ntype = "modal"\nmodes = 1\ntarget_hz = 1e9\n')
    run_cli(["run", modal, "--out", tmp_path / "m", "--quiet"])
    omega_max = read_table(tmp_path / "m" / "modes.csv")["omega"].max()
    assert omega_max <= note["omega_max_bound"] <= 2.5 * omega_max, (omega_max, note)
    assert note["omega_max_dt"] == pytest.approx(note["omega_max_bound"] * 1e-5, rel=1e-12)
    assert note["resolved_frequency_hz"] == pytest.approx(1 / (20 * 1e-5), rel=1e-12)
