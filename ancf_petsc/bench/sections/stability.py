"""Stress tests of numerical stability: Sze §3.1 from h/L = 1e-2 to 1e-5 against the elastica;
the pinched hemisphere's membrane locking; a J2 strip to 50 % stretch against the stated law;
the condition number of the iteration matrix with and without scaling; §5.4 and §5.5 over
dt = 1e-4 .. 1e-2 with both integrators."""
import argparse
import tempfile
from pathlib import Path

import numpy as np

from ..harness import ROOT, run, run_or_record, try_run
from ..histories import first_yield, history_error
from ..registry import option, section

__all__ = ["stability", "elastica_tip", "TIME_STEP_CASES"]

TIME_STEP_CASES = ("5.4-elastic", "5.4-plastic", "5.5-plastic")     # the dt study's scenes, in its order


def elastica_tip(k: float, n: int = 2000) -> tuple[float, float]:
    """Tip of the inextensible cantilever elastica under a dead end shear (Mattiasson 1981):
    θ'' = -k cos θ on s in [0, 1], θ(0) = 0, θ'(1) = 0, k = P L²/EI; shooting on θ'(0) with
    RK4.  Returns (shortening u/L, deflection w/L); k = 4: (0.32894, 0.66996)."""
    def shoot(c):
        h, s = 1.0 / n, np.array([0.0, c, 0.0, 0.0])          # θ, θ', x, z

        def F(s):
            return np.array([s[1], -k * np.cos(s[0]), np.cos(s[0]), np.sin(s[0])])
        for _ in range(n):
            k1 = F(s)
            k2 = F(s + h / 2 * k1)
            k3 = F(s + h / 2 * k2)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + F(s + h * k3))
        return s
    lo, hi = 0.0, k                                         # θ'(0) = k ∫ cos θ ds <= k
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if shoot(mid)[1] > 0 else (mid, hi)
    s = shoot(0.5 * (lo + hi))
    return 1.0 - s[2], s[3]


@section("stability", "thinness (Sze §3.1 to h/L = 1e-5, the hemisphere), large strain, conditioning, "
         "time step (§5.4, §5.5 over dt, both integrators)",
         options=(option("--thin-meshes", type=int, nargs="+", default=[16, 32],
                         help="stability: strip meshes n x 1 of the thinness study"),
                  option("--thin-thicknesses", type=float, nargs="+", default=[0.1, 0.01, 1e-3, 1e-4],
                         help="stability: the strip thicknesses h of the thinness study"),
                  option("--hemisphere-thicknesses", type=float, nargs="+", default=[0.04, 0.02, 0.01, 0.004],
                         help="stability: the hemisphere thicknesses"),
                  option("--hemisphere-meshes", type=int, nargs="+", default=[4, 8, 16, 32, 64],
                         help="stability: the hemisphere meshes n x n (the last the reference)"),
                  option("--dt-t-end", type=float, default=0.05, help="stability: simulated seconds of the dt study"),
                  option("--time-steps", type=float, nargs="+", default=[1e-4, 3e-4, 1e-3, 3e-3, 1e-2],
                         help="stability: the time steps of the dt study"),
                  option("--time-step-cases", nargs="+", choices=list(TIME_STEP_CASES), default=list(TIME_STEP_CASES),
                         help="stability: the scenes of the dt study")),
         tiny={"thin_meshes": [2], "thin_thicknesses": [0.1], "hemisphere_thicknesses": [0.04],
               "hemisphere_meshes": [2, 4], "dt_t_end": 0.001, "time_steps": [1e-3],
               "time_step_cases": ["5.5-plastic"]})
