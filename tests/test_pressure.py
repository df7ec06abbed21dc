"""Surface pressure (elements/pressure.py; [[load]] type = "pressure"): its load stiffness
against central differences, and the pressurised shells of the closed forms: an open-ended
cylinder (linear, static and suddenly loaded) and a plate in cylindrical bending at large
deflection."""
import json
import math
import re
import tomllib

import numpy as np
import petsc4py
import pytest

petsc4py.init([])
from petsc4py import PETSc  # noqa: E402

from conftest import RUNS, read_history, run_cli  # noqa: E402
from helpers import residual_differences  # noqa: E402
from ancf_petsc.assembly.assembler import Assembler  # noqa: E402
from ancf_petsc.elements import shape  # noqa: E402
from ancf_petsc.elements.pressure import pressure_force, pressure_rule  # noqa: E402
from ancf_petsc.runner import prepare, run  # noqa: E402

CYLINDER = RUNS / "pressurised_cylinder.toml"
STRIP = RUNS / "pressure_strip_cylindrical_bending.toml"
# the cylinder scene's numbers: p R² / (E h) etc.
P, R, E, H, L, NU, RHO = 10.0, 1.0, 1.0e7, 0.01, 2.0, 0.3, 1000.0


def test_pressure_load_stiffness_is_the_derivative_of_its_force():
    """On a curved, twisted element (random coordinates about a cylindrical patch) the
    kernel's K = ∂F/∂q equals central differences of F (h = 1e-6: truncation O(h²) ~ 1e-12
    of the force's scale, round-off ~1e-10), and the force sums to p times the integral of
    r_ξ × r_η, whose z part on the flat reference element is p times its area."""
    weights, tables = pressure_rule()
    rng = np.random.default_rng(3)
    a, b = 0.5, 0.25
    scale = np.ascontiguousarray(np.broadcast_to(shape.slope_scales(a, b), (1, 12)))
    corners = np.array([(0, 0), (a, 0), (a, b), (0, b)])
    flat = np.zeros((4, 9))
    flat[:, 0:2] = corners
    flat[:, 3] = 1.0                      # r_u = e_x, r_v = e_y
    flat[:, 7] = 1.0
    ldofs = np.arange(36, dtype=np.int64).reshape(1, 36)
    pressure = np.array([3.0])
    F = np.zeros((1, 36))
    K = np.zeros((1, 36, 36))
    pressure_force(flat.ravel().copy(), ldofs, tables, scale, weights, pressure, False, F, K)
    node_forces = F.reshape(12, 3)[0::3]  # the position coordinates of the 4 nodes
    assert node_forces[:, 2].sum() == pytest.approx(3.0 * a * b, rel=1e-13)
    assert np.abs(node_forces[:, :2]).max() < 1e-14
    q = flat.ravel() + 0.05 * rng.standard_normal(36)
    pressure_force(q, ldofs, tables, scale, weights, pressure, True, F, K)
    Kfd = np.empty((36, 36))
    h = 1e-6
    Fp, Fm = np.zeros((1, 36)), np.zeros((1, 36))
    for j in range(36):
        qp, qm = q.copy(), q.copy()
        qp[j] += h
        qm[j] -= h
        pressure_force(qp, ldofs, tables, scale, weights, pressure, False, Fp, K[:0])
        pressure_force(qm, ldofs, tables, scale, weights, pressure, False, Fm, K[:0])
        Kfd[:, j] = (Fp[0] - Fm[0]) / (2 * h)
    assert np.abs(K[0] - Kfd).max() < 1e-8 * np.abs(K[0]).max()
    # a follower pressure's stiffness is not symmetric element by element
    assert np.abs(K[0] - K[0].T).max() > 1e-3 * np.abs(K[0]).max()


