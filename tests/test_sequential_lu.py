"""The whole-matrix LU of dynamics' small saddle points (solvers/sequential_lu.py).

PETSc's LU does not pivot: the zero-diagonal rows (multipliers) are placed after the
coordinates they couple to, so that their pivots are Schur complements.  Checked against a
dense solve on a saddle point like dynamics' (a symmetric positive definite block and
constraint rows), on the fallback to MUMPS where a pivot vanishes all the same, and on a
dynamic scene against MUMPS' pivoting LU."""
import json

import numpy as np
from petsc4py import PETSc

from ancf_petsc.solvers.sequential_lu import SequentialLU, take_fallback_notice
from conftest import read_history, run_cli


def _solve_with(dense):
    """(SequentialLU's solution of dense x = b, the dense solution, the PC context, the KSP)."""
    n = dense.shape[0]
    A = PETSc.Mat().createAIJ((n, n), comm=PETSc.COMM_WORLD)
    A.setUp()
    rows, cols = np.nonzero(dense)
    for i, j in zip(rows, cols):
        A.setValue(int(i), int(j), dense[i, j])
    for i in range(n):                       # the zero block's diagonal as explicit zeros (saddle.py)
        if dense[i, i] == 0.0:
            A.setValue(i, i, 0.0)
    A.assemble()
    ksp = PETSc.KSP().create(comm=PETSc.COMM_WORLD)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("python")
    context = SequentialLU()
    pc.setPythonContext(context)
    ksp.setOperators(A)
    b, x = A.createVecs()
    rhs = np.arange(1.0, n + 1.0)
    b.setArray(rhs)
    ksp.solve(b, x)
    return x.getArray().copy(), np.linalg.solve(dense, rhs), context, ksp


def test_saddle_point_solve_matches_the_dense_one():
    """A 1D chain of 30 coordinates (banded SPD block, as a shell strip's) with 4
    constraint rows coupling its ends and middle: a dense LU agrees to round-off (1e-12
    relative: the matrix's condition number is ~1e3); every candidate ordering was
    factored and the one kept has the fewest factor entries."""
    n, m = 30, 4
    K = 4.0 * np.eye(n) - np.eye(n, k=1) - np.eye(n, k=-1) + 0.5 * (np.eye(n, k=2) + np.eye(n, k=-2))
    C = np.zeros((m, n))
    C[0, 0], C[1, 1], C[2, 15], C[3, [28, 29]] = 1.0, 1.0, 1.0, (1.0, -1.0)
    dense = np.block([[K, C.T], [C, np.zeros((m, m))]])
    x, exact, context, _ = _solve_with(dense)
    assert np.abs(x - exact).max() <= 1e-12 * np.abs(exact).max()
    assert context.fallback is None and len(context.fill) == 4
    assert context.fill[context.ordering] == min(context.fill.values())


def test_a_vanishing_pivot_falls_back_to_mumps():
    """[[1,1,1],[1,1,-1],[1,-1,0]]: the coordinates' block is singular (the whole matrix
    is not, det -4) and the multiplier couples to both, so in every candidate order the
    second pivot is 0: PETSc's LU fails and the solve is MUMPS' pivoting LU's, exact."""
    dense = np.array([[1.0, 1.0, 1.0], [1.0, 1.0, -1.0], [1.0, -1.0, 0.0]])
    x, exact, context, ksp = _solve_with(dense)
    assert context.fallback is not None
    assert np.abs(x - exact).max() <= 1e-14 * np.abs(exact).max()
    # the run is told once (the dynamics drivers log it and count it in run.json's work)
    assert "zero pivot" in take_fallback_notice(ksp)
    assert take_fallback_notice(ksp) is None


def test_dynamics_default_follows_mumps_path(tmp_path):
    """A 4x4 plate pendulum (225 coordinates, a spherical joint) takes SequentialLU by
    default and MUMPS with -pc_type lu: the same iterations every step and histories within
    1e-9 of their range (each step converges to 1e-8; the two factorisations differ by
    round-off only)."""
    from test_joints import scene_text
    pendulum = tmp_path / "pendulum.toml"
    pendulum.write_text(scene_text(t_end=2e-3))
    run_cli(["run", pendulum, "--out", tmp_path / "own", "--quiet"])
    run_cli(["run", pendulum, "--out", tmp_path / "mumps", "--quiet", "-pc_type", "lu"])
    own = json.loads((tmp_path / "own" / "run.json").read_text())["options"]
    mumps = json.loads((tmp_path / "mumps" / "run.json").read_text())["options"]
    assert own["pc_type"] == "python" and own["pc_python_type"].endswith("SequentialLU")
    assert mumps["pc_type"] == "lu" and mumps["pc_factor_mat_solver_type"] == "mumps"
    assert "pc_python_type" not in mumps
    a, b = read_history(tmp_path / "own"), read_history(tmp_path / "mumps")
    assert list(a["iterations"]) == list(b["iterations"])
    # the tip's motion, the joint's reaction and the energies (the pin's own displacement is
    # the joint's round-off, ~1e-27, nothing to compare)
    for k in ("tip_z", "tip_vz", "fz", "fx", "ek", "ep", "es"):
        assert np.abs(a[k] - b[k]).max() <= 1e-9 * np.ptp(b[k]), k
