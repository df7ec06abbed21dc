"""The arc length's default step control (analysis.step_control = "auto"): a scene with no step
settings traces a snap-through on any mesh and lands on its stop value; the paper's plain
method, as given, says when its increments turned too much (docs/theory/arclength.md)."""
import json
import re

import numpy as np
import pytest

from conftest import RUNS, read_history, reference_table, run_cli

ROOF = RUNS / "sze_3_8_hinged_roof.toml"


def roof_without_step_settings(tmp_path):
    """The Sze §3.8 roof scene with its step settings (initial_load_factor, max_arc_length) removed."""
    text = re.sub(r"^(initial_load_factor|max_arc_length) = .*\n", "", ROOF.read_text(), flags=re.M)
    assert "initial_load_factor" not in text.split("[analysis]")[1].split("[[probe]]")[0]
    scene = tmp_path / "roof_auto.toml"
    scene.write_text(text)
    return scene


def limit_loads(h):
    """(the load maximum before the snap, the minimum after it) of a roof history."""
    w, P = -h["W_C"], h["load_factor"]
    return P[w < 15].max(), P[(w > 15) & (w < 25)].min()


@pytest.mark.parametrize("n", [8, 12, 16])
def test_no_step_settings_trace_the_roof_snap_on_three_meshes(tmp_path, n):
    """No arc_length, initial_load_factor or max_arc_length: the same scene on 8x8, 12x12 and
    16x16 against a finely stepped run of the same mesh (increments <= 0.6 n/8 of the
    coordinates' norm):
    - every increment lies on the fine path: the load factor at its W_C within 2e-4 of the
      fine path's (linear between its increments; seen 4.4e-5 to 4.5e-5, most of it the fine
      path's own interpolation error: 1.5e-5 against a path twice as finely stepped);
    - both limit loads within 0.3 % of the fine run's (seen 0.002-0.08 %: the increments
      bracket each extreme; the sampled extreme of 30 increments is what limits it);
    - the snap is passed, not stepped over: both limit points are in run.json;
    - the last increment ends on the stop value W_C = -30 (to 1e-9 of it);
    - the number of increments does not depend on the mesh (seen 32-33 on 8x8 to 24x24)."""
    scene = roof_without_step_settings(tmp_path)
    mesh = ["--set", f"body.roof.divisions=[{n},{n}]"]
    run_cli(["run", scene, "--out", tmp_path / "auto", "--quiet", *mesh])
    run_cli(["run", scene, "--out", tmp_path / "fine", "--quiet", *mesh,
             "--set", f"analysis.max_arc_length={0.6 * n / 8}", "--set", "analysis.max_steps=3000"])
    h, hf = read_history(tmp_path / "auto"), read_history(tmp_path / "fine")
    info = json.loads((tmp_path / "auto" / "run.json").read_text())
    path = info["path"]
    assert info["exit_status"] == 0 and path["step_control"] == "auto" and path["coarse_increments"] == 0
    on_fine = np.interp(-h["W_C"], -hf["W_C"], hf["load_factor"])
    assert np.abs(on_fine - h["load_factor"]).max() < 2e-4
    for ours, fine in zip(limit_loads(h), limit_loads(hf)):
        assert abs(ours / fine - 1) < 3e-3, (ours, fine)
    kinds = [lp["kind"] for lp in path["limit_points"]]
    assert kinds == ["maximum", "minimum"], path["limit_points"]
    # W_C at the sampled maximum: the load is flat there, so W_C is the increment that came
    # nearest (the fine path's maximum is at -10.4; increments there are ~1 apart in W_C)
    assert path["limit_points"][0]["probes"]["W_C"] == pytest.approx(-10.4, abs=1.0)
    assert h["W_C"][-1] == pytest.approx(-30.0, rel=1e-9) and path["landed"] is True
    assert 25 <= info["steps"] <= 45, info["steps"]


def test_auto_caps_a_first_increment_that_would_step_over_the_snap(tmp_path):
    """A first arc length of 500 (or a first load factor of 5): the plain method jumps past
    both limit points in one increment and lands on the far branch (λ = 206 at W_C = -30),
    warning that the increment turned the path more than max_turn; the auto control caps the
    first increment (to a fifth of the linear response's length to the stop) and traces the
    path as without the setting: limit loads within 0.6 % and 2.5 % of ABAQUS S4R's (the
    tolerances of test_hinged_roof_follows_sze_through_both_limit_points)."""
    scene = roof_without_step_settings(tmp_path)
    ref = reference_table("sze2004_3_8_hinged_roof_h12p7_isotropic.csv")
    Pr, wr = ref[:, 0], ref[:, 1]
    ref_limits = Pr[wr < 15].max(), Pr[(wr > 15) & (wr < 25)].min()
    for label, setting in (("arc", "analysis.arc_length=500"), ("lambda", "analysis.initial_load_factor=5")):
        run_cli(["run", scene, "--out", tmp_path / label, "--quiet", "--set", setting])
        h = read_history(tmp_path / label)
        for ours, reference, tol in zip(limit_loads(h), ref_limits, (0.006, 0.025)):
            assert abs(ours / reference - 1) < tol, (label, ours, reference)
    run_cli(["run", scene, "--out", tmp_path / "plain", "--quiet", "--set", "analysis.arc_length=500",
             "--set", 'analysis.step_control="plain"'])
    info = json.loads((tmp_path / "plain" / "run.json").read_text())
    assert info["steps"] == 1 and info["path"]["coarse_increments"] == 1 and not info["path"]["limit_points"]
    # the paper's method keeps its increments as given, and says so (exit 0: the user asked for them)
    assert info["exit_status"] == 0 and "warning: 1 increment(s) turned the path more than max_turn" in info["reason"]


def test_a_load_factor_stop_is_landed_on_exactly_at_newtons_state(tmp_path):
    """stop = {load_factor above 1} on Sze §3.1 (end shear, a smooth path): the last increment
    is shortened to end on λ = 1 (to 1e-9), and the tip there equals a load-controlled Newton
    solve at λ = 1 (40 steps, tolerance 1e-10) to 1e-6 relative: both are converged
    equilibria of the same mesh at the same load (arc length tolerance 1e-8 of the forces, whose
    displacement error is of that order times the tangent's condition on this strip)."""
    scene = RUNS / "sze_3_1_end_shear.toml"
    text = re.sub(r"\[analysis\][^\[]*", '[analysis]\ntype = "arclength"\ntolerance = 1e-8\n'
                  'stop = { probe = "load_factor", above = 1.0 }\n\n', scene.read_text(), count=1)
    (tmp_path / "al.toml").write_text(text)
    run_cli(["run", tmp_path / "al.toml", "--out", tmp_path / "al", "--quiet"])
    run_cli(["run", scene, "--out", tmp_path / "newton", "--quiet", "--set", "analysis.steps=40",
             "--set", "analysis.tolerance=1e-10"])
    ha, hn = read_history(tmp_path / "al"), read_history(tmp_path / "newton")
    assert ha["load_factor"][-1] == pytest.approx(1.0, abs=1e-9)
    assert ha["load_factor"][:-1].max() < 1.0
    for probe in ("w_tip", "u_tip"):
        assert ha[probe][-1] == pytest.approx(hn[probe][-1], rel=1e-6), probe
    path = json.loads((tmp_path / "al" / "run.json").read_text())["path"]
    assert path["landed"] is True and path["limit_points"] == []
