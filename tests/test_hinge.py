"""[[joint]] type = "hinge": a shell edge whose positions and slopes along the edge follow the
ground (or a rigid body) while the cross slope turns about it (constraints/joints.py,
model._constraints): against a simply supported plate's series solution (statics) and a
flap swinging on its hinge (dynamics, the exact pendulum period)."""
import math

import numpy as np
import pytest

from conftest import ROOT, read_history, run_cli
from helpers import elliptic_k, rectangle_toml

PLATE = rectangle_toml("plate", [1.0, 1.0], ["{n}", "{n}"], 0.01, 1.0e7, 0.3).replace("'", "") + """
{supports}

[[load]]
type = "pressure"
at = ["plate:all"]
value = 0.01
follower = false

[analysis]
type = "static"
steps = 1
tolerance = 1e-10

[[probe]]
name = "w"
at = ["plate:nearest(0.5,0.5,0)"]
quantity = "u.z"
"""
HINGES = '[[joint]]\ntype = "hinge"\nat = ["plate:u=0", "plate:u=1", "plate:v=0", "plate:v=1"]\n'
FIXES = ('[[fix]]\nat = ["plate:u=0", "plate:u=1"]\ncoords = ["r", "r_v"]\n\n'
         '[[fix]]\nat = ["plate:v=0", "plate:v=1"]\ncoords = ["r", "r_u"]\n')


def navier_centre(q, a, D, nu_terms=199):
    """Navier's series for the centre of a simply supported square plate under uniform q:
    w = 16 q a⁴/(π⁶ D) Σ_{m,n odd} sin(mπ/2) sin(nπ/2) / (m n (m² + n²)²)."""
    m = np.arange(1, nu_terms + 1, 2)[:, None]
    n = m.T
    terms = np.sin(m * np.pi / 2) * np.sin(n * np.pi / 2) / (m * n * (m ** 2 + n ** 2) ** 2)
    return 16 * q * a ** 4 / (np.pi ** 6 * D) * terms.sum()


def test_a_hinged_square_plate_matches_navier(tmp_path):
    """Four hinged edges (one joint table; the corners, on two edges, hold both edges' slots
    once), uniform pressure: the centre deflection against Navier's series (0.00406 q a⁴/D,
    ν = 0.3) converges at second order (the error falls 3.5 to 4.5 times from 8×8 to 16×16;
    seen 1.64 % and 0.41 %, a ratio of 4.0), its Richardson extrapolation (4 w₁₆ - w₈)/3 is on
    the series within 2e-4 (seen 2.2e-5), and the run is the explicit [[fix]] spelling's to the
    last bit (statics holds a ground joint's coordinates: the same held set)."""
    D = 1.0e7 * 0.01 ** 3 / (12 * (1 - 0.3 ** 2))
    ref = navier_centre(0.01, 1.0, D)
    assert ref * D / 0.01 == pytest.approx(0.00406, abs=5e-6)
    w = {}
    for n in (8, 16):
        for name, supports in (("hinge", HINGES), ("fix", FIXES)):
            (tmp_path / f"{name}{n}.toml").write_text(PLATE.format(n=n, supports=supports))
            run_cli(["run", tmp_path / f"{name}{n}.toml", "--out", tmp_path / f"{name}{n}", "--quiet"])
        h, f = read_history(tmp_path / f"hinge{n}"), read_history(tmp_path / f"fix{n}")
        assert np.array_equal(h["w"], f["w"])
        w[n] = h["w"][-1]
    e8, e16 = w[8] / ref - 1, w[16] / ref - 1
    assert 3.5 < e8 / e16 < 4.5, (e8, e16)
    assert (4 * w[16] - w[8]) / 3 == pytest.approx(ref, rel=2e-4)


FLAP = rectangle_toml("flap", [1.0, 0.2], [8, 1], 0.02, 2.0e11, 0.3, density=7800.0) + """
[[joint]]
type = "hinge"
at = ["flap:u=0"]

[[load]]
type = "gravity"
value = [0.0, 0.0, -9.81]

[analysis]
type = "dynamic"
dt = 2e-3
t_end = 0.5
rho_inf = 1.0
tolerance = 1e-10

[[probe]]
name = "tip_x"
at = ["flap:u=1"]
quantity = "r.x"

[[probe]]
name = "phi"
at = ["flap"]
quantity = "constraint_residual"
"""



