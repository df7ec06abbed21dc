"""dimension = 2: in-plane (plane-stress membrane) bodies, Li et al. §5.3."""
import json

import numpy as np

from conftest import read_history, run_cli

E, NU, RHO, L, W, H, P = 2.1e11, 0.3, 7800.0, 4.0, 0.5, 0.01, 1e4
I_, A_ = H * W**3 / 12, W * H
G = E / (2 * (1 + NU))
KAPPA = 5.0 / 6.0

BEAM = """
[[body]]
name = "beam"
surface = "rectangle"
lengths = [4.0, 0.5]
divisions = [{nu}, {nv}]
thickness = 0.01
material = "steel"
dimension = {dim}
thickness_points = {layers}

[material.steel]
model = "{model}"
E = 2.1e11
nu = 0.3
density = 7800.0
{plastic}

[[fix]]
at = ["beam:u=0"]
coords = ["r", "r_v"]
{hold_z}

[[load]]
type = "force"
at = ["beam:nearest(4.0, 0.25, 0.0)"]
value = [0.0, -1e4, 0.0]

[analysis]
{analysis}

[[probe]]
name = "vA"
at = ["beam:nearest(4.0, 0.25, 0.0)"]
quantity = "u.y"

[[probe]]
name = "ek"
at = ["beam"]
quantity = "{ek}"

[[probe]]
name = "es"
at = ["beam"]
quantity = "energy_strain"

[[probe]]
name = "wp"
at = ["beam"]
quantity = "work_plastic"

[[probe]]
name = "we"
at = ["beam"]
quantity = "work_external"
"""
STATIC = 'type = "static"\nsteps = 1\ntolerance = 1e-10'
DYNAMIC = 'type = "dynamic"\ndt = {dt}\nt_end = {t_end}\nrho_inf = {rho}\ntolerance = {tol}'
HOLD_Z = '[[fix]]\nat = ["beam:all"]\ncoords = ["r.z", "r_u.z", "r_v.z"]'


def run(tmp_path, name, nu=12, nv=6, dim=2, model="elastic", layers=0, analysis=STATIC, ranks=1, tol=1e-8, **dyn):
    plastic = "yield_stress = 1e8\nhardening = 0.0" if model == "j2" else ""
    text = BEAM.format(nu=nu, nv=nv, dim=dim, layers=layers, model=model, plastic=plastic,
                       hold_z=HOLD_Z if dim == 3 else "", analysis=analysis.format(tol=tol, **dyn),
                       ek="energy_kinetic" if "dt" in dyn else "energy_strain")
    scene = tmp_path / f"{name}.toml"
    scene.write_text(text)
    run_cli(["run", scene, "--out", tmp_path / name, "--quiet"], ranks=ranks)
    return read_history(tmp_path / name), json.loads((tmp_path / name / "run.json").read_text())


def timoshenko_first_frequency(n=400):
    """Clamped-free Timoshenko beam (κ = 5/6, rotary inertia), n linear elements with
    one-point shear integration: f1 in Hz, converged to ~1e-5."""
    le = L / n
    K = np.zeros((2 * n + 2, 2 * n + 2))
    M = np.zeros_like(K)
    kb = E * I_ / le * np.array([[0, 0, 0, 0], [0, 1, 0, -1], [0, 0, 0, 0], [0, -1, 0, 1]])
    b = np.array([-1 / le, -0.5, 1 / le, -0.5])
    ks = KAPPA * G * A_ * le * np.outer(b, b)
    m2 = le / 6 * np.array([[2, 1], [1, 2]])
    me = np.zeros((4, 4))
    me[np.ix_([0, 2], [0, 2])] = RHO * A_ * m2
    me[np.ix_([1, 3], [1, 3])] = RHO * I_ * m2
    for e in range(n):
        idx = np.arange(2 * e, 2 * e + 4)
        K[np.ix_(idx, idx)] += kb + ks
        M[np.ix_(idx, idx)] += me
    K, M = K[2:, 2:], M[2:, 2:]
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    return np.sqrt(np.sort(w2)[0]) / (2 * np.pi)


def test_static_tip_deflection_against_timoshenko(tmp_path):
    """Tip deflection under P: Timoshenko δ = PL³/(3EI) + PL/(κGA) = 9.871 mm.  The
    membrane converges to 9.855 mm on 48x24 (6x3: 9.824, 24x12: 9.851): the point load's
    local indentation and the held wall edge make the plane-stress solid differ from the
    beam by ~0.2 %; 12x6 within 0.5 % asserted.  Only in-plane unknowns: 6 per node."""
    h, info = run(tmp_path, "static")
    delta = P * L**3 / (3 * E * I_) + P * L / (KAPPA * G * A_)
    assert abs(-h["vA"][-1] / delta - 1) < 5e-3, -h["vA"][-1] / delta
    assert info["coordinates"] == 6 * 13 * 7


