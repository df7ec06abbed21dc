"""Benchmarks of ancf_petsc (run through scripts/bench).

  dynamics:   §5.3 cantilever and §5.4 pendulum, run time against error over mesh and dt
              sweeps, generalized-α against TS alpha2, plastic against elastic cost.
  integrators: generalized-α against TS alpha2 on scenes with joints (§5.4 pendulum, a free
              rigid body, §5.5): error against a fine reference, constraint drift, time.
  multibody:  §5.5 cube with two arms: time per step on 1 and 2 ranks split into assembly,
              solve and output, -log_view stages, run time against error for dt, plastic
              against elastic cost; the 7 s runs of scripts/li2021_5_5 if present.
  multibody_mesh: §5.5 run time against error over the arms' mesh, elastic and plastic.
  fuzz:       the scene reader under mutation (tests/scene_fuzz.py): --fuzz-mutants mutants of
              the runs/ scenes, each run for its first step; outcomes, distinct messages.
  stepping:   the modified-Newton policy against full Newton on §5.4, §5.5, §5.2 and Sze §3.1
              (iterations, residuals, Jacobians, factorisations, ms per step, difference);
              MUMPS / PETSc LU / Cholesky and orderings on the §5.2 octant on 1 and 2 ranks.
  peers:      the §5.4 elastic pendulum beside Exudyn's ObjectANCFThinPlate (modified and full
              Newton) and the §5.2 octant's first 30 mm beside Kratos' MITC4 shell (per Newton
              iteration); the peers installed into .venv-peers: time per step, tip traces.
  paths:      the §5.2 path-following sweep: meshes x initial_load_factor x max_arc_length with
              the default driver against a fine-step reference per mesh.
  cylinder:   the §5.2 scene as it is but the mesh (default 48x48), 2 ranks: the wall time of
              the full path against issue 12's goal (48x48 <= 5 minutes), its work and loads.
  onset:      the §5.2 24x24 local buckle near w = 200 (the sweep's worst station): where its
              load peak lies against the plastic strain allowed per increment and the arc length.
  stability:  stress tests of numerical stability: Sze §3.1 from h/L = 1e-2 to 1e-5 against
              the elastica; a J2 strip to 50 % stretch against the stated law; the condition
              number of the iteration matrix with and without scaling; the §5.4 pendulum over
              dt = 1e-5 .. 1e-2, both integrators.
  compare:    (not in the default list; --baseline REV) the short targets of "fast stepping"
              run by this tree and an earlier commit alternately on this machine: medians, ratios.
  foundation: element kernel throughput (residual; residual + Jacobian) in elements per
              second per core; time per Newton iteration split into assembly and linear
              solve for flat plates of ~1e3 .. 1e5 unknowns on 1 and 2 ranks; the whole
              process time of a warm 16x1 scene.
Writes bench/<name>.md (Markdown tables that the README quotes) and prints them.
"""
import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
PY = str(ROOT / ".venv" / "bin" / "python")

PLATE = ROOT / "tests" / "data" / "scenes" / "clamped_plate.toml"
CYLINDER = ROOT / "runs" / "li2021_5_2_pinched_cylinder.toml"   # §5.2, the scene of every cylinder section


def kernel_throughput(n=100, repeats=7):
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


def run_scene(scene, ranks, tmp, extra=()):
    out = Path(tmp) / f"out{ranks}"
    cmd = [PY, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet", *extra]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    subprocess.run(cmd, check=True, cwd=ROOT)
    return json.loads((out / "run.json").read_text())


def newton_split(divisions, ranks_list=(1, 2)):
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in divisions:
            for ranks in ranks_list:
                info = run_scene(PLATE, ranks, tmp, extra=("--set", f"body.p.divisions=[{n},{n}]"))
                its = info["iterations"]
                t = info["timings_s"]
                rows.append((info["coordinates"], n * n, ranks, its, t["assembly"] / its, t["linear_solve"] / its,
                             info["wall_time_s"]))
    return rows


def warm_process_time(repeats=5):
    scene = ROOT / "runs" / "sze_3_1_end_shear.toml"
    ts = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeats + 1):
            t = time.perf_counter()
            subprocess.run([str(ROOT / ".venv" / "bin" / "ancf-petsc"), "run", str(scene), "--out", tmp, "--quiet"],
                           check=True, cwd=ROOT)
            if k:                                   # the first run may compile
                ts.append(time.perf_counter() - t)
    return statistics.median(ts)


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


def startup_stages(repeats=5):
    """Median wall time of a fresh process that does only each stage's imports (cumulative),
    from an environment without Open MPI's transport settings: where the time of a short
    run goes before any work."""
    clean = {k: v for k, v in os.environ.items()
             if k not in ("OMPI_MCA_pml", "OMPI_MCA_ess_singleton_isolated")}
    lone = {**clean, "OMPI_MCA_pml": "ob1", "OMPI_MCA_ess_singleton_isolated": "1"}
    rows = []
    for label, code, as_cli in STARTUP_STAGES:
        ts = []
        for k in range(repeats + 1):
            t = time.perf_counter()
            subprocess.run([PY, "-c", code], check=True, cwd=ROOT, env=lone if as_cli else clean)
            if k:
                ts.append(time.perf_counter() - t)
        rows.append((label, statistics.median(ts)))
    return rows


def foundation(args):
    lines = ["## Foundation benchmark (`scripts/bench foundation`)", ""]
    ne, thr = kernel_throughput()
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
    t = warm_process_time()
    lines += ["", f"Warm whole-process time of `ancf-petsc run runs/sze_3_1_end_shear.toml` (16x1, 20 steps), "
              f"median of 5: **{t:.2f} s**", ""]
    lines += ["Start-up before any work: a fresh process doing only these imports (cumulative; the MPI rows "
              "from an environment without OMPI_MCA_pml), median of 5:", "", "| stage | process wall [s] |",
              "|---|---|"]
    lines += [f"| {label} | {t:.3f} |" for label, t in startup_stages()]
    lines += ["", "(then Numba's first load of its cached kernels initialises its typing context, within the "
              "run's `setup` timing)", ""]
    return "\n".join(lines)


def _bent_strip_state(model, curvature):
    """Nodal coordinates of the strip bent to a circular arc of the given curvature."""
    X = model.X0.reshape(-1, 9).copy()
    x = X[:, 0].copy()
    k = curvature
    X[:, 0], X[:, 2] = np.sin(k * x) / k, (1 - np.cos(k * x)) / k
    X[:, 3], X[:, 5] = np.cos(k * x), np.sin(k * x)
    return X.ravel()


def layered_assembly_cost(points_list=(0, 3, 5, 7, 9), divisions=(120, 12), repeats=9):
    """Median seconds of one Newton iteration's assembly (residual + Jacobian into PETSc)
    on the §5.1 strip bent to 5x the yield strain at the surface.  The configurations
    are timed in interleaved rounds so that a change of machine load hits all alike."""
    import petsc4py
    petsc4py.init([])
    from petsc4py import PETSc
    from ancf_petsc.assembly.assembler import Assembler
    from ancf_petsc.runner import prepare
    configs = []
    for tp in points_list:
        scene_file = ROOT / "runs" / "li2021_5_1_strip_plastic.toml"
        sets = [f"body.strip.thickness_points={tp}", f"body.strip.divisions=[{divisions[0]},{divisions[1]}]"]
        if tp == 0:     # the same strip with an elastic material on the resultant path
            text = "\n".join(l for l in scene_file.read_text().splitlines()
                             if not l.startswith(("yield_stress", "hardening", "return_mapping")))
            scene_file = Path(tempfile.mkdtemp()) / "elastic.toml"
            scene_file.write_text(text.replace('model = "j2"', 'model = "elastic"'))
        scene, model = prepare(scene_file, sets)
        asm = Assembler(model, PETSc.COMM_SELF)
        configs.append((tp, model, asm, asm.X0.copy(), asm.X0.duplicate(), _bent_strip_state(model, 0.2), []))
    rng = np.random.default_rng(0)
    for k in range(repeats + 1):
        for tp, model, asm, x, f, bent, ts in configs:
            # a new state each time, as in Newton: residual then Jacobian at that state
            x.setArray(bent + 1e-9 * rng.standard_normal(bent.size))
            t = time.perf_counter()
            asm.residual(x, f, 1.0)
            asm.jacobian(x, asm.J, 1.0)
            if k:
                ts.append(time.perf_counter() - t)
    rows = []
    for tp, model, asm, x, f, bent, ts in configs:
        plastic = 0.0
        if tp:
            asm.commit(x)           # surface strain 0.2 * 0.05 = 5 x yield (0.002)
            plastic = asm.measures.max_plastic_strain({"strip"})
        rows.append((tp, len(model.blocks[0].dofs), statistics.median(ts), plastic))
    return rows


def strip_time_vs_error(meshes=((10, 1), (20, 1), (30, 1), (40, 2), (60, 2)), points=(3, 5, 7, 9),
                        reference=((120, 4), 9)):
    scene = ROOT / "runs" / "li2021_5_1_strip_plastic.toml"
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        def one(div, tp):
            out = Path(tmp) / f"{div[0]}x{div[1]}_{tp}"
            subprocess.run([PY, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet",
                            "--set", f"body.strip.divisions=[{div[0]},{div[1]}]",
                            "--set", f"body.strip.thickness_points={tp}"], check=True, cwd=ROOT)
            from ancf_petsc.plot import read_history
            return read_history(out)["F"], json.loads((out / "run.json").read_text())["wall_time_s"]
        ref, _ = one(*reference)
        for div in meshes:
            for tp in points:
                F, wall = one(div, tp)
                results[(div, tp)] = (np.abs(F - ref).max() / np.abs(ref).max(), wall)
    return results, ref


def plasticity(args):
    lines = ["## Layered plasticity benchmark (`scripts/bench plasticity`)", "",
             "Assembly of one Newton iteration (residual + Jacobian into PETSc, one rank) on the §5.1 strip, "
             "120x12 elements, bent to 5x the yield strain at the surface (median of 9, interleaved):", "",
             "| thickness_points | elements | assembly [s] | ratio to elastic resultants | max eps_p |",
             "|---|---|---|---|---|"]
    rows = layered_assembly_cost()
    base = rows[0][2]
    for tp, ne, t, ep in rows:
        label = "0 (elastic resultants)" if tp == 0 else str(tp)
        lines.append(f"| {label} | {ne} | {t:.4f} | {t / base:.2f} | {ep:.4f} |")
    res, ref = strip_time_vs_error()
    lines += ["", "§5.1 strip, run time against error (one rank; error = max over the 20 steps of "
              "|F - F_ref| / max F_ref, reference 120x4 elements with 9 points):", "",
              "| mesh | " + " | ".join(f"{tp} points: error, time [s]" for tp in (3, 5, 7, 9)) + " |",
              "|---|---|---|---|---|"]
    meshes = sorted({m for m, _ in res})
    for m in meshes:
        lines.append(f"| {m[0]}x{m[1]} | " + " | ".join(f"{res[(m, tp)][0]:.4f}, {res[(m, tp)][1]:.2f}"
                                                      for tp in (3, 5, 7, 9)) + " |")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for tp in (3, 5, 7, 9):
            e = [res[(m, tp)][0] for m in meshes]
            t = [res[(m, tp)][1] for m in meshes]
            ax.loglog(t, e, "o-", label=f"{tp} points")
            for m, ti, ei in zip(meshes, t, e):
                if tp == 9:
                    ax.annotate(f"{m[0]}x{m[1]}", (ti, ei), fontsize=7)
        ax.set_xlabel("run time [s] (one rank)")
        ax.set_ylabel("max relative error of F")
        ax.set_title("Li et al. 2021 §5.1 strip: time against error")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
        fig.tight_layout()
        (ROOT / "docs" / "figures").mkdir(parents=True, exist_ok=True)
        fig.savefig(ROOT / "docs" / "figures" / "strip_time_vs_error.png", dpi=110)
        lines += ["", "![time vs error](../docs/figures/strip_time_vs_error.png)"]
    except ImportError:
        pass
    return "\n".join(lines) + "\n"


