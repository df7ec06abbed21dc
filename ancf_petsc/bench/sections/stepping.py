"""The modified-Newton policy against full Newton on the targets of issue "fast stepping";
the linear solvers on the §5.2 octant on 1 and 2 ranks and by size."""
import argparse
import json
import math
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from ..harness import (CYLINDER, PLATE, ROOT, Spread, alternate, cli_command, median_run, run, run_json, tiny,
                       tiny_subset, warm_process_time)
from ..histories import CUBE_PROBES, PLATE_PROBES, max_rel_diff, path_rel_diff, per_step
from ..registry import option, section

__all__ = ["stepping"]


def _stepping_row(label, policy, info, err, spread=None):
    """A row of the policy table; spread: the ms / step of every repetition (median and range shown)."""
    w = info["work"]
    ms = spread.format() if spread is not None else f"{1e3 * per_step(info):.2f}"
    return (f"| {label} | {policy} | {info['steps']} | {w['newton_iterations']} | {w['residual_evaluations']} | "
            f"{w['jacobian_evaluations']} | {w['factorizations']} | {ms} | "
            f"{info['wall_time_s']:.2f} | {err} |")


def _policies(scene, out, sets, ranks, repeats):
    """Full and modified Newton on the same case, in turn, `repeats` times each: {policy: the
    run of median wall time}, {policy: Spread of ms / step}."""
    policies = ("full", "modified")
    runs = alternate([lambda r, p=p: run(scene, f"{out}{p}_{r}", list(sets) + [f'analysis.newton="{p}"'], ranks=ranks)
                      for p in policies], repeats)
    return ({p: median_run(rs) for p, rs in zip(policies, runs)},
            {p: Spread(tuple(1e3 * per_step(i) for _, i in rs)) for p, rs in zip(policies, runs)})


# The figures before this work (issue "fast stepping", measured with the commands of the
# repo at the time; bench/stepping.md of commit 83e19a9 for the modified-Newton column): what the
# targets table compares against.  History, not a reference value: nothing is tested against it.
STEPPING_BEFORE = {
    "§5.4 elastic, ms/step": (21.5, 8.13), "§5.4 plastic, ms/step": (None, 11.95),
    "§5.5 plastic 7 s, 2 ranks, min": (48.0, 9.6), "§5.2 16x16 to 299, 2 ranks, s": (36.0, 29.1),
    "Sze §3.1 solve, s": (0.22, 0.224), "Sze §3.1 whole process, s": (1.2, 1.68),
}


def _li55_checks(h):
    """The §5.5 checks of scripts/check_li2021_5_5.py on a history: first yield, angular momentum
    against the moments' impulse (ramp(4.0) of 1e4 N m), energy balance."""
    t = h["time"]
    impulse = 1e4 * np.where(t < 4.0, t ** 2 / 8.0, t - 2.0)
    yielded = np.flatnonzero(h["eps_p"] > 0)
    balance = h["kinetic"] + h["strain"] + h["plastic"] - h["work"]
    return {"first_yield": float(t[yielded[0]]) if yielded.size else None,
            "L": max(float(np.abs(h[k] - impulse).max() / impulse.max()) for k in ("Ly", "Lz")),
            "balance": float(np.abs(balance).max() / np.abs(h["work"]).max())}


def _stepping_targets(args, extrapolated, cases, res_cyl, sze_solve):
    """The issue's targets, before and now, from runs of this bench (the §5.4 script's 0.5 s and
    the full 7 s of §5.5 run here, modified Newton, 2 ranks)."""
    lines = ["### Targets (issue \"fast stepping\"): before and now", "",
             "Before: the issue's figures (full Newton, as the paper) and the modified-Newton figures of "
             "bench/stepping.md at commit 83e19a9 (before the lean residual kernels and the one-reduction "
             "iteration test).", "",
             "| target | before (full Newton) | before (modified) | now | goal | met |", "|---|---|---|---|---|---|"]

    def row(name, now, goal, fmt="{:.2f}"):
        full, mod = STEPPING_BEFORE[name]
        show = lambda v: "—" if v is None else fmt.format(v)
        lines.append(f"| {name} | {show(full)} | {show(mod)} | {fmt.format(now)} | ≤ {fmt.format(goal)} | "
                     f"{'yes' if now <= goal else '**no**'} |")

    row("§5.4 elastic, ms/step", 1e3 * extrapolated.get(cases[0][0], (math.nan, math.nan))[1], 4.0)
    row("§5.4 plastic, ms/step", 1e3 * extrapolated.get(cases[2][0], (math.nan, math.nan))[1], 6.0)
    with tempfile.TemporaryDirectory() as tmp:
        # as scripts/li2021_5_4 runs them: the two scenes side by side, one rank each
        t0 = time.perf_counter()
        procs = [subprocess.Popen(cli_command(ROOT / "runs" / f"li2021_5_4_pendulum_{kind}.toml", Path(tmp) / kind),
                                  cwd=ROOT) for kind in ("elastic", "plastic")]
        if any(p.wait() for p in procs):
            raise RuntimeError("a §5.4 run of the scripts/li2021_5_4 timing failed")
        script54 = time.perf_counter() - t0
        h55, info55 = run(ROOT / "runs" / "li2021_5_5_multibody_plastic.toml", Path(tmp) / "li55", [], ranks=2)
    row("§5.5 plastic 7 s, 2 ranks, min", info55["wall_time_s"] / 60, 6.0, "{:.1f}")
    row("§5.2 16x16 to 299, 2 ranks, s", res_cyl["full"][1]["wall_time_s"], 10.0, "{:.1f}")
    row("Sze §3.1 solve, s", sze_solve["full"], 0.1, "{:.3f}")
    c = _li55_checks(h55)
    lines += ["", f"The 0.5 s of `scripts/li2021_5_4` (elastic and plastic side by side, one rank each, the runs only): "
                  f"**{script54:.1f} s** (goal: under 60 s).",
              f"§5.5 plastic, the full 7 s on 2 ranks: {info55['steps']} steps, {info55['wall_time_s']:.0f} s, "
              f"work {info55['work']}; first yield at t = {c['first_yield']} s, angular momentum against the "
              f"impulse of the moments within {c['L']:.1e} of its maximum, energy balance "
              f"|E_k + E_s + W_p − W| within {c['balance']:.1e} of max W.", ""]
    return lines


