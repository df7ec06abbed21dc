"""The Python API (ancf_petsc.Scene / run / Results) and the examples that use it."""
import re

import numpy as np
import pytest

from conftest import ROOT, RUNS, read_history, run_cli, run_python

STRIP = RUNS / "li2021_5_1_strip_plastic.toml"


@pytest.fixture
def api():
    import ancf_petsc
    return ancf_petsc


def test_api_run_equals_the_command_line(tmp_path, api, petsc_options):
    """Scene + with_overrides + run give the very run of `ancf-petsc run --set`: the same
    history to the last digit (the same code path: runner.run)."""
    scene = api.Scene.from_toml(STRIP).with_overrides({"analysis.steps": 10, "body.strip.thickness_points": 5})
    res = api.run(scene, out=tmp_path / "api")
    run_cli(["run", STRIP, "--out", tmp_path / "cli", "--quiet", "--set", "analysis.steps=10",
             "--set", "body.strip.thickness_points=5"])
    cli = read_history(tmp_path / "cli", start=True)
    for name in ("step", "load_factor", "wA", "F", "eps_p_max"):
        assert np.array_equal(res.history[name], cli[name]), name
    assert list(res.steps) == list(range(0, 11)) and res.info["converged"] and res.info["scene"] == STRIP.name
    # fields: the reference state and every step (output.every = 1 here), nodes x 3
    assert list(res.field_steps()) == list(range(11))
    u = res.field("displacement", step=10)
    assert u.shape == (62, 3) and np.isclose(u[:, 2].max(), 4.0)       # the tip corners driven to w = 4
    assert np.array_equal(res.field("displacement", step=0), np.zeros((62, 3)))
    assert res.field("eps_p_layers").shape == (30, 5)
    with pytest.raises(KeyError, match=r"no field 'stress'"):
        res.field("stress")
    with pytest.raises(KeyError, match=r"no fields at step 11 \(written at steps 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10\)"):
        res.field("position", step=11)
    assert api.Results(tmp_path / "cli").history["F"][-1] == res.history["F"][-1]


def test_api_validation_names_the_key(api):
    scene = api.Scene.from_toml(STRIP)
    from ancf_petsc.io.scene import SceneError
    with pytest.raises(SceneError, match=r"li2021_5_1_strip_plastic\.toml: body\.strip\.thickness: must be > 0"):
        scene.with_overrides({"body.strip.thickness": -0.1})
    with pytest.raises(SceneError, match=r"analysis\.stepz"):
        scene.with_overrides({"analysis.stepz": 3})
    with pytest.raises(SceneError, match=r"my\.toml: .*body"):
        api.Scene.from_dict({"analysis": {"type": "static"}}, name="my.toml")
    with pytest.raises(SceneError, match=r"a set has no TOML form"):
        scene.with_overrides({"analysis.steps": {1, 2}})
    # the dict form of a file is the same scene
    import tomllib
    same = api.Scene.from_dict(tomllib.loads(STRIP.read_text()), name=STRIP.name)
    assert same.validated["analysis"] == scene.validated["analysis"]


def test_api_petsc_options_win_and_are_put_back(tmp_path, api, petsc_options):
    """petsc_options act as command-line options for that run only: one Newton iteration
    allowed makes the first step fail (RunFailed, the run recorded), and the options
    database is as before afterwards."""
    from petsc4py import PETSc
    from ancf_petsc.io.run_record import RunFailed
    scene = api.Scene.from_toml(STRIP).with_overrides({"analysis.max_cutbacks": 0})
    with pytest.raises(RunFailed, match=r"step 1 .* did not converge"):
        api.run(scene, out=tmp_path / "one", petsc_options={"-snes_max_it": 1})
    assert not PETSc.Options().hasName("snes_max_it")
    assert api.Results(tmp_path / "one").info["converged"] is False


def test_api_under_mpirun_every_rank_gets_the_results(tmp_path):
    script = tmp_path / "two.py"
    script.write_text(f"""
from pathlib import Path
from mpi4py import MPI
from ancf_petsc import Scene, run
res = run(Scene.from_toml({str(STRIP)!r}).with_overrides({{"analysis.steps": 4}}), out={str(tmp_path / 'out')!r})
Path({str(tmp_path)!r}, f"rank{{MPI.COMM_WORLD.rank}}.txt").write_text(f"{{res.info['ranks']}} {{res.history['F'][-1]!r}}")
""")
    run_python([script], ranks=2)
    seen = [(tmp_path / f"rank{r}.txt").read_text() for r in (0, 1)]
    assert seen[0] == seen[1] and seen[0].startswith("2 "), seen


def test_example_thickness_sweep(tmp_path):
    """examples/thickness_sweep_5_1.py runs and plots.  Its numbers: at w = 4 the strip's
    clamped end is fully plastic (eps_p_max 7-10 times the yield strain), where the moment
    is the plastic moment σ_y b h²/4, so F scales as h²; the elastic core (2 ε_y / κ thick)
    and the hardening (K = E/1000) keep it within 2 % of that (seen 0.6 %)."""
    proc = run_python([ROOT / "examples" / "thickness_sweep_5_1.py", tmp_path, "--steps", "10"])
    F = {float(h): float(f) for h, f in re.findall(r"h = ([0-9.]+): F = ([0-9.]+)", proc.stdout)}
    assert sorted(F) == [0.08, 0.1, 0.12] and (tmp_path / "F_w.png").stat().st_size > 10000
    for h in (0.08, 0.12):
        assert abs(F[h] / F[0.1] / (h / 0.1) ** 2 - 1) < 0.02, F


