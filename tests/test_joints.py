"""Constrained dynamics: spherical joints with Lagrange multipliers (index-3 DAE, Li et al.
Eq. 90), their reactions, energies, and order of accuracy with λ."""
import numpy as np
import pytest

from conftest import read_history, run_cli

PENDULUM = """
# a square plate hanging from one corner (spherical joint), released flat under gravity
[[body]]
name = "p"
surface = "rectangle"
lengths = [0.3, 0.3]
divisions = [{n}, {n}]
thickness = {h}
material = "m"
thickness_points = {layers}
inplane_points = {gp}

[material.m]
model = "{model}"
E = 2.4e9
nu = 0.3
density = 1800.0
{plastic}

[[joint]]
type = "{joint}"
at = ["p:node(0,0)"]

[[load]]
type = "gravity"
value = [0.0, 0.0, -9.81]
time_function = "{gtf}"

[analysis]
type = "dynamic"
integrator = "{integrator}"
dt = {dt}
t_end = {t_end}
rho_inf = {rho}
tolerance = {tol}{predictor}

[output]
every = {every}

[[probe]]
name = "tip_z"
at = ["p:node(-1,-1)"]
quantity = "u.z"

[[probe]]
name = "tip_vz"
at = ["p:node(-1,-1)"]
quantity = "v.z"

[[probe]]
name = "pin_x"
at = ["p:node(0,0)"]
quantity = "u.x"

[[probe]]
name = "pin_z"
at = ["p:node(0,0)"]
quantity = "u.z"

[[probe]]
name = "fz"
at = ["p:node(0,0)"]
quantity = "reaction.z"

[[probe]]
name = "fx"
at = ["p:node(0,0)"]
quantity = "reaction.x"

[[probe]]
name = "ek"
at = ["p"]
quantity = "energy_kinetic"

[[probe]]
name = "ep"
at = ["p"]
quantity = "energy_potential"

[[probe]]
name = "es"
at = ["p"]
quantity = "energy_strain"

[[probe]]
name = "wp"
at = ["p"]
quantity = "work_plastic"
"""
PLASTIC = "yield_stress = {sy}\nhardening = 1.2e7"
MASS = 1800.0 * 0.3 * 0.3


def scene_text(n=4, h=0.35e-3, layers=0, gp=3, model="elastic", sy=6e6, dt=1e-4, t_end=0.01, rho=0.8,
               tol=1e-8, every=1000, gtf="constant", joint="spherical", integrator="generalized-alpha", predictor=None):
    plastic = PLASTIC.format(sy=sy) if model == "j2" else ""
    return PENDULUM.format(n=n, h=h, layers=layers, gp=gp, model=model, plastic=plastic, dt=dt, t_end=t_end,
                           rho=rho, tol=tol, every=every, gtf=gtf, joint=joint, integrator=integrator,
                           predictor=f'\npredictor = "{predictor}"' if predictor else "")


def run(tmp_path, name, ranks=1, sets=(), **kw):
    scene = tmp_path / f"{name}.toml"
    scene.write_text(scene_text(**kw))
    run_cli(["run", scene, "--out", tmp_path / name, "--quiet", *[x for v in sets for x in ("--set", v)]],
            ranks=ranks)
    return read_history(tmp_path / name)


def rigid_corner_pendulum(a, t_end, n=20000):
    """Rigid square plate (side a) on a spherical joint at a corner, released flat: it
    swings about the horizontal axis through the pivot normal to the diagonal, with
    I = m a²/12 + m d² = 7/12 m a² (d = a/√2, the centre's distance) and
    I θ̈ = m g d cos θ.  Returns t, θ, the joint's vertical force per unit mass
    g + a_cz = g - d (θ̈ cos θ - θ̇² sin θ), and the far corner's vertical displacement
    -2 d sin θ (RK4, n steps: exact to plotting accuracy)."""
    g, d = 9.81, a / np.sqrt(2.0)
    k = 9.81 * d / (7.0 / 12.0 * a * a)
    f = lambda y: np.array([y[1], k * np.cos(y[0])])
    t = np.linspace(0.0, t_end, n + 1)
    y = np.zeros((n + 1, 2))
    dt = t[1]
    for i in range(n):
        k1 = f(y[i]); k2 = f(y[i] + dt / 2 * k1); k3 = f(y[i] + dt / 2 * k2); k4 = f(y[i] + dt * k3)
        y[i + 1] = y[i] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    th, om = y.T
    acc = k * np.cos(th)
    return t, th, g - d * (acc * np.cos(th) - om**2 * np.sin(th)), -2 * d * np.sin(th)


