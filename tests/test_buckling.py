"""Linearized buckling (analysis.type = "buckling", solvers/eigen.py, the stress stiffness of
assembly/eigen.py) against closed forms: the simply supported square plate under uniaxial
compression (k = 4, 6.25, 11.11), with its mesh convergence; 1 and 2 ranks."""
import csv
import json
import math

import numpy as np
import pytest

from conftest import RUNS, run_cli

PLATE = RUNS / "plate_buckling_uniaxial.toml"


def load_factors(out):
    with open(out / "buckling.csv") as f:
        return np.array([float(r["load_factor"]) for r in csv.DictReader(f)])


def timoshenko_gere(count=3):
    """N_cr / N of the scene: k π² D / (b² N), k = (m b/a + a/(m b))² for m = 1, 2, 3 (a = b)."""
    D = 2.1e11 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    k = np.array([(m + 1.0 / m) ** 2 for m in range(1, count + 1)])
    return k * math.pi ** 2 * D / 1.0e5


def test_simply_supported_plate_buckles_at_k_4_then_6_25_and_11_1(tmp_path):
    """16 and 32 elements a side: the first three load factors converge to the closed form
    at second order from below (as the frequencies, tests/test_modal.py); on 32 x 32 within
    0.3 % (measured 0.12 / 0.23 / 0.26 %), on 16 x 16 within 1.2 % (0.52 / 0.92 / 1.0 %); 1 and 2
    ranks agreed to 2e-13 when measured."""
    exact = timoshenko_gere()
    errors = []
    for n in (16, 32):
        out = tmp_path / f"n{n}"
        run_cli(["run", PLATE, "--out", out, "--quiet", "--set", f"body.plate.divisions=[{n},{n}]"])
        errors.append((load_factors(out) - exact) / exact)
    assert np.all(errors[0] < 0) and np.all(errors[1] < 0), errors
    assert np.abs(errors[0]).max() < 1.2e-2 and np.abs(errors[1]).max() < 3e-3, errors
    orders = np.log2(errors[0] / errors[1])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders
    run = json.loads((tmp_path / "n32" / "run.json").read_text())
    assert run["exit_status"] == 0 and run["buckling"]["converged"] >= 3


@pytest.mark.mpi
def test_buckling_loads_on_one_and_two_ranks_agree(tmp_path):
    """The same load factors on 2 ranks (1e-9 relative: the central differences of K_σ are
    the same sums in another order, their round-off amplified by 1/ε ~ 1e5)."""
    run_cli(["run", PLATE, "--out", tmp_path / "n1", "--quiet"])
    run_cli(["run", PLATE, "--out", tmp_path / "n2", "--quiet"], ranks=2)
    assert np.allclose(load_factors(tmp_path / "n1"), load_factors(tmp_path / "n2"), rtol=1e-9, atol=0)
