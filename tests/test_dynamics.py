"""Generalized-α dynamics (groundwork of the dynamics issue: no joints yet)."""
import numpy as np
import pytest

from conftest import ROOT, read_history, run_cli

# the plate strip of tests/data/scenes/plate_strip.toml, 1 m x 0.1 m x 0.01 m steel, under a
# suddenly applied (or ramped) tip load, with its kinetic energy as a probe
STRIP_TEXT = (ROOT / "tests" / "data" / "scenes" / "plate_strip.toml").read_text() + """
[[probe]]
name = "ek"
at = ["p:all"]
quantity = "energy_kinetic"
"""


def strip_scene(tmp_path, name, q, dt, t_end, rho, tf, integrator="generalized-alpha"):
    """The dynamic strip scene written to tmp_path/name.toml and the --set arguments that make it."""
    scene = tmp_path / f"{name}.toml"
    scene.write_text(STRIP_TEXT)
    sets = ["body.p.lengths=[1.0,0.1]", "body.p.thickness=0.01", "material.m.E=2.1e11", f"load.0.value=[0,0,{q}]",
            f'load.0.time_function="{tf}"', 'analysis.type="dynamic"', f"analysis.dt={dt}",
            f"analysis.t_end={t_end}", f"analysis.rho_inf={rho}", f'analysis.integrator="{integrator}"']
    return [scene] + [x for v in sets for x in ("--set", v)]
E, H, RHO, L, NU = 2.1e11, 0.01, 7800.0, 1.0, 0.3
D = E * H**3 / (12 * (1 - NU**2))


def run(tmp_path, name, **kw):
    run_cli(["run", *strip_scene(tmp_path, name, **kw), "--out", tmp_path / name, "--quiet"])
    return read_history(tmp_path / name)


def test_first_bending_period_and_static_deflection(tmp_path):
    """Euler-Bernoulli plate strip: f1 = 1.8751²/(2π) √(D/(ρ h L⁴)), static tip deflection
    q L³/(3D).  A suddenly applied load makes the undamped (ρ∞ = 1) tip oscillate between
    0 and twice the static value.  Tolerance 0.3 %: 8 cubic elements with the consistent
    mass give f1 to ~1e-4, the trapezoidal rule's period error is (ωh)²/12 ~ 3e-6, and the
    higher modes excited by the step load shift the zero crossings by ~0.1 %."""
    q = 1.0
    h = run(tmp_path, "period", q=q, dt=1e-4, t_end=0.47, rho=1.0, tf="constant")
    t, w = h["time"], h["w"]
    static = q * L**3 / (3 * D)
    m = w - static
    k = np.flatnonzero((m[:-1] < 0) & (m[1:] >= 0))                  # upward crossings
    tc = t[k] - m[k] * (t[k + 1] - t[k]) / (m[k + 1] - m[k])
    period = np.diff(tc).mean()
    f1 = 1.8751041**2 / (2 * np.pi) * np.sqrt(D / (RHO * H * L**4))
    assert len(tc) >= 4
    assert abs(period * f1 - 1) < 3e-3
    assert abs(0.5 * (w.max() + w.min()) / static - 1) < 3e-3
    # undamped: the amplitude does not decay over 4 periods (generalized-α with ρ∞ = 1);
    # the maxima carry the beating higher modes (~0.6 %), hence 1 %
    first, last = w[t < 0.12].max(), w[t > 0.35].max()
    assert abs(last / first - 1) < 1e-2


def test_second_order_convergence_in_dt(tmp_path):
    """A large-amplitude (geometrically nonlinear) response at t = 0.05 under a load
    ramped over the interval (smooth: the stiff membrane modes, ωh >> 1, stay quiet):
    errors against dt/8 shrink by ~4 per halving; observed order asserted > 1.8."""
    q = 2000.0                                      # static deflection ~ 0.035 L: nonlinear
    res = {dt: run(tmp_path, f"dt{k}", q=q, dt=dt, t_end=0.05, rho=0.8, tf="ramp(0.05)")["w"][-1]
           for k, dt in enumerate((4e-4, 2e-4, 1e-4, 5e-5))}
    dts = sorted(res)[::-1]
    e = [abs(res[d] - res[dts[-1]]) for d in dts[:-1]]
    order = np.log2(e[0] / e[1]), np.log2(e[1] / e[2])
    assert min(order) > 1.8, (e, order)


