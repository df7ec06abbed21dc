"""Linearized buckling (analysis.type = "buckling", solvers/eigen.py, the stress stiffness of
assembly/eigen.py) against closed forms: the simply supported square plate under uniaxial
compression (k = 4, 6.25, 11.11), with its mesh convergence; a cylinder under axial
compression against the classical load; 1 and 2 ranks."""
import csv
import json
import math

import h5py
import numpy as np
import pytest

from conftest import RUNS, run_cli

PLATE = RUNS / "plate_buckling_uniaxial.toml"
CYLINDER = RUNS / "cylinder_buckling_axial.toml"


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


def classical_cylinder_strain(E=2.1e11, h=0.01, R=1.0, nu=0.3):
    """σ_cl / E = h / (R √(3(1 − ν²))): the classical load of axial compression as a strain."""
    return h / (R * math.sqrt(3.0 * (1.0 - nu ** 2)))


def test_cylinder_under_axial_compression_buckles_at_the_classical_load(tmp_path):
    """The quarter cylinder of the scene (R/h = 100, one axisymmetric half-wave long, ends as
    loading plates, the end shortening 1e-3 L per unit load factor): the first load factor
    against σ_cl / (E · 1e-3), and the cluster of Koiter's circle above it.  Bound 1 %:
    Donnell's theory, which puts the minimum at σ_cl, is itself accurate to O(1/(αR)²) = 0.3 %
    for these waves, plus the mesh's share (measured +0.14 %; the converged mesh +0.23 %).  The
    four lowest modes are n = 2, 4, 0 and 6 circumferential waves (Donnell: +0.03, +0.5, 0,
    +2.4 % above σ_cl): the first three within 1 %, the fourth above them, and one of the first
    three axisymmetric (its radial displacement the same all round, to 1e-6 of its largest)."""
    out = tmp_path / "cyl"
    run_cli(["run", CYLINDER, "--out", out, "--quiet"])
    exact = classical_cylinder_strain() / 1e-3
    lam = load_factors(out)
    assert abs(lam[0] - exact) / exact < 1e-2, (lam, exact)
    assert np.all(np.abs(lam[:3] - exact) / exact < 1e-2) and lam[3] > lam[2], (lam, exact)
    with h5py.File(out / "fields.h5", "r") as f:     # field state k: mode k
        X = f["position"][0]
        theta = np.arctan2(X[:, 1], X[:, 0])
        spreads = []
        for k in range(1, 4):
            d = f["displacement"][k]
            w = (d[:, 0] * np.cos(theta) + d[:, 1] * np.sin(theta)).reshape(9, 33)   # rows along z
            spreads.append(np.ptp(w, axis=1).max() / np.abs(w).max())
    assert min(spreads) < 1e-6, spreads


@pytest.mark.mpi
def test_buckling_loads_on_one_and_two_ranks_agree(tmp_path):
    """The same load factors on 2 ranks (1e-9 relative: the central differences of K_σ are
    the same sums in another order, their round-off amplified by 1/ε ~ 1e5); the cylinder's
    prescribed end shortening and symmetry planes too."""
    for scene in (PLATE, CYLINDER):
        run_cli(["run", scene, "--out", tmp_path / scene.stem / "n1", "--quiet"])
        run_cli(["run", scene, "--out", tmp_path / scene.stem / "n2", "--quiet"], ranks=2)
        assert np.allclose(load_factors(tmp_path / scene.stem / "n1"), load_factors(tmp_path / scene.stem / "n2"),
                           rtol=1e-9, atol=0), scene


def test_loads_of_zero_value_end_as_a_failed_analysis_that_says_so(tmp_path):
    """Every load of value 0: the linear response is zero, there is nothing to buckle under:
    exit 3 (an analysis that could not be done), run.json and the message saying why."""
    proc = run_cli(["run", PLATE, "--out", tmp_path / "o", "--set", "load.0.value=[0.0, 0.0, 0.0]"], check=False)
    assert proc.returncode == 3, (proc.returncode, proc.stderr)
    assert "no load to buckle under" in proc.stderr, proc.stderr
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    assert run["exit_status"] == 3 and "no load to buckle under" in run["reason"]
