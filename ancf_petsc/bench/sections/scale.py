"""Dynamics at scale: the §5.4 plate refined to 10⁴ … 10⁶ unknowns, the direct solver (MUMPS)
against the iterative one (CG with block Jacobi/ICC(0), the multipliers eliminated:
solvers/saddle.py) on 1, 2 and 4 ranks: time per step, Krylov iterations per solve, peak
memory per rank, and the difference to the first run of each mesh."""
import argparse
import tempfile
from pathlib import Path
from typing import Any

from ..harness import ROOT, tiny, tiny_subset, try_run
from ..histories import PLATE_PROBES, max_rel_diff, per_step
from ..registry import option, section

__all__ = ["scale"]

SCENE = "runs/li2021_5_4_pendulum_elastic.toml"
SOLVERS = {"direct": "MUMPS LU", "iterative": "CG, block Jacobi/ICC(0)", "auto": "auto"}
# what "auto" chose (run.json linear_solver.choice), in the table's words
AUTO_CHOICES = {"direct": "MUMPS in core", "out_of_core": "MUMPS out of core", "iterative": "CG, block Jacobi/ICC(0)"}


@section("scale", "dynamics at 10⁴ … 10⁶ unknowns: MUMPS against CG + block Jacobi/ICC(0) on 1, 2, 4 ranks "
         "(time per step, Krylov iterations, peak memory per rank)",
         options=(option("--scale-meshes", type=int, nargs="+", default=[33, 105, 200, 333],
                         help="scale: the §5.4 plate's n x n meshes (9 (n+1)² unknowns)"),
                  option("--scale-ranks", type=int, nargs="+", default=[1, 2, 4],
                         help="scale: rank counts (more than the cores: oversubscribed)"),
                  option("--scale-steps", type=int, default=10, help="scale: time steps of 1e-4 s per run"),
                  option("--scale-solvers", nargs="+", choices=list(SOLVERS), default=["direct", "iterative"],
                         help="scale: analysis.linear_solver of the dynamic runs (auto: what it chooses, "
                              "in core, out of core or iterative, is named)"),
                  option("--scale-static-meshes", type=int, nargs="*", default=[60, 208],
                         help="scale: the clamped plate's n x n meshes (statics; none: no static rows)"),
                  option("--scale-static-ranks", type=int, nargs="+", default=[1, 2],
                         help="scale: rank counts of the static cases")),
         tiny={"scale_meshes": [4], "scale_ranks": [1], "scale_steps": 2, "scale_static_meshes": [4],
               "scale_static_ranks": [1]})
