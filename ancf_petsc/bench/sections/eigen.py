"""Natural frequencies on SLEPc: the first ten modes of the simply supported plate from 16x16
to 96x96 on 1 and 2 ranks, beside OpenSees' `eigen` on its thin shell ShellDKGQ, and SLEPc's
solvers and spectral transformations side by side."""
import argparse
import csv
import math
import tempfile
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..harness import ROOT, median_run, run, tiny, tiny_subset
from ..registry import option, section
from .peers import OPENSEES_VERSION, peer_script, peers_venv

__all__ = ["eigen"]

PLATE = ROOT / "runs" / "plate_modes_simply_supported.toml"

# SLEPc's ways to the lowest modes (each the command-line options over the default, which is
# Krylov-Schur with shift-and-invert, the factorisation by MUMPS' LDLᵀ)
SOLVERS: tuple[tuple[str, list[str]], ...] = (
    ("Krylov-Schur + shift-and-invert (default)", []),
    ("Lanczos (full reorthogonalisation) + shift-and-invert", ["-eps_type", "lanczos", "-eps_lanczos_reorthog", "full"]),
    ("generalized Davidson + Cholesky preconditioner", ["-eps_type", "gd", "-st_type", "precond",
                                                         "-st_ksp_type", "preonly", "-st_pc_type", "cholesky",
                                                         "-st_pc_factor_mat_solver_type", "mumps",
                                                         "-eps_smallest_real"]),
    ("LOBPCG + Cholesky preconditioner", ["-eps_type", "lobpcg", "-st_type", "precond", "-st_ksp_type", "preonly",
                                          "-st_pc_type", "cholesky", "-st_pc_factor_mat_solver_type", "mumps",
                                          "-eps_smallest_real"]),
)


# the solvers' table: at most this many iterations (restarts) each; one that needs more is marked failed
SOLVER_ITERATIONS = 200


def _kirchhoff(count: int = 10) -> np.ndarray:
    """The scene's closed-form ω_mn (runs/plate_modes_simply_supported.toml), the lowest `count`."""
    a, b, h, E, nu, rho = 1.0, 0.8, 0.01, 2.1e11, 0.3, 7800.0
    D = E * h ** 3 / (12 * (1 - nu ** 2))
    w = sorted(math.pi ** 2 * (m * m / a ** 2 + n * n / b ** 2) * math.sqrt(D / (rho * h))
               for m in range(1, 12) for n in range(1, 12))
    return np.array(w[:count])


def _omegas(out: Path) -> np.ndarray:
    with open(out / "modes.csv") as f:
        return np.array([float(r["omega"]) for r in csv.DictReader(f)])


def _error(omega: Optional[np.ndarray]) -> float:
    """The largest |ω − ω_Kirchhoff| of the ten, of the tenth ω (nan where fewer came)."""
    exact = _kirchhoff()
    return float(np.abs(omega - exact).max() / exact.max()) if omega is not None and omega.size == exact.size \
        else math.nan


