"""Benchmarks of ancf_petsc (run through scripts/bench).

  foundation: element kernel throughput (residual; residual + Jacobian) in elements per
              second per core; time per Newton iteration split into assembly and linear
              solve for flat plates of ~1e3 .. 1e5 unknowns on 1 and 2 ranks; the whole
              process time of a warm 16x1 scene.
Writes bench/<name>.md (Markdown tables that the README quotes) and prints them.
"""
import argparse
import json
import os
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

PLATE = """
# benchmark plate: clamped at u = 0, small line load at u = 1 (a few Newton iterations)
[[body]]
name = "p"
surface = "rectangle"
lengths = [1.0, 1.0]
divisions = [{n}, {n}]
thickness = 0.01
material = "m"
inplane_points = 3

[material.m]
E = 1.0e7
nu = 0.3

[[fix]]
at = ["p:u=0"]
coords = ["r", "r_u", "r_v"]

[[load]]
type = "line_force"
at = ["p:u=1"]
value = [0.0, 0.0, 0.05]

[analysis]
steps = 1
tolerance = 1e-8
"""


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


def run_scene(text, ranks, tmp, extra=()):
    scene = Path(tmp) / "plate.toml"
    scene.write_text(text)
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
                info = run_scene(PLATE.format(n=n), ranks, tmp)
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


def foundation(args):
    lines = ["## Foundation benchmark (`scripts/bench foundation`)", ""]
    ne, thr = kernel_throughput()
    lines += [f"Element kernels, elastic resultant path, 3x3 Gauss points, {ne} elements, one core "
              "(median of 7):", "", "| kernel | elements / s / core |", "|---|---|"]
    lines += [f"| {k} | {v:,.0f} |" for k, v in thr.items()]
    lines += ["", "Newton iteration on a clamped flat plate (MUMPS LU; assembly = residual + Jacobian "
              "evaluations of one iteration incl. COO insertion; linear solve = MUMPS factorisation (PCSetUp) + KSPSolve):", "",
              "| unknowns | elements | ranks | iterations | assembly / it [s] | linear solve / it [s] | "
              "assembly / solve | run wall [s] |", "|---|---|---|---|---|---|---|---|"]
    for coords, ne, ranks, its, ta, ts, wall in newton_split(args.divisions):
        lines.append(f"| {coords} | {ne} | {ranks} | {its} | {ta:.4f} | {ts:.4f} | {ta / ts:.2f} | {wall:.2f} |")
    t = warm_process_time()
    lines += ["", f"Warm whole-process time of `ancf-petsc run runs/sze_3_1_end_shear.toml` (16x1, 20 steps), "
              f"median of 5: **{t:.2f} s**", ""]
    return "\n".join(lines)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("which", nargs="*", default=["foundation"], choices=["foundation"])
    p.add_argument("--divisions", type=int, nargs="+", default=[10, 32, 104],
                   help="plate divisions n (n x n elements; 9(n+1)^2 unknowns)")
    args = p.parse_args()
    out_dir = ROOT / "bench"
    out_dir.mkdir(exist_ok=True)
    for which in args.which:
        text = {"foundation": foundation}[which](args)
        stamp = f"_{time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores, `{' '.join(sys.argv[1:]) or 'default'}`_\n\n"
        (out_dir / f"{which}.md").write_text(text.replace("\n\n", "\n\n" + stamp, 1))
        print(text)


if __name__ == "__main__":
    main()