def test_example_timestep_study(tmp_path):
    """examples/timestep_study_5_4.py runs (a short window: the time-step error falls with dt)."""
    proc = run_python([ROOT / "examples" / "timestep_study_5_4.py", tmp_path, "--t-end", "0.01",
                       "--dts", "1e-3", "5e-4", "2.5e-4"])
    assert len(re.findall(r"dt = [0-9.e-]+: \d+ steps", proc.stdout)) == 3, proc.stdout


def test_example_slider_crank_time_step(tmp_path):
    """examples/slider_crank_time_step.py: the first turn's time against the energy integral
    falls at generalized-α's second order (seen 1.99 from dt = 8e-3 to 4e-3, then 2.00 to
    1e-3; the order within 0.1 of 2) and is 2.2e-4 off at dt = 8e-3 (bound 5e-4)."""
    proc = run_python([ROOT / "examples" / "slider_crank_time_step.py", tmp_path, "--dts", "8e-3", "4e-3"])
    errors = [float(e) for e in re.findall(r"error ([-+0-9.e]+)", proc.stdout)]
    orders = [float(o) for o in re.findall(r"order ([0-9.]+)", proc.stdout)]
    assert len(errors) == 2 and abs(errors[0]) < 5e-4 and len(orders) == 1 and abs(orders[0] - 2) < 0.1, proc.stdout


def test_example_pressure_strip_sweep(tmp_path):
    """examples/pressure_strip_sweep.py runs and plots; from the plate regime (q = 0.1, w = 0.13 h,
    5 % under the linear plate's already) to the membrane regime (q = 200, w = 4.4 h, 23 times
    under it) every centre deflection within 1e-3 of the closed form (the small-slope
    membrane strain's error grows with the strain, test_pressure.py; seen 7.6e-6, 1.1e-4 and
    6.2e-4)."""
    proc = run_python([ROOT / "examples" / "pressure_strip_sweep.py", tmp_path, "--pressures", "0.1", "5", "200"])
    errors = [float(e) for e in re.findall(r"error ([-+0-9.e]+)", proc.stdout)]
    assert len(errors) == 3 and (tmp_path / "w_q.png").stat().st_size > 10000, proc.stdout
    assert max(map(abs, errors)) < 1e-3, proc.stdout


def test_example_pretension_frequency_sweep(tmp_path):
    """examples/pretension_frequency_sweep.py runs a sequence per tension and plots; ω₁
    within 1e-3 of the pre-stressed beam from T = 0.1 to 10 Euler loads (measured 2.7e-5 at
    T_E, the mesh's error; 4.1e-4 at 10 T_E, about half the stretch T/EA = 8e-4 that the
    formula, on the reference length and mass, leaves out)."""
    proc = run_python([ROOT / "examples" / "pretension_frequency_sweep.py", tmp_path, "--tensions", "0.1", "1", "10"])
    errors = [float(e) for e in re.findall(r"error ([-+0-9.e]+)", proc.stdout)]
    assert len(errors) == 3 and (tmp_path / "omega_T.png").stat().st_size > 10000, proc.stdout
    assert max(map(abs, errors)) < 1e-3, proc.stdout


def test_example_roof_imperfection_sensitivity(tmp_path):
    """examples/roof_imperfection_sensitivity.py: buckling, its mode as imperfection, then the
    arc length, per amplitude.  With a = 0 the sequence's limit load is the perfect roof's,
    which tests/test_arclength_scenes.py holds to ABAQUS S4R (0.6 %): 0.7408 here against the
    plain scene's 0.7406 (its own given steps sample the flat maximum elsewhere: 3e-4; bound
    3e-3); along the mode (a = -h/10) it falls (measured 0.638, -14 %), against it (+h/10) it
    rises (0.857)."""
    proc = run_python([ROOT / "examples" / "roof_imperfection_sensitivity.py", tmp_path, "--amplitudes",
                       "-1.27", "0", "1.27"])
    limits = [float(v) for v in re.findall(r"first limit load ([0-9.e+-]+)", proc.stdout)]
    assert len(limits) == 3 and (tmp_path / "limit_a.png").stat().st_size > 5000, proc.stdout
    assert limits[0] < limits[1] < limits[2], limits
    run_cli(["run", ROOT / "runs" / "sze_3_8_hinged_roof.toml", "--out", tmp_path / "plain", "--quiet",
             "--set", "analysis.stop={probe=\"W_C\", below=-15.0}", "--set", "analysis.initial_load_factor=0.05"])
    import json
    plain = json.loads((tmp_path / "plain" / "run.json").read_text())["path"]["limit_points"][0]["load_factor"]
    assert abs(limits[1] - plain) < 3e-3 * plain, (limits[1], plain)