def test_in_plane_body_equals_the_shell_held_in_its_plane(tmp_path):
    """The same beam as a 3-D shell with its out-of-plane coordinates held: the membrane
    response is identical (the in-plane problem's bending terms vanish exactly), elastic
    and with the plastic membrane (2 layers through the thickness see the same strain as
    the mid-surface point): to round-off, 1e-10 relative."""
    a, _ = run(tmp_path, "d2", dim=2)
    b, _ = run(tmp_path, "d3", dim=3)
    assert abs(a["vA"][-1] / b["vA"][-1] - 1) < 1e-10
    dyn = dict(analysis=DYNAMIC, dt=4e-4, t_end=0.02, rho=0.8)      # any dt: the two must agree
    a, _ = run(tmp_path, "p2", dim=2, model="j2", **dyn)
    b, _ = run(tmp_path, "p3", dim=3, model="j2", layers=2, **dyn)
    assert a["wp"][-1] > 0
    for k in ("vA", "wp", "es"):
        assert np.abs(a[k] - b[k]).max() <= 1e-9 * np.abs(a[k]).max(), k


def test_first_period_against_timoshenko(tmp_path):
    """Suddenly applied P, ρ∞ = 1: the tip oscillates about the static deflection with the
    first bending period.  Euler-Bernoulli gives 26.20 Hz, the Timoshenko beam (κ = 5/6,
    rotary inertia) 25.87 Hz; the membrane gives 26.02 Hz on 12x6 and 26.01 Hz on 24x12
    (mesh-converged: the rest is the model's, a plane-stress solid whose wall section is
    held flat vs a beam's shear kinematics, the same order as the static 0.2 %).  Asserted:
    between the two beam theories and within 1 % of Timoshenko (the trapezoidal rule's
    period error (ωh)²/12 ~ 4e-4 at dt = 4e-4 plays no part)."""
    h, _ = run(tmp_path, "dyn", analysis=DYNAMIC, dt=4e-4, t_end=0.12, rho=1.0)
    t, v = h["time"], h["vA"]
    m = v - 0.5 * (v.max() + v.min())
    k = np.flatnonzero((m[:-1] < 0) & (m[1:] >= 0))
    tc = t[k] - m[k] * (t[k + 1] - t[k]) / (m[k + 1] - m[k])
    f = 1.0 / np.diff(tc).mean()
    f_t = timoshenko_first_frequency()
    assert len(tc) >= 3
    f_eb = 1.8751041**2 / (2 * np.pi) * np.sqrt(E * I_ / (RHO * A_ * L**4))
    assert f_t < f < f_eb and abs(f / f_t - 1) < 1e-2, (f, f_t, f_eb)
    # energy: no dissipation with ρ∞ = 1 (the load's work is all kinetic + strain)
    assert np.abs(h["ek"] + h["es"] - h["we"]).max() < 2e-3 * h["we"].max()


def test_plastic_cantilever_dissipates(tmp_path):
    """Perfect plasticity (σY = 1e8): the suddenly loaded beam yields at the root, the
    tip swings back less far than the elastic one, and the energy balance holds with the
    plastic work (ρ∞ = 1): kinetic + stored elastic + plastic work = work of P, within
    1e-6 of the work (seen: 1.2e-8; the plastic work is 47 % of it).  Newton starts from
    the last state (predictor "none": see GeneralizedAlpha.step, 4x fewer iterations
    here); the default predictor's retry path is exercised by the scenes."""
    dyn = dict(analysis=DYNAMIC + '\npredictor = "none"', dt=2e-4, t_end=0.04, rho=1.0, tol=1e-6)
    el, _ = run(tmp_path, "el", **dyn)
    pl, _ = run(tmp_path, "pl", model="j2", **dyn)
    assert pl["wp"][-1] > 0.3 * pl["we"].max()
    balance = np.abs(pl["ek"] + pl["es"] + pl["wp"] - pl["we"]).max()
    assert balance < 1e-6 * pl["we"].max(), balance / pl["we"].max()
    assert pl["vA"].min() < el["vA"].min()      # yielding softens: it swings further down