def test_stiff_pendulum_against_the_rigid_body(tmp_path):
    """A stiff plate (h = 10 mm: sag ~1e-4 of a) swinging from its corner joint follows the
    rigid pendulum: the joint's vertical force (from the multiplier) and the far corner's
    drop agree with the rigid solution once the bending vibration set off by the sudden
    release has been damped (ρ∞ = 0 with dt = 4e-3 damps those modes, ωh ~ 2.5, within a
    few steps, while the swing, ωh ~ 0.03, keeps second-order accuracy).  Compared over
    0.1-0.2 s (the rigid force rises from 0.35 to 1.4 m g there); tolerances 1 % of m g in
    force and 0.5 % of the drop (seen: 0.3 % and 0.07 %; the residual vibration, the
    plate's elastic deflection and the O(dt²) error; dt = 2e-3 leaves the vibration
    undamped at 2 %).  The pinned point stays on its ground point
    to round-off (|u| < 1e-14 m)."""
    h = run(tmp_path, "stiff", n=4, h=0.01, dt=4e-3, t_end=0.2, tol=1e-10, rho=0.0)
    m = 1800.0 * 0.01 * 0.09
    t, _, fz_per_mass, tip = rigid_corner_pendulum(0.3, 0.2)
    late = h["time"] >= 0.1
    fz_rigid = np.interp(h["time"][late], t, fz_per_mass) * m
    tip_rigid = np.interp(h["time"][late], t, tip)
    assert np.abs(h["fz"][late] - fz_rigid).max() < 0.01 * m * 9.81
    assert np.abs(h["tip_z"][late] - tip_rigid).max() < 0.005 * np.abs(tip_rigid).max()
    assert np.abs(h["pin_x"]).max() < 1e-14 and np.abs(h["pin_z"]).max() < 1e-14


@pytest.mark.parametrize("integrator", ["generalized-alpha", "alpha2"])
def test_second_order_with_multipliers(tmp_path, integrator):
    """Errors of the tip deflection and of the joint force (the multiplier λ), maximum over
    the coarse step's times in 0-0.04 s against a dt/16 reference, shrink by ~4 per
    halving of dt (Arnold & Brüls: second order in q and λ with the consistent initial
    acceleration); observed order > 1.8 asserted (seen 2.02-2.07).  The reference's own
    error, 1/16 of the finest coarse step's, biases the observed orders by at most +0.09
    (2.02 and 2.09 for an exact order 2 with errors of one sign), inside the margin.
    Gravity is applied by smooth(T): a ramp's slope jump at t = 0 sets the membrane modes
    (ωh ≫ 1) ringing, and λ, which sees them directly, then converges erratically (seen:
    orders 0.5-3.8).  The same holds for PETSc's TSALPHA2 with the multipliers as TS
    unknowns (seen 1.96-2.07): the spherical joint is linear, so enforcing it at
    q_{n+α_f} also holds it at q_{n+1} (the pin stays put to round-off, asserted)."""
    dts = (1e-3, 5e-4, 2.5e-4, 6.25e-5)
    res = {dt: run(tmp_path, f"dt{k}", n=4, h=0.002, dt=dt, t_end=0.04, tol=1e-12, gtf="smooth(0.04)",
                   integrator=integrator)
           for k, dt in enumerate(dts)}
    for h in res.values():
        assert np.abs(h["pin_x"]).max() < 1e-14 and np.abs(h["pin_z"]).max() < 1e-14
    ref = res[dts[-1]]
    tc = res[dts[0]]["time"]
    for name in ("tip_z", "fz"):
        e = [np.abs(np.interp(tc, res[d]["time"], res[d][name]) - np.interp(tc, ref["time"], ref[name])).max()
             for d in dts[:-1]]
        order = np.log2(e[0] / e[1]), np.log2(e[1] / e[2])
        assert min(order) > 1.8, (name, e, order)


