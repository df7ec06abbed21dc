"""Our §5.4 elastic pendulum beside Exudyn's ObjectANCFThinPlate (the same element) and the §5.2
octant's first 30 mm beside Kratos' MITC4 shell; the peers live in .venv-peers (not project
dependencies), which this section installs on its first run (the tiny setting does not
install them: it reports them absent)."""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Optional

import numpy as np

from ..harness import CYLINDER, PY, ROOT, Spread, Table, alternate, run, tiny
from ..histories import first_crossing
from ..registry import option, section

__all__ = ["KRATOS_PACKAGES", "OPENSEES_VERSION", "peer_script", "peers", "peers_venv"]


def peers_venv(install: bool = True) -> Optional[Path]:
    """A venv of its own for the peers (not project dependencies): .venv-peers (None where it is
    missing and install is false)."""
    venv = ROOT / ".venv-peers"
    py = venv / "bin" / "python"
    if not install:
        ready = py.exists() and subprocess.run([str(py), "-c", "import exudyn, KratosMultiphysics, openseespy.opensees"],
                                               capture_output=True).returncode == 0
        return py if ready else None
    if not py.exists():
        subprocess.run([sys.executable if not Path(PY).exists() else PY, "-m", "venv", str(venv)], check=True)
    if subprocess.run([str(py), "-c", "import exudyn"], capture_output=True).returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", "exudyn==1.13.6", "numpy"], check=True)
    if subprocess.run([str(py), "-c", "import KratosMultiphysics.StructuralMechanicsApplication"],
                      capture_output=True).returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", *(f"{app}==10.4.4" for app in KRATOS_PACKAGES)],
                       check=True)
    if subprocess.run([str(py), "-c", "import openseespy.opensees"], capture_output=True).returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", f"openseespy=={OPENSEES_VERSION}"], check=True)
    return py


OPENSEES_VERSION = "3.7.1.2"
KRATOS_PACKAGES = ("KratosMultiphysics", "KratosStructuralMechanicsApplication", "KratosLinearSolversApplication")


PENDULUM = ROOT / "runs" / "li2021_5_4_pendulum_elastic.toml"
EXUDYN = "Exudyn 1.13.6 ObjectANCFThinPlate"
KRATOS = "Kratos 10.4.4 MITC4 (ShellThickElementCorotational3D4N), elastic"


