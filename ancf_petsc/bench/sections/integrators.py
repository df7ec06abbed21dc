"""Our index-3 generalized-α against PETSc TSALPHA2 on scenes with joints: accuracy against a
fine reference, constraint drift, time."""
import argparse
import tempfile
from pathlib import Path

from ..harness import ROOT, warm_up
from ..registry import option, section
from ..sweeps import INTEG_HEADER, integrator_sweep

__all__ = ["integrators"]


# the torque-free asymmetric body of the tests (5 s, rho_inf 0.8, its probes include "constraints")
FREE_BODY = ROOT / "tests" / "data" / "scenes" / "free_rigid_body.toml"
CONSTRAINT_PROBE = '\n[[probe]]\nname = "constraints"\nat = ["{body}"]\nquantity = "constraint_residual"\n'


@section("integrators", "generalized-α against TS alpha2 on scenes with joints (§5.4, a free rigid body, "
         "§5.5): error against a fine reference, constraint drift, time",
         options=(option("--multibody-t-end", type=float, default=0.3,
                         help="multibody, multibody_mesh, integrators: simulated seconds of the §5.5 runs "
                              "(constant moments: first yield at 0.19 s)"),
                  option("--integrators-t-ends", type=float, nargs=2, default=[0.2, 5.0],
                         help="integrators: simulated seconds of the §5.4 and of the free-body runs"),
                  option("--integrator-scenes", nargs="+", choices=["pendulum", "free-body", "multibody"],
                         default=["pendulum", "free-body", "multibody"],
                         help="integrators: the scenes (§5.4, the free rigid body, §5.5)")),
         tiny={"multibody_t_end": 0.0005, "integrators_t_ends": [0.0005, 0.005], "integrator_scenes": ["free-body"]})
def integrators(args: argparse.Namespace) -> str:
    """Our index-3 generalized-α (constraints at t_{n+1}) against PETSc TSALPHA2 with the
    multipliers as TS unknowns (Chung-Hulbert form: constraints at t_{n+α_f}) on scenes
    with joints: accuracy against a fine reference, constraint drift, time."""
    lines = ["## Integrators with constraints (`scripts/bench integrators`)", ""]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        pend = tmp / "pendulum.toml"
        pend.write_text((ROOT / "runs" / "li2021_5_4_pendulum_plastic.toml").read_text()
                        + CONSTRAINT_PROBE.format(body="plate"))
        body = tmp / "free_body.toml"
        body.write_text(FREE_BODY.read_text())
        mb = tmp / "multibody.toml"
        mb.write_text((ROOT / "runs" / "li2021_5_5_multibody_plastic.toml").read_text())
        # warm the Numba cache (rigid-body and layered shell kernels): a first run would
        # otherwise count its JIT compilation
        warm_up(body, tmp / "warm_body", ["analysis.t_end=0.01"])
        warm_up(pend, tmp / "warm_pend", ["analysis.t_end=0.001", "body.plate.divisions=[2,2]"])
        t_pend, t_body = args.integrators_t_ends
        if "pendulum" in args.integrator_scenes:
            lines += [f"§5.4 plate pendulum, elasto-plastic, clamped corner (linear joint equations), 6x6, 0-{t_pend:g} s, "
                      "ρ∞ = 0.8, 2 ranks; error = max over time of |u_z,tip - ref| / max |ref|, reference our "
                      "dt = 2.5e-5:", ""]
            lines += INTEG_HEADER + integrator_sweep(pend, tmp, "pend", (4e-4, 2e-4, 1e-4), 2.5e-5, "tip_uz",
                                                      [f"analysis.t_end={t_pend}", "body.plate.divisions=[6,6]"])
        if "free-body" in args.integrator_scenes:
            lines += ["", "Torque-free asymmetric rigid body (natural coordinates: six quadratic normality/orthogonality "
                      f"equations), I = (1, 2, 2.5), ω0 = (2, 0, 1), 0-{t_body:g} s, ρ∞ = 0.8, 1 rank; error = max over time "
                      "of |ω_x - ref| / max |ref|, reference our dt = 1.25e-4:", ""]
            lines += INTEG_HEADER + integrator_sweep(body, tmp, "body", (2e-3, 1e-3, 5e-4), 1.25e-4, "wx",
                                                     [f"analysis.t_end={t_body}"], ranks=1)
        if "multibody" in args.integrator_scenes:
            T = args.multibody_t_end
            lines += ["", f"§5.5 cube with two elasto-plastic arms (shells clamped to the body, the body's quadratic "
                      f"constraints), constant moments, 0-{T} s, ρ∞ = 0.8, 2 ranks; error = max over time of "
                      "|u_z - ref| / max |ref| at the free edge's midpoint, reference our dt = 5e-5:", ""]
            lines += INTEG_HEADER + integrator_sweep(
                mb, tmp, "mb", (2e-4, 1e-4), 5e-5, "uz",
                ['load.0.time_function="constant"', 'load.1.time_function="constant"', f"analysis.t_end={T}",
                 "output.every=1000"])
    return "\n".join(lines) + "\n"