def test_energy_conserved_elastic_pendulum(tmp_path):
    """Elastic plate pendulum (spherical joint, the paper's plate on a 4x4 mesh) over
    0.5 s with ρ∞ = 1 (no numerical dissipation): kinetic + gravity potential + strain
    energy stays at its initial 0 within 5e-4 of the largest kinetic energy (measured
    1.7e-4; the trapezoidal rule conserves energy only approximately for the nonlinear
    shell, and the joint's multiplier does no work)."""
    h = run(tmp_path, "e", n=4, dt=2e-4, t_end=0.5, rho=1.0, tol=1e-8)
    total = h["ek"] + h["ep"] + h["es"]
    assert h["ek"].max() > 0.1            # it swings: the tip falls ~0.4 m
    assert np.abs(total).max() < 5e-4 * h["ek"].max(), np.abs(total).max() / h["ek"].max()
    assert np.all(h["wp"] == 0.0)


def test_energy_balance_with_plastic_dissipation(tmp_path):
    """Elasto-plastic plate on a clamped corner (which yields at ~0.12 s, as the paper's
    §5.4), ρ∞ = 1, 0.3 s: kinetic + potential + stored elastic + dissipated plastic work
    stays constant within 2 % of the largest kinetic energy at dt = 2e-4 (seen 1.4 %; the
    plastic work is 5.5 % of it, so leaving it out fails), and the imbalance shrinks when
    dt is halved (seen by 2.4x): it is the integrator's error, not a missing term."""
    kw = dict(n=4, t_end=0.3, rho=1.0, tol=1e-8, model="j2", layers=3, joint="clamp")
    drift = {}
    for dt in (2e-4, 1e-4):
        h = run(tmp_path, f"p{dt}", dt=dt, **kw)
        total = h["ek"] + h["ep"] + h["es"] + h["wp"]
        drift[dt] = np.abs(total).max()
        assert h["wp"][-1] > 0.04 * h["ek"].max()
    assert drift[2e-4] < 0.02 * h["ek"].max(), drift
    assert drift[2e-4] / drift[1e-4] > 1.8, drift


@pytest.mark.mpi
@pytest.mark.parametrize("integrator,newton", [("generalized-alpha", "full"), ("generalized-alpha", "modified"),
                                               ("alpha2", "full")])
def test_joint_one_and_two_ranks_agree(tmp_path, integrator, newton):
    """With the multipliers owned by the last rank: positions, the joint force and the
    energies agree to round-off on 1 and 2 ranks (the reaction is a sum of cancelling
    forces: 1e-9 relative, as in the static parallel test), with either integrator and
    full Newton.  The modified Newton (the default) decides when to rebuild its matrix
    from residual ratios, which round-off can tip on one rank count and not the other:
    then the two runs stop at different points within the Newton tolerance (1e-10 of
    the forces here), so they agree to the tolerance's reach, 1e-8 relative (seen:
    3.5e-9 for the reaction, 1e-10 for the positions)."""
    kw = dict(n=4, dt=2e-4, t_end=0.02, tol=1e-10, model="j2", layers=3, joint="clamp", sy=1e5,
              integrator=integrator, sets=[f'analysis.newton="{newton}"'])
    a = run(tmp_path, "n1", **kw)
    b = run(tmp_path, "n2", ranks=2, **kw)
    assert len(a["tip_z"]) == len(b["tip_z"]) == 100
    assert a["wp"][-1] > 0
    tols = (("tip_z", 1e-10), ("tip_vz", 1e-10), ("ek", 1e-10), ("wp", 1e-9), ("fz", 1e-9))
    if newton == "modified":
        tols = tuple((name, 1e-8) for name, _ in tols)
    for name, tol in tols:
        assert np.abs(a[name] - b[name]).max() <= tol * np.abs(a[name]).max(), name


# A run whose ranks take SLOW_FINISH_S seconds between seeing a signal and finishing their
# step's writes, as on a loaded machine (the suite once lost run.json that way under mpirun:
# Open MPI 4 sends SIGCONT at once, SIGTERM odls_base_sigkill_timeout seconds later and
# SIGKILL as long after that, by default 1 s; scripts/env.sh and MPI_ENV set 3; the ranks
# stop at the SIGCONT, io/interrupt.py).
def _open_mpi_major():
    import subprocess
    try:
        out = subprocess.run(["mpirun", "--version"], capture_output=True, text=True).stdout
        return int(out.split("\n")[0].split()[-1].split(".")[0])
    except (OSError, ValueError, IndexError):
        return 4