def scale(args: argparse.Namespace) -> str:
    import os
    cores = os.cpu_count() or 1
    steps = args.scale_steps
    lines = ["## Dynamics at scale (`scripts/bench scale`)", "",
             f"§5.4 plate ({SCENE}: elastic, the corner clamped by a joint, 9 multipliers), n x n elements, "
             f"{steps} steps of 1e-4 s from rest (t_end = {steps}e-4 s; modified Newton, tolerance 1e-6), fields "
             "only at the end; each case run once, in turn. `analysis.linear_solver`: direct = MUMPS' LU of the "
             "saddle-point matrix (LDLᵀ where symmetric); iterative = CG on the structural block with block "
             "Jacobi/ICC(0), ksp_rtol 1e-8, the multipliers eliminated by their Schur complement (9 more solves per "
             "new matrix); auto = what analysis.linear_solver = \"auto\" chose by MUMPS' memory estimates: in "
             "core, its factors out of core (on disk, ICNTL(22) = 1) or iterative. ms / step: (wall − setup) / steps; linear solve: run.json's timings_s.linear_solve per "
             "step; Krylov its / solve: run.json's work.krylov_iterations / krylov_solves; matrices: new "
             "iteration matrices (factorisations, or preconditioner set-ups); peak memory: the largest ranks' "
             "ru_maxrss (run.json's peak_memory_mb); difference: the largest over the probes "
             f"({', '.join(PLATE_PROBES)}) of |a − b| / max |b|, step by step, against the first run of the mesh. "
             f"This machine has {cores} cores: runs on more ranks are oversubscribed and show memory and "
             "agreement, not speed.", "",
             "| mesh | unknowns | ranks | solver | ms / step | linear solve, ms / step | Krylov its / solve | "
             "matrices | peak memory per rank, MB | setup, s | difference |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for n in tiny_subset(args.scale_meshes):
            sets = [f"body.plate.divisions=[{n},{n}]", f"analysis.t_end={steps * 1e-4!r}", "output.every=100000"]
            first: Any = None
            for ranks in tiny_subset(args.scale_ranks):
                for solver in args.scale_solvers:
                    result = try_run(ROOT / SCENE, tmp / f"{n}_{ranks}_{solver}",
                                     [*sets, f'analysis.linear_solver="{solver}"'], ranks=ranks)
                    label = SOLVERS[solver]
                    if solver == "auto" and not isinstance(result, str):
                        choice = result[1].get("linear_solver", {}).get("choice", "")
                        label = f"auto: {AUTO_CHOICES.get(choice, choice)}"
                    if not isinstance(result, str) and result[1].get("dynamic", {}).get("out_of_core"):
                        # the first matrix's own check took MUMPS out of core (solvers/saddle.py)
                        label += ", out of core from the first matrix"
                    lines.append(_row(n, ranks, label, result, first))
                    if first is None and not isinstance(result, str):
                        first = result[0]
        if args.scale_static_meshes:
            lines += ["", *_static(args, tmp)]
    return "\n".join(lines + [""])


STATIC_SCENE = "runs/clamped_plate_pressure.toml"
STATIC_SOLVERS: tuple[tuple[str, list[str]], ...] = (("MUMPS LDLᵀ", []), ("CG, GAMG", ["-ksp_type", "cg", "-pc_type", "gamg", "-ksp_rtol", "1e-10"]))


def _static(args: argparse.Namespace, tmp: Path) -> list[str]:
    """The static rows: the clamped plate under pressure (one load step, Newton to 1e-10),
    MUMPS against CG with GAMG and the rigid-body near null space."""
    lines = [f"Statics: the clamped plate under pressure ({STATIC_SCENE}, one load step, Newton to 1e-10), MUMPS' "
             "LDLᵀ (the default) against CG with GAMG (`-ksp_type cg -pc_type gamg -ksp_rtol 1e-10`; the rigid-body "
             "motions as its near null space, solvers/near_null_space.py). s / iteration: (wall − setup) / Newton "
             "iterations; difference: |w − w_first| / |w_first| at the centre against the first run of the mesh.",
             "", "| mesh | unknowns | ranks | solver | Newton its | s / iteration | Krylov its / solve | "
             "peak memory per rank, MB | setup, s | difference |", "|---|---|---|---|---|---|---|---|---|---|"]
    for n in tiny_subset(args.scale_static_meshes):
        first: Any = None
        for ranks in tiny_subset(args.scale_static_ranks):
            for label, petsc in STATIC_SOLVERS:
                result = try_run(ROOT / STATIC_SCENE, tmp / f"static{n}_{ranks}_{len(petsc)}",
                                 [f"body.plate.divisions=[{n},{n}]"], ranks=ranks, petsc_options=petsc)
                unknowns = 9 * (n + 1) ** 2
                if isinstance(result, str):
                    lines.append(f"| {n}x{n} | {unknowns} | {ranks} | {label} | — | — | — | — | — | {result[:160]} |")
                    continue
                h, info = result
                work, w = info["work"], float(h["w_centre"][-1])
                its = (f"{work['krylov_iterations'] / work['krylov_solves']:.1f}" if work.get("krylov_solves")
                       else "—")
                diff = "—" if first is None or tiny() else f"{abs(w / first - 1):.1e}"
                lines.append(f"| {n}x{n} | {info['coordinates']} | {ranks} | {label} | {work['newton_iterations']} | "
                             f"{(info['wall_time_s'] - info['timings_s']['setup']) / work['newton_iterations']:.2f} | "
                             f"{its} | {max(info['peak_memory_mb']):.0f} | {info['timings_s']['setup']:.1f} | {diff} |")
                if first is None:
                    first = w
    return lines


def _row(n: int, ranks: int, label: str, result: Any, first: Any) -> str:
    unknowns = 9 * (n + 1) ** 2
    if isinstance(result, str):            # refused or stopped: why, in its own words
        return f"| {n}x{n} | {unknowns} | {ranks} | {label} | — | — | — | — | — | — | {result[:160]} |"
    h, info = result
    work = info["work"]
    its = (f"{work['krylov_iterations'] / work['krylov_solves']:.1f}" if work.get("krylov_solves") else "—")
    diff = "—" if first is None or tiny() else f"{max_rel_diff(h, first, PLATE_PROBES):.1e}"
    return (f"| {n}x{n} | {info['coordinates']} | {ranks} | {label} | {1e3 * per_step(info):.0f} | "
            f"{1e3 * info['timings_s']['linear_solve'] / max(info['steps'], 1):.0f} | {its} | "
            f"{work['factorizations']} | {max(info['peak_memory_mb']):.0f} | {info['timings_s']['setup']:.1f} | "
            f"{diff} |")