@section("stepping", "the modified-Newton policy against full Newton on §5.4, §5.5, §5.2 and Sze §3.1; MUMPS / "
         "PETSc LU / Cholesky and orderings on the §5.2 octant on 1 and 2 ranks and by size",
         options=(option("--stepping-t-end", type=float, default=0.05, help="stepping: simulated seconds of §5.4"),
                  option("--stepping-plates", type=int, nargs="*", default=[10, 32, 104],
                         help="stepping: plate divisions of the linear-solver-by-size table (9(n+1)^2 unknowns)"),
                  option("--small-plates", type=int, nargs="*", default=[4, 6, 8, 12],
                         help="stepping: plate divisions of the small-systems table"),
                  option("--stepping-t55", type=float, default=0.2, help="stepping: simulated seconds of §5.5"),
                  option("--stepping-repeats", type=int, default=3,
                         help="stepping: runs of each short case (§5.4, §5.5 0.2 s; Sze twice as many less one), "
                              "the median's row; the small systems' least of as many")),
         tiny={"stepping_t_end": 0.0005, "stepping_plates": [], "small_plates": [], "stepping_t55": 0.0005,
               "stepping_repeats": 1})
def stepping(args: argparse.Namespace) -> str:
    """The modified-Newton policy against full Newton on the issue's targets, side by side."""
    lines = ["## Fast stepping (`scripts/bench stepping`)", "",
             "Each case run with `analysis.newton = \"full\"` (a new iteration matrix and factorisation at every "
             "Newton iteration: the method as the paper states it, and our default before) and with the default "
             "`\"modified\"` policy (solvers/reuse.py), the same scene, tolerances and quadrature; counts from "
             "run.json `work` (failed attempts included). Error: the largest difference of the histories relative "
             "to each probe's range over the run (dynamics, step by step), or of the load at the path's "
             "deflection stations (arc length: the two runs take different increments). The §5.4, §5.5 (0.2 s) "
             "and Sze rows are the runs of median wall time of %d (Sze: %d) of each, the two policies in turn; ms / step: "
             "the median with the least and largest of those runs." % (args.stepping_repeats,
                                                                                   2 * args.stepping_repeats - 1),
             "",
             "| case | policy | steps | Newton its | residuals | Jacobians | factorisations | ms / step | run wall [s] | "
             "rel. diff. to full |", "|---|---|---|---|---|---|---|---|---|---|"]
    t54 = args.stepping_t_end
    cases = [
        ("§5.4 elastic 10x10, dt 1e-4, 1 rank, 0-%g s" % t54, ROOT / "runs" / "li2021_5_4_pendulum_elastic.toml",
         [f"analysis.t_end={t54}"], 1, PLATE_PROBES),
        ("§5.4 elastic, predictor constant", ROOT / "runs" / "li2021_5_4_pendulum_elastic.toml",
         [f"analysis.t_end={t54}", 'analysis.predictor="constant"'], 1, PLATE_PROBES),
        ("§5.4 plastic 10x10, 1 rank, 0-%g s" % t54, ROOT / "runs" / "li2021_5_4_pendulum_plastic.toml",
         [f"analysis.t_end={t54}"], 1, PLATE_PROBES),
        ("§5.5 plastic, 2 ranks, 0-%g s" % args.stepping_t55, ROOT / "runs" / "li2021_5_5_multibody_plastic.toml",
         [f"analysis.t_end={args.stepping_t55}"], 2, CUBE_PROBES),
    ]
    extrapolated: dict[str, tuple[float, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, sets, ranks, probes in (cases[:1] if tiny() else cases):
            res, spread = _policies(scene, Path(tmp) / f"{len(extrapolated)}", sets, ranks, args.stepping_repeats)
            (hf, inf_), (hm, inm) = res["full"], res["modified"]
            err = max_rel_diff(hf, hm, probes)
            lines.append(_stepping_row(label, "full", inf_, "—", spread["full"]))
            lines.append(_stepping_row(label, "modified", inm, f"{err:.1e}", spread["modified"]))
            extrapolated[label] = (per_step(inf_), per_step(inm))
        cyl = CYLINDER
        n_cyl = 4 if tiny() else 16             # (the tiny setting: a run of seconds, the section's shape only)
        res = {policy: run(cyl, Path(tmp) / f"cyl{policy}", [f'analysis.newton="{policy}"',
                                                             f"body.cyl.divisions=[{n_cyl},{n_cyl}]"], ranks=2)
               for policy in ("full", "modified")}
        err = path_rel_diff(res["full"][0], res["modified"][0], "wA", "load_factor", (-50, -100, -150, -200, -250,
                                                                                        -298))
        res_cyl = res
        cyl_label = f"§5.2 {n_cyl}x{n_cyl} to w = 299, 2 ranks (per increment)"
        lines.append(_stepping_row(cyl_label, "full", res["full"][1], "—"))
        lines.append(_stepping_row(cyl_label, "modified", res["modified"][1], f"{err:.1e}"))
        sze = ROOT / "runs" / "sze_3_1_end_shear.toml"
        res, spread = _policies(sze, Path(tmp) / "sze", [], 1, 2 * args.stepping_repeats - 1)
        err = max_rel_diff(res["full"][0], res["modified"][0], ("u_tip", "w_tip", "support_z"))
        lines.append(_stepping_row("Sze §3.1 16x1, 20 steps, 1 rank", "full", res["full"][1], "—", spread["full"]))
        lines.append(_stepping_row("Sze §3.1 16x1, 20 steps, 1 rank", "modified", res["modified"][1], f"{err:.1e}",
                                   spread["modified"]))
        sze_solve = {p: res[p][1]["wall_time_s"] - res[p][1]["timings_s"]["setup"] for p in res}
    f55, m55 = extrapolated.get(cases[3][0], (math.nan, math.nan))
    lines += ["", f"§5.5 plastic, the paper's 7 s (70 000 steps) at these rates on 2 ranks: full Newton "
                  f"≈ {70000 * f55 / 60:.0f} min, modified ≈ {70000 * m55 / 60:.1f} min.",
              f"Sze §3.1 solve (wall less setup): full {sze_solve['full']:.3f} s, modified {sze_solve['modified']:.3f} s; "
              f"warm whole process (modified, median of {args.stepping_repeats + 2}): "
              f"{warm_process_time(1 if tiny() else args.stepping_repeats + 2):.2f} s.", ""]
    lines += _stepping_targets(args, extrapolated, cases, res_cyl, sze_solve)
    lines += ["### Linear solvers (first 40 increments of the §5.2 16x16 octant, 2601 unknowns, full Newton; "
              "the plate of `bench/foundation.md` covers larger sizes)", "",
              "| ranks | solver | factorisations | linear solve [s] | per factorisation + its solves [ms] | outcome |",
              "|---|---|---|---|---|---|"]
    variants = [(1, "MUMPS LDLᵀ (-pc_type cholesky, the default here: symmetric matrix)", []),
                (1, "MUMPS LU", ["-pc_type", "lu"]),
                (1, "MUMPS LU, AMD ordering (icntl_7 = 0)", ["-pc_type", "lu", "-mat_mumps_icntl_7", "0"]),
                (1, "MUMPS LU, METIS ordering (icntl_7 = 5)", ["-pc_type", "lu", "-mat_mumps_icntl_7", "5"]),
                (1, "MUMPS LDLᵀ, METIS ordering", ["-mat_mumps_icntl_7", "5"]),
                (1, "PETSc LU, nested dissection", ["-pc_type", "lu", "-pc_factor_mat_solver_type", "petsc",
                                                    "-pc_factor_mat_ordering_type", "nd"]),
                (1, "PETSc Cholesky, nested dissection", ["-pc_factor_mat_solver_type", "petsc",
                                                          "-pc_factor_mat_ordering_type", "nd"]),
                (2, "MUMPS LDLᵀ distributed (default)", []),
                (2, "MUMPS LU distributed", ["-pc_type", "lu"]),
                (2, "MUMPS LDLᵀ, METIS ordering", ["-mat_mumps_icntl_7", "5"]),
                (2, "redundant: MUMPS LDLᵀ of the whole matrix on each rank",
                 ["-pc_type", "redundant", "-redundant_pc_type", "cholesky",
                  "-redundant_pc_factor_mat_solver_type", "mumps"])]
    with tempfile.TemporaryDirectory() as tmp:
        for k, (ranks, label, opts) in enumerate(variants[:1] if tiny() else variants):
            out = Path(tmp) / f"ls{k}"
            cmd = cli_command(cyl, out, ["analysis.max_steps=40", 'analysis.newton="full"'], ranks, opts)
            subprocess.run(cmd, cwd=ROOT, capture_output=True)
            info = json.loads((out / "run.json").read_text())
            w, t = info["work"], info["timings_s"]
            outcome = "40 increments" if info["steps"] == 40 else f"fails: {info['reason'][:90]}"
            lines.append(f"| {ranks} | {label} | {w['factorizations']} | {t['linear_solve']:.2f} | "
                         f"{1e3 * t['linear_solve'] / max(w['factorizations'], 1):.1f} | {outcome} |")
    lines += ["", "By size (the clamped plate of tests/data/scenes/clamped_plate.toml, one load step, full "
                  "Newton): seconds per factorisation and its solves", "",
              "| unknowns | ranks | MUMPS LU | MUMPS LDLᵀ | LDLᵀ / LU |", "|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.stepping_plates:
            for ranks in (1, 2):
                per = {}
                for pc in ("lu", "cholesky"):
                    info = run_json(PLATE, ranks, tmp, extra=("--set", f"body.p.divisions=[{n},{n}]", "--set",
                                                               'analysis.newton="full"', "-pc_type", pc,
                                                               "-pc_factor_mat_solver_type", "mumps"))
                    per[pc] = info["timings_s"]["linear_solve"] / info["work"]["factorizations"]
                lines.append(f"| {9 * (n + 1) ** 2} | {ranks} | {per['lu']:.4f} | {per['cholesky']:.4f} | "
                             f"{per['cholesky'] / per['lu']:.2f} |")
    lines += ["", "LDLᵀ needs the symmetric elimination of the held coordinates (assembly/assembler.py: their "
                  "columns are zeroed too where nothing is prescribed to move); with it the path is the LU one to "
                  "round-off (2.6e-14 of the load factor over these 40 increments).", ""]
    lines += _small_systems_table(args.small_plates, args.stepping_repeats)
    return "\n".join(lines)


def _small_systems_table(plates, repeats=3):
    """MUMPS' LDLᵀ against PETSc's own Cholesky on the small systems of one rank, where
    MUMPS' fixed cost per factorisation shows (solvers/options.py SMALL_SEQUENTIAL_UNKNOWNS
    is read off this table): ms per factorisation and its solves, the least of `repeats`
    runs (full Newton, 4 load steps)."""
    variants = (("MUMPS LDLᵀ", ["-pc_factor_mat_solver_type", "mumps"]),
                ("PETSc Cholesky, RCM (the default up to 400)", ["-pc_factor_mat_solver_type", "petsc",
                                                                "-pc_factor_mat_ordering_type", "rcm"]),
                ("PETSc Cholesky, nested dissection", ["-pc_factor_mat_solver_type", "petsc",
                                                       "-pc_factor_mat_ordering_type", "nd"]))
    cases = [("Sze §3.1 strip 16x1", ROOT / "runs" / "sze_3_1_end_shear.toml", [])]
    cases += [(f"plate {n}x{n}", PLATE, ["--set", f"body.p.divisions=[{n},{n}]", "--set", "analysis.steps=4"])
              for n in plates]
    lines = ["Small systems on one rank (full Newton; the least of %d runs): ms per factorisation and its solves" % repeats, "",
             "| system | unknowns | " + " | ".join(v for v, _ in variants) + " |", "|---|---|" + "---|" * len(variants)]
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, sets in cases:
            per, unknowns = [], None
            for k, (_, opts) in enumerate(tiny_subset(variants)):
                best = math.inf
                for r in range(repeats):
                    info = run_json(scene, 1, Path(tmp) / f"{k}_{r}", extra=(*sets, "--set", 'analysis.newton="full"',
                                                                            *opts))
                    best = min(best, info["timings_s"]["linear_solve"] / info["work"]["factorizations"])
                    unknowns = info["coordinates"]
                per.append(best)
            lines.append(f"| {label} | {unknowns} | " + " | ".join(f"{1e3 * t:.2f}" for t in per) + " |")
    lines += ["", "PETSc's Cholesky does not pivot: the default takes it only for symmetric statics and arc length "
                  "on one rank (dynamics' saddle points have a zero block); tests/test_static_newton.py checks "
                  "that it follows MUMPS' path.", ""]
    return lines