def test_assembled_jacobian_with_follower_pressure_against_differences():
    """The assembled tangent of the cylinder with its follower pressure (load factor 0.7, a
    perturbed state): the element and pressure parts on the free columns agree with central
    differences of the residual to 1e-6 of the matrix's scale (differences of h = 1e-6 on
    forces ~1e3: round-off ~1e-7 relative), and the matrix is flagged unsymmetric (LU)."""
    scene, model = prepare(CYLINDER, ["body.cyl.divisions=[16,2]"])
    asm = Assembler(model, PETSc.COMM_SELF)
    assert not asm.symmetric
    lam = 0.7
    x = asm.X0.copy()
    rng = np.random.default_rng(11)
    x.setArray(x.getArray() + 0.01 * rng.standard_normal(x.getSize()))
    a = x.getArray()
    a[asm.con_local] = asm.layout.con_ref
    del a
    asm.jacobian(x, asm.J, lam)
    K = asm.J.convert("dense").getDenseArray().copy()
    free = np.setdiff1d(np.arange(model.ndofs), model.constrained)
    Kfd = residual_differences(asm, x, lam, free)
    assert np.abs(K[:, free] - Kfd).max() < 1e-6 * np.abs(K).max()


def test_open_cylinder_under_internal_pressure_matches_the_thin_shell_closed_form(tmp_path):
    """Free ends, internal pressure p: w = p R²/(E h) = 1e-4, ΔL = -ν p R L/(E h), and the
    stored energy ½ p (2π R L) w = π p² R³ L/(E h) (Clapeyron).  w and ΔL within 2e-4 (seen
    4.4e-5 and 5.7e-6: the closed forms are linear, the model is not, and w/R = 1e-4), U
    (∝ w²) within 5e-4 (seen 1.7e-4 follower, 3.1e-4 fixed direction), the same at 90° as at
    0° (axisymmetric to round-off), with the follower pressure and with the fixed-direction
    one (they differ by O(w/R))."""
    for follower in ("true", "false"):
        out = tmp_path / follower
        run_cli(["run", CYLINDER, "--out", out, "--quiet", "--set", f"load.0.follower={follower}"])
        h = read_history(out)
        w = P * R * R / (E * H)
        assert h["w_0"][-1] == pytest.approx(w, rel=2e-4)
        assert h["w_90"][-1] == pytest.approx(h["w_0"][-1], rel=1e-9)
        assert h["dL"][-1] == pytest.approx(-NU * P * R * L / (E * H), rel=2e-4)
        assert h["U"][-1] == pytest.approx(math.pi * P * P * R ** 3 * L / (E * H), rel=5e-4)


@pytest.mark.mpi
def test_pressurised_cylinder_one_and_two_ranks_agree(tmp_path):
    """The follower pressure's elements split over two ranks: the same history to round-off."""
    run_cli(["run", CYLINDER, "--out", tmp_path / "n1", "--quiet"])
    run_cli(["run", CYLINDER, "--out", tmp_path / "n2", "--quiet"], ranks=2)
    h1, h2 = read_history(tmp_path / "n1"), read_history(tmp_path / "n2")
    for name in ("w_0", "w_90", "dL", "U"):
        assert abs(h1[name][-1] - h2[name][-1]) <= 1e-10 * abs(h1[name][-1]), name


def test_suddenly_pressurised_cylinder_breathes_at_the_ring_frequency(tmp_path):
    """The pressure applied at t = 0 and held (time_function "constant"), the cylinder at
    rest, every node held axially (no axial motion: with free ends the axial mode, slower,
    would take part): the breathing mode of a ring in plane strain, ω = √(E/(ρ(1 - ν²)))/R,
    about the static expansion p R²(1 - ν²)/(E h): w peaks at twice it at half the period.
    Generalized-α with ρ∞ = 1 (no numerical damping) and 60 steps a period: the peak within
    2e-3 of 2 w_static (seen 5e-5: the period error (ωΔt)²/12 ≈ 0.1 % shifts the sampled peak
    by a fraction of a step, which costs the amplitude that fraction squared) and at the step
    nearest T/2 (seen exactly there)."""
    T = 2 * math.pi * R / math.sqrt(E / (RHO * (1 - NU ** 2)))
    dt = T / 60
    text = re.sub(r"\[analysis\][^\[]*", f'[analysis]\ntype = "dynamic"\ndt = {dt!r}\nt_end = {0.75 * T!r}\n'
                  'rho_inf = 1.0\ntolerance = 1e-10\n\n', CYLINDER.read_text(), count=1)
    text = text.replace('value = 10.0', 'value = 10.0\ntime_function = "constant"')
    (tmp_path / "breathe.toml").write_text(text)
    run_cli(["run", tmp_path / "breathe.toml", "--out", tmp_path / "dyn", "--quiet", "--set", 'fix.0.at=["cyl:all"]'])
    h = read_history(tmp_path / "dyn")
    w_static = P * R * R * (1 - NU ** 2) / (E * H)
    k = int(np.argmax(h["w_0"]))
    assert h["w_0"][k] == pytest.approx(2 * w_static, rel=2e-3)
    assert abs(h["time"][k] - T / 2) <= 0.5 * dt