def test_a_flap_on_its_hinge_swings_with_the_pendulums_period(tmp_path):
    """A stiff flap (its first bending frequency 100 times the swing's) hinged at x = 0, released
    horizontal under gravity: a compound pendulum from 90°, I = m L²/3 about the hinge, d = L/2,
    whose quarter period is √(I/(m g d)) K(sin 45°) (K by the arithmetic-geometric mean):
    the tip passes under the hinge (x = 0) within 1e-4 of it (seen 7.9e-6: dt = 2e-3 is
    1/200 of the swing, ρ∞ = 1, and the mid-surface model carries no rotary inertia of the
    thickness), the hinge equations to round-off."""
    (tmp_path / "flap.toml").write_text(FLAP)
    run_cli(["run", tmp_path / "flap.toml", "--out", tmp_path / "o", "--quiet"])
    h = read_history(tmp_path / "o")
    L, g = 1.0, 9.81
    K = elliptic_k(math.sqrt(0.5))
    quarter = math.sqrt((L ** 2 / 3) / (g * L / 2)) * K
    t, x = h["time"], h["tip_x"]
    k = int(np.argmax(x <= 0.0))
    assert k > 0 and x[k - 1] > 0.0
    crossing = t[k - 1] + (t[k] - t[k - 1]) * x[k - 1] / (x[k - 1] - x[k])
    assert crossing == pytest.approx(quarter, rel=1e-4)
    assert h["phi"].max() < 1e-10


def test_a_hinge_is_an_edge(tmp_path):
    text = PLATE.format(n=4, supports='[[joint]]\ntype = "hinge"\nat = ["plate:node(0,0)"]\n')
    (tmp_path / "bad.toml").write_text(text)
    proc = run_cli(["check", tmp_path / "bad.toml"], check=False)
    assert proc.returncode == 2 and "joint[0].at: 'plate:node(0,0)': a hinge is an edge" in proc.stderr, proc.stderr


def test_a_hinge_to_a_held_rigid_body_is_a_hinge_to_the_ground(tmp_path):
    """The flap hinged to a rigid base held in place ([[fix]] holds a rigid body whole): its
    hinge equations tie the edge to the base's natural coordinates (r = r_b + Σ x̄_k e_k, the
    along-edge slopes Σ ā_k e_k); with the base held they are the ground's, and the swing is the
    same to 1e-9 of the span (the multipliers and the base's normality equations differ: the
    round-off of a larger saddle system)."""
    base = ('\n[[body]]\nname = "base"\ntype = "rigid"\nmass = 1.0\n'
            'inertia = [[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]]\nposition = [0.0, 0.1, 0.0]\n'
            '\n[[fix]]\nat = ["base"]\n')
    on_body = FLAP.replace('at = ["flap:u=0"]\n', 'at = ["flap:u=0"]\nto = "base"\n') + base
    (tmp_path / "ground.toml").write_text(FLAP)
    (tmp_path / "body.toml").write_text(on_body)
    for name in ("ground", "body"):
        run_cli(["run", tmp_path / f"{name}.toml", "--out", tmp_path / name, "--quiet", "--set", "analysis.t_end=0.2"])
    a, b = read_history(tmp_path / "ground"), read_history(tmp_path / "body")
    assert np.abs(a["tip_x"] - b["tip_x"]).max() < 1e-9 and b["phi"].max() < 1e-10


def test_the_hinged_flap_keeps_the_gusts_angular_impulse(tmp_path):
    """runs/hinged_flap_gust.toml: the follower pressure's moment about the
    hinge is p A L/2 whatever the flap's angle (normal to it everywhere), the hinge's reaction
    has none about its axis, so once the gust (a triangle, ∫φ dt = 0.05 s) is over the flap's
    angular momentum about the hinge is -p A L/2 · 0.05 (r × F along -y for a force along +z
    at x > 0): within 2e-6 (seen 4.8e-7: the flap bends a little, which moves the pressure's
    arm by the square of its slope, and the scheme's O(dt²)); the gust's kinks are steps' ends."""
    out = tmp_path / "gust"
    run_cli(["run", ROOT / "runs" / "hinged_flap_gust.toml", "--out", out, "--quiet"])
    h = read_history(out)
    after = h["time"] >= 0.1
    impulse = 200.0 * (1.0 * 0.5) * 0.5 * 0.05
    assert np.abs(h["L_y"][after] / -impulse - 1).max() < 2e-6
    assert h["tip_z"][-1] > 0.1 and h["joint"].max() < 1e-10