# Open MPI 5 sends SIGTERM 0.25 s after its SIGCONT (no parameter changes it): the slow
# finish there fits in that
SLOW_FINISH_S = 2.0 if _open_mpi_major() < 5 else 0.1
SLOW_FINISH = f"""
import sys, time
from ancf_petsc.io import interrupt
requested = interrupt.StepBoundaryInterrupt.requested
def slow_requested(self, comm, *args, **kwargs):
    if self.signal_name is not None and not getattr(self, "slowed", False):
        self.slowed = True
        time.sleep({SLOW_FINISH_S})
    return requested(self, comm, *args, **kwargs)
interrupt.StepBoundaryInterrupt.requested = slow_requested
from ancf_petsc.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.serial
@pytest.mark.parametrize("case", ["generalized-alpha, SIGINT", "2 ranks, SIGINT to mpirun, slow finish",
                                  "alpha2, SIGTERM"])
def test_interrupted_run_keeps_finished_steps(tmp_path, case):
    """A signal in the middle of a dynamic run stops it after a finished step: the exit
    status says it did not finish, run.json names the interruption, and history.csv and
    fields.h5 hold every finished step (fields.xdmf lists exactly the steps in fields.h5:
    an output step is never cut between the two, io/interrupt.py).  Under mpirun, which
    forwards Ctrl-C to the ranks as SIGTERM, both ranks stop after the same step, even
    when they take SLOW_FINISH_S (Open MPI 4: 2× its default SIGKILL delay) to get there.
    Each run then continues from its last checkpoint."""
    import os
    import signal
    import subprocess
    import sys
    import time
    import h5py
    from conftest import MPI_ENV, ROOT
    text = scene_text(n=4, dt=1e-4, t_end=10.0, every=10,
                      integrator="alpha2" if case.startswith("alpha2") else "generalized-alpha")
    ranks = 2 if case.startswith("2 ranks") else 1
    scene = tmp_path / "long.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet"]
    if ranks > 1:
        cmd = ["mpirun", "-n", "2", sys.executable, "-c", SLOW_FINISH, *cmd[3:]]
    proc = subprocess.Popen(cmd, env={**os.environ, **MPI_ENV}, cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline:
        hist = out / "history.csv"
        if hist.exists() and len(hist.read_text().splitlines()) > 60:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM if "SIGTERM" in case else signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    # docs/guide/command_line.md: a run that did not finish exits 3 (mpirun, having forwarded a signal itself,
    # reports its own status 1 whatever the ranks returned)
    assert proc.returncode == (3 if ranks == 1 else 1), err
    import json
    info = json.loads((out / "run.json").read_text())
    assert not info["converged"] and "interrupted" in info["reason"], (info["reason"], err)
    h = read_history(out)
    steps = len(h["step"])
    assert steps >= 60 and np.array_equal(h["step"], np.arange(1, steps + 1))
    assert f"after step {steps} " in info["reason"]
    with h5py.File(out / "fields.h5", "r") as f:
        pos = f["position"][()]
    # step 0 and every 10th step, each complete and each in fields.xdmf
    assert pos.shape[0] == 1 + steps // 10 and np.isfinite(pos).all()
    assert (out / "fields.xdmf").read_text().count("<Time ") == pos.shape[0]
    # the stopping step has its checkpoint, and the run continues from it (alpha2 too)
    ckpt = json.loads((out / "restart" / "state.json").read_text())["checkpoints"][0]
    assert ckpt["step"] == steps
    t_ckpt = ckpt["time"]
    run_cli(["run", scene, "--restart", out, "--set", f"analysis.t_end={t_ckpt + 0.002!r}", "--quiet"],
            ranks=ranks)
    h2 = read_history(out)
    assert np.array_equal(h2["step"], np.arange(1, len(h2["step"]) + 1))
    assert abs(h2["time"][-1] - (t_ckpt + 0.002)) < 1e-12 and h2["time"][-1] > h["time"][-1] - 0.001


# the elasto-plastic pendulum of the restart tests: the clamped corner yields within 0.02 s
RESTART_CASE = dict(n=4, dt=2e-4, tol=1e-10, model="j2", layers=3, joint="clamp", sy=2e5, every=10)


def whole_and_continued(tmp_path, ranks=(1, 1), **kw):
    """Histories of RESTART_CASE (updated by kw) run to 0.02 s in one go on ranks[0], and
    run to 0.01 s on ranks[0] then continued by --restart to 0.02 s on ranks[1]."""
    kw = {**RESTART_CASE, **kw}
    whole, part = tmp_path / "whole.toml", tmp_path / "part.toml"
    whole.write_text(scene_text(t_end=0.02, **kw))
    part.write_text(scene_text(t_end=0.01, **kw))
    run_cli(["run", whole, "--out", tmp_path / "whole", "--quiet"], ranks=ranks[0])
    run_cli(["run", part, "--out", tmp_path / "part", "--quiet"], ranks=ranks[0])
    run_cli(["run", part, "--restart", tmp_path / "part", "--set", "analysis.t_end=0.02", "--quiet"],
            ranks=ranks[1])
    return read_history(tmp_path / "whole", start=True), read_history(tmp_path / "part", start=True)


@pytest.mark.parametrize("predictor", ["acceleration", "extrapolate"])
def test_restart_equals_the_uninterrupted_run(tmp_path, predictor):
    """An elasto-plastic pendulum (clamped corner: it yields) run to 0.02 s in one go, and
    run to 0.01 s then continued with --restart to 0.02 s: the same history.csv to
    round-off (1e-12 relative; the state, multipliers, committed plastic history, plastic
    work and the work integral all come back from the checkpoint; with "extrapolate" also
    the predictor's q̈_{n-1} and its step), and fields.xdmf lists the steps of both parts."""
    a, b = whole_and_continued(tmp_path, predictor=predictor)
    # row 0 (the start) once, then the 100 steps: the continued run does not repeat it
    assert list(a["step"]) == list(b["step"]) == list(range(101))
    assert a["wp"][-1] > 0
    for k in a:
        assert np.abs(a[k] - b[k]).max() <= 1e-12 * max(np.abs(a[k]).max(), 1e-300), k
    assert (tmp_path / "part" / "fields.xdmf").read_text().count("<Time ") == 11


def test_alpha2_cuts_back_a_failed_step_and_lands_on_t_end(tmp_path):
    """TSALPHA2 with a failed Newton solve (here forced: -snes_max_it 6 at dt = 4e-3 on
    the clamped elasto-plastic plate, whose steps need up to 13 iterations): the step is
    halved and grows back by doubling, the run ends at t_end exactly, and the tip still
    follows our dt = 1e-3 run (second order: 1/16 of dt = 4e-3's error) within 3 % of its
    range (seen 1.3 %; 1.7 % for the same dt without failures against dt = 5e-4: the
    error of dt = 4e-3 itself).  With -ts_max_step_rejections 0 the same run stops at the
    first failure and says so."""
    kw = dict(n=4, dt=4e-3, t_end=0.2, tol=1e-10, model="j2", layers=3, joint="clamp")
    scene = tmp_path / "a2.toml"
    scene.write_text(scene_text(integrator="alpha2", **kw))
    run_cli(["run", scene, "--out", tmp_path / "cut", "--quiet", "-snes_max_it", "6"])
    h = read_history(tmp_path / "cut")
    steps = np.diff(np.concatenate([[0.0], h["time"]]))
    assert steps.min() < 0.6 * 4e-3 and np.isclose(steps, 4e-3).sum() > 10     # cut back, and grown back
    assert h["time"][-1] == pytest.approx(0.2, abs=1e-12)
    ref = run(tmp_path, "ref", **{**kw, "dt": 1e-3})
    tip = np.interp(h["time"], ref["time"], ref["tip_z"])
    assert np.abs(h["tip_z"] - tip).max() < 0.03 * np.abs(ref["tip_z"]).max()
    proc = run_cli(["run", scene, "--out", tmp_path / "stop", "--quiet", "-snes_max_it", "6", "-ts_max_step_rejections", "0"],
                   check=False)
    assert proc.returncode != 0
    assert "TS alpha2 stopped at t = " in proc.stderr and "DIVERGED_STEP_REJECTED" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