def test_cylindrical_bending_at_large_deflection_matches_the_closed_form(tmp_path):
    """A plate strip with immovable hinged edges under q = 50 (Timoshenko & Woinowsky-Krieger
    §3): the membrane tension S that the deflection builds, S (1 - ν²)/(E h) = (1/2l)∫w'²,
    and w(x) = q x(l - x)/(2S) + (q D/S²)(cosh(k(x - l/2))/cosh(kl/2) - 1), k² = S/D, solved
    here for S by bisection: w_centre = 2.76 h (the linear plate would give 71 h).  Ours
    within 1e-3 (seen 3.1e-4; the closed form's small-slope membrane strain drops terms of
    the order of the strain, ~1e-3 here), with the pressure of fixed direction and as a
    follower (the rotation of the load is of the order of the slopes squared)."""
    q, l, h, nu = 50.0, 1.0, 0.01, 0.3
    D, C = E * h ** 3 / (12 * (1 - nu ** 2)), E * h / (1 - nu ** 2)
    x = np.linspace(0.0, l, 20001)

    def deflection(S):
        k = math.sqrt(S / D)
        d = np.abs(x - l / 2)
        ratio = np.exp(k * d - k * l / 2) * (1 + np.exp(-2 * k * d)) / (1 + math.exp(-k * l))  # cosh/cosh
        return q * x * (l - x) / (2 * S) + q * D / S ** 2 * (ratio - 1)

    lo, hi = 1e-6, 1e6
    for _ in range(200):
        S = math.sqrt(lo * hi)
        w = deflection(S)
        stretch = np.trapezoid(0.5 * np.gradient(w, x) ** 2, x) / l
        lo, hi = (S, hi) if C * stretch > S else (lo, S)
    w_ref = deflection(math.sqrt(lo * hi))[len(x) // 2]
    assert w_ref / h == pytest.approx(2.76, abs=0.01)
    for follower in ("false", "true"):
        out = tmp_path / follower
        run_cli(["run", STRIP, "--out", out, "--quiet", "--set", f"load.0.follower={follower}"])
        assert read_history(out)["w_centre"][-1] == pytest.approx(w_ref, rel=1e-3), follower


def test_pressure_input_errors_name_the_field(tmp_path):
    """A pressure's value is a number, its selector a surface, its body not in-plane, and
    'follower' belongs to pressures only."""
    base = CYLINDER.read_text()
    cases = {
        'value = [0.0, 0.0, 10.0]': r"load\[0\]\.value: must be a finite number",
        'at = ["cyl:u=0"]': r"load\[0\]\.at: selector 'cyl:u=0': a surface load needs BODY:all or "
                            r"BODY:cells\(i0:i1,j0:j1\)",
        'at = ["cyl:cells(20:30,0:1)"]': r"load\[0\]\.at: selector 'cyl:cells\(20:30,0:1\)': no elements",
        'follower = "yes"': r"load\[0\]\.follower: must be true or false",
    }
    for i, (line, message) in enumerate(cases.items()):
        key = line.split(" = ")[0]
        text = base.replace('at = ["cyl:all"]\nvalue = 10.0', {
            "value": 'at = ["cyl:all"]\n' + line,
            "at": line + "\nvalue = 10.0",
            "follower": 'at = ["cyl:all"]\nvalue = 10.0\n' + line}[key])
        assert text != base
        (tmp_path / f"bad{i}.toml").write_text(text)
        proc = run_cli(["check", tmp_path / f"bad{i}.toml"], check=False)
        assert proc.returncode == 2 and re.search(message, proc.stderr), (line, proc.stderr)


def test_a_mechanism_is_named_before_any_step(tmp_path):
    """The cylinder without its support against y (or without both against x): that
    translation is free and the stiffness singular; the run is refused (exit 2, nothing
    written) naming the motion, not after cut-backs at residuals of 1e19.  The rotation about
    z stays held either way (the remaining tangential support resists it) and is not named."""
    base = CYLINDER.read_text()
    no_y = base.replace('[[fix]]\nat = ["cyl:nearest(1,0,0)"]\ncoords = ["r.y"]\n', "")
    no_x = base.replace('[[fix]]\nat = ["cyl:nearest(0,1,0)", "cyl:nearest(0,-1,0)"]\ncoords = ["r.x"]\n', "")
    for text, free, held in ((no_y, "translation along y", "rotation about z"),
                             (no_x, "translation along x", "rotation about z")):
        assert text != base
        (tmp_path / "m.toml").write_text(text)
        proc = run_cli(["run", tmp_path / "m.toml", "--out", tmp_path / "out"], check=False)
        assert proc.returncode == 2 and f"fix: the supports leave a mechanism: body cyl: {free}" in proc.stderr, proc.stderr
        assert held not in proc.stderr and not (tmp_path / "out").exists()


@pytest.mark.parametrize("alpha,beta", [(10.48, 0.0), (0.0, 9.54e-4)], ids=["mass", "stiffness"])
def test_rayleigh_damping_decays_the_breathing_mode_at_its_rate(tmp_path, alpha, beta):
    """The suddenly pressurised cylinder of the test above with Rayleigh damping
    (runs/pressurised_cylinder_damped.toml: analysis.damping):
    one mode, ζ = (α/ω + β ω)/2 = 0.05 either way (α = 2ζω, β = 2ζ/ω, ω = 104.8 rad/s).  The
    step response's first overshoot over the static expansion is exp(-πζ/√(1 - ζ²)) of it
    (0.855): within 1e-3 (seen 1.9e-4 with either: the peak sampled at 60 steps a period)."""
    T = 2 * math.pi * R / math.sqrt(E / (RHO * (1 - NU ** 2)))
    omega = 2 * math.pi / T
    zeta = (alpha / omega + beta * omega) / 2
    assert zeta == pytest.approx(0.05, rel=2e-3)
    damped = RUNS / "pressurised_cylinder_damped.toml"        # the mass-proportional case
    scene = tomllib.loads(damped.read_text())
    assert scene["analysis"]["dt"] == pytest.approx(T / 60, rel=1e-12)
    assert scene["analysis"]["damping"] == {"alpha": 10.48, "beta": 0.0}
    run_cli(["run", damped, "--out", tmp_path / "o", "--quiet", "--set",
             f"analysis.damping={{ alpha = {alpha}, beta = {beta} }}"])
    h = read_history(tmp_path / "o")
    w_static = P * R * R * (1 - NU ** 2) / (E * H)
    overshoot = h["w_0"].max() / w_static - 1
    assert overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), rel=1e-3)


