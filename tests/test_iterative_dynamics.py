"""Dynamics' iterative linear solver (issue 35 item 3; solvers/saddle.py): the structural block
by a Krylov method, the joints' multipliers eliminated by their Schur complement; chosen by
analysis.linear_solver or, under "auto", where MUMPS' estimate does not fit the memory."""
import json

import numpy as np
import pytest

from conftest import RUNS, read_history, run_cli

PLATE = RUNS / "li2021_5_4_pendulum_elastic.toml"
MULTIBODY = RUNS / "li2021_5_5_multibody_plastic.toml"


def _largest_difference(a, b, names):
    """max over the probes of |a - b| / max |b| over the run."""
    return max(float(np.abs(a[n] - b[n]).max() / max(np.abs(b[n]).max(), 1e-300)) for n in names)


def test_rigid_body_modes_do_no_work():
    """The six rigid motions (assembly/rigid_modes.py) are in the null space of the elastic
    tangent at the stress-free reference (a rigid motion strains nothing, to first order):
    |K0 z|_inf <= 1e-10 |K0|_inf |z|_inf (round-off), on a flat plate and on a curved cylinder
    patch, all coordinates free."""
    from helpers import assembled_tangent, serial_block, shell_scene

    from ancf_petsc.assembly.rigid_modes import rigid_body_modes
    for surface in ({"surface": "rectangle", "lengths": [0.3, 0.2]},
                    {"surface": "cylinder", "radius": 1.0, "length": 0.5, "axis": "y", "angles": [0.0, 60.0],
                     "axial": [0.0, 0.5]}):
        model, lb = serial_block(shell_scene({**surface, "divisions": [4, 3]}))
        K = assembled_tangent(lb, model.X0, model.ndofs)
        modes = rigid_body_modes(model)
        scale = np.abs(K).sum(axis=1).max()
        for mode in modes:
            assert np.abs(K @ mode).max() <= 1e-10 * scale * np.abs(mode).max(), surface["surface"]
        assert np.linalg.matrix_rank(modes) == 6


@pytest.mark.parametrize("case", ["plate, clamp joint", "multibody, 2 ranks"])
def test_iterative_equals_direct(tmp_path, case):
    """analysis.linear_solver = "iterative" against the direct default, step by step: the §5.4
    plate on its clamp joint (9 multipliers eliminated, CG) and §5.5's rigid hub with its
    plastic arms (joints between rigid and flexible bodies, rigid-body equations: GMRES where
    the plastic tangent is unsymmetric, else CG) on 2 ranks.  The Krylov solves stop at
    ksp_rtol 1e-8 and Newton at its tolerance 1e-6 against the forces: the probes agree to
    1e-6 of their range (measured 1.6e-9 on the plate, 1.8e-9 on the hub's arm),
    and the joints close to round-off either way (the elimination's B Δq = g is exact)."""
    if case.startswith("plate"):
        scene, ranks, sets = PLATE, 1, ["analysis.t_end=0.01", "body.plate.divisions=[12,12]"]
        names = ["tip_ux", "tip_uy", "tip_uz", "joint_fz"]
    else:
        scene, ranks, sets = MULTIBODY, 2, ["analysis.t_end=0.02"]
        names = ["uy", "omega_z", "kinetic", "strain"]     # (ux, uz stay at 1e-10 m in 0.02 s: round-off)
    args = [a for s in sets for a in ("--set", s)]
    run_cli(["run", scene, "--out", tmp_path / "direct", "--quiet", *args], ranks=ranks)
    run_cli(["run", scene, "--out", tmp_path / "krylov", "--quiet", *args,
             "--set", 'analysis.linear_solver="iterative"'], ranks=ranks)
    info = json.loads((tmp_path / "krylov" / "run.json").read_text())
    assert info["linear_solver"] == {"choice": "iterative", "why": "analysis.linear_solver"}
    assert info["options"]["pc_type"] == "bjacobi" and info["options"]["ksp_type"] in ("cg", "gmres")
    assert info["options"]["sub_pc_type"] == ("icc" if info["options"]["ksp_type"] == "cg" else "ilu")
    direct, krylov = read_history(tmp_path / "direct"), read_history(tmp_path / "krylov")
    assert len(direct["step"]) == len(krylov["step"])
    assert _largest_difference(krylov, direct, names) < 1e-6
    if "constraints" in krylov:
        assert np.abs(krylov["constraints"]).max() < 1e-12


def test_a_preconditioner_given_takes_the_structural_block(tmp_path):
    """-pc_type jacobi alone (no analysis.linear_solver): the preconditioner takes the
    structural block, the multipliers eliminated, and the iterative defaults fill in the rest
    (CG, ksp_rtol 1e-8); the answer is the direct one to the tolerance above."""
    args = ["run", PLATE, "--quiet", "--set", "analysis.t_end=0.002", "--set", "body.plate.divisions=[8,8]"]
    run_cli([*args, "--out", tmp_path / "jacobi", "-pc_type", "jacobi"])
    run_cli([*args, "--out", tmp_path / "direct"])
    info = json.loads((tmp_path / "jacobi" / "run.json").read_text())
    assert info["linear_solver"]["choice"] == "options"
    assert info["options"]["ksp_type"] == "cg" and info["options"]["ksp_rtol"] == "1e-08"
    assert info["work"]["krylov_solves"] > info["work"]["newton_iterations"]      # (the W columns too)
    a, b = read_history(tmp_path / "jacobi"), read_history(tmp_path / "direct")
    assert _largest_difference(a, b, ["tip_ux", "tip_uz", "joint_fz"]) < 1e-6


