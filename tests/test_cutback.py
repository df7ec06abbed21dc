"""A diverging Newton step is cut back; a step that cannot be rescued stops the run with
a clear message and keeps every finished step readable."""
import json
import re

import h5py
import numpy as np
import pytest

from conftest import RUNS, read_history, run_cli


def test_cutback_rescues_a_too_large_step(tmp_path):
    # the full roll-up in a single step cannot converge in 12 iterations: it is halved
    # until it does, and the run still reaches M = Mmax with the 20-step answer
    proc = run_cli(["run", RUNS / "sze_3_2_end_moment.toml", "--out", tmp_path, "--set", "analysis.steps=1",
                    "--set", "analysis.max_iterations=12"])
    assert "cutting the increment" in proc.stdout
    h = read_history(tmp_path)
    assert len(h["step"]) > 1 and h["load_factor"][-1] == 1.0
    assert abs(h["u_tip"][-1] - (-11.9846)) < 1e-3        # same converged end state as 20 steps


def test_failed_step_reports_and_keeps_results(tmp_path):
    # Sze 3.1 needs 5 iterations at steps 1-2 and 6 at step 3; allowing 5 and no cut-back
    # makes step 3 fail
    proc = run_cli(["run", RUNS / "sze_3_1_end_shear.toml", "--out", tmp_path, "--quiet",
                    "--set", "analysis.max_iterations=5", "--set", "analysis.max_cutbacks=0"], check=False)
    assert proc.returncode == 3
    assert "step 3 (load factor 0.1 -> 0.15) did not converge (DIVERGED_MAX_IT)" in proc.stderr
    h = read_history(tmp_path)
    assert list(h["step"]) == [1, 2]
    with h5py.File(tmp_path / "fields.h5") as f:
        assert f["position"].shape[0] == 3                  # reference state + 2 finished steps
        assert np.all(np.isfinite(f["position"][...]))
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["converged"] is False and info["steps"] == 2 and "step 3" in info["reason"]
    assert (tmp_path / "fields.xdmf").read_text().count("<Grid Name=\"step") == 3


@pytest.mark.parametrize("case", ["static", "dynamic, 2 ranks"])
def test_a_factorisation_out_of_memory_says_so_without_cutting_back(tmp_path, case):
    """MUMPS capped at 1 MB a process (-mat_mumps_icntl_23 1) cannot factor the matrix: the
    run stops at the first factorisation (a smaller step would factor the same matrix: no
    cut-back), exit 3, run.json not converged, and the reason says what it is: MUMPS' code
    INFOG(1) = -19, its memory estimate, and what to do (more ranks, ICNTL(14))."""
    if case == "static":
        from test_pressure import CLAMPED_PLATE        # (a clamped plate under pressure, 16 x 16 here)
        (tmp_path / "p.toml").write_text(CLAMPED_PLATE.format(p=1.0, follower="true", steps=2).replace(
            "divisions = [8, 8]", "divisions = [16, 16]"))
        args, ranks = ["run", tmp_path / "p.toml"], 1
    else:
        args, ranks = ["run", RUNS / "li2021_5_4_pendulum_elastic.toml", "--set", "analysis.t_end=0.001",
                       "-pc_type", "lu"], 2
    proc = run_cli([*args, "--out", tmp_path / "out", "-mat_mumps_icntl_23", "1"], ranks=ranks, check=False)
    assert proc.returncode == 3, proc.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert not info["converged"] and info["exit_status"] == 3
    assert info["reason"].startswith("the direct solver (MUMPS) ran out of memory factoring the ")
    assert "INFOG(1) = -19" in info["reason"] and "more ranks" in info["reason"] and "icntl_14" in info["reason"]
    assert "halving" not in proc.stdout + proc.stderr and "cutting" not in proc.stdout + proc.stderr



@pytest.mark.parametrize("case", ["static", "dynamic"])
def test_a_factorisation_that_cannot_fit_is_refused_before_it(tmp_path, case):
    """From 20 000 rows (solvers/factor_memory.CHECK_UNKNOWNS) MUMPS' analysis runs before the
    first factorisation and its estimate INFO(15) is compared with what a rank may use (here
    the cap -mat_mumps_icntl_23 5 MB; on a machine the node's available memory shared by its
    ranks and the address-space limit): the 23 418-row plate and the 21 636-row strip need
    more, so the run is refused before any factorisation and any step, exit 3, with the
    estimate, the bound and what to do.  Without the cap the same model runs (its estimate is
    far below this machine's memory)."""
    if case == "static":            # Sze §3.1's strip as 600 x 3 elements
        args = ["run", RUNS / "sze_3_1_end_shear.toml", "--set", "body.strip.divisions=[600,3]", "--set",
                "analysis.steps=1"]
    else:                           # §5.4's plate as 50 x 50 elements, with its joint's multipliers
        args = ["run", RUNS / "li2021_5_4_pendulum_elastic.toml", "--set", "analysis.t_end=0.0001", "--set",
                "body.plate.divisions=[50,50]", "--set", "output.every=100000",
                "--set", 'analysis.linear_solver="direct"']     # ("auto" takes the iterative solver instead)
    proc = run_cli([*args, "--out", tmp_path / "out", "-mat_mumps_icntl_23", "5"], check=False)
    assert proc.returncode == 3, proc.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert info["exit_status"] == 3 and info["steps"] == 0
    assert re.search(r"the direct solver \(MUMPS\) would need about \d+ MB on rank 0 of 1 to factor the (23418|21636)-row "
                     r"matrix .* more than the 5 MB it may use \(MUMPS' cap ICNTL\(23\) = 5 MB\): refused before the "
                     r"factorisation", info["reason"]), info["reason"]
    run_cli([*args, "--out", tmp_path / "fits", "--quiet"])
    assert json.loads((tmp_path / "fits" / "run.json").read_text())["steps"] == 1


def test_the_memory_bound_is_the_least_of_its_sources():
    from ancf_petsc.solvers.factor_memory import memory_verdict
    assert memory_verdict(100.0, 150.0, "x", 60000, 0, 1) is None
    message = memory_verdict(300.0, 150.0, "the node's available memory 300 MB shared by 2 ranks", 60000, 1, 2)
    assert "about 300 MB on rank 1 of 2" in message and "150 MB it may use (the node's available" in message


def test_the_memory_still_to_come_is_taken_off_the_machines_bounds_not_off_mumps_cap(monkeypatch):
    """The set-up check (single_run.py, "auto") runs before the run's own value arrays exist:
    their size (reserve_mb) comes off the node's available memory and the address-space
    limit, and is named; MUMPS' own cap ICNTL(23) bounds MUMPS alone and stays.  (At 10⁶
    unknowns on 4 ranks the check without it passed at set-up and the first matrix's refused,
    exit 3: the page of commit 96e723c, `git show ba284e6:bench/scale_1e6_4.md`.)"""
    from petsc4py import PETSc
    from ancf_petsc.solvers import factor_memory
    monkeypatch.setattr(factor_memory, "available_memory", lambda: 1000 * 2**20)
    free, why = factor_memory.available_mb(PETSc.COMM_SELF)
    assert free == pytest.approx(1000.0) and "less" not in why
    free, why = factor_memory.available_mb(PETSc.COMM_SELF, reserve_mb=300.0)
    assert free == pytest.approx(700.0) and "less the run's 300 MB still to come" in why
    free, why = factor_memory.available_mb(PETSc.COMM_SELF, cap_mb=500, reserve_mb=300.0)
    assert free == pytest.approx(500.0) and "ICNTL(23) = 500 MB" in why