FLAP = """
[material.m]
E = 1e9
nu = 0.3

[[body]]
name = "flap"
surface = "rectangle"
lengths = [1.0, 0.5]
divisions = [4, 2]
thickness = 0.01
material = "m"

[[joint]]
type = "hinge"
at = ["flap:u=0"]

[[load]]
type = "force"
at = ["flap:u=1"]
value = [0.0, 0.0, -1.0]

[analysis]
type = "static"
steps = 2

[[probe]]
name = "w"
at = ["flap:u=1"]
quantity = "u.z"
"""
SECOND_FLAP = """
[[body]]
name = "other"
surface = "rectangle"
lengths = [1.0, 0.5]
origin = [0.0, 2.0, 0.0]
divisions = [4, 2]
thickness = 0.01
material = "m"

[[joint]]
type = "hinge"
at = ["other:u=0"]
"""


@pytest.mark.parametrize("case", ["one flap", "one flap, 2 ranks", "arc length", "two flaps"])
def test_a_mechanism_that_is_no_rigid_motion_is_named_at_the_first_failure(tmp_path, case):
    """A plate hinged along one edge only turns about it: no rigid motion of the body about
    its centroid is free (each is resisted; their combination is not), so the check before
    the first step passes and the step fails.  At that first failure, before any cut-back,
    MUMPS' null-pivot detection on the tangent at the start finds the mechanism and the run
    ends (exit 3, run.json not converged) naming it by its largest coordinate: the far edge's
    r.z (the first far corner, node (4, 0), on any rank count); two hinged flaps: two null
    pivots, one motion in each body."""
    text = FLAP + (SECOND_FLAP if case == "two flaps" else "")
    if case == "arc length":
        text = text.replace('type = "static"\nsteps = 2', 'type = "arclength"\nstop = { probe = "w", below = -0.1 }')
    (tmp_path / "m.toml").write_text(text)
    proc = run_cli(["run", tmp_path / "m.toml", "--out", tmp_path / "out"], ranks=2 if "2 ranks" in case else 1,
                   check=False)
    assert proc.returncode == 3, proc.stderr
    assert "supports leave a mechanism" not in proc.stderr and "cutting" not in proc.stdout + proc.stderr
    count = 2 if case == "two flaps" else 1
    assert f"the stiffness at the start is singular: MUMPS finds {count} null pivot" in proc.stderr, proc.stderr
    assert "a motion of 27 coordinates, the largest r.z of body flap at node (4, 0)" in proc.stderr, proc.stderr
    if case == "two flaps":
        assert "the largest r.z of body other at node (4, 0)" in proc.stderr, proc.stderr
    info = json.loads((tmp_path / "out" / "run.json").read_text())
    assert not info["converged"] and info["exit_status"] == 3 and "null pivot" in info["reason"]


