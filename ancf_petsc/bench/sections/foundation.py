"""Element kernel throughput; the Newton iteration split into assembly and linear solve for
flat plates of ~1e3 .. 1e5 unknowns on 1 and 2 ranks; the whole process time of a warm 16x1
scene and where a short run's start-up goes."""
import argparse
import os
import statistics
import subprocess
import tempfile
import time
from typing import Any, Sequence

import numpy as np

from ..harness import PLATE, PY, ROOT, run_json, tiny, warm_process_time
from ..registry import option, section

__all__ = ["foundation"]


def kernel_throughput(n: int = 100, repeats: int = 7) -> tuple[int, dict[str, float]]:
    """Median elements/s of the serial Numba kernels on an n x n flat plate, 3x3 points."""
    from ancf_petsc.assembly.local import make_local_block
    from ancf_petsc.io.scene import validate
    from ancf_petsc.model import build_model
    scene = validate({"body": [{"name": "p", "surface": "rectangle", "lengths": [1.0, 1.0], "divisions": [n, n],
                                "thickness": 0.01, "material": "m"}],
                      "material": {"m": {"E": 1e7, "nu": 0.3}}}, "bench")
    model = build_model(scene)
    b = model.blocks[0]
    lb = make_local_block(b, np.arange(len(b.dofs)), lambda g: g, model.X0)
    q = model.X0 + 1e-3 * np.random.default_rng(0).standard_normal(model.X0.size)
    lb.evaluate(q, tangent=True)          # compile / load from cache
    out = {}
    for label, tangent in (("residual", False), ("residual + Jacobian", True)):
        ts = []
        for _ in range(repeats):
            t = time.perf_counter()
            lb.evaluate(q, tangent=tangent)
            ts.append(time.perf_counter() - t)
        out[label] = lb.num_elements / statistics.median(ts)
    return lb.num_elements, out


def newton_split(divisions: Sequence[int], ranks_list: Sequence[int] = (1, 2)) -> list[tuple[Any, ...]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in divisions:
            for ranks in ranks_list:
                info = run_json(PLATE, ranks, tmp, extra=("--set", f"body.p.divisions=[{n},{n}]"))
                its = info["iterations"]
                t = info["timings_s"]
                rows.append((info["coordinates"], n * n, ranks, its, t["assembly"] / its, t["linear_solve"] / its,
                             info["wall_time_s"]))
    return rows


STARTUP_STAGES = [  # label, code, the CLI's lone-process MPI settings (cli.py)
    ("Python alone", "pass", True),
    ("+ NumPy", "import numpy", True),
    ("+ Numba", "import numpy, numba", True),
    ("+ MPI_Init, Open MPI's default singleton (helper daemon, every transport probed)",
     "import numpy, numba; from mpi4py import MPI", False),
    ("+ MPI_Init as ancf-petsc starts a lone process (isolated singleton, ob1)",
     "import numpy, numba; from mpi4py import MPI", True),
    ("+ PETSc initialised", "import numpy, numba; import petsc4py; petsc4py.init([]); from petsc4py import PETSc", True),
    ("+ our modules (ancf_petsc.runner and what it imports)",
     "import petsc4py; petsc4py.init([]); from petsc4py import PETSc; import ancf_petsc.runner", True),
]


def startup_stages(repeats: int = 5) -> list[tuple[Any, ...]]:
    """Median wall time of a fresh process that does only each stage's imports (cumulative),
    from an environment without Open MPI's transport settings: where the time of a short
    run goes before any work."""
    clean = {k: v for k, v in os.environ.items()
             if k not in ("OMPI_MCA_pml", "OMPI_MCA_ess_singleton_isolated")}
    lone = {**clean, "OMPI_MCA_pml": "ob1", "OMPI_MCA_ess_singleton_isolated": "1"}
    rows = []
    for label, code, as_cli in STARTUP_STAGES:
        ts = []
        first = 0 if tiny() else 1           # a run that may load caches first (none when tiny)
        for k in range(repeats + first):
            t = time.perf_counter()
            subprocess.run([PY, "-c", code], check=True, cwd=ROOT, env=lone if as_cli else clean)
            if k >= first:
                ts.append(time.perf_counter() - t)
        rows.append((label, statistics.median(ts)))
    return rows


@section("foundation", "element kernel throughput; Newton iteration split into assembly and linear solve for "
         "plates of ~1e3 .. 1e5 unknowns on 1 and 2 ranks; warm process time and start-up stages",
         options=(option("--divisions", type=int, nargs="+", default=[10, 32, 104],
                         help="foundation: plate divisions n (n x n elements; 9(n+1)^2 unknowns)"),
                  option("--kernel-divisions", type=int, default=100,
                         help="foundation: the n x n plate of the kernel throughput"),
                  option("--foundation-repeats", type=int, default=5,
                         help="foundation: runs of the warm process and of each start-up stage (median)")),
         tiny={"divisions": [2], "kernel_divisions": 4, "foundation_repeats": 1})
def foundation(args: argparse.Namespace) -> str:
    lines = ["## Foundation benchmark (`scripts/bench foundation`)", ""]
    ne, thr = kernel_throughput(args.kernel_divisions)
    lines += [f"Element kernels, elastic resultant path, 3x3 Gauss points, {ne} elements, one core "
              "(median of 7):", "", "| kernel | elements / s / core |", "|---|---|"]
    lines += [f"| {k} | {v:,.0f} |" for k, v in thr.items()]
    lines += ["", "Newton iteration on a clamped flat plate (MUMPS LDLᵀ, the default for this symmetric problem; "
              "assembly = residual + Jacobian evaluations of one iteration incl. COO insertion; linear solve = MUMPS "
              "factorisation (PCSetUp) + KSPSolve):", "",
              "| unknowns | elements | ranks | iterations | assembly / it [s] | linear solve / it [s] | "
              "assembly / solve | run wall [s] |", "|---|---|---|---|---|---|---|---|"]
    for coords, ne, ranks, its, ta, ts, wall in newton_split(args.divisions):
        lines.append(f"| {coords} | {ne} | {ranks} | {its} | {ta:.4f} | {ts:.4f} | {ta / ts:.2f} | {wall:.2f} |")
    t = warm_process_time(args.foundation_repeats)
    lines += ["", f"Warm whole-process time of `ancf-petsc run runs/sze_3_1_end_shear.toml` (16x1, 20 steps), "
              f"median of {args.foundation_repeats}: **{t:.2f} s**", ""]
    lines += ["Start-up before any work: a fresh process doing only these imports (cumulative; the MPI rows "
              "from an environment without OMPI_MCA_pml), "
              f"median of {args.foundation_repeats}:", "", "| stage | process wall [s] |",
              "|---|---|"]
    lines += [f"| {label} | {t:.3f} |" for label, t in startup_stages(args.foundation_repeats)]
    lines += ["", "(then Numba's first load of its cached kernels initialises its typing context, within the "
              "run's `setup` timing)", ""]
    return "\n".join(lines)