def stability(args: argparse.Namespace) -> str:
    """Stress tests of numerical stability (issue 13 item 5): thinness, large strain,
    conditioning, time step."""
    sze = ROOT / "runs" / "sze_3_1_end_shear.toml"
    u_ex, w_ex = elastica_tip(4.0)
    lines = ["## Stability stress tests (`scripts/bench stability`)", "",
             "Thinness: Sze §3.1 end shear (L = 10, b = 1, E = 1.2e6) with the thickness h from 0.1 down to 1e-4 "
             "(h/L 1e-2 .. 1e-5) and the end shear P = 4 (h/0.1)³, so that P L²/EI = 4 stays (scaling E "
             "instead passes the scene reader's 1e15 limit); the membrane stiffness grows as 1/h² against "
             "the bending one. Tip at the full load against the inextensible elastica "
             f"(Mattiasson: u/L = {u_ex:.5f}, w/L = {w_ex:.5f}); 20 equal load steps, tolerance 1e-8, 1 rank.", "",
             "| mesh | h/L | EA/(EI/L²) | reached P = 4 | u error | w error | Newton iterations (max per step) | "
             "wall [s] |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.thin_meshes:
            for h in args.thin_thicknesses:
                P = 4.0 * (h / 0.1) ** 3
                out = Path(tmp) / f"thin{n}_{h}"
                sets = [f"body.strip.divisions=[{n},1]", f"body.strip.thickness={h}", f"load.0.value=[0.0, 0.0, {P!r}]"]
                ratio = 12 * 100.0 / h ** 2          # EA / (EI / L²) = 12 L² / h²
                hist = try_run(sze, out, sets, ranks=1)
                if isinstance(hist, str):
                    lines.append(f"| {n}x1 | {h / 10:g} | {ratio:.3g} | no: {hist[:140]} | | | | |")
                    continue
                history, info = hist
                u, w = -history["u_tip"][-1] / 10.0, history["w_tip"][-1] / 10.0
                lines.append(f"| {n}x1 | {h / 10:g} | {ratio:.3g} | yes | {u / u_ex - 1:+.5f} | {w / w_ex - 1:+.5f} | "
                             f"{info['work']['newton_iterations']} ({int(history['iterations'].max())}) | "
                             f"{info['wall_time_s']:.2f} |")
        hemisphere = _hemisphere_table(Path(tmp), args.hemisphere_thicknesses, args.hemisphere_meshes)
        large_strain = _large_strain_table(Path(tmp))
        time_step = _time_step_table(Path(tmp), args.dt_t_end, args.time_steps, args.time_step_cases)
        # last: the conditioning table initialises MPI in this process, and an mpirun started
        # from an MPI process inherits its singleton's environment and fails (exit 1)
        conditioning = _conditioning_table()
        for part in (hemisphere, large_strain, conditioning, time_step):
            lines += ["", part]
    return "\n".join(lines) + "\n"


def _hemisphere_table(tmp, thicknesses=(0.04, 0.02, 0.01, 0.004), meshes=(4, 8, 16, 32, 64)):
    """Membrane locking of the curved element: the pinched hemisphere (MacNeal-Harder, Sze
    §3.4's setup, linear range) with h from 0.04 down to 0.004 and E h³ kept, error of
    each mesh against the finest of the same h."""
    scene = ROOT / "runs" / "macneal_harder_hemisphere.toml"
    lines = ["Thinness, curved: the pinched hemisphere of runs/macneal_harder_hemisphere.toml (R = 10, 18° hole, "
             "quarter, loads 1e-3 of F/2 = 1: linear range) with h from 0.04 (R/h = 250) down to 0.004 (R/h = 2500), "
             "E = 6.825e7 (0.04/h)³ so that the bending stiffness and the displacement stay; u = radial "
             f"displacement under the outward load per unit load. error: against the {meshes[-1]}x{meshes[-1]} mesh "
             f"of the same h (its own error is about the {meshes[-2]}→{meshes[-1]} change, last column). "
             "MacNeal & Harder's value for h = 0.04 is 0.094 (two digits). 1 rank.", "",
             "| h | R/h | " + " | ".join(f"u {n}x{n} (error)" for n in meshes) + f" | {meshes[-2]}→{meshes[-1]} change | "
             "mesh within 2 % |", "|" + "---|" * (len(meshes) + 4)]
    for h in thicknesses:
        E = 6.825e7 * (0.04 / h) ** 3
        u = []
        for n in meshes:
            hist, _ = run(scene, tmp / f"hemi{n}_{h}", [f"body.hemi.divisions=[{n},{n}]", f"body.hemi.thickness={h}",
                                                        f"material.mat.E={E!r}"], ranks=1)
            u.append(hist["u_A"][-1] / 1e-3)
        u = np.array(u)
        err = u / u[-1] - 1
        ok = [n for n, e in zip(meshes, err) if abs(e) < 0.02]
        lines.append(f"| {h:g} | {10.0 / h:g} | " + " | ".join(f"{v:.5f} ({e:+.4f})" for v, e in zip(u, err)) +
                     f" | {u[-1] / u[-2] - 1:+.1e} | {ok[0]}x{ok[0]} |")
    return "\n".join(lines)


def _large_strain_table(tmp):
    """The uniaxial J2 strip to 50 % stretch against the law the model states (E-S)."""
    h, info = run(ROOT / "tests" / "data" / "scenes" / "uniaxial_strip.toml", tmp / "uniaxial", ranks=1)
    E, sy, K, b, t, L = 1.2e7, 2.4e4, 1.2e5, 1.0, 0.1, 10.0
    lam = 1 + h["stretch"] / L
    Exx = 0.5 * (lam ** 2 - 1)
    F_law = lam * np.where(E * Exx <= sy, E * Exx, sy + E * K / (E + K) * (Exx - sy / E)) * b * t
    lines = ["Large strain: a flat J2 strip (E = 1.2e7, ν = 0.3, σ_y = 2.4e4, K = 1.2e5) stretched uniaxially to "
             "50 % (tests/data/scenes/uniaxial_strip.toml), end force against the law the model states: "
             "Green-Lagrange strain, second Piola-Kirchhoff stress, additive plastic strain (F = λ S b h):", "",
             "| stretch | E_xx | ε_p | F | F of the law | difference |", "|---|---|---|---|---|---|"]
    for target in (0.01, 0.1, 0.2, 0.3, 0.4, 0.5):
        k = int(np.argmin(np.abs(lam - 1 - target)))
        lines.append(f"| {lam[k] - 1:.3f} | {Exx[k]:.4f} | {h['eps_p_max'][k]:.4f} | {h['F'][k]:.2f} | "
                     f"{F_law[k]:.2f} | {h['F'][k] / F_law[k] - 1:+.1e} |")
    return "\n".join(lines)


def _conditioning_table(divisions=4):
    """2-norm condition number of generalized-α's iteration matrix (Eq. 92) for the §5.4
    pendulum at its reference state, with the row scaling of solvers/saddle.py (s = βh²,
    c) and without it (s = c = 1), for h = 1e-6 .. 1e-2; dense, a small mesh."""
    from petsc4py import PETSc
    from ...assembly.assembler import Assembler
    from ...runner import prepare
    from ...solvers.dynamic import DynamicProblem, GeneralizedAlpha
    scene, model = prepare(ROOT / "runs" / "li2021_5_4_pendulum_elastic.toml",
                           [f"body.plate.divisions=[{divisions},{divisions}]"])
    asm = Assembler(model, PETSc.COMM_SELF)
    ga = GeneralizedAlpha(DynamicProblem(asm, scene["analysis"]), scene["analysis"], log=lambda *a: None)
    p, q = ga.p, asm.X0
    lam = np.zeros(p.joints.count)
    lines = [f"Conditioning: 2-norm condition number of the iteration matrix [s K_q, c Φ_qᵀ; c Φ_q, 0] "
             f"(Li et al. Eq. 92) of the §5.4 pendulum ({divisions}x{divisions}, {model.ndofs} coordinates + "
             f"{p.joints.count} multipliers, reference state, dense), with the scaling of solvers/saddle.py "
             "(s = βh², c = s·con_scale + (1-α_m)/(1-α_f)·mass diagonal) and unscaled (s = c = 1):", "",
             "| h | scaled | unscaled |", "|---|---|---|"]
    for h in (1e-6, 1e-5, 1e-4, 1e-3, 1e-2):
        am, af, beta = ga.am, ga.af, ga.beta
        bp = (1.0 - am) / (h * h * beta * (1.0 - af))
        s = beta * h * h
        c = s * asm.con_scale + (1.0 - am) / (1.0 - af) * p.mass_diag
        values = p.iteration_values(q, bp, lam)
        conds = []
        for scale, cc in ((s, c), (1.0, 1.0)):
            ga.system.set_matrix(values, scale, cc, q.getArray(readonly=True))
            conds.append(np.linalg.cond(ga.system.A.convert("dense", PETSc.Mat()).getDenseArray()))
        lines.append(f"| {h:g} | {conds[0]:.3g} | {conds[1]:.3g} |")
    return "\n".join(lines)


def _time_step_table(tmp, t_end, time_steps, which=TIME_STEP_CASES):
    """§5.4 (elastic and elasto-plastic) and §5.5 (elasto-plastic) over dt = 1e-4 .. 1e-2, both
    integrators, against a fine-step reference; the plastic windows run past first yield."""
    constant = ['load.0.time_function="constant"', 'load.1.time_function="constant"']
    cases = [  # label, scene, probe, window [s], reference dt, ranks, settings
        ("§5.4 elastic", "li2021_5_4_pendulum_elastic.toml", "tip_uz", t_end, 1e-5, 1, []),
        ("§5.4 plastic", "li2021_5_4_pendulum_plastic.toml", "tip_uz", 0.15, 1e-5, 1, []),
        # the scene's moments ramp over 4 s (first yield at 1.15 s); constant ones yield at 0.19 s
        ("§5.5 plastic", "li2021_5_5_multibody_plastic.toml", "uz", 0.22, 2e-5, 2, constant),
    ]
    cases = [c for c, key in zip(cases, TIME_STEP_CASES) if key in which]
    lines = ["Time step: the §5.4 pendulum (10x10, clamped corner) and the §5.5 cube with plastic arms (ρ∞ = 0.8 "
             "both), dt from 1e-4 to 1e-2 with both integrators against our generalized-α at the reference dt; "
             f"windows: §5.4 elastic 0-{t_end:g} s, §5.4 plastic 0-0.15 s (first yield at 0.118 s), §5.5 plastic "
             "with constant moments (as bench/multibody.md) 0-0.22 s (first yield at 0.19 s). error = max over the steps of |probe - ref| / max |ref| (tip u_z; "
             "§5.5: u_z of arm 1's tip), the reference interpolated onto each run's steps (the §5.5 reference at "
             "dt = 2e-5: its own error is (2e-5/1e-4)² = 4 % of the dt = 1e-4 row's). first yield: the first "
             "output time with ε_p > 0. What fails first is the run's own message.", "",
             "| case | integrator | dt | steps | error | first yield [s] | Newton iterations (factorisations) | "
             "wall [s] | outcome |", "|---|---|---|---|---|---|---|---|---|"]
    for label, name, probe, window, ref_dt, ranks, extra in cases:
        scene = ROOT / "runs" / name
        common = [f"analysis.t_end={window}", "output.every=100000", *extra]
        ref, ref_info = run_or_record(scene, tmp / f"dtref_{name}", common + [f"analysis.dt={ref_dt}"], ranks=ranks)
        if ref is None:
            lines.append(f"| {label} | generalized-alpha (reference) | {ref_dt:g} | {ref_info.get('steps', 0)} | | | | | "
                         f"stopped: {ref_info.get('reason', 'no run.json')[:200]} |")
            continue
        lines.append(f"| {label} | generalized-alpha (reference) | {ref_dt:g} | {len(ref['time'])} | | "
                     f"{first_yield(ref)} | | | reached t_end |")
        for integ in ("generalized-alpha", "alpha2"):
            for dt in time_steps:
                out = tmp / f"dt_{name}_{integ}_{dt}"
                sets = common + [f"analysis.dt={dt}", f'analysis.integrator="{integ}"']
                h, info = run_or_record(scene, out, sets, ranks=ranks)
                if h is not None:
                    outcome, err = "reached t_end", history_error(h, ref, probe)
                else:
                    outcome, err = f"stopped: {info.get('reason', 'refused')[:140]}", float("nan")
                work = info.get("work", {})
                lines.append(f"| {label} | {integ} | {dt:g} | {info.get('steps', 0)} | {err:.2e} | "
                             f"{first_yield(h) if h is not None else ''} | "
                             f"{work.get('newton_iterations', 0)} ({work.get('factorizations', 0)}) | "
                             f"{info.get('wall_time_s', float('nan')):.1f} | {outcome} |")
    return "\n".join(lines)