CLAMPED_PLATE = """
[material.m]
E = 1e7
nu = 0.3

[[body]]
name = "plate"
surface = "rectangle"
lengths = [1.0, 1.0]
divisions = [8, 8]
thickness = 0.01
material = "m"

[[fix]]
at = ["plate:u=0", "plate:u=1", "plate:v=0", "plate:v=1"]
coords = ["r", "r_u", "r_v"]

[[load]]
type = "pressure"
at = ["plate:all"]
value = {p!r}
follower = {follower}

[analysis]
type = "static"
steps = {steps}
tolerance = 1e-10

[[probe]]
name = "U"
at = ["plate"]
quantity = "energy_strain"

[[probe]]
name = "dV"
at = ["plate"]
quantity = "volume_change"
"""


def _pressure_work(h, p_end):
    """∫₀^P p dV = P V(P) − ∫₀^P V dp, the last by Simpson's rule on the equal load steps."""
    p, V = p_end * h["load_factor"], h["dV"]
    n = len(p) - 1
    simpson = (p[1] - p[0]) / 3 * (V[0] + V[n] + 4 * V[1:n:2].sum() + 2 * V[2:n - 1:2].sum())
    return p[n] * V[n] - simpson


def test_the_work_of_a_follower_pressure_is_p_dv_and_stored_as_strain_energy(tmp_path):
    """A clamped square plate (edges held: the boundary does not move, so the swept volume is
    the change of (1/3)∫ r·n da, the probe volume_change) under follower pressure, to
    w = 3.4 h (membrane action): the pressure is conservative, with potential −p ΔV, so the
    stored energy equals ∫ p dV along the path.  Against the strain energy (from the
    stresses): within 2e-4 (Simpson's rule in p over 40 steps: seen −3.5e-5; 20 steps 3.6e-4,
    its O(Δp⁴)); a pressure of fixed direction, not conservative with that potential, is off
    by more than 1e-3 (seen 2.3e-3) at this small rotation.  In the linear range (w = 1.4e-3 h)
    Clapeyron's U = ½ p ΔV within 1e-5 (seen 4.8e-7: the geometric terms (w/h)²)."""
    for name, p, follower, steps in (("follower", 200.0, "true", 40), ("dead", 200.0, "false", 40),
                                     ("linear", 0.01, "true", 1)):
        (tmp_path / f"{name}.toml").write_text(CLAMPED_PLATE.format(p=p, follower=follower, steps=steps))
        run(tmp_path / f"{name}.toml", tmp_path / name, quiet=True)
    follower = read_history(tmp_path / "follower", start=True)
    dead = read_history(tmp_path / "dead", start=True)
    linear = read_history(tmp_path / "linear", start=True)
    assert abs(_pressure_work(follower, 200.0) / follower["U"][-1] - 1) < 2e-4
    assert abs(_pressure_work(dead, 200.0) / dead["U"][-1] - 1) > 1e-3
    assert abs(0.5 * 0.01 * linear["dV"][-1] / linear["U"][-1] - 1) < 1e-5
