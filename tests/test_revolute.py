"""[[joint]] type = "revolute": a rigid body turning about an axis fixed in space (linear
equations in its natural coordinates, constraints/joints.py): the compound pendulum."""
import math

import numpy as np
import pytest

from helpers import elliptic_k
from conftest import read_history, run_cli

# a 2 kg bar 1 x 0.1 x 0.1 whose centre is 0.5 from the pivot at the origin, the axis along y,
# released horizontal
PENDULUM = """
[[body]]
name = "bar"
type = "rigid"
mass = 2.0
inertia = [[{Ixx!r}, 0, 0], [0, {Iyy!r}, 0], [0, 0, {Izz!r}]]
position = [0.5, 0.0, 0.0]

[[joint]]
type = "revolute"
body = "bar"
point = [0.0, 0.0, 0.0]
axis = [0.0, 1.0, 0.0]

[[load]]
type = "gravity"
value = [0.0, 0.0, -9.81]

[analysis]
type = "dynamic"
dt = {dt!r}
t_end = {t_end!r}
rho_inf = 0.95
tolerance = 1e-10

[[probe]]
name = "x"
at = ["bar"]
quantity = "r.x"

[[probe]]
name = "y"
at = ["bar"]
quantity = "r.y"

[[probe]]
name = "kinetic"
at = ["bar"]
quantity = "energy_kinetic"

[[probe]]
name = "potential"
at = ["bar"]
quantity = "energy_potential"

[[probe]]
name = "phi"
at = ["bar"]
quantity = "constraint_residual"
"""
M, A, B = 2.0, 1.0, 0.1
I_C = {"Ixx": M * (B * B + B * B) / 12, "Iyy": M * (A * A + B * B) / 12, "Izz": M * (A * A + B * B) / 12}



def test_a_compound_pendulum_from_90_degrees_keeps_the_exact_period(tmp_path):
    """Released horizontal: the quarter period √(I_p/(m g d)) K(sin 45°) (I_p = I_yy + m d²,
    K by the arithmetic-geometric mean) is when the centre passes under the pivot (x = 0):
    within 1e-4 (seen 4.2e-6 at dt = 1e-3, 1/480 of the swing).  Over 10⁴ steps (about 6
    periods) at ρ∞ = 0.95: the energy kinetic + potential within 3e-5 m g d of its start (seen
    1.1e-5: the scheme's bounded O(dt²) exchange; the swing's own numerical damping at
    ρ∞ = 0.95 is O((ωΔt)³), 5e-6 over the run), the centre in the plane y = 0, the joint and
    normality equations 1e-10 at every step (index 3: no drift).  At ρ∞ = 1 the same run
    keeps 1e-5 for 5 s and then its energy grows without bound (the constraint's parasitic
    modes are undamped there): rigid bodies want ρ∞ < 1."""
    d = 0.5
    Ip = I_C["Iyy"] + M * d * d
    quarter = math.sqrt(Ip / (M * 9.81 * d)) * elliptic_k(math.sqrt(0.5))
    (tmp_path / "p.toml").write_text(PENDULUM.format(dt=1e-3, t_end=10.0, **I_C))
    run_cli(["run", tmp_path / "p.toml", "--out", tmp_path / "o", "--quiet", "--set", "output.every=1000"])
    h = read_history(tmp_path / "o")
    assert len(h["step"]) == 10000                 # no step was cut back
    t, x = h["time"], h["x"]
    k = int(np.argmax(x <= 0.0))
    crossing = t[k - 1] + (t[k] - t[k - 1]) * x[k - 1] / (x[k - 1] - x[k])
    assert crossing == pytest.approx(quarter, rel=1e-4)
    energy = h["kinetic"] + h["potential"]
    assert np.abs(energy - energy[0]).max() < 3e-5 * M * 9.81 * d
    assert np.abs(h["y"]).max() < 1e-10 and h["phi"].max() < 1e-10


def test_a_revolute_joint_names_its_body(tmp_path):
    text = PENDULUM.format(dt=1e-3, t_end=0.01, **I_C).replace('body = "bar"\npoint', 'body = "rod"\npoint')
    (tmp_path / "bad.toml").write_text(text)
    proc = run_cli(["check", tmp_path / "bad.toml"], check=False)
    assert proc.returncode == 2 and "joint[0].body: a revolute joint joins a rigid body: one of bar" in proc.stderr
