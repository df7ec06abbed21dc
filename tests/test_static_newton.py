"""Static Newton from a predicted start (issue 13, item 0).

The §5.1 strip in 10 steps (0.4 of tip travel each) used to "diverge" in 12 of 28
increments: the secant predictor extrapolates the nodal positions and slope vectors of the
rotating strip linearly, which stretches it by about Δθ² (3.6e-3 at step 2, where the
solution's membrane strain is 1e-5 and the yield strain 2e-3); the predicted state yields in
membrane tension at half the layer points, its plastic tangent (H/E = 1e-3) sends the first
correction to 5 times the whole increment, and Newton never comes back.  The first Newton
correction now must halve the residual, else the step restarts from the last converged
state (and the rest of the run does without the predictor)."""
import json

from conftest import RUNS, read_history, run_cli

STRIP = RUNS / "li2021_5_1_strip_plastic.toml"
REFINED = ["--set", "body.strip.divisions=[30,3]", "--set", "body.strip.thickness_points=9"]


def _run(tmp_path, steps):
    out = tmp_path / f"steps{steps}"
    proc = run_cli(["run", STRIP, "--out", out, *REFINED, "--set", f"analysis.steps={steps}"])
    return proc, read_history(out), json.loads((out / "run.json").read_text())


def test_large_plastic_steps_converge_without_cutback(tmp_path):
    proc, h, info = _run(tmp_path, 10)
    assert "cutting the increment" not in proc.stdout
    assert list(h["step"]) == list(range(1, 11))
    # at most 7 per step (seen 4-6, 7 at step 9): the test measures the residual against the
    # driving force's increment (test_displacement_controlled_steps_meet_the_tolerance_in_force);
    # its last iterations are quadratic (step 9: 4e-2, 4e-6, 1e-8 against a yardstick of 6e-7).
    # The constraint rows' weight as yardstick stopped them two iterations earlier (3-5 per
    # step, which this bound was first set from), 2e-4 off the converged reaction
    assert max(h["iterations"]) <= 7, list(h["iterations"])
    assert "secant-predicted start" in proc.stdout          # the rejected predictor is said
    # all the work, the one rejected first correction included: at most 7 per step
    assert info["work"]["factorizations"] <= 70, info["work"]


def test_load_step_error_is_first_order(tmp_path):
    """The return map is backward Euler along the path: the tip force at w = 4 converges
    linearly in the step size (seen: F10 - F20 = -2.2e-3, F20 - F40 = -1.1e-3, ratio 2.0).
    The ratio between 1.5 and 2.7 allows the second-order remainder at these step sizes
    and rejects a zeroth-order (non-converging) or a spurious path."""
    F = {n: _run(tmp_path, n)[1]["F"][-1] for n in (10, 20, 40)}
    ratio = (F[20] - F[10]) / (F[40] - F[20])
    assert 1.5 < ratio < 2.7, (F, ratio)


def test_small_sequential_systems_use_petscs_cholesky_with_the_mumps_answer(tmp_path):
    """The linear solver by size (solvers/options.py, SMALL_SEQUENTIAL_UNKNOWNS): Sze §3.1
    (306 unknowns, one rank, symmetric statics) is factored by PETSc's own Cholesky in RCM
    order, a larger one (the 16x16 plate, 2601) by MUMPS, and a small dynamic system (a
    saddle point with multipliers) by neither: solvers/sequential_lu.py (tested in
    test_sequential_lu.py); -pc_factor_mat_solver_type on the command line wins.  The
    same Newton path as MUMPS' pivoted LDLᵀ: the same iterations per step, and the
    histories within 1e-9 of their range (both converge each step to a relative residual of
    1e-8, so the iterates agree far below that; seen 1e-15)."""
    import numpy as np

    def solver(out):
        info = json.loads((out / "run.json").read_text())
        return info["options"].get("pc_factor_mat_solver_type"), info["options"].get("pc_factor_mat_ordering_type")

    sze = RUNS / "sze_3_1_end_shear.toml"
    run_cli(["run", sze, "--out", tmp_path / "own", "--quiet"])
    run_cli(["run", sze, "--out", tmp_path / "mumps", "--quiet", "-pc_factor_mat_solver_type", "mumps"])
    assert solver(tmp_path / "own") == ("petsc", "rcm")
    assert solver(tmp_path / "mumps") == ("mumps", None)
    a, b = read_history(tmp_path / "own"), read_history(tmp_path / "mumps")
    assert list(a["iterations"]) == list(b["iterations"])
    for k in ("u_tip", "w_tip", "support_z"):
        assert np.abs(a[k] - b[k]).max() <= 1e-9 * np.ptp(b[k]), k
    plate = RUNS.parent / "tests" / "data" / "scenes" / "clamped_plate.toml"
    run_cli(["run", plate, "--out", tmp_path / "plate", "--quiet"])
    assert solver(tmp_path / "plate") == ("mumps", None)
    from test_joints import scene_text            # a 4x4 plate pendulum: 225 unknowns and a joint
    pendulum = tmp_path / "pendulum.toml"
    pendulum.write_text(scene_text(t_end=5e-4))
    run_cli(["run", pendulum, "--out", tmp_path / "dyn", "--quiet"])
    assert solver(tmp_path / "dyn")[0] is None           # not PETSc's Cholesky: no pivoting there
    assert json.loads((tmp_path / "dyn" / "run.json").read_text())["options"]["pc_type"] == "python"


def test_displacement_controlled_steps_meet_the_tolerance_in_force(tmp_path):
    """Under prescribed motion the step's yardstick is the driving force's increment (the
    driven rows' reactions since the step's start, at least their average increment so
    far), not the constraint rows' weighted jump s·Δq̄, which on the §5.1 strip is ~1e4 times
    the reaction and let tolerance 1e-6 accept residual forces of 1e-3 of it: the modified
    policy, which stops right at the tolerance, then ended 3.6e-3 off full Newton in F.
    Now both converge each step to 1e-6 of a force increment of ~F/20, so their reactions
    agree to ~1e-7 of F; 1e-5 leaves room for the path dependence of plasticity (a layer
    point yielding one step later moves F by less than its own residual share) and fails
    the old yardstick by two orders."""
    import numpy as np

    def strip(name, *extra):
        out = tmp_path / name
        run_cli(["run", STRIP, "--out", out, "--quiet", *extra])
        return read_history(out), json.loads((out / "run.json").read_text())

    full, _ = strip("full", "--set", "analysis.tolerance=1e-10")
    modified, info = strip("modified", "--set", "analysis.newton=modified")
    assert np.allclose(full["wA"], modified["wA"], rtol=1e-12)
    assert full["eps_p_max"][-1] > 0.01                  # deep in the plastic range
    assert np.abs(modified["F"] / full["F"] - 1).max() < 1e-5, np.abs(modified["F"] / full["F"] - 1).max()
    assert info["work"]["factorizations"] < info["work"]["newton_iterations"]   # the policy kept matrices