def test_last_step_lands_on_t_end(tmp_path):
    """0.03 s in steps of 1e-4: the sum of 300 steps falls short of 0.03 by round-off, and
    the run must end with the 300th step at t_end, not add a sliver step of ~1e-17 s (whose
    1/h² Newmark factors turned the last row's velocities into noise: the kinetic energy of
    a free rigid body jumped by 59 % in the last row before this was fixed).  The last
    kinetic energy continues the previous rows' trend (within 10 % of the last change)."""
    h = run(tmp_path, "s", q=100.0, dt=1e-4, t_end=0.03, rho=0.8, tf="constant")
    assert len(h["time"]) == 300 and h["time"][-1] == 0.03
    assert np.all(np.diff(h["time"]) > 0.9e-4)
    trend = 2 * h["ek"][-2] - h["ek"][-3]
    assert abs(h["ek"][-1] - trend) <= 0.1 * abs(h["ek"][-2] - h["ek"][-3]) + 1e-12 * h["ek"].max()


@pytest.mark.mpi
def test_one_and_two_ranks_agree(tmp_path):
    scene = strip_scene(tmp_path, "s", q=100.0, dt=1e-4, t_end=0.01, rho=0.8, tf="constant")
    run_cli(["run", *scene, "--out", tmp_path / "n1", "--quiet"])
    run_cli(["run", *scene, "--out", tmp_path / "n2", "--quiet"], ranks=2)
    a, b = read_history(tmp_path / "n1"), read_history(tmp_path / "n2")
    assert len(a["w"]) == len(b["w"]) == 100
    for name in ("w", "ek"):
        # round-off only (seen: 2e-15)
        assert np.abs(a[name] - b[name]).max() <= 1e-10 * np.abs(a[name]).max()


def test_petsc_alpha2_matches_generalized_alpha(tmp_path):
    """TSALPHA2 (PETSc, Chung-Hulbert form, its own start-up) and our Arnold-Brüls
    generalized-α, both at ρ∞ = 0.8 on the nonlinear ramp-loaded strip: for the linear
    SDOF the two give the same displacement sequence (refs/generalized_alpha.md); here the
    difference is the start-up and where the nonlinear forces are evaluated, O(dt²):
    within 0.5 % of the response at dt = 2e-4, and both converge to the dt = 2.5e-5
    solution (alpha2 at second order: observed > 1.8)."""
    res = {}
    # the runs the assertions use: alpha2 at three steps, ours at 2e-4 and the fine reference
    runs = [("alpha2", 4e-4), ("alpha2", 2e-4), ("alpha2", 1e-4), ("generalized-alpha", 2e-4),
            ("generalized-alpha", 2.5e-5)]
    for k, (integ, dt) in enumerate(runs):
        scene = strip_scene(tmp_path, f"{integ}{k}", q=2000.0, dt=dt, t_end=0.05, rho=0.8, tf="ramp(0.05)",
                            integrator=integ)
        run_cli(["run", *scene, "--out", tmp_path / f"{integ}{k}", "--quiet"])
        res[integ, dt] = read_history(tmp_path / f"{integ}{k}")["w"][-1]
    w = res["generalized-alpha", 2.5e-5]
    assert abs(res["alpha2", 2e-4] / res["generalized-alpha", 2e-4] - 1) < 5e-3
    e = [abs(res["alpha2", dt] - w) for dt in (4e-4, 2e-4, 1e-4)]
    assert min(np.log2(e[0] / e[1]), np.log2(e[1] / e[2])) > 1.8, e