def _run(scene, out, sets=(), ranks=2, petsc_options=(), tree=None):
    """tree: run the ancf_petsc of another checkout (compare's baseline worktree) instead."""
    if ranks > 1 and "petsc4py.PETSc" in sys.modules:
        raise RuntimeError("bench: PETSc (and MPI) are initialised in this process, and Open MPI then refuses "
                           "the mpirun of a 2-rank run without a word: run in-process sections (fuzz) last")
    cmd = [PY, "-m", "ancf_petsc.cli", "run", str(scene), "--out", str(out), "--quiet", *petsc_options]
    for k in sets:
        cmd += ["--set", k]
    if ranks > 1:
        cmd = ["mpirun", "-n", str(ranks), *cmd]
    env = None if tree is None else {**os.environ, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=tree or ROOT, env=env)
    process_wall = time.perf_counter() - start
    from ancf_petsc.plot import read_history
    info = json.loads((Path(out) / "run.json").read_text())
    info["process_wall_s"] = process_wall        # start-up and exit included (not in run.json)
    return read_history(out), info


def _run_median(scene, out, sets=(), ranks=2, repeats=3):
    """_run `repeats` times (into out_0, out_1, ...): the run of the median wall time (this
    shared machine's timings move by 10-25 % from one moment to the next)."""
    return _median_run([_run(scene, f"{out}_{r}", sets, ranks=ranks) for r in range(repeats)])


