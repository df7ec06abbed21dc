"""Small-load cantilever plate strip against plate-strip (cylindrical bending) theory."""
import numpy as np
import pytest

from conftest import ROOT, run_cli

SCENE = ROOT / "tests" / "data" / "scenes" / "plate_strip.toml"


def strip_sets(L, n, h, E, nu):
    return ["--set", f"body.p.lengths=[{L},1.0]", "--set", f"body.p.divisions=[{n},1]",
            "--set", f"body.p.thickness={h}", "--set", f"material.m.E={E}", "--set", f"material.m.nu={nu}",
            "--set", "analysis.steps=1"]


@pytest.mark.parametrize("n", [2, 8])
def test_cantilever_plate_strip_tip_deflection(tmp_path, n):
    L, h, E, nu = 10.0, 0.1, 1.2e7, 0.3
    D = E * h**3 / (12 * (1 - nu**2))
    q = 1e-6 * 3 * D / L**3 * L         # tip deflection 1e-5 L: geometric nonlinearity ~ (w/L)^2 = 1e-10
    run_cli(["run", SCENE, "--out", tmp_path / "out", "--quiet", *strip_sets(L, n, h, E, nu),
             "--set", f"load.0.value=[0.0,0.0,{q}]"])
    w = np.loadtxt(tmp_path / "out" / "history.csv", delimiter=",", skiprows=1)[-1][4]     # the last row's probe
    w_theory = q * L**3 / (3 * D)        # per unit width
    # the cubic ANCF interpolation contains the exact cubic deflection, so the only
    # differences are the nonlinear terms (~1e-10) and the solver tolerance
    assert abs(w - w_theory) < 1e-6 * w_theory


def test_cantilever_plate_strip_under_gravity(tmp_path):
    """Uniform load q = ρ h g: w_tip = q L⁴ / (8 D) (cylindrical bending).  The exact
    deflection is quartic; 16 cubic elements reproduce the tip value to ~1e-5."""
    L, h, E, nu, rho, g = 10.0, 0.1, 1.2e7, 0.3, 10.0, 1e-3
    D = E * h**3 / (12 * (1 - nu**2))
    text = SCENE.read_text().replace('[[load]]\ntype = "line_force"\nat = ["p:u=1"]\nvalue = [0.0, 0.0, 0.0]',
                                     f'[[load]]\ntype = "gravity"\nvalue = [0.0, 0.0, {g}]')
    assert "gravity" in text
    scene = tmp_path / "g.toml"
    scene.write_text(text)
    run_cli(["run", scene, "--out", tmp_path / "out", "--quiet", *strip_sets(L, 16, h, E, nu),
             "--set", f"material.m.density={rho}"])
    row = np.loadtxt(tmp_path / "out" / "history.csv", delimiter=",", skiprows=1)[-1]   # the last step's
    w, reaction = row[4], row[5]
    q = rho * h * g
    assert abs(w / (q * L**4 / (8 * D)) - 1) < 1e-4
    assert abs(reaction + q * L * 1.0) < 1e-9 * q * L           # the support carries the weight
