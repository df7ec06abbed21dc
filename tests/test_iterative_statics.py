"""Statics with an iterative solver (issue 35 item 5): -ksp_type cg -pc_type gamg, the
rigid-body motions as the multigrid's near null space (solvers/near_null_space.py), on the
clamped plate of runs/clamped_plate_pressure.toml."""
import json

import pytest

from conftest import RUNS, read_history, run_cli

PLATE = RUNS / "clamped_plate_pressure.toml"


def _centre_deflection_closed_form(p=1.0, a=1.0, E=1e7, t=0.01, nu=0.3):
    """Timoshenko & Woinowsky-Krieger (1959) Table 35: w = 0.00126 p a^4 / D at the centre of
    a clamped square plate (the coefficient to 3 digits)."""
    return 0.00126 * p * a ** 4 / (E * t ** 3 / (12 * (1 - nu ** 2)))


@pytest.mark.parametrize("solver", ["direct", "gamg"])
def test_clamped_plate_under_pressure_against_the_table(tmp_path, solver):
    """The 16 x 16 plate's centre deflection within 0.5 % of the table (its coefficient's
    rounding is 0.4 %; measured +0.18 %), by MUMPS and by CG + GAMG alike (the iterative
    solve at ksp_rtol 1e-10 under Newton's 1e-10: the same deflection to 1e-8), and the
    Krylov work in run.json."""
    extra = ["-ksp_type", "cg", "-pc_type", "gamg", "-ksp_rtol", "1e-10"] if solver == "gamg" else []
    run_cli(["run", PLATE, "--out", tmp_path / solver, "--quiet", *extra])
    w = read_history(tmp_path / solver)["w_centre"][-1]
    assert abs(w / _centre_deflection_closed_form() - 1) < 5e-3, w
    work = json.loads((tmp_path / solver / "run.json").read_text())["work"]
    if solver == "gamg":
        run_cli(["run", PLATE, "--out", tmp_path / "direct", "--quiet"])
        assert abs(w / read_history(tmp_path / "direct")["w_centre"][-1] - 1) < 1e-8
        # multigrid with the rigid motions: tens of iterations a solve (block Jacobi: ~160 on 60 x 60)
        assert work["krylov_solves"] == work["newton_iterations"] and work["krylov_iterations"] < 60 * work["krylov_solves"]
    else:
        assert "krylov_solves" not in work