def _median_run(runs):
    """The (history, run.json) of median wall time among runs."""
    return sorted(runs, key=lambda hr: hr[1]["wall_time_s"])[len(runs) // 2]


# the probes whose histories the dynamics tables compare, relative to their range: §5.4's plate, and
# §5.5's cube and arms without ux, uz (1e-8 m: zero by symmetry) and the constraint residual (round-off)
PLATE_PROBES = ("tip_ux", "tip_uz", "joint_fz")
CUBE_PROBES = ("uy", "omega_y", "omega_z", "Ly", "Lz", "kinetic", "strain", "work")


def _first_crossing(x, y, target):
    k = int(np.argmax(x >= target))
    return y[k - 1] + (y[k] - y[k - 1]) * (target - x[k - 1]) / (x[k] - x[k - 1])


def _run_or_record(scene, out, sets=(), ranks=2):
    """(history, run.json) of a run; (None, run.json) of one that stopped early, ({} where
    nothing was written: refused input)."""
    try:
        return _run(scene, out, sets, ranks=ranks)
    except subprocess.CalledProcessError:
        path = Path(out) / "run.json"
        return None, json.loads(path.read_text()) if path.exists() else {}


def _try_run(scene, out, sets, ranks=2):
    """(history, run.json) of a run, or the reason it stopped early (a string)."""
    h, info = _run_or_record(scene, out, sets, ranks)
    return (h, info) if h is not None else info.get("reason", "refused (bad input)")


# the §5.2 deflection stations the path tables compare loads at, and the fine-step reference
# of the sweep (the default driver with Δl <= 1 on the same mesh)
STATIONS = (50.0, 100.0, 150.0, 200.0, 250.0, 299.0)
FINE_STEP = ["analysis.max_arc_length=1.0", "analysis.initial_load_factor=2.0", "analysis.max_steps=8000"]


def _loads_at(h, stations):
    """The pinched cylinder's load P at the first crossing of each deflection station."""
    return np.array([_first_crossing(-h["wA"], h["load_factor"], t) for t in stations])


def _mesh_row(n, info, P, P_ref, note=""):
    t = info["timings_s"]
    err = np.abs(P / P_ref - 1).max() if P_ref is not None else float("nan")
    return (f"| {n}x{n} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{t['assembly'] / info['steps']:.4f} | {t['linear_solve'] / info['steps']:.4f} | "
            f"{err:.4f}{note} | {P[1]:.0f}, {P[3]:.0f}, {P[5]:.0f} |")


MESH_HEADER = ["| mesh | increments | iterations | wall [s] | assembly / increment [s] | "
               "linear solve / increment [s] | error | P at w = 100, 200, 299 |", "|---|---|---|---|---|---|---|---|"]


def arclength(args):
    cyl = CYLINDER
    roof = ROOT / "runs" / "sze_3_8_hinged_roof.toml"
    lines = ["## Arc-length benchmark (`scripts/bench arclength`)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        runs, failed = {}, {}
        for n in list(args.meshes) + [args.reference_mesh]:
            r = _try_run(cyl, Path(tmp) / f"cyl{n}", [f"body.cyl.divisions=[{n},{n}]"])
            (failed if isinstance(r, str) else runs)[n] = r
        P_ref = _loads_at(runs[args.reference_mesh][0], STATIONS) if args.reference_mesh in runs else None
        lines += [f"§5.2 pinched cylinder (2 ranks, 5 points, exact return), run time against error; error = max "
                  f"over w = {', '.join(f'{t:g}' for t in STATIONS)} of |P - P_ref| / P_ref at the first "
                  f"crossing of w, reference {args.reference_mesh}x{args.reference_mesh}:", "", *MESH_HEADER]
        for n, (h, info) in runs.items():
            lines.append(_mesh_row(n, info, _loads_at(h, STATIONS), P_ref,
                                   " (reference)" if n == args.reference_mesh else ""))
        for n, why in failed.items():
            lines.append(f"| {n}x{n} | did not reach w = 299: {why} | | | | | | |")
        # the same meshes under displacement control of the load point (analysis.control)
        ctl = ['analysis.control="wA"', "analysis.max_arc_length=2.0"]
        lines += ["", "The same with displacement control of the load point (`analysis.control = \"wA\"`, "
                  f"Δw at most 2); error against the same reference ({args.reference_mesh}x{args.reference_mesh}, "
                  "cylindrical):", "", *MESH_HEADER]
        cruns = {}
        for n in list(args.meshes) + [args.reference_mesh]:
            r = _try_run(cyl, Path(tmp) / f"ctl{n}", [f"body.cyl.divisions=[{n},{n}]"] + ctl)
            if isinstance(r, str):
                lines.append(f"| {n}x{n} | did not reach w = 299: {r} | | | | | | |")
            else:
                cruns[n] = r
        for n, (h, info) in cruns.items():
            lines.append(_mesh_row(n, info, _loads_at(h, STATIONS), P_ref))
        # the increment size is an error source of its own: incremental plasticity on a path
        # with local buckles; 16x16 under control with Δw_max from 4 to 0.5, and the cylindrical run
        lines += ["", "Increment size, 16x16: P at the stations under displacement control with Δw at most "
                  "4, 2, 1, 0.5, and with the cylindrical constraint (table 1); difference = max over the "
                  "stations against the finest run that got through:", "",
                  "| run | increments | wall [s] | P at w = 50, 100, 150, 200, 250, 299 | difference |",
                  "|---|---|---|---|---|"]
        steps = {}
        for dw in (4.0, 2.0, 1.0, 0.5):
            label = f"control, Δw ≤ {dw:g}"
            if dw == 2.0 and 16 in cruns:
                steps[label] = cruns[16]
                continue
            r = _try_run(cyl, Path(tmp) / f"dw{dw}", ["body.cyl.divisions=[16,16]", 'analysis.control="wA"',
                                                      f"analysis.max_arc_length={dw}", "analysis.max_steps=3000"])
            if isinstance(r, str):
                lines.append(f"| {label} | did not reach w = 299: {r} | | | |")
            else:
                steps[label] = r
        if 16 in runs:
            steps["cylindrical"] = runs[16]
        ref_label = next((k for k in ("control, Δw ≤ 0.5", "control, Δw ≤ 1", "cylindrical") if k in steps), None)
        finest = _loads_at(steps[ref_label][0], STATIONS) if ref_label else np.full(len(STATIONS), np.nan)
        for label, (h, info) in steps.items():
            P = _loads_at(h, STATIONS)
            lines.append(f"| {label} | {info['steps']} | {info['wall_time_s']:.1f} | "
                         f"{', '.join(f'{v:.0f}' for v in P)} | {np.abs(P / finest - 1).max():.4f} |")
        res = {n: ROOT / "results" / f"li2021_5_2_{n}x{n}_exact" for n in (32, 48)}
        if all((d / "history.csv").exists() for d in res.values()):
            from ancf_petsc.plot import read_history
            h32, h48 = (read_history(res[n]) for n in (32, 48))
            lines += ["", "32x32 against 48x48 (the runs of `scripts/li2021_5_2 32 48`, cylindrical, 2 ranks): "
                      "P at matched w, and w at matched P (first crossings):", "",
                      "| w | P 32x32 | P 48x48 | P difference | w of 32x32 at P of 48x48 | w difference |",
                      "|---|---|---|---|---|---|"]
            for t in (100.0, 200.0, 299.0):
                p32, p48 = (_first_crossing(-h["wA"], h["load_factor"], t) for h in (h32, h48))
                w32 = _first_crossing(h32["load_factor"], -h32["wA"], p48)
                lines.append(f"| {t:g} | {p32:.0f} | {p48:.0f} | {p32 / p48 - 1:+.4f} | {w32:.2f} | "
                             f"{w32 / t - 1:+.4f} |")
        lines += ["", "Our Crisfield driver against PETSc's SNESNEWTONAL (`analysis.driver = \"petsc\"`, "
                  "fixed step from the same first increment, Euclidean norm), 1 rank:", "",
                  "| scene | driver | increments | iterations | wall [s] | first limit load | result at the end |",
                  "|---|---|---|---|---|---|---|"]
        for label, scene, probe, extra in (("Sze §3.8 roof", roof, "W_C", []),
                                           ("§5.2 cylinder 8x8", cyl, "wA", ["body.cyl.divisions=[8,8]"])):
            for driver in ("crisfield", "petsc"):
                try:
                    h, info = _run(scene, Path(tmp) / f"{driver}{probe}", extra + [f'analysis.driver="{driver}"'],
                                   ranks=1)
                except subprocess.CalledProcessError:
                    lines.append(f"| {label} | {driver} | failed | | | | |")
                    continue
                w, P = -h[probe], h["load_factor"]
                first_limit = P[:int(np.argmax(np.diff(P) < 0)) + 1].max() if (np.diff(P) < 0).any() else P.max()
                lines.append(f"| {label} | {driver} | {info['steps']} | {info['iterations']} | "
                             f"{info['wall_time_s']:.2f} | {first_limit:.4g} | w = {w[-1]:.1f}, P = {P[-1]:.4g} |")
        lines += ["", "Factorisation reuse (one MUMPS factorisation, two back-substitutions per iteration, "
                  "against factoring again for the second right-hand side), §5.2 cylinder 16x16 to w = 100, "
                  "1 rank:", "", "| reuse | linear solve [s] | wall [s] |", "|---|---|---|"]
        for reuse in ("true", "false"):
            h, info = _run(cyl, Path(tmp) / f"reuse{reuse}", [f"analysis.reuse_factorization={reuse}",
                                                              "analysis.stop={probe=\"wA\", below=-100.0}"],
                           ranks=1)
            lines.append(f"| {reuse} | {info['timings_s']['linear_solve']:.2f} | {info['wall_time_s']:.2f} |")
    return "\n".join(lines) + "\n"


def paths(args):
    """The §5.2 sweep of issue 13: every mesh x initial_load_factor x max_arc_length with the
    default driver (cylindrical constraint, retrace watch "switch"), against a fine-step
    reference of the same mesh (the default driver with Δl <= 1); the displacement-controlled
    path (Δw <= 1) beside it."""
    cyl = CYLINDER
    lines = ["## Path-following sweep (`scripts/bench paths`)", "",
             "§5.2 pinched cylinder (exact return, 5 points, 2 ranks), the scene's settings but the mesh, "
             "`initial_load_factor` and `max_arc_length` (`none`: 1e9); default driver (cylindrical constraint, "
             "`retrace = \"switch\"`). error: max over w = 50, 100, 150, 200, 250, 299 of |P / P_ref - 1| (P "
             "interpolated linearly between increments), P_ref from the same driver with Δl ≤ 1 on the same mesh. "
             "retrace: the largest accepted step back of w from its furthest value (a genuine snap-back of the "
             "load point).", ""]
    policy = []
    if args.path_set:
        # the cells only, as --paths-newton: the references stay the default driver's
        policy += list(args.path_set)
        lines[-1:-1] = ["", "Settings of the cells: " + ", ".join(f"`{k}`" for k in args.path_set)
                        + " (`--path-set`); the references as in the default table."]
    if args.paths_newton:
        # the cells only: the references stay the default driver's, as in the default table
        policy += [f'analysis.newton="{args.paths_newton}"']
        lines[-1:-1] = ["", f"Newton policy of the cells: `analysis.newton = \"{args.paths_newton}\"` "
                        "(`--paths-newton`); the references as in the default table."]
    rows = ["| mesh | initial load factor | max arc length | reached w = 299 | min P | retrace [mm] | "
            "rejected / switches | increments | wall [s] | error |", "|---|---|---|---|---|---|---|---|---|---|"]
    refs = ["| mesh | reference increments | wall [s] | displacement control (Δw ≤ 1): reached, increments | "
            "its difference to the reference |", "|---|---|---|---|---|"]
    through = within = cells = 0
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.path_meshes:
            mesh = f"body.cyl.divisions=[{n},{n}]"
            ref, ref_info = _run_or_record(cyl, Path(tmp) / f"ref{n}", [mesh, *FINE_STEP])
            P_ref = _loads_at(ref, STATIONS) if ref is not None else None
            ctl, ctl_info = _run_or_record(cyl, Path(tmp) / f"ctl{n}", [mesh, 'analysis.control="wA"', *FINE_STEP])
            ctl_diff = (f"{np.abs(_loads_at(ctl, STATIONS) / P_ref - 1).max():.4f}"
                        if ctl is not None and P_ref is not None else "")
            refs.append(f"| {n}x{n} | {ref_info.get('steps', 0)}{'' if ref is not None else ' (failed)'} | "
                        f"{ref_info.get('wall_time_s', float('nan')):.1f} | "
                        f"{'yes' if ctl is not None else 'no'}, {ctl_info.get('steps', 0)} | {ctl_diff} |")
            for lam0 in args.path_initial_load_factors:
                for dl in (4.0, 8.0, 16.0, None):
                    cells += 1
                    out = Path(tmp) / f"c{n}_{lam0:g}_{dl}"
                    h, info = _run_or_record(cyl, out, [mesh, f"analysis.initial_load_factor={lam0}",
                                                    f"analysis.max_arc_length={dl or 1e9}", *policy])
                    path = info.get("path", {})
                    reached = h is not None and -h["wA"][-1] >= 299.0
                    err = float(np.abs(_loads_at(h, STATIONS) / P_ref - 1).max()) if reached and P_ref is not None \
                        else float("nan")
                    through += reached and (path.get("min_load_factor") or -1) > 0
                    within += err < 0.03
                    verdict = "yes" if reached else f"no: {info.get('reason', '')[:160]}"
                    rows.append(f"| {n}x{n} | {lam0:g} | {dl or 'none'} | {verdict} | "
                                f"{path.get('min_load_factor', float('nan')):.0f} | "
                                f"{path.get('largest_retrace', float('nan')):.2f} | "
                                f"{path.get('rejected_increments', 0)} / {len(path.get('switches', []))} | "
                                f"{info.get('steps', 0)} | {info.get('wall_time_s', float('nan')):.1f} | {err:.4f} |")
    lines += rows + ["", f"{through} of {cells} cells reach w = 299 with P > 0 throughout; {within} within 3 % of the "
                     "reference at every station.", "", "The references, and the displacement-controlled path against "
                     "them (it cannot follow a snap-back of w and lands further on, beyond it):", ""] + refs
    return "\n".join(lines) + "\n"


# the path-following strategies of issue 13 (item 1), from the paper's plain method to the default,
# as --set values on the §5.2 scene (label, sets); the bounds' 0 turns them off
NO_BOUNDS = ["analysis.max_plastic_increment=0", "analysis.max_dissipation_share=0"]
PATH_STRATEGIES = [
    ("plain cylindrical (the paper's; `retrace = \"allow\"`, no bound)", ['analysis.retrace="allow"', *NO_BOUNDS]),
    ("retrace watch, `\"stop\"` (exit 3), no bound", ['analysis.retrace="stop"', *NO_BOUNDS]),
    ("retrace watch, `\"switch\"` (control and back), no bound", NO_BOUNDS),
    ("switch + plastic strain bound", ["analysis.max_dissipation_share=0"]),
    ("switch + strain and dissipation-share bounds (default)", []),
]


def strategies(args):
    """Issue 13, item 1: the path-following strategies against each other on the same §5.2
    cells (mesh x max_arc_length at the scene's initial load factor), each cell's outcome,
    path health, cost and error against the sweep's fine-step reference of its mesh; and
    displacement control of the load point beside them."""
    cyl = CYLINDER
    lines = ["## Path-following strategies side by side (`scripts/bench strategies`)", "",
             "§5.2 pinched cylinder (exact return, 5 points, 2 ranks), the scene's settings (initial load factor 20) "
             "but the mesh, `max_arc_length` (`none`: 1e9) and the strategy. error: max over w = 50, 100, 150, 200, "
             "250, 299 of |P / P_ref - 1|, P_ref the sweep's reference (the default driver with Δl ≤ 1, same mesh); "
             "only for a run that reached w = 299 with P > 0 throughout (a path through negative loads is wrong "
             "whatever its end). retrace: the largest accepted step back of w from its furthest value.", "",
             "| mesh | max arc length | strategy | outcome | min P | retrace [mm] | rejected / switches | "
             "increments | wall [s] | error |", "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.strategy_meshes:
            mesh = f"body.cyl.divisions=[{n},{n}]"
            ref, _ = _run_or_record(cyl, Path(tmp) / f"ref{n}", [mesh, *FINE_STEP])
            P_ref = _loads_at(ref, STATIONS) if ref is not None else None
            runs = [(dl, label, [f"analysis.max_arc_length={dl or 1e9}", *sets])
                    for dl in (8.0, None) for label, sets in PATH_STRATEGIES]
            # under control max_arc_length is the step of w itself: the cells' 8 and the finer 2
            runs += [(dw, f"displacement control of w (`control = \"wA\"`, Δw ≤ {dw:g})",
                      ['analysis.control="wA"', f"analysis.max_arc_length={dw}"]) for dw in (8.0, 2.0)]
            for k, (dl, label, sets) in enumerate(runs):
                h, info = _run_or_record(cyl, Path(tmp) / f"s{n}_{k}", [mesh, *sets])
                path = info.get("path", {})
                w_end = -h["wA"][-1] if h is not None else float("nan")
                positive = (path.get("min_load_factor") or -1.0) > 0
                if h is None:
                    outcome = f"exit 3: {info.get('reason', 'no run.json')[:150]}"
                elif w_end < 299.0:
                    outcome = f"ended at w = {w_end:.1f} ({info.get('reason', '')[:100]})"
                else:
                    outcome = "w = 299, P > 0" if positive else "**w = 299 after P < 0: a wrong path reported as reached**"
                good = h is not None and w_end >= 299.0 and positive and P_ref is not None
                err = f"{np.abs(_loads_at(h, STATIONS) / P_ref - 1).max():.4f}" if good else ""
                lines.append(f"| {n}x{n} | {dl or 'none'} | {label} | {outcome} | "
                             f"{path.get('min_load_factor', float('nan')):.0f} | "
                             f"{path.get('largest_retrace', float('nan')):.2f} | "
                             f"{path.get('rejected_increments', 0)} / {len(path.get('switches', []))} | "
                             f"{info.get('steps', 0)} | {info.get('wall_time_s', float('nan')):.1f} | {err} |")
    return "\n".join(lines) + "\n"


def cylinder(args):
    """The §5.2 scene's own settings on larger meshes, 2 ranks: the full path to w = 299 and
    what it costs (issue 12: 48x48 in at most 5 minutes; before the plastic-increment bound
    and the fast-stepping work it took about 21)."""
    cyl = CYLINDER
    lines = ["## §5.2 on larger meshes (`scripts/bench cylinder`)", "",
             "runs/li2021_5_2_pinched_cylinder.toml as it is but the mesh, 2 ranks, to w = 299; work from run.json "
             "(failed attempts included). Goal (issue 12) for 48x48: ≤ 5 minutes; before: ~21 minutes "
             "(2026-12-13, 2 ranks, before the plastic-increment bound). Each mesh also with the modified Newton "
             "policy (not the arc length's default, see the README's Newton policy).", "",
             "| mesh | unknowns | reached | increments | Newton its | factorisations | wall [s] | wall / factorisation [s] | "
             "assembly / linear solve / other [s] | P at w = 50, 100, 150, 200, 250, 299 |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n, policy in [(n, p) for n in args.cylinder_meshes for p in ("default", "modified")]:
            sets = [f"body.cyl.divisions=[{n},{n}]"] + (['analysis.newton="modified"'] if policy == "modified" else [])
            h, info = _run_or_record(cyl, Path(tmp) / f"cyl{n}{policy}", sets)
            reached = h is not None and -h["wA"][-1] >= 299.0
            loads = _loads_at(h, STATIONS) if reached else None
            if policy == "default":
                base = loads
            diff = (f"; largest difference to the default: {np.abs(loads / base - 1).max():.1e}"
                    if policy != "default" and loads is not None and base is not None else "")
            P = (", ".join(f"{v:.0f}" for v in loads) + diff) if reached else info.get("reason", "")[:160]
            w = info.get("work", {})
            label = f"{n}x{n}" + ("" if policy == "default" else ', `analysis.newton = "modified"`')
            lines.append(f"| {label} | {info.get('coordinates', 0)} | {'yes' if reached else 'no'} | "
                         f"{info.get('steps', 0)} | {w.get('newton_iterations', 0)} | {w.get('factorizations', 0)} | "
                         f"{info.get('wall_time_s', float('nan')):.0f} | "
                         f"{info.get('wall_time_s', float('nan')) / max(w.get('factorizations', 1), 1):.3f} | "
                         f"{_split(info)} | {P} |")
    return "\n".join(lines) + "\n"


def _split(info):
    """run.json's timings_s as 'assembly / linear solve / other' seconds (the floor of a
    factorisation per correction is the linear solve's share)."""
    t = info.get("timings_s", {})
    if not t:
        return ""
    other = t.get("other", 0.0) + t.get("output", 0.0)
    return f"{t.get('assembly', 0.0):.0f} / {t.get('linear_solve', 0.0):.0f} / {other:.0f}"


def _local_peak(h, lo, hi, drop=0.01, span=3.0):
    """(w, P) of the first local maximum of P with lo <= w <= hi after which P falls by more
    than `drop` of it within `span` mm of w (a local buckle, not a wiggle); None if none."""
    w, P = -np.asarray(h["wA"]), np.asarray(h["load_factor"])
    for j in range(1, len(w) - 1):
        if lo <= w[j] <= hi and P[j] >= P[j - 1] and P[j] > P[j + 1]:
            after = (w > w[j]) & (w <= w[j] + span) & (np.arange(len(w)) > j)
            if after.any() and P[after].min() < (1.0 - drop) * P[j]:
                return float(w[j]), float(P[j])
    return None


def onset(args):
    """With the strain bound alone, the sweep's cells over 3 % were 24x24 at arc lengths >= 8,
    at the station w = 200: there the path has a local buckle (a load peak, then a dip of
    ~3 %).  Its position with the default bounds, and with the strain bound alone against
    the plastic strain increment allowed per increment (the default bound, half and a quarter
    of it) and against the arc length 4 that meets 3 %, all against the sweep's fine-step
    reference (Δl <= 1)."""
    cyl = CYLINDER
    n = args.onset_mesh
    mesh = f"body.cyl.divisions=[{n},{n}]"
    lines = ["## The 24x24 local buckle near w = 200 (`scripts/bench onset`)", "",
             f"§5.2 {n}x{n} (2 ranks, the scene's settings but those named): the first local load peak in "
             "190 ≤ w ≤ 215 (P then falls by over 1 % within 3 mm), and |P / P_ref - 1| at the sweep's stations, "
             "P_ref from the sweep's fine-step reference (Δl ≤ 1, the default bounds). bound: "
             "`analysis.max_plastic_increment`, the default 0.3 of the yield strain; share: "
             "`analysis.max_dissipation_share`, the default 6e-3 (0: off, the strain bound alone).", "",
             "| run | max_plastic_increment | max_dissipation_share | max_arc_length | increments | wall [s] | "
             "peak w [mm] | peak P | error at w = 200 | largest error (station) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        ref, ref_info = _run(cyl, Path(tmp) / "ref", [mesh, *FINE_STEP])
        P_ref = _loads_at(ref, STATIONS)
        many = "analysis.max_steps=8000"         # a quarter of the bound takes ~4x the increments
        default, info = _run(cyl, Path(tmp) / "default", [mesh, "analysis.max_arc_length=1e9", many])
        bound, share = info["path"]["plastic_increment_bound"], info["path"]["dissipation_share_bound"] or 0.0
        runs = [("reference", ref, ref_info, bound, share, "1"), ("default bounds", default, info, bound, share, "none")]
        off = "analysis.max_dissipation_share=0"
        for k in (1, 2, 4):
            h, i = _run(cyl, Path(tmp) / f"b{k}", [mesh, "analysis.max_arc_length=1e9", many, off,
                                                   f"analysis.max_plastic_increment={bound / k}"])
            runs.append(("strain bound alone" if k == 1 else f"bound / {k}", h, i, bound / k, 0.0, "none"))
        h, i = _run(cyl, Path(tmp) / "arc4", [mesh, "analysis.max_arc_length=4.0", "analysis.initial_load_factor=2.0",
                                              many, off])
        runs.append(("arc length 4", h, i, bound, 0.0, "4"))
        for label, h, i, b, sh, dl in runs:
            peak = _local_peak(h, 190.0, 215.0)
            err = np.abs(_loads_at(h, STATIONS) / P_ref - 1)
            k = int(np.argmax(err))
            where = f"{peak[0]:.2f} | {peak[1]:.0f}" if peak else "none | "
            lines.append(f"| {label} | {b:.3g} | {sh:g} | {dl} | {i['steps']} | {i['wall_time_s']:.1f} | {where} | "
                         f"{err[STATIONS.index(200.0)]:.4f} | {err[k]:.4f} (w = {STATIONS[k]:g}) |")
    return "\n".join(lines) + "\n"


def elastica_tip(k, n=2000):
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


def stability(args):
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
            for h in (0.1, 0.01, 1e-3, 1e-4):
                P = 4.0 * (h / 0.1) ** 3
                out = Path(tmp) / f"thin{n}_{h}"
                sets = [f"body.strip.divisions=[{n},1]", f"body.strip.thickness={h}", f"load.0.value=[0.0, 0.0, {P!r}]"]
                ratio = 12 * 100.0 / h ** 2          # EA / (EI / L²) = 12 L² / h²
                hist = _try_run(sze, out, sets, ranks=1)
                if isinstance(hist, str):
                    lines.append(f"| {n}x1 | {h / 10:g} | {ratio:.3g} | no: {hist[:140]} | | | | |")
                    continue
                hist, info = hist
                u, w = -hist["u_tip"][-1] / 10.0, hist["w_tip"][-1] / 10.0
                lines.append(f"| {n}x1 | {h / 10:g} | {ratio:.3g} | yes | {u / u_ex - 1:+.5f} | {w / w_ex - 1:+.5f} | "
                             f"{info['work']['newton_iterations']} ({int(hist['iterations'].max())}) | "
                             f"{info['wall_time_s']:.2f} |")
        hemisphere, large_strain = _hemisphere_table(Path(tmp)), _large_strain_table(Path(tmp))
        time_step = _time_step_table(Path(tmp), args.dt_t_end)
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
            hist, _ = _run(scene, tmp / f"hemi{n}_{h}", [f"body.hemi.divisions=[{n},{n}]", f"body.hemi.thickness={h}",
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
    h, info = _run(ROOT / "tests" / "data" / "scenes" / "uniaxial_strip.toml", tmp / "uniaxial", ranks=1)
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
    from ancf_petsc.assembly.assembler import Assembler
    from ancf_petsc.runner import prepare
    from ancf_petsc.solvers.dynamic import DynamicProblem, GeneralizedAlpha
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


def _time_step_table(tmp, t_end):
    """§5.4 (elastic and elasto-plastic) and §5.5 (elasto-plastic) over dt = 1e-4 .. 1e-2, both
    integrators, against a fine-step reference; the plastic windows run past first yield."""
    constant = ['load.0.time_function="constant"', 'load.1.time_function="constant"']
    cases = [  # label, scene, probe, window [s], reference dt, ranks, settings
        ("§5.4 elastic", "li2021_5_4_pendulum_elastic.toml", "tip_uz", t_end, 1e-5, 1, []),
        ("§5.4 plastic", "li2021_5_4_pendulum_plastic.toml", "tip_uz", 0.15, 1e-5, 1, []),
        # the scene's moments ramp over 4 s (first yield at 1.15 s); constant ones yield at 0.19 s
        ("§5.5 plastic", "li2021_5_5_multibody_plastic.toml", "uz", 0.22, 2e-5, 2, constant),
    ]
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
        ref, ref_info = _run_or_record(scene, tmp / f"dtref_{name}", common + [f"analysis.dt={ref_dt}"], ranks=ranks)
        if ref is None:
            lines.append(f"| {label} | generalized-alpha (reference) | {ref_dt:g} | {ref_info.get('steps', 0)} | | | | | "
                         f"stopped: {ref_info.get('reason', 'no run.json')[:200]} |")
            continue
        lines.append(f"| {label} | generalized-alpha (reference) | {ref_dt:g} | {len(ref['time'])} | | "
                     f"{_first_yield(ref)} | | | reached t_end |")
        for integ in ("generalized-alpha", "alpha2"):
            for dt in (1e-4, 3e-4, 1e-3, 3e-3, 1e-2):
                out = tmp / f"dt_{name}_{integ}_{dt}"
                sets = common + [f"analysis.dt={dt}", f'analysis.integrator="{integ}"']
                h, info = _run_or_record(scene, out, sets, ranks=ranks)
                if h is not None:
                    outcome, err = "reached t_end", _history_error(h, ref, probe)
                else:
                    outcome, err = f"stopped: {info.get('reason', 'refused')[:140]}", float("nan")
                work = info.get("work", {})
                lines.append(f"| {label} | {integ} | {dt:g} | {info.get('steps', 0)} | {err:.2e} | "
                             f"{_first_yield(h) if h is not None else ''} | "
                             f"{work.get('newton_iterations', 0)} ({work.get('factorizations', 0)}) | "
                             f"{info.get('wall_time_s', float('nan')):.1f} | {outcome} |")
    return "\n".join(lines)


def _first_yield(h):
    """The first history time with a plastic strain probe > 0 ('-' if none yields, '' if
    the scene has no such probe)."""
    cols = [k for k in h if k.startswith("eps_p")]
    if not cols:
        return ""
    yielded = np.flatnonzero(np.any([h[k] > 0 for k in cols], axis=0))
    return f"{h['time'][yielded[0]]:.4f}" if yielded.size else "-"


def _history_error(h, ref, probe):
    """max over h's times of |probe - probe_ref| / max |probe_ref| (reference interpolated)."""
    r = np.interp(h["time"], ref["time"], ref[probe])
    return float(np.abs(h[probe] - r).max() / np.abs(ref[probe]).max())


def _dyn_row(label, h, info, err):
    t, n = info["timings_s"], max(info["steps"], 1)
    return (f"| {label} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{1e3 * t['assembly'] / n:.2f} | {1e3 * t['linear_solve'] / n:.2f} | {1e3 * t['output'] / n:.2f} | "
            f"{err} |")


def _integ_row(label, h, info, err):
    """_dyn_row with the run's max constraint residual |Φ(q_{n+1})| in place of the output time."""
    t, n = info["timings_s"], max(info["steps"], 1)
    return (f"| {label} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{1e3 * t['assembly'] / n:.2f} | {1e3 * t['linear_solve'] / n:.2f} | {h['constraints'].max():.1e} | "
            f"{err} |")


DYN_HEADER = ["| run | steps | iterations | wall [s] | assembly / step [ms] | linear solve / step [ms] | "
              "output / step [ms] | error |", "|---|---|---|---|---|---|---|---|"]


def _sweep(scene, tmp, tag, variants, probe, extra=(), ranks=2, row=_dyn_row, error_format="{:.5f}"):
    """Run `scene` once per (label, [--set ...]) in variants; the last is the reference.
    Returns table rows (row(label, history, run.json, error)) with the error of `probe`
    against it."""
    runs = [(label, *_run(scene, tmp / f"{tag}{k}", list(sets) + list(extra), ranks=ranks))
            for k, (label, sets) in enumerate(variants)]
    ref = runs[-1][1]
    return [row(label, h, info, "reference" if k == len(runs) - 1
                else error_format.format(_history_error(h, ref, probe)))
            for k, (label, h, info) in enumerate(runs)]


def _integrator_variants(dts, ref_dt):
    """Both integrators at each dt, then our run at ref_dt (the reference), as _sweep variants."""
    variants = [(f"{integ}, dt {dt:g}", [f"analysis.dt={dt}", f'analysis.integrator="{integ}"'])
                for integ in ("generalized-alpha", "alpha2") for dt in dts]
    return variants + [(f"generalized-alpha, dt {ref_dt:g}", [f"analysis.dt={ref_dt}"])]


def dynamics(args):
    """§5.3 and §5.4: run time against error (mesh and dt sweeps against fine references),
    generalized-α against TS alpha2, and the plastic model's cost against the elastic one."""
    beam = {k: ROOT / "runs" / f"li2021_5_3_cantilever_{k}.toml" for k in ("elastic", "plastic")}
    plate = {k: ROOT / "runs" / f"li2021_5_4_pendulum_{k}.toml" for k in ("elastic", "plastic")}
    T_BEAM, T_PLATE = 0.05, 0.2
    lines = ["## Dynamics benchmark (`scripts/bench dynamics`)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # warm the Numba cache (in-plane, resultant and layered kernels) so that no row
        # counts JIT compilation
        for scene, sets in ((beam["plastic"], ["body.beam.divisions=[2,1]"]),
                            (beam["elastic"], ["body.beam.divisions=[2,1]"]),
                            (plate["elastic"], ["body.plate.divisions=[2,2]"]),
                            (plate["plastic"], ["body.plate.divisions=[2,2]"])):
            _run(scene, tmp / "warm", sets + ["analysis.t_end=0.0005"], ranks=1)
        lines += [f"§5.3 plane-stress cantilever, 0-{T_BEAM} s, 2 ranks, error = max over time of |v_A - v_A,ref| / "
                  "max |v_A,ref|; meshes at dt = 1e-4 against 48x24, time steps on 12x6 against dt = 1.25e-5:", ""]
        lines += DYN_HEADER
        for kind in ("elastic", "plastic"):
            t_end = [f"analysis.t_end={T_BEAM}"]
            lines += _sweep(beam[kind], tmp, f"bm{kind}", [(f"{kind} {nu}x{nv}, dt 1e-4", [f"body.beam.divisions=[{nu},{nv}]"])
                                                          for nu, nv in ((6, 3), (12, 6), (24, 12), (48, 24))],
                            "vA", t_end)
            lines += _sweep(beam[kind], tmp, f"bt{kind}", [(f"{kind} 12x6, dt {dt:g}", [f"analysis.dt={dt}"])
                                                          for dt in (4e-4, 2e-4, 1e-4, 1.25e-5)],
                            "vA", t_end + ["body.beam.divisions=[12,6]"])
        lines += ["", "Our generalized-α (Arnold-Brüls) against PETSc TSALPHA2 (`analysis.integrator = \"alpha2\"`), "
                  f"both ρ∞ = 0.8, §5.3 elastic 12x6, 0-{T_BEAM} s, 1 rank; error against our dt = 1.25e-5 run:", ""]
        lines += DYN_HEADER
        lines += _sweep(beam["elastic"], tmp, "integ", _integrator_variants((4e-4, 2e-4, 1e-4), 1.25e-5), "vA",
                        [f"analysis.t_end={T_BEAM}", "body.beam.divisions=[12,6]"], ranks=1)
        lines += ["", f"§5.4 plate pendulum (clamped corner), 0-{T_PLATE} s, 2 ranks, error = max over time of "
                  "|u_z,tip - ref| / max |ref|; meshes at dt = 1e-4 against 16x16, time steps on 6x6 against "
                  "dt = 2.5e-5:", ""]
        lines += DYN_HEADER
        for kind in ("elastic", "plastic"):
            t_end = [f"analysis.t_end={T_PLATE}"]
            lines += _sweep(plate[kind], tmp, f"pm{kind}", [(f"{kind} {n}x{n}, dt 1e-4", [f"body.plate.divisions=[{n},{n}]"])
                                                           for n in (4, 6, 10, 16)], "tip_uz", t_end)
            lines += _sweep(plate[kind], tmp, f"pt{kind}", [(f"{kind} 6x6, dt {dt:g}", [f"analysis.dt={dt}"])
                                                           for dt in (4e-4, 2e-4, 1e-4, 2.5e-5)],
                            "tip_uz", t_end + ["body.plate.divisions=[6,6]"])
    lines += ["", "The plastic model's cost is the ratio of the plastic to the elastic rows at equal mesh and dt "
              "(the elastic §5.4 scene uses closed-form resultants, the plastic one 5 layers)."]
    return "\n".join(lines) + "\n"


# the torque-free asymmetric body of the tests (5 s, rho_inf 0.8, its probes include "constraints")
FREE_BODY = ROOT / "tests" / "data" / "scenes" / "free_rigid_body.toml"
CONSTRAINT_PROBE = '\n[[probe]]\nname = "constraints"\nat = ["{body}"]\nquantity = "constraint_residual"\n'
INTEG_HEADER = ["| run | steps | iterations | wall [s] | assembly / step [ms] | linear solve / step [ms] | "
                "max constraint residual | error |", "|---|---|---|---|---|---|---|---|"]


def _integrator_sweep(scene, tmp, tag, dts, ref_dt, probe, extra=(), ranks=2):
    """Both integrators at each dt (same scene, ρ∞ of the scene), against our run at ref_dt,
    with the max constraint residual |Φ(q_{n+1})| of each run beside its error."""
    return _sweep(scene, tmp, tag, _integrator_variants(dts, ref_dt), probe, extra, ranks=ranks,
                  row=_integ_row, error_format="{:.2e}")


def integrators(args):
    """Our index-3 generalized-α (constraints at t_{n+1}) against PETSc TSALPHA2 with the
    multipliers as TS unknowns (Chung-Hulbert form: constraints at t_{n+α_f}) on scenes
    with joints: accuracy against a fine reference, constraint drift, time."""
    lines = ["## Integrators with constraints (`scripts/bench integrators`)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        pend = tmp / "pendulum.toml"
        pend.write_text((ROOT / "runs" / "li2021_5_4_pendulum_plastic.toml").read_text()
                        + CONSTRAINT_PROBE.format(body="plate"))
        body = tmp / "free_body.toml"
        body.write_text(FREE_BODY.read_text())
        mb = tmp / "multibody.toml"
        mb.write_text((ROOT / "runs" / "li2021_5_5_multibody_plastic.toml").read_text())
        # warm the Numba cache (rigid-body and layered shell kernels): a first run would
        # otherwise count its JIT compilation
        _run(body, tmp / "warm_body", ["analysis.t_end=0.01"], ranks=1)
        _run(pend, tmp / "warm_pend", ["analysis.t_end=0.001", "body.plate.divisions=[2,2]"], ranks=1)
        lines += ["§5.4 plate pendulum, elasto-plastic, clamped corner (linear joint equations), 6x6, 0-0.2 s, "
                  "ρ∞ = 0.8, 2 ranks; error = max over time of |u_z,tip - ref| / max |ref|, reference our "
                  "dt = 2.5e-5:", ""]
        lines += INTEG_HEADER + _integrator_sweep(pend, tmp, "pend", (4e-4, 2e-4, 1e-4), 2.5e-5, "tip_uz",
                                                  ["analysis.t_end=0.2", "body.plate.divisions=[6,6]"])
        lines += ["", "Torque-free asymmetric rigid body (natural coordinates: six quadratic normality/orthogonality "
                  "equations), I = (1, 2, 2.5), ω0 = (2, 0, 1), 0-5 s, ρ∞ = 0.8, 1 rank; error = max over time "
                  "of |ω_x - ref| / max |ref|, reference our dt = 1.25e-4:", ""]
        lines += INTEG_HEADER + _integrator_sweep(body, tmp, "body", (2e-3, 1e-3, 5e-4), 1.25e-4, "wx", ranks=1)
        T = args.multibody_t_end
        lines += ["", f"§5.5 cube with two elasto-plastic arms (shells clamped to the body, the body's quadratic "
                  f"constraints), constant moments, 0-{T} s, ρ∞ = 0.8, 2 ranks; error = max over time of "
                  "|u_z - ref| / max |ref| at the free edge's midpoint, reference our dt = 5e-5:", ""]
        lines += INTEG_HEADER + _integrator_sweep(
            mb, tmp, "mb", (2e-4, 1e-4), 5e-5, "uz",
            ['load.0.time_function="constant"', 'load.1.time_function="constant"', f"analysis.t_end={T}",
             "output.every=1000"])
    return "\n".join(lines) + "\n"


def _log_view_summary(path):
    """The stage summary and our events from a -log_view file."""
    text = Path(path).read_text().splitlines()
    keep, on = [], False
    for line in text:
        if line.startswith("Summary of Stages:"):
            on = True
        elif on and line.startswith("----"):
            break
        if on:
            keep.append(line)
    for line in text:
        if line.split()[:1] and line.split()[0] in ("ANCFAssembly", "ANCFOutput", "KSPSolve", "PCSetUp",
                                                     "MatLUFactorNum", "MatSolve", "MatAssemblyEnd") \
                and line not in keep:
            keep.append(line)
    return keep


def multibody(args):
    """§5.5: where the time goes and how it falls with ranks, dt and mesh.  The scene's ramped
    moments reach the first yield only at 1.15 s; the sweeps use constant moments (the roots
    yield at 0.19 s) over 0-T s so that they include plastic flow at a fraction of 7 s."""
    plastic = ROOT / "runs" / "li2021_5_5_multibody_plastic.toml"
    elastic = ROOT / "runs" / "li2021_5_5_multibody_elastic.toml"
    T = args.multibody_t_end
    base = ['load.0.time_function="constant"', 'load.1.time_function="constant"', f"analysis.t_end={T}",
            "output.every=1000"]
    lines = ["## Multibody benchmark (`scripts/bench multibody`)", ""]
    full = [(kind, ROOT / "results" / f"li2021_5_5_multibody_{kind}" / "run.json") for kind in ("plastic", "elastic")]
    full = [(kind, json.loads(f.read_text())) for kind, f in full if f.exists()]
    if full:
        lines += ["The 7 s runs of `scripts/li2021_5_5` (run.json in results/; a run continued by `--restart` "
                  "reports its last part only, from the step it restarted at), 2 ranks:", "",
                  "| scene | steps | iterations | wall [s] | assembly [s] | linear solve [s] | output [s] | "
                  "reason |", "|---|---|---|---|---|---|---|---|"]
        for kind, info in full:
            t = info["timings_s"]
            lines.append(f"| {kind} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.0f} | "
                         f"{t['assembly']:.0f} | {t['linear_solve']:.0f} | {t['output']:.0f} | {info['reason']} |")
        lines.append("")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        log_file = tmp / "log_view.txt"
        # warm the Numba cache first: a first run would otherwise count its JIT compilation
        _run(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001", "output.every=1000"], ranks=1)
        runs = {}
        for label, scene, ranks, extra in (("plastic, 2 ranks", plastic, 2, []), ("plastic, 1 rank", plastic, 1, []),
                                           ("elastic, 2 ranks", elastic, 2, [])):
            opts = ["-log_view", f":{log_file}"] if label == "plastic, 2 ranks" else []
            runs[label] = _run(scene, tmp / label.replace(", ", "_").replace(" ", ""), base + extra, ranks, opts)
        lines += [f"Cost per step, 20x4 arms, 5x5 in-plane points (plastic: 5 layers; elastic: closed-form "
                  f"resultants), dt = 1e-4, constant moments, 0-{T} s:", ""]
        lines += DYN_HEADER
        for label, (h, info) in runs.items():
            lines.append(_dyn_row(label, h, info, f"first yield at {h['time'][np.argmax(h['eps_p'] > 0)]:.4f} s"
                                  if (h["eps_p"] > 0).any() else "no yield"))
        one, two = runs["plastic, 1 rank"][1], runs["plastic, 2 ranks"][1]
        el = runs["elastic, 2 ranks"][1]
        stepping = lambda info: info["wall_time_s"] - info["timings_s"]["setup"]
        lines += ["", f"Time stepping (wall minus setup): plastic {stepping(one):.1f} s on 1 rank, "
                  f"{stepping(two):.1f} s on 2 ranks, speed-up {stepping(one) / stepping(two):.2f}x "
                  f"(assembly {one['timings_s']['assembly'] / two['timings_s']['assembly']:.2f}x, linear solve "
                  f"{one['timings_s']['linear_solve'] / two['timings_s']['linear_solve']:.2f}x: the direct solve of "
                  f"{one['coordinates']} unknowns, redundant on every rank, gains nothing from a second rank); plastic / elastic on 2 ranks: "
                  f"{stepping(two) / stepping(el):.2f}x, {two['iterations'] / el['iterations']:.2f}x the Newton "
                  "iterations.", "",
                  "`-log_view` of the 2-rank plastic run (stages and the main events):", "", "```"]
        lines += _log_view_summary(log_file) + ["```", ""]
        lines += [f"Run time against error, plastic, 2 ranks, 0-{T} s, constant moments; error = max over time of "
                  "|u_z - u_z,ref| / max |u_z,ref| at the midpoint of the free edge; time steps on 20x4 against "
                  "dt = 5e-5 (meshes: `scripts/bench multibody_mesh`):", ""]
        lines += DYN_HEADER
        lines += _sweep(plastic, tmp, "dt", [(f"20x4, dt {dt:g}", [f"analysis.dt={dt}"])
                                             for dt in (4e-4, 2e-4, 1e-4, 5e-5)], "uz", base)
    return "\n".join(lines) + "\n"


def multibody_mesh(args):
    """§5.5 run time against error over the arms' mesh, elastic and elasto-plastic, constant
    moments, 0-T s, dt = 2e-4, against 40x8 (the probes sit at the free edge's midpoint,
    nearest(6, 0, 0), the same point on every mesh)."""
    plastic = ROOT / "runs" / "li2021_5_5_multibody_plastic.toml"
    elastic = ROOT / "runs" / "li2021_5_5_multibody_elastic.toml"
    T = args.multibody_t_end
    base = ['load.0.time_function="constant"', 'load.1.time_function="constant"', f"analysis.t_end={T}",
            "output.every=1000", "analysis.dt=2e-4"]
    mesh = lambda nu, nv: [f"body.arm1.divisions=[{nu},{nv}]", f"body.arm2.divisions=[{nu},{nv}]"]
    lines = ["## Multibody mesh benchmark (`scripts/bench multibody_mesh`)", "",
             f"§5.5, 2 ranks, 0-{T} s, constant moments, dt = 2e-4; error = max over time of |u_z - u_z,ref| / "
             "max |u_z,ref| at the midpoint of the +X arm's free edge, reference 40x8:", ""]
    lines += DYN_HEADER
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _run(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001"], ranks=1)
        for kind, scene in (("plastic", plastic), ("elastic", elastic)):
            lines += _sweep(scene, tmp, f"mesh{kind}", [(f"{kind} {nu}x{nv}", mesh(nu, nv))
                                                        for nu, nv in ((10, 2), (20, 4), (40, 8))], "uz", base)
    return "\n".join(lines) + "\n"


def fuzz(args):
    """The long sweep of the scene fuzzer (the test suite runs 300 derandomized mutants):
    mutants drawn uniformly over (scene, key path, mutation kind) with a fixed seed, each
    run in-process for its first step; any outcome the promise does not allow stops the
    sweep with the mutant named."""
    import random
    from collections import Counter
    sys.path.insert(0, str(ROOT / "tests"))
    import scene_fuzz as fz
    bases = fz.base_scenes()
    paths = {name: fz.paths(raw) for name, raw in bases.items()}
    rng = random.Random(args.fuzz_seed)
    outcomes, messages, kinds = Counter(), Counter(), Counter()
    t0 = time.perf_counter()
    tried = 0
    with tempfile.TemporaryDirectory() as tmp:
        while tried < args.fuzz_mutants:
            name = rng.choice(sorted(bases))
            path, kind = rng.choice(paths[name]), rng.choice(fz.KINDS)
            raw = fz.mutate(bases[name], path, kind)
            if raw is None:
                continue
            work = Path(tmp) / str(tried)
            outcome, message = fz.run_mutant(raw, name, work)
            shutil.rmtree(work, ignore_errors=True)
            if outcome is None:
                continue
            tried += 1
            outcomes[outcome] += 1
            kinds[(kind, outcome)] += 1
            if message:
                text = message[len(name) + 2:] if message.startswith(name + ": ") else message
                messages[(outcome, fz.normalised(text))] += 1
    wall = time.perf_counter() - t0
    lines = ["# Scene fuzzing (`scripts/bench fuzz`)", "",
             f"{tried} mutants of the {len(bases)} scenes of runs/ (seed {args.fuzz_seed}), {wall:.0f} s: "
             f"{outcomes['ran']} ran their first step, {outcomes['input']} refused with a message naming the key "
             f"(exit 2, nothing written), {outcomes['step']} reported an unconverged first step (exit 3); "
             f"no traceback, no internal error. {len(messages)} distinct messages (numbers and quoted values "
             "removed).", "",
             "| mutation | ran | refused (2) | step failed (3) |", "|---|---|---|---|"]
    for kind in fz.KINDS:
        lines.append(f"| {kind} | {kinds[(kind, 'ran')]} | {kinds[(kind, 'input')]} | {kinds[(kind, 'step')]} |")
    lines += ["", "The most frequent messages:", "", "| count | exit | message (after the file name) |",
              "|---|---|---|"]
    for (outcome, message), count in messages.most_common(25):
        code = {"input": 2, "step": 3}[outcome]
        lines.append(f"| {count} | {code} | `{message.replace('|', '/')[:140]}` |")
    return "\n".join(lines) + "\n"


def _per_step(info):
    """Seconds per step of the solve (wall time less setup)."""
    return (info["wall_time_s"] - info["timings_s"]["setup"]) / max(info["steps"], 1)


def _max_rel_diff(a, b, probes):
    """max over the probes of max_t |a - b| / max_t max(|a|, |b|) (the histories step by
    step); probes that are zero throughout both runs (no yield yet) are left out."""
    n = min(len(a["step"]), len(b["step"]))
    out = 0.0
    for k in probes:
        scale = max(np.abs(a[k][:n]).max(), np.abs(b[k][:n]).max())
        if scale > 0:
            out = max(out, float(np.abs(a[k][:n] - b[k][:n]).max() / scale))
    return out


def _path_rel_diff(a, b, x, y, stations):
    """max over the stations of |y_b(x) - y_a(x)| / |y_a(x)| (paths with different increments)."""
    out = 0.0
    for xs in stations:
        ya = np.interp(xs, a[x], a[y]) if a[x][-1] > a[x][0] else np.interp(-xs, -a[x], a[y])
        yb = np.interp(xs, b[x], b[y]) if b[x][-1] > b[x][0] else np.interp(-xs, -b[x], b[y])
        out = max(out, abs(yb - ya) / abs(ya))
    return out


def _stepping_row(label, policy, info, err):
    w = info["work"]
    return (f"| {label} | {policy} | {info['steps']} | {w['newton_iterations']} | {w['residual_evaluations']} | "
            f"{w['jacobian_evaluations']} | {w['factorizations']} | {1e3 * _per_step(info):.2f} | "
            f"{info['wall_time_s']:.2f} | {err} |")


# The issue's figures before this work (issue "fast stepping", measured with the commands of the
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

    row("§5.4 elastic, ms/step", 1e3 * extrapolated[cases[0][0]][1], 4.0)
    row("§5.4 plastic, ms/step", 1e3 * extrapolated[cases[2][0]][1], 6.0)
    with tempfile.TemporaryDirectory() as tmp:
        # as scripts/li2021_5_4 runs them: the two scenes side by side, one rank each
        t0 = time.perf_counter()
        procs = [subprocess.Popen([PY, "-m", "ancf_petsc.cli", "run", str(ROOT / "runs" / f"li2021_5_4_pendulum_{kind}.toml"),
                                   "--out", str(Path(tmp) / kind), "--quiet"], cwd=ROOT) for kind in ("elastic", "plastic")]
        if any(p.wait() for p in procs):
            raise RuntimeError("a §5.4 run of the scripts/li2021_5_4 timing failed")
        script54 = time.perf_counter() - t0
        h55, info55 = _run(ROOT / "runs" / "li2021_5_5_multibody_plastic.toml", Path(tmp) / "li55", [], ranks=2)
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


def stepping(args):
    """The modified-Newton policy against full Newton on the issue's targets, side by side."""
    lines = ["## Fast stepping (`scripts/bench stepping`)", "",
             "Each case run with `analysis.newton = \"full\"` (a new iteration matrix and factorisation at every "
             "Newton iteration: the method as the paper states it, and our default before) and with the default "
             "`\"modified\"` policy (solvers/reuse.py), the same scene, tolerances and quadrature; counts from "
             "run.json `work` (failed attempts included). Error: the largest difference of the histories relative "
             "to each probe's range over the run (dynamics, step by step), or of the load at the path's "
             "deflection stations (arc length: the two runs take different increments). The §5.4, §5.5 (0.2 s) "
             "and Sze rows are the runs of median wall time of %d (Sze: %d) of each." % (args.stepping_repeats,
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
    extrapolated = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, sets, ranks, probes in cases:
            res = {}
            for policy in ("full", "modified"):
                res[policy] = _run_median(scene, Path(tmp) / f"{len(extrapolated)}{policy}",
                                          sets + [f'analysis.newton="{policy}"'], ranks=ranks,
                                          repeats=args.stepping_repeats)
            (hf, inf_), (hm, inm) = res["full"], res["modified"]
            err = _max_rel_diff(hf, hm, probes)
            lines.append(_stepping_row(label, "full", inf_, "—"))
            lines.append(_stepping_row(label, "modified", inm, f"{err:.1e}"))
            extrapolated[label] = (_per_step(inf_), _per_step(inm))
        cyl = CYLINDER
        res = {policy: _run(cyl, Path(tmp) / f"cyl{policy}", [f'analysis.newton="{policy}"'], ranks=2)
               for policy in ("full", "modified")}
        err = _path_rel_diff(res["full"][0], res["modified"][0], "wA", "load_factor", (-50, -100, -150, -200, -250,
                                                                                        -298))
        res_cyl = res
        lines.append(_stepping_row("§5.2 16x16 to w = 299, 2 ranks (per increment)", "full", res["full"][1], "—"))
        lines.append(_stepping_row("§5.2 16x16 to w = 299, 2 ranks (per increment)", "modified", res["modified"][1],
                                   f"{err:.1e}"))
        sze = ROOT / "runs" / "sze_3_1_end_shear.toml"
        res = {policy: _run_median(sze, Path(tmp) / f"sze{policy}", [f'analysis.newton="{policy}"'], ranks=1,
                                   repeats=2 * args.stepping_repeats - 1)
               for policy in ("full", "modified")}
        err = _max_rel_diff(res["full"][0], res["modified"][0], ("u_tip", "w_tip", "support_z"))
        lines.append(_stepping_row("Sze §3.1 16x1, 20 steps, 1 rank", "full", res["full"][1], "—"))
        lines.append(_stepping_row("Sze §3.1 16x1, 20 steps, 1 rank", "modified", res["modified"][1], f"{err:.1e}"))
        sze_solve = {p: res[p][1]["wall_time_s"] - res[p][1]["timings_s"]["setup"] for p in res}
    f55, m55 = extrapolated[cases[3][0]]
    lines += ["", f"§5.5 plastic, the paper's 7 s (70 000 steps) at these rates on 2 ranks: full Newton "
                  f"≈ {70000 * f55 / 60:.0f} min, modified ≈ {70000 * m55 / 60:.1f} min.",
              f"Sze §3.1 solve (wall less setup): full {sze_solve['full']:.3f} s, modified {sze_solve['modified']:.3f} s; "
              f"warm whole process (modified, median of 5): {warm_process_time():.2f} s.", ""]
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
        for k, (ranks, label, opts) in enumerate(variants):
            out = Path(tmp) / f"ls{k}"
            cmd = [PY, "-m", "ancf_petsc.cli", "run", str(cyl), "--out", str(out), "--quiet", "--set",
                   "analysis.max_steps=40", "--set", 'analysis.newton="full"', *opts]
            if ranks > 1:
                cmd = ["mpirun", "-n", str(ranks), *cmd]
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
                    info = run_scene(PLATE, ranks, tmp, extra=("--set", f"body.p.divisions=[{n},{n}]", "--set",
                                                               'analysis.newton="full"', "-pc_type", pc,
                                                               "-pc_factor_mat_solver_type", "mumps"))
                    per[pc] = info["timings_s"]["linear_solve"] / info["work"]["factorizations"]
                lines.append(f"| {9 * (n + 1) ** 2} | {ranks} | {per['lu']:.4f} | {per['cholesky']:.4f} | "
                             f"{per['cholesky'] / per['lu']:.2f} |")
    lines += ["", "LDLᵀ needs the symmetric elimination of the held coordinates (assembly/assembler.py: their "
                  "columns are zeroed too where nothing is prescribed to move); with it the path is the LU one to "
                  "round-off (2.6e-14 of the load factor over these 40 increments).", ""]
    lines += _small_systems_table()
    return "\n".join(lines)


def _small_systems_table(repeats=3):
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
              for n in (4, 6, 8, 12)]
    lines = ["Small systems on one rank (full Newton; the least of %d runs): ms per factorisation and its solves" % repeats, "",
             "| system | unknowns | " + " | ".join(v for v, _ in variants) + " |", "|---|---|" + "---|" * len(variants)]
    with tempfile.TemporaryDirectory() as tmp:
        for label, scene, sets in cases:
            per, unknowns = [], None
            for k, (_, opts) in enumerate(variants):
                best = math.inf
                for r in range(repeats):
                    info = run_scene(scene, 1, Path(tmp) / f"{k}_{r}", extra=(*sets, "--set", 'analysis.newton="full"',
                                                                            *opts))
                    best = min(best, info["timings_s"]["linear_solve"] / info["work"]["factorizations"])
                    unknowns = info["coordinates"]
                per.append(best)
            lines.append(f"| {label} | {unknowns} | " + " | ".join(f"{1e3 * t:.2f}" for t in per) + " |")
    lines += ["", "PETSc's Cholesky does not pivot: the default takes it only for symmetric statics and arc length "
                  "on one rank (dynamics' saddle points have a zero block); tests/test_static_newton.py checks "
                  "that it follows MUMPS' path.", ""]
    return lines


def _peers_venv():
    """A venv of its own for the peers (not project dependencies): .venv-peers."""
    venv = ROOT / ".venv-peers"
    py = venv / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable if not Path(PY).exists() else PY, "-m", "venv", str(venv)], check=True)
    if subprocess.run([str(py), "-c", "import exudyn"], capture_output=True).returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", "exudyn==1.13.6", "numpy"], check=True)
    if subprocess.run([str(py), "-c", "import KratosMultiphysics.StructuralMechanicsApplication"],
                      capture_output=True).returncode != 0:
        subprocess.run([str(py), "-m", "pip", "install", "-q", *(f"{app}==10.4.4" for app in KRATOS_PACKAGES)],
                       check=True)
    return py


KRATOS_PACKAGES = ("KratosMultiphysics", "KratosStructuralMechanicsApplication", "KratosLinearSolversApplication")


def _kratos_rows(py, tmp):
    """§5.2 16x16 octant to w = 30 mm: ours (the scene, J2; and with σ_y = 1e12, elastic) against
    Kratos' MITC4 (elastic: see scripts/peer_kratos_cylinder.py), per Newton iteration."""
    cyl = CYLINDER
    stop = 'analysis.stop={probe="wA", below=-30.0}'
    rows, ours_el = [], None
    for k, (label, sets) in enumerate((("ancf_petsc, J2 (the scene), arc length", [stop]),
                                       ("ancf_petsc, σ_y = 1e12 (elastic), arc length",
                                        [stop, "material.mat.yield_stress=1e12"]))):
        h, info = _run(cyl, Path(tmp) / f"ours{k}", sets, ranks=1)
        its = info["work"]["newton_iterations"]
        rows.append((label, 1e3 * (info["wall_time_s"] - info["timings_s"]["setup"]) / its, its,
                     info["work"]["factorizations"]))
        ours_el = h
    # Kratos to the load at which our elastic path reaches w = 30, in 10 load steps
    p_end = float(_first_crossing(-ours_el["wA"], ours_el["load_factor"], 30.0))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([str(py), str(ROOT / "scripts" / "peer_kratos_cylinder.py"), str(p_end), "10"], check=True,
                         capture_output=True, text=True, cwd=ROOT, env=env).stdout
    k = json.loads(next(line for line in out.splitlines() if line.startswith("{")))   # Kratos prints at exit
    rows.append(("Kratos 10.4.4 MITC4 (ShellThickElementCorotational3D4N), elastic, 10 load steps, Eigen sparse LU",
                 1e3 * k["wall_s"] / k["newton_iterations"], k["newton_iterations"], k["newton_iterations"]))
    return rows, p_end, -k["w"][-1]


def peers(args):
    """Our §5.4 elastic pendulum beside Exudyn's ObjectANCFThinPlate (the same element), one run after
    the other on one core each."""
    t_end = args.peers_t_end
    py = _peers_venv()
    rows, traces = [], {}
    for newton in ("modified", "full"):
        out = subprocess.run([str(py), str(ROOT / "scripts" / "peer_exudyn_pendulum.py"), str(t_end), newton],
                             check=True, capture_output=True, text=True, cwd=ROOT).stdout
        d = json.loads(out.strip().splitlines()[-1])
        traces[newton] = d
        rows.append((f"Exudyn 1.13.6 ObjectANCFThinPlate, {newton} Newton", d["wall_s"] / d["steps"],
                     d["newton_iterations"], d["jacobians"]))
    with tempfile.TemporaryDirectory() as tmp:
        ours = {}
        for newton in ("modified", "full"):
            h, info = _run(ROOT / "runs" / "li2021_5_4_pendulum_elastic.toml", Path(tmp) / newton,
                           [f"analysis.t_end={t_end}", f'analysis.newton="{newton}"'], ranks=1)
            ours[newton] = h
            rows.append((f"ancf_petsc, {newton} Newton", _per_step(info), info["work"]["newton_iterations"],
                         info["work"]["jacobian_evaluations"]))
    lines = ["## Peers (`scripts/bench peers`)", "",
             f"§5.4 elastic plate pendulum 10x10, 5x5 Gauss points, corner node clamped, generalized-α ρ∞ = 0.8, "
             f"dt = 1e-4, 0-{t_end} s, 1 rank / 1 thread; Exudyn in `.venv-peers` (its Newton tolerance set to "
             "1e-6 relative, 1e-8 absolute: its defaults lie below this plate's round-off floor).", "",
             "| code | ms / step | Newton iterations | Jacobians |", "|---|---|---|---|"]
    lines += [f"| {label} | {1e3 * t:.2f} | {its} | {jac} |" for label, t, its, jac in rows]
    best_peer = min(t for label, t, _, _ in rows if label.startswith("Exudyn"))
    ours_mod = next(t for label, t, _, _ in rows if label == "ancf_petsc, modified Newton")
    e = traces["modified"]
    h = ours["modified"]
    t_e = np.array(e["time"])
    diffs = []
    for ours_key, peer_key in (("tip_uz", "tip_uz"), ("tip_ux", "tip_ux")):
        ref = np.interp(h["time"], t_e, np.array(e[peer_key]))
        diffs.append(float(np.abs(h[ours_key] - ref).max() / np.abs(ref).max()))
    lines += ["", f"ancf_petsc (modified) / Exudyn's best: **{ours_mod / best_peer:.2f}×** the time per step. "
                  f"Far-corner traces: max |ours − Exudyn| / max |Exudyn| = {diffs[0]:.1e} (u_z), {diffs[1]:.1e} "
                  f"(u_x) over 0-{t_end} s.", ""]
    with tempfile.TemporaryDirectory() as tmp:
        krows, p_end, w_kratos = _kratos_rows(py, tmp)
    lines += ["§5.2 pinched-cylinder octant 16x16, the first 30 mm under the load, 1 rank / 1 thread, per Newton "
              "iteration (ours: wall less setup over all iterations of the arc length, 5 Gauss points through the "
              "thickness, 3x3 in-plane, MUMPS LDLᵀ; Kratos: its solution loop, the elastic resultant law its MITC4 element takes, ReissnerMindlinShellElasticConstitutiveLaw). "
              "Kratos' shells take J2 only from its ConstitutiveLawsApplication (not among the issue's packages): "
              "its row is elastic, beside ours with the layered J2 law never yielding (σ_y = 1e12).", "",
              "| code | ms / Newton iteration | Newton iterations | factorisations |", "|---|---|---|---|"]
    lines += [f"| {label} | {t:.1f} | {its} | {fac} |" for label, t, its, fac in krows]
    kratos_t, elastic_t = krows[2][1], krows[1][1]
    lines += ["", f"ancf_petsc (elastic layers) / Kratos: **{elastic_t / kratos_t:.2f}×** the time per Newton "
                  f"iteration. Crown deflection at P = {p_end:.1f} (where our elastic path reaches 30 mm): Kratos' "
                  f"MITC4 {w_kratos:.2f} mm (the two elements' discretisations of the same shell on the same mesh).",
              ""]
    return "\n".join(lines)


def compare(args):
    """The targets' short cases of issue "fast stepping" run by this tree and by an earlier
    commit (--baseline, a git worktree of this repository with the same .venv), alternately,
    `--compare-repeats` times each: medians and their ratio.  This machine's speed moves by up
    to ~1.6x from one hour to the next, so tables of different hours do not compare; this is
    the side-by-side measure of what a change moved."""
    rev = subprocess.run(["git", "rev-parse", "--short", args.baseline], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode:
        raise SystemExit(f"compare: --baseline {args.baseline!r} is not a commit of {ROOT}: {rev.stderr.strip()}")
    base_rev = rev.stdout.strip()
    cases = [("Sze §3.1 16x1, 20 steps, 1 rank: solve (wall less setup) [s]", "runs/sze_3_1_end_shear.toml", [], 1,
              lambda i: i["wall_time_s"] - i["timings_s"]["setup"]),
             ("Sze §3.1 16x1, 20 steps, 1 rank: whole process [s]", "runs/sze_3_1_end_shear.toml", [], 1,
              lambda i: i["process_wall_s"]),
             ("§5.4 elastic 10x10, 0-0.05 s, 1 rank [ms per step]", "runs/li2021_5_4_pendulum_elastic.toml",
              ["analysis.t_end=0.05"], 1, lambda i: 1e3 * _per_step(i)),
             ("§5.2 16x16 to w = 299, 2 ranks [s]", "runs/li2021_5_2_pinched_cylinder.toml", [], 2,
              lambda i: i["wall_time_s"])]
    lines = ["## Side by side with an earlier commit (`scripts/bench compare --baseline REV`)", "",
             f"This tree against commit {base_rev} (a git worktree, the same .venv and machine), run alternately "
             f"{args.compare_repeats} times each after one warm-up run each (the Numba cache); medians.", "",
             f"| case | {base_rev} | this tree | ratio | work ({base_rev} / this tree) |", "|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), base_rev], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            for label, scene, sets, ranks, measure in cases:
                values = {"base": [], "this": []}
                work = {}
                for r in range(args.compare_repeats + 1):
                    for key, tree in (("base", base), ("this", ROOT)):
                        _, info = _run(tree / scene, Path(tmp) / f"{key}{r}", sets, ranks=ranks, tree=tree)
                        if r:                       # the first is the warm-up
                            values[key].append(measure(info))
                        w = info.get("work", {})
                        work[key] = f"{w.get('factorizations', '?')} factorisations, {w.get('newton_iterations', '?')} its"
                b, t = statistics.median(values["base"]), statistics.median(values["this"])
                lines.append(f"| {label} | {b:.4g} | {t:.4g} | {t / b:.2f} | {work['base']} / {work['this']} |")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT, capture_output=True)
    return "\n".join(lines + [""])


def saddle(args):
    """Dynamics' linear solver (solvers/sequential_lu.py, the default up to
    SEQUENTIAL_LU_UNKNOWNS): PETSc's LU of the whole saddle-point matrix on every rank, the
    multipliers after their coordinates, against MUMPS' pivoting LU (-pc_type lu, the default
    before), the same runs alternately, medians of --compare-repeats."""
    # read, not imported: importing the package initialises MPI in this process, and Open MPI
    # then refuses the mpirun of the 2-rank cases (exit 1, no output)
    source = (ROOT / "ancf_petsc" / "solvers" / "sequential_lu.py").read_text()
    SEQUENTIAL_LU_UNKNOWNS = int(re.search(r"^SEQUENTIAL_LU_UNKNOWNS = (\d+)", source, re.M).group(1))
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
        for label, scene, sets, ranks, probes in cases:
            runs = {"own": [], "mumps": []}
            for r in range(args.compare_repeats):
                for key, opts in (("own", own), ("mumps", mumps)):
                    runs[key].append(_run(ROOT / scene, Path(tmp) / f"{key}{r}", sets, ranks=ranks,
                                          petsc_options=opts))
            med = {k: _median_run(v) for k, v in runs.items()}
            diff = _max_rel_diff(med["own"][0], med["mumps"][0], probes)
            for key, name in (("own", "PETSc LU, whole matrix per rank"), ("mumps", "MUMPS LU")):
                h, info = med[key]
                w = info["work"]
                lines.append(f"| {label} | {info['coordinates']} | {name} | {1e3 * _per_step(info):.2f} | "
                             f"{1e3 * info['timings_s']['linear_solve'] / info['steps']:.2f} | {w['factorizations']} | "
                             f"{w['newton_iterations']} | {f'{diff:.1e}' if key == 'own' else '—'} |")
    return "\n".join(lines + [""])


WARM_UP = """
import sys
from pathlib import Path
from ancf_petsc import api
for k, scene in enumerate(sorted(Path(sys.argv[1]).glob("*.toml"))):
    try:
        api.run(scene, out=Path(sys.argv[2]) / str(k), step_limit=2)
    except Exception:          # a first step that fails still compiled its kernels
        pass
"""


def warm_kernels():
    """Run every scene of runs/ for its first two steps (one child process, one rank), so that
    the Numba kernels of every signature the sections use are in the cache before anything is
    timed: a fresh clone has no cache, and its first run of each kind would time the compiler
    (seen: the first §5.2 8x8 row of `arclength` at 15.7 s instead of 6)."""
    # Python's own byte code too: with PYTHONDONTWRITEBYTECODE set (as on some machines) a fresh
    # clone, or a copied venv whose sources' times changed, compiled ~400 modules from source in
    # every process (seen: 0.3 s more setup in each run of a scene); compileall writes them anyway
    site = sorted((ROOT / ".venv" / "lib").glob("python*/site-packages"))
    subprocess.run([PY, "-m", "compileall", "-q", "-j", "0", str(ROOT / "ancf_petsc"), *map(str, site)],
                   cwd=ROOT, capture_output=True)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([PY, "-c", WARM_UP, str(ROOT / "runs"), tmp], cwd=ROOT, capture_output=True)


def _cpu_model():
    """The CPU's model name and widest vector unit (machines of this size differ in both)."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "unknown CPU"
    model = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")),
                 "unknown CPU")
    flags = next((line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    vector = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in flags), "")
    return f"{model}, {vector}" if vector else model


def _options_of(parser, args):
    """The command line of args' options that differ from their defaults (the sections left
    out), for a child process: rebuilt from the parsed values, since an option's value may be
    spelt like a section (`--tag paths`) and cannot be told from one in argv."""
    out = []
    for action in parser._actions:         # argparse keeps no public list of its actions
        if not action.option_strings or action.dest == "help":
            continue
        value = getattr(args, action.dest)
        if value == action.default:
            continue
        out.append(action.option_strings[0])
        out += [str(v) for v in value] if isinstance(value, list) else [str(value)]
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sections = ["foundation", "plasticity", "arclength", "dynamics", "integrators", "multibody", "multibody_mesh",
                "fuzz", "stepping", "peers", "paths", "strategies", "onset", "cylinder", "stability", "saddle"]
    # compare needs --baseline: not part of the default "every section"
    p.add_argument("which", nargs="*", default=sections, choices=sections + ["compare"])
    p.add_argument("--baseline", default="HEAD~1", help="compare: the earlier commit (default HEAD~1)")
    p.add_argument("--compare-repeats", type=int, default=3, help="compare: timed runs per tree and case")
    p.add_argument("--peers-t-end", type=float, default=0.02, help="peers: simulated seconds of the §5.4 runs")
    p.add_argument("--stepping-t-end", type=float, default=0.05, help="stepping: simulated seconds of §5.4")
    p.add_argument("--stepping-plates", type=int, nargs="+", default=[10, 32, 104],
                   help="stepping: plate divisions of the linear-solver-by-size table (9(n+1)^2 unknowns)")
    p.add_argument("--stepping-t55", type=float, default=0.2, help="stepping: simulated seconds of §5.5")
    p.add_argument("--stepping-repeats", type=int, default=3,
                   help="stepping: runs of each short case (§5.4, §5.5 0.2 s; Sze twice as many less one), "
                        "the median's row")
    p.add_argument("--fuzz-mutants", type=int, default=3000, help="fuzz: number of mutants")
    p.add_argument("--fuzz-seed", type=int, default=20261215, help="fuzz: random seed")
    p.add_argument("--multibody-t-end", type=float, default=0.3,
                   help="multibody: simulated seconds of each run (constant moments: first yield at 0.19 s)")
    p.add_argument("--meshes", type=int, nargs="+", default=[8, 12, 16, 24],
                   help="arclength: pinched-cylinder meshes n (n x n on the octant)")
    p.add_argument("--reference-mesh", type=int, default=32, help="arclength: the reference mesh")
    p.add_argument("--dt-t-end", type=float, default=0.05, help="stability: simulated seconds of the dt study")
    p.add_argument("--thin-meshes", type=int, nargs="+", default=[16, 32],
                   help="stability: strip meshes n x 1 of the thinness study")
    p.add_argument("--path-meshes", type=int, nargs="+", default=[8, 12, 16, 24, 32],
                   help="paths: pinched-cylinder meshes of the sweep (48: the long variant)")
    p.add_argument("--path-initial-load-factors", type=float, nargs="+", default=[2.0, 20.0, 100.0],
                   help="paths: the initial_load_factor values of the sweep (a long mesh's row may take one)")
    p.add_argument("--strategy-meshes", type=int, nargs="+", default=[8, 16],
                   help="strategies: pinched-cylinder meshes n x n of the side-by-side table")
    p.add_argument("--cylinder-meshes", type=int, nargs="+", default=[48],
                   help="cylinder: pinched-cylinder meshes n x n of the full-path timing")
    p.add_argument("--path-set", nargs="+", default=[], metavar="KEY=VALUE",
                   help="paths: --set values for the sweep's cells (not the references), e.g. "
                        "analysis.max_dissipation_share=6e-3; use with --tag")
    p.add_argument("--paths-newton", choices=["full", "modified"], default=None,
                   help="paths: the cells' analysis.newton (default: the driver's own, full Newton)")
    p.add_argument("--onset-mesh", type=int, default=24, help="onset: the pinched-cylinder mesh n x n")
    p.add_argument("--divisions", type=int, nargs="+", default=[10, 32, 104],
                   help="plate divisions n (n x n elements; 9(n+1)^2 unknowns)")
    p.add_argument("--tag", default="", help="write bench/<section>_<tag>.md instead of bench/<section>.md (a "
                   "part of a long section run on its own, e.g. paths --path-meshes 32 --tag 32)")
    args = p.parse_args()
    out_dir = ROOT / "bench"
    out_dir.mkdir(exist_ok=True)
    if not os.environ.get("ANCF_BENCH_WARM"):
        warm_kernels()
    if len(args.which) > 1:
        # each section in a process of its own: plasticity, fuzz and stability's conditioning table
        # initialise PETSc and MPI in the bench process, after which Open MPI refuses every mpirun
        # that process starts (exit 1, no output: seen as a missing §5.5 row when stability ran
        # after fuzz in one invocation)
        options = _options_of(p, args)
        env = {**os.environ, "ANCF_BENCH_WARM": "1", "ANCF_BENCH_INVOCATION": " ".join(sys.argv[1:]) or "default"}
        for which in args.which:
            subprocess.run([PY, str(Path(__file__).resolve()), which, *options], cwd=ROOT, env=env, check=True)
        return
    for which in args.which:
        text = {"foundation": foundation, "plasticity": plasticity, "arclength": arclength,
                "dynamics": dynamics, "integrators": integrators, "multibody": multibody, "multibody_mesh": multibody_mesh,
                "fuzz": fuzz, "stepping": stepping, "peers": peers, "paths": paths, "strategies": strategies, "onset": onset,
                "cylinder": cylinder, "stability": stability, "compare": compare, "saddle": saddle}[which](args)
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip() or "unknown"
        stamp = (f"_{time.strftime('%Y-%m-%d')}, commit {commit}, {os.cpu_count()} cores ({_cpu_model()}), "
                 f"`{os.environ.get('ANCF_BENCH_INVOCATION') or ' '.join(sys.argv[1:]) or 'default'}`_\n\n")
        name = f"{which}_{args.tag}" if args.tag else which
        (out_dir / f"{name}.md").write_text(text.replace("\n\n", "\n\n" + stamp, 1))
        print(text)


if __name__ == "__main__":
    main()
