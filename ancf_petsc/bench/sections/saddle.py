"""Dynamics' linear solver: PETSc's LU of the whole saddle-point matrix on every rank against
MUMPS' pivoting LU, alternately, medians."""
import argparse
import re
import tempfile
from typing import Any
from pathlib import Path

from ..harness import ROOT, median_run, run, tiny_subset
from ..histories import CUBE_PROBES, PLATE_PROBES, max_rel_diff, per_step
from ..registry import option, section

__all__ = ["saddle"]


@section("saddle", "dynamics' linear solver: PETSc's LU of the whole saddle point per rank against MUMPS' "
         "LU, alternately, medians",
         options=(option("--compare-repeats", type=int, default=3,
                         help="compare, saddle: timed runs per tree (solver) and case"),),
         tiny={"compare_repeats": 1})
def saddle(args: argparse.Namespace) -> str:
    """Dynamics' linear solver (solvers/sequential_lu.py, the default up to
    SEQUENTIAL_LU_UNKNOWNS): PETSc's LU of the whole saddle-point matrix on every rank, the
    multipliers after their coordinates, against MUMPS' pivoting LU (-pc_type lu, the default
    before), the same runs alternately, medians of --compare-repeats."""
    # read, not imported: importing the package initialises MPI in this process, and Open MPI
    # then refuses the mpirun of the 2-rank cases (exit 1, no output)
    source = (ROOT / "ancf_petsc" / "solvers" / "sequential_lu.py").read_text()
    found = re.search(r"^SEQUENTIAL_LU_UNKNOWNS = (\d+)", source, re.M)
    if found is None:
        raise RuntimeError("bench saddle: solvers/sequential_lu.py states no SEQUENTIAL_LU_UNKNOWNS")
    SEQUENTIAL_LU_UNKNOWNS = int(found.group(1))
    own = ["-pc_type", "python", "-pc_python_type", "ancf_petsc.solvers.sequential_lu.SequentialLU"]
    mumps = ["-pc_type", "lu", "-pc_factor_mat_solver_type", "mumps"]
    plate, cube = PLATE_PROBES, CUBE_PROBES
    cases = [("§5.4 elastic 10x10, 0-0.05 s, 1 rank", "runs/li2021_5_4_pendulum_elastic.toml",
              ["analysis.t_end=0.05"], 1, plate),
             ("§5.4 plastic 10x10, 0-0.05 s, 1 rank", "runs/li2021_5_4_pendulum_plastic.toml",
              ["analysis.t_end=0.05"], 1, plate),
             ("§5.5 plastic, 0-0.2 s, 2 ranks", "runs/li2021_5_5_multibody_plastic.toml", ["analysis.t_end=0.2"], 2,
              cube),
             ("§5.5 plastic, 0-0.2 s, 1 rank", "runs/li2021_5_5_multibody_plastic.toml", ["analysis.t_end=0.2"], 1,
              cube),
             ("§5.4 elastic 12x12, 0-0.05 s, 1 rank", "runs/li2021_5_4_pendulum_elastic.toml",
              ["analysis.t_end=0.05", "body.plate.divisions=[12,12]"], 1, plate),
             ("§5.4 elastic 14x14, 0-0.05 s, 1 rank", "runs/li2021_5_4_pendulum_elastic.toml",
              ["analysis.t_end=0.05", "body.plate.divisions=[14,14]"], 1, plate)]
    lines = ["## Dynamics' linear solver (`scripts/bench saddle`)", "",
             "The generalized-α iteration matrix (a saddle point: coordinates and multipliers) factored by PETSc's "
             "own LU of the whole matrix on every rank, the multipliers after their coordinates, in the RCM or "
             "nested-dissection order with the fewer factor entries (solvers/sequential_lu.py; the default up to "
             f"{SEQUENTIAL_LU_UNKNOWNS} coordinates) against MUMPS' pivoting LU of the distributed matrix "
             "(`-pc_type lu`, the default before and above that size); the default modified-Newton policy, "
             f"the two runs alternately, medians of {args.compare_repeats}. linear solve: run.json's "
             "`timings_s.linear_solve` (factorisations and solves) per step. difference: the largest over the "
             "probes of |a − b| / max |b|, step by step.", "",
             "| case | unknowns | solver | ms / step | linear solve, ms / step | factorisations | Newton its | "
             "difference |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, sets, ranks, probes in tiny_subset(cases):
            runs: dict[str, list[Any]] = {"own": [], "mumps": []}
            for r in range(args.compare_repeats):
                for key, opts in (("own", own), ("mumps", mumps)):
                    runs[key].append(run(ROOT / scene, Path(tmp) / f"{key}{r}", sets, ranks=ranks,
                                          petsc_options=opts))
            med = {k: median_run(v) for k, v in runs.items()}
            diff = max_rel_diff(med["own"][0], med["mumps"][0], probes)
            for key, name in (("own", "PETSc LU, whole matrix per rank"), ("mumps", "MUMPS LU")):
                h, info = med[key]
                w = info["work"]
                lines.append(f"| {label} | {info['coordinates']} | {name} | {1e3 * per_step(info):.2f} | "
                             f"{1e3 * info['timings_s']['linear_solve'] / info['steps']:.2f} | {w['factorizations']} | "
                             f"{w['newton_iterations']} | {f'{diff:.1e}' if key == 'own' else '—'} |")
    return "\n".join(lines + [""])