def test_auto_takes_the_factors_out_of_core_then_the_iterative_solver_where_a_factorisation_would_not_fit(tmp_path):
    """analysis.linear_solver = "auto" (the default) on the 50 x 50 plate (23 418 rows, from
    factor_memory.CHECK_UNKNOWNS MUMPS' analysis is asked), MUMPS capped (ICNTL(23)) at
    40 MB a process: the in-core factorisation would not fit (its estimate 70 MB, INFO(15);
    measured) but the out-of-core one does (23 MB, INFO(17)), so the run keeps MUMPS with its
    factors on disk, says so and records why, and gives the in-core run's answer to round-off
    (the same factorisation; 1e-9 of the probes' range); capped at 5 MB neither fits, so the run
    takes the iterative solver and gives the direct run's answer to the tolerance above."""
    args = ["run", PLATE, "--set", "analysis.t_end=0.0003", "--set", "body.plate.divisions=[50,50]",
            "--set", "output.every=100000"]
    run_cli([*args, "--out", tmp_path / "direct", "--quiet"])
    assert json.loads((tmp_path / "direct" / "run.json").read_text())["linear_solver"]["choice"] == "direct"
    direct = read_history(tmp_path / "direct")
    proc = run_cli([*args, "--out", tmp_path / "ooc", "-mat_mumps_icntl_23", "40",
                    "-mat_mumps_ooc_tmpdir", str(tmp_path)])
    assert f"linear solver: direct, its factors out of core (MUMPS ICNTL(22) = 1, on disk in {tmp_path}), since " \
        "the direct solver (MUMPS) would need about 70 MB" in proc.stdout, proc.stdout
    info = json.loads((tmp_path / "ooc" / "run.json").read_text())
    assert info["linear_solver"]["choice"] == "out_of_core" and "40 MB it may use" in info["linear_solver"]["why"]
    assert info["converged"] and info["steps"] == 3
    assert _largest_difference(read_history(tmp_path / "ooc"), direct, ["tip_uz", "joint_fz"]) < 1e-9
    proc = run_cli([*args, "--out", tmp_path / "auto", "-mat_mumps_icntl_23", "5"])
    assert "linear solver: iterative (CG, block Jacobi/ICC(0)), since the direct solver (MUMPS) would need" \
        in proc.stdout
    info = json.loads((tmp_path / "auto" / "run.json").read_text())
    assert info["linear_solver"]["choice"] == "iterative" and "5 MB it may use" in info["linear_solver"]["why"]
    assert "out of core: the direct solver (MUMPS out of core) would need" in info["linear_solver"]["why"]
    assert info["converged"] and info["steps"] == 3
    assert _largest_difference(read_history(tmp_path / "auto"), direct, ["tip_uz", "joint_fz"]) < 1e-6


def test_too_many_multipliers_for_the_elimination_are_refused(tmp_path):
    """A clamp along a whole edge (41 nodes x 9 equations = 369 multipliers) would cost 369
    Krylov solves per matrix: refused with the count and what to use (exit 2, nothing run)."""
    proc = run_cli(["run", PLATE, "--out", tmp_path / "o", "--set", "body.plate.divisions=[2,40]",
                    "--set", 'joint.0.at=["plate:u=0"]', "--set", "analysis.t_end=0.0001",
                    "--set", 'analysis.linear_solver="iterative"'], check=False)
    assert proc.returncode == 2, proc.stderr
    assert "this model has" in proc.stderr and "more than 200" in proc.stderr and "-pc_type lu" in proc.stderr


def test_a_first_matrix_that_would_not_fit_in_core_is_factored_out_of_core(tmp_path, monkeypatch):
    """The saddle-point matrix's own check at the first factorisation (after the set-up's, which
    sees the structural pattern only): where MUMPS' in-core estimate (70 MB on the 50 x 50 plate,
    measured) exceeds what a rank may use and the out-of-core one (23 MB) does not, the run goes
    on out of core instead of ending (run.json dynamic.out_of_core says why) and gives the
    in-core run's answer to round-off (the same factorisation: 1e-9 of the probes' range).  The
    machine's memory bound is set to 40 MB here (in-process, factor_memory.available_mb): a cap
    through ICNTL(23) does not reach this path (seen: under a 30-40 MB cap our check of the
    saddle matrix finds it fitting and MUMPS' printout shows ICNTL(22) = 1 with nothing of ours
    asking; not looked into further)."""
    from ancf_petsc import Scene, run
    from ancf_petsc.solvers import factor_memory
    scene = Scene.from_toml(PLATE).with_overrides({"analysis.t_end": 0.0003, "body.plate.divisions": [50, 50],
                                                   "output.every": 100000, "analysis.linear_solver": "direct"})
    direct = run(scene, out=tmp_path / "direct")
    assert "out_of_core" not in direct.info["dynamic"]
    monkeypatch.setattr(factor_memory, "available_mb", lambda comm, cap=0, reserve=0.0: (40.0, "a 40 MB test bound"))
    ooc = run(scene, out=tmp_path / "ooc", petsc_options={"-mat_mumps_ooc_tmpdir": str(tmp_path)})
    assert ooc.info["converged"] and ooc.info["steps"] == 3
    why = ooc.info["dynamic"]["out_of_core"]
    assert "would need about 70 MB" in why and "more than the 40 MB it may use (a 40 MB test bound)" in why
    assert _largest_difference(ooc.history, direct.history, ["tip_uz", "joint_fz"]) < 1e-9