def peer_script(py: Path, script: str, *argv: Any) -> tuple[dict[str, Any], str, float]:
    """Run a peer script in the peers' venv, one thread: (its JSON line, its whole stdout,
    the process's wall time)."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    start = time.perf_counter()
    out = subprocess.run([str(py), str(ROOT / "scripts" / script), *map(str, argv)], check=True,
                         capture_output=True, text=True, cwd=ROOT, env=env).stdout
    wall = time.perf_counter() - start
    line = next(line for line in reversed(out.splitlines()) if line.startswith("{"))   # Kratos prints at exit too
    return json.loads(line), out, wall


def _ours(tmp, scene, tag, sets, petsc_options=()):
    """A case of ours: each repetition a run into its own folder; what the tables read."""
    def case(r):
        h, info = run(scene, Path(tmp) / f"{tag}{r}", sets, ranks=1, petsc_options=petsc_options)
        w, t = info["work"], info["timings_s"]
        return {"loop_s": info["wall_time_s"] - t["setup"], "setup_s": t["setup"], "process_s": info["process_wall_s"],
                "steps": info["steps"], "its": w["newton_iterations"], "jacobians": w["jacobian_evaluations"],
                "factorizations": w["factorizations"], "linear_solve_s": t["linear_solve"],
                "unknowns": info["coordinates"], "history": h}
    return case


def _exudyn(py, t_end, newton, solver):
    def case(r):
        d, _, wall = peer_script(py, "peer_exudyn_pendulum.py", t_end, newton, solver)
        return {"loop_s": d["wall_s"], "setup_s": d["setup_s"], "process_s": wall, "steps": int(d["steps"]),
                "its": d["newton_iterations"], "jacobians": d["jacobians"], "factorizations": d["jacobians"],
                "trace": d}
    return case


def _kratos(py, p_end, steps, solver):
    def case(r):
        d, out, wall = peer_script(py, "peer_kratos_cylinder.py", p_end, steps, solver)
        solves = [float(s) for s in re.findall(r"System solve time: ([0-9.eE+-]+)", out)]
        return {"loop_s": d["wall_s"], "setup_s": d["setup_s"], "process_s": wall, "steps": d["steps"],
                "its": d["newton_iterations"], "factorizations": len(solves), "linear_solve_s": sum(solves),
                "unknowns": d["unknowns"], "w": d["w"]}
    return case


def _spread(results, f):
    return Spread(tuple(f(x) for x in results))


def _pendulum(py, tmp, args):
    """§5.4 elastic: ours and Exudyn's same element, alternately; modified Newton is each code's
    best configuration, full Newton the paper's method (a shorter window: Exudyn's full Newton
    takes ~0.4 s a step)."""
    t_mod, t_full = args.peers_t_end, args.peers_full_t_end
    cases = [("ancf_petsc, modified Newton (MUMPS LDLᵀ of the saddle point)",
              _ours(tmp, PENDULUM, "pm", [f"analysis.t_end={t_mod}", 'analysis.newton="modified"']), t_mod),
             (f"{EXUDYN}, modified Newton, EigenSparse (SparseLU)", _exudyn(py, t_mod, "modified", "EigenSparse"), t_mod),
             (f"{EXUDYN}, modified Newton, EigenDense", _exudyn(py, t_mod, "modified", "EigenDense"), t_mod),
             ("ancf_petsc, full Newton", _ours(tmp, PENDULUM, "pf", [f"analysis.t_end={t_full}", 'analysis.newton="full"']),
              t_full),
             (f"{EXUDYN}, full Newton, EigenSparse", _exudyn(py, t_full, "full", "EigenSparse"), t_full)]
    results = alternate([c for _, c, _ in cases], args.peers_repeats)
    table = Table("code, configuration", "simulated [s]", "ms / step: median (least–largest)", "solver set-up [s]",
                  "whole process [s]", "Newton iterations", "Jacobians (factorisations)")
    for (label, _, t_end), res in zip(cases, results):
        last = res[-1]
        table.add(label, f"{t_end:g}", _spread(res, lambda x: 1e3 * x["loop_s"] / max(x["steps"], 1)).format(),
                  _spread(res, lambda x: x["setup_s"]).format("{:.3f}"),
                  _spread(res, lambda x: x["process_s"]).format(), last["its"], last["jacobians"])
    ours, exu = results[0], results[1]
    ratios = Spread(tuple((a["loop_s"] / a["steps"]) / (b["loop_s"] / b["steps"]) for a, b in zip(ours, exu)))
    h, e = ours[-1]["history"], exu[-1]["trace"]
    t_e = np.array(e["time"])
    diffs = []
    for key in ("tip_uz", "tip_ux"):
        ref = np.interp(h["time"], t_e, np.array(e[key]))
        diffs.append(float(np.abs(h[key] - ref).max() / max(np.abs(ref).max(), 1e-300)))
    return [f"§5.4 elastic plate pendulum 10x10, 5x5 Gauss points, corner node clamped, generalized-α ρ∞ = 0.8, "
            f"dt = 1e-4, 1 rank / 1 thread, both codes' Newton tolerance 1e-6 relative (Exudyn's defaults lie below "
            f"this plate's round-off floor; its absolute floor 1e-8). The cases run in turn, "
            f"{args.peers_repeats} times. ms / step: the time steps only, set-up apart in both codes (ours: run.json "
            "wall less setup; Exudyn: SolveSteps, InitializeSolver apart); whole process: start to exit of "
            "each code's process (imports, model building, steps).", "", *table.lines(), "",
            f"ancf_petsc / Exudyn, both modified Newton with their sparse LU, time per step: **{ratios.format()}×** "
            f"(the ratio in each repetition: median, least–largest). Far-corner traces: max |ours − Exudyn| / "
            f"max |Exudyn| = {diffs[0]:.1e} (u_z), {diffs[1]:.1e} (u_x) over 0-{t_mod:g} s.", ""]


def _cylinder(py, tmp, args):
    """§5.2 16x16 octant to w = 30 mm, per Newton iteration and per unknown: ours (J2, and
    elastic with σ_y = 1e12; MUMPS LDLᵀ, and LU to separate the linear solver from the element)
    against Kratos' MITC4 with each direct solver its wheel ships."""
    stop = 'analysis.stop={probe="wA", below=-30.0}'
    elastic = [stop, "material.mat.yield_stress=1e12"]
    first = _ours(tmp, CYLINDER, "probe", elastic)(0)
    p_end = float(first_crossing(-first["history"]["wA"], first["history"]["load_factor"], 30.0))
    if not np.isfinite(p_end):          # (a run stopped before w = 30: the tiny setting)
        p_end = float(first["history"]["load_factor"][-1])
    steps = args.kratos_steps
    cases = [("ancf_petsc, J2 (the scene), arc length, MUMPS LDLᵀ", _ours(tmp, CYLINDER, "j2", [stop])),
             ("ancf_petsc, σ_y = 1e12 (elastic), arc length, MUMPS LDLᵀ", _ours(tmp, CYLINDER, "el", elastic)),
             ("ancf_petsc, σ_y = 1e12 (elastic), arc length, MUMPS LU (`-pc_type lu`)",
              _ours(tmp, CYLINDER, "lu", elastic, ("-pc_type", "lu"))),
             (f"{KRATOS}, {steps} load steps, Eigen SparseLU (`sparse_lu`)", _kratos(py, p_end, steps, "sparse_lu")),
             (f"{KRATOS}, {steps} load steps, Kratos' skyline LU", _kratos(py, p_end, steps,
                                                                          "skyline_lu_factorization"))]
    results = alternate([c for _, c in cases], args.peers_repeats)
    table = Table("code, configuration", "unknowns", "ms / Newton iteration: median (least–largest)",
                  "µs / iteration / unknown", "linear solve ms / factorisation", "Newton iterations",
                  "factorisations (counted)", "set-up [s]", "whole process [s]")
    per_it = []
    for (label, _), res in zip(cases, results):
        last = res[-1]
        it = _spread(res, lambda x: 1e3 * x["loop_s"] / max(x["its"], 1))
        per_it.append(it)
        table.add(label, last["unknowns"], it.format("{:.1f}"), f"{1e3 * it.median / last['unknowns']:.2f}",
                  _spread(res, lambda x: 1e3 * x["linear_solve_s"] / max(x["factorizations"], 1)).format("{:.1f}"),
                  last["its"], last["factorizations"], _spread(res, lambda x: x["setup_s"]).format(),
                  _spread(res, lambda x: x["process_s"]).format())
    best = min((3, 4), key=lambda k: per_it[k].median)
    ratio = Spread(tuple((a["loop_s"] / a["its"]) / (b["loop_s"] / b["its"]) for a, b in zip(results[2], results[best])))
    per_unknown = ratio.median * results[best][-1]["unknowns"] / results[2][-1]["unknowns"]
    w_kratos = -results[best][-1]["w"][-1]
    return ["§5.2 pinched-cylinder octant 16x16, the first 30 mm under the load, 1 rank / 1 thread, the cases in turn "
            f"{args.peers_repeats} times. Ours: the arc length (5 Gauss points through the thickness, 3x3 in-plane), "
            "ms per iteration = run.json wall less setup over all Newton iterations; Kratos: its solution loop "
            f"(load control, {steps} steps to the load at which our elastic path reaches 30 mm, P = {p_end:.1f}), the "
            "elastic resultant law its MITC4 element takes (ReissnerMindlinShellElasticConstitutiveLaw; its shells "
            "take J2 only from the ConstitutiveLawsApplication, not among the issue's packages), so its rows stand "
            "beside ours with the layered J2 law never yielding (σ_y = 1e12). Its wheel's direct solvers are Eigen's "
            "SparseLU and its own skyline LU (no Pardiso, Cholmod, UMFPACK): both shown. Factorisations counted: "
            "ours from run.json, Kratos' from its builder's log (one \"System solve\" line per linear solve, a "
            "factorisation and its solve for a direct solver); linear solve per factorisation likewise from each "
            "code's own timer. Kratos' mesh has 6 unknowns a node, ours 9.", "", *table.lines(), "",
            f"ancf_petsc (elastic layers, MUMPS LU: the same kind of solver) / Kratos with its faster solver "
            f"({'SparseLU' if best == 3 else 'skyline LU'}): **{ratio.format()}×** the time per Newton iteration "
            f"(per-repetition ratios), {per_unknown:.2f}× per unknown. Crown deflection at P = {p_end:.1f}: Kratos' "
            f"MITC4 {w_kratos:.2f} mm (the two elements' discretisations of the same shell on the same mesh).", ""]


