"""Small-load cantilever plate strip against plate-strip (cylindrical bending) theory."""
import numpy as np
import pytest

from conftest import run_cli

SCENE = """
# plate-strip check: cylindrical bending enforced by holding r_v = (0, 1, 0) everywhere
[[body]]
name = "p"
surface = "rectangle"
lengths = [{L}, 1.0]
divisions = [{n}, 1]
thickness = {h}
material = "m"

[material.m]
E = {E}
nu = {nu}

[[fix]]
at = ["p:u=0"]
coords = ["r", "r_u", "r_v"]

[[fix]]
at = ["p:all"]
coords = ["r_v"]

[[load]]
type = "line_force"
at = ["p:u=1"]
value = [0.0, 0.0, {q}]

[analysis]
steps = 1
tolerance = 1e-10

[[probe]]
name = "w"
at = ["p:u=1"]
quantity = "u.z"

[[probe]]
name = "moment_reaction"
at = ["p:u=0"]
quantity = "reaction.z"
"""


@pytest.mark.parametrize("n", [2, 8])
def test_cantilever_plate_strip_tip_deflection(tmp_path, n):
    L, h, E, nu = 10.0, 0.1, 1.2e7, 0.3
    D = E * h**3 / (12 * (1 - nu**2))
    q = 1e-6 * 3 * D / L**3 * L         # tip deflection 1e-5 L: geometric nonlinearity ~ (w/L)^2 = 1e-10
    scene = tmp_path / "strip.toml"
    scene.write_text(SCENE.format(L=L, n=n, h=h, E=E, nu=nu, q=q))
    run_cli(["run", scene, "--out", tmp_path / "out", "--quiet"])
    w = np.loadtxt(tmp_path / "out" / "history.csv", delimiter=",", skiprows=1)[3 + 1 - 1 + 1]
    w_theory = q * L**3 / (3 * D)        # per unit width
    # the cubic ANCF interpolation contains the exact cubic deflection, so the only
    # differences are the nonlinear terms (~1e-10) and the solver tolerance
    assert abs(w - w_theory) < 1e-6 * w_theory


def test_cantilever_plate_strip_under_gravity(tmp_path):
    """Uniform load q = ρ h g: w_tip = q L⁴ / (8 D) (cylindrical bending).  The exact
    deflection is quartic; 16 cubic elements reproduce the tip value to ~1e-5."""
    L, h, E, nu, rho, g = 10.0, 0.1, 1.2e7, 0.3, 10.0, 1e-3
    D = E * h**3 / (12 * (1 - nu**2))
    text = SCENE.format(L=L, n=16, h=h, E=E, nu=nu, q=0.0).replace(
        "nu = 0.3\n", f"nu = 0.3\ndensity = {rho}\n").replace(
        '[[load]]\ntype = "line_force"\nat = ["p:u=1"]\nvalue = [0.0, 0.0, 0.0]',
        f'[[load]]\ntype = "gravity"\nvalue = [0.0, 0.0, {g}]')
    assert "gravity" in text and "density" in text
    scene = tmp_path / "g.toml"
    scene.write_text(text)
    run_cli(["run", scene, "--out", tmp_path / "out", "--quiet"])
    row = np.loadtxt(tmp_path / "out" / "history.csv", delimiter=",", skiprows=1)
    w, reaction = row[4], row[5]
    q = rho * h * g
    assert abs(w / (q * L**4 / (8 * D)) - 1) < 1e-4
    assert abs(reaction + q * L * 1.0) < 1e-9 * q * L           # the support carries the weight