def _opensees_rows(meshes: list[int], repeats: int) -> list[str]:
    """OpenSees' ShellDKGQ plate on each mesh: medians of `repeats` runs of
    scripts/peer_opensees_plate_modes.py (one thread), or one line saying it is absent."""
    py = peers_venv(install=not tiny())
    if py is None:
        return ["", f"(OpenSees {OPENSEES_VERSION}: the peers' venv is not installed; `scripts/bench eigen` without "
                "--tiny installs it)"]
    lines = ["", f"Beside a peer: OpenSees {OPENSEES_VERSION} (openseespy), `eigen -genBandArpack` (ARPACK on its banded "
             "factorisation, its default) on the same plate of ShellDKGQ, the discrete-Kirchhoff thin shell "
             "(scripts/peer_opensees_plate_modes.py, one thread; six dofs per node, lumped mass): the time of the "
             "model's set-up and of `eigen` in the process (the import apart, as our wall time leaves out the "
             "interpreter's start), and the error as above. Medians of "
             f"{repeats} runs.", "",
             "| mesh | dofs | peer | set-up + eigen [s] | eigen [s] | error |", "|---|---|---|---|---|---|"]
    for n in meshes:
        runs = [peer_script(py, "peer_opensees_plate_modes.py", n)[0] for _ in range(repeats)]
        runs.sort(key=lambda d: d["model_s"] + d["eigen_s"])
        d = runs[len(runs) // 2]
        lines.append(f"| {n}x{n} | {d['dofs']} | OpenSees ShellDKGQ | {d['model_s'] + d['eigen_s']:.2f} | "
                     f"{d['eigen_s']:.2f} | {_error(np.array(d['omega'])):.2e} |")
    return lines


def _row(label: str, n: int, ranks: int, info: dict[str, Any], omega: Optional[np.ndarray]) -> str:
    err = _error(omega)
    t = info["timings_s"]
    modal = info.get("modal", {})
    return (f"| {n}x{n} | {info['coordinates']} | {ranks} | {label} | {info['wall_time_s']:.2f} | "
            f"{t.get('setup', math.nan):.2f} | {modal.get('restarts', '—')} | {max(modal.get('relative_errors', [math.nan])):.0e} | "
            f"{err:.2e} |")


@section("eigen", "natural frequencies: the first ten modes of plates 16x16 to 96x96 on 1 and 2 ranks, beside OpenSees, and SLEPc's "
         "solvers side by side, medians",
         options=(option("--eigen-repeats", type=int, default=3, help="eigen: timed runs per case (median)"),
                  option("--eigen-meshes", type=int, nargs="+", default=[16, 32, 64, 96],
                         help="eigen: elements per side of the plates"),
                  option("--eigen-peer-meshes", type=int, nargs="+", default=[16, 32, 64],
                         help="eigen: elements per side of OpenSees' plates (its banded solver: 40 s at 64x64)")),
         tiny={"eigen_repeats": 1, "eigen_meshes": [8], "eigen_peer_meshes": [8]})
def eigen(args: argparse.Namespace) -> str:
    """The simply supported plate's first ten modes (runs/plate_modes_simply_supported.toml)
    on every mesh of --eigen-meshes, 1 and 2 ranks, by the default; OpenSees' on those of
    --eigen-peer-meshes (scripts/peer_opensees_plate_modes.py); then each of SOLVERS on
    the two finest meshes, one rank; medians of --eigen-repeats runs (wall time of the run,
    setup included); error: the largest |ω - ω_Kirchhoff| over the ten, of the tenth ω."""
    lines = ["## Natural frequencies (`scripts/bench eigen`)", "",
             "The first ten modes of the simply supported plate 1 × 0.8 (runs/plate_modes_simply_supported.toml) "
             "by `[analysis] type = \"modal\"`: the wall time of the run (setup, the factorisation and the "
             "eigensolver), the setup's share, SLEPc's restarts, the largest relative residual of the ten, and the "
             "error against the Kirchhoff closed form (largest |ω − ω_exact| over the ten, of the tenth ω; the "
             "mesh's own error, second order). Medians of "
             f"{args.eigen_repeats} runs. The solvers' table: each of SLEPc's ways to the lowest modes on the "
             "finest meshes, one rank (the options it takes over the default are in the code, "
             "`ancf_petsc/bench/sections/eigen.py`), each at most "
             f"{SOLVER_ITERATIONS} iterations; a solver that fails or converges fewer than ten in them is marked so.",
             "", "| mesh | coordinates | ranks | solver | wall [s] | setup [s] | restarts | residual | error |",
             "|---|---|---|---|---|---|---|---|---|"]
    meshes = list(args.eigen_meshes)
    with tempfile.TemporaryDirectory() as tmp:
        for n in meshes:
            for ranks in ((1,) if tiny() else (1, 2)):
                out = Path(tmp) / f"p{n}_{ranks}"
                runs = [run(PLATE, f"{out}_{r}", [f"body.plate.divisions=[{n},{n}]"], ranks=ranks)
                        for r in range(args.eigen_repeats)]
                _, info = median_run(runs)
                best = min(range(len(runs)), key=lambda r: abs(runs[r][1]["wall_time_s"] - info["wall_time_s"]))
                lines.append(_row(SOLVERS[0][0], n, ranks, info, _omegas(Path(f"{out}_{best}"))))
        lines += _opensees_rows(list(args.eigen_peer_meshes), args.eigen_repeats)
        lines += ["", "| mesh | coordinates | ranks | solver | wall [s] | setup [s] | restarts | residual | error |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for n in (meshes[-2:] if len(meshes) > 1 and not tiny() else meshes[-1:]):
            for label, opts in tiny_subset(SOLVERS) if tiny() else SOLVERS:
                out = Path(tmp) / f"s{n}_{len(lines)}"
                try:
                    runs = [run(PLATE, f"{out}_{r}", [f"body.plate.divisions=[{n},{n}]",
                                                      f"analysis.max_iterations={SOLVER_ITERATIONS}"],
                                ranks=1, petsc_options=opts) for r in range(args.eigen_repeats)]
                except Exception as err:          # noqa: BLE001  (a solver that fails is a row)
                    lines.append(f"| {n}x{n} | — | 1 | {label} | failed: {type(err).__name__} | | | | |")
                    continue
                _, info = median_run(runs)
                best = min(range(len(runs)), key=lambda r: abs(runs[r][1]["wall_time_s"] - info["wall_time_s"]))
                lines.append(_row(label, n, 1, info, _omegas(Path(f"{out}_{best}"))))
    return "\n".join(lines + [""])