@section("peers", "the §5.4 elastic pendulum beside Exudyn's ObjectANCFThinPlate and the §5.2 octant's first "
         "30 mm beside Kratos' MITC4 shell, each in its best configuration, alternately, medians",
         options=(option("--peers-t-end", type=float, default=0.02,
                         help="peers: simulated seconds of the §5.4 modified-Newton runs"),
                  option("--peers-full-t-end", type=float, default=0.005,
                         help="peers: simulated seconds of the §5.4 full-Newton runs"),
                  option("--kratos-steps", type=int, default=10, help="peers: Kratos' load steps to w = 30 mm"),
                  option("--peers-repeats", type=int, default=3, help="peers: runs of each case, in turn")),
         tiny={"peers_t_end": 0.0005, "peers_full_t_end": 0.0003, "kratos_steps": 2, "peers_repeats": 1})
def peers(args: argparse.Namespace) -> str:
    py = peers_venv(install=not tiny())
    lines = ["## Peers (`scripts/bench peers`)", ""]
    if py is None:
        return "\n".join(lines + ["The peers are not installed in .venv-peers (the tiny setting does not install "
                                  "them; `scripts/bench peers` does).", ""])
    with tempfile.TemporaryDirectory() as tmp:
        lines += _pendulum(py, tmp, args)
        lines += _cylinder(py, tmp, args)
    return "\n".join(lines)
