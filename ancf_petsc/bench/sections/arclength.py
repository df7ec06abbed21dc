"""§5.2 run time against error over meshes (cylindrical and displacement control), the
increment size as an error source, our Crisfield driver against SNESNEWTONAL, and the reuse of
one factorisation for both right-hand sides."""
import argparse
import subprocess
import tempfile
from typing import Any
from pathlib import Path

import numpy as np

from ..harness import CYLINDER, ROOT, run, tiny, try_run
from ..histories import first_crossing
from ..registry import option, section
from ._pinched import MESH_HEADER, STATIONS, loads_at, mesh_row

__all__ = ["arclength"]


@section("arclength", "§5.2 run time against error over meshes, cylindrical and under displacement control; "
         "increment size; Crisfield against SNESNEWTONAL; factorisation reuse",
         options=(option("--meshes", type=int, nargs="*", default=[8, 12, 16, 24],
                         help="arclength: pinched-cylinder meshes n (n x n on the octant)"),
                  option("--reference-mesh", type=int, default=32, help="arclength: the reference mesh"),
                  option("--increment-mesh", type=int, default=16,
                         help="arclength: the mesh of the increment-size table")),
         tiny={"meshes": [], "reference_mesh": 4, "increment_mesh": 4})
def arclength(args: argparse.Namespace) -> str:
    cyl = CYLINDER
    roof = ROOT / "runs" / "sze_3_8_hinged_roof.toml"
    lines = ["## Arc-length benchmark (`scripts/bench arclength`)", ""]
    with tempfile.TemporaryDirectory() as tmp:
        runs: dict[int, Any] = {}
        failed: dict[int, Any] = {}
        for n in list(args.meshes) + [args.reference_mesh]:
            r = try_run(cyl, Path(tmp) / f"cyl{n}", [f"body.cyl.divisions=[{n},{n}]"])
            (failed if isinstance(r, str) else runs)[n] = r
        P_ref = loads_at(runs[args.reference_mesh][0], STATIONS) if args.reference_mesh in runs else None
        lines += [f"§5.2 pinched cylinder (2 ranks, 5 points, exact return), run time against error; error = max "
                  f"over w = {', '.join(f'{t:g}' for t in STATIONS)} of |P - P_ref| / P_ref at the first "
                  f"crossing of w, reference {args.reference_mesh}x{args.reference_mesh}:", "", *MESH_HEADER]
        for n, (h, info) in runs.items():
            lines.append(mesh_row(n, info, loads_at(h, STATIONS), P_ref,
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
            r = try_run(cyl, Path(tmp) / f"ctl{n}", [f"body.cyl.divisions=[{n},{n}]"] + ctl)
            if isinstance(r, str):
                lines.append(f"| {n}x{n} | did not reach w = 299: {r} | | | | | | |")
            else:
                cruns[n] = r
        for n, (h, info) in cruns.items():
            lines.append(mesh_row(n, info, loads_at(h, STATIONS), P_ref))
        # the increment size is an error source of its own: incremental plasticity on a path
        # with local buckles; 16x16 under control with Δw_max from 4 to 0.5, and the cylindrical run
        m = args.increment_mesh
        lines += ["", f"Increment size, {m}x{m}: P at the stations under displacement control with Δw at most "
                  "4, 2, 1, 0.5, and with the cylindrical constraint (table 1); difference = max over the "
                  "stations against the finest run that got through:", "",
                  "| run | increments | wall [s] | P at w = 50, 100, 150, 200, 250, 299 | difference |",
                  "|---|---|---|---|---|"]
        steps = {}
        for dw in (4.0, 2.0, 1.0, 0.5):
            label = f"control, Δw ≤ {dw:g}"
            if dw == 2.0 and m in cruns:
                steps[label] = cruns[m]
                continue
            r = try_run(cyl, Path(tmp) / f"dw{dw}", [f"body.cyl.divisions=[{m},{m}]", 'analysis.control="wA"',
                                                      f"analysis.max_arc_length={dw}", "analysis.max_steps=3000"])
            if isinstance(r, str):
                lines.append(f"| {label} | did not reach w = 299: {r} | | | |")
            else:
                steps[label] = r
        if m in runs:
            steps["cylindrical"] = runs[m]
        ref_label = next((k for k in ("control, Δw ≤ 0.5", "control, Δw ≤ 1", "cylindrical") if k in steps), None)
        finest = loads_at(steps[ref_label][0], STATIONS) if ref_label else np.full(len(STATIONS), np.nan)
        for label, (h, info) in steps.items():
            P = loads_at(h, STATIONS)
            lines.append(f"| {label} | {info['steps']} | {info['wall_time_s']:.1f} | "
                         f"{', '.join(f'{v:.0f}' for v in P)} | {np.abs(P / finest - 1).max():.4f} |")
        res = {n: ROOT / "results" / f"li2021_5_2_{n}x{n}_exact" for n in (32, 48)}
        if all((d / "history.csv").exists() for d in res.values()):
            from ...plot import read_history
            h32, h48 = (read_history(res[n]) for n in (32, 48))
            lines += ["", "32x32 against 48x48 (the runs of `scripts/li2021_5_2 32 48`, cylindrical, 2 ranks): "
                      "P at matched w, and w at matched P (first crossings):", "",
                      "| w | P 32x32 | P 48x48 | P difference | w of 32x32 at P of 48x48 | w difference |",
                      "|---|---|---|---|---|---|"]
            for t in (100.0, 200.0, 299.0):
                p32, p48 = (first_crossing(-h["wA"], h["load_factor"], t) for h in (h32, h48))
                w32 = first_crossing(h32["load_factor"], -h32["wA"], p48)
                lines.append(f"| {t:g} | {p32:.0f} | {p48:.0f} | {p32 / p48 - 1:+.4f} | {w32:.2f} | "
                             f"{w32 / t - 1:+.4f} |")
        lines += ["", "Our Crisfield driver against PETSc's SNESNEWTONAL (`analysis.driver = \"petsc\"`, "
                  "fixed step from the same first increment, Euclidean norm), 1 rank:", "",
                  "| scene | driver | increments | iterations | wall [s] | first limit load | result at the end |",
                  "|---|---|---|---|---|---|---|"]
        drivers: tuple[tuple[str, Path, str, list[str]], ...] = (("Sze §3.8 roof", roof, "W_C", []), ("§5.2 cylinder 8x8", cyl, "wA", ["body.cyl.divisions=[8,8]"]))
        for label, scene, probe, extra in (drivers[:1] if tiny() else drivers):
            for driver in ("crisfield", "petsc"):
                try:
                    h, info = run(scene, Path(tmp) / f"{driver}{probe}", extra + [f'analysis.driver="{driver}"'],
                                   ranks=1)
                except subprocess.CalledProcessError:
                    lines.append(f"| {label} | {driver} | failed | | | | |")
                    continue
                w, P = -h[probe], h["load_factor"]
                first_limit = P[:int(np.argmax(np.diff(P) < 0)) + 1].max() if (np.diff(P) < 0).any() else P.max()
                lines.append(f"| {label} | {driver} | {info['steps']} | {info['iterations']} | "
                             f"{info['wall_time_s']:.2f} | {first_limit:.4g} | w = {w[-1]:.1f}, P = {P[-1]:.4g} |")
        lines += ["", "Factorisation reuse (one MUMPS factorisation, two back-substitutions per iteration, "
                  f"against factoring again for the second right-hand side), §5.2 cylinder {m}x{m} to w = 100, "
                  "1 rank:", "", "| reuse | linear solve [s] | wall [s] |", "|---|---|---|"]
        for reuse in ("true", "false"):
            h, info = run(cyl, Path(tmp) / f"reuse{reuse}", [f"analysis.reuse_factorization={reuse}",
                                                              "analysis.stop={probe=\"wA\", below=-100.0}",
                                                              f"body.cyl.divisions=[{m},{m}]"],
                           ranks=1)
            lines.append(f"| {reuse} | {info['timings_s']['linear_solve']:.2f} | {info['wall_time_s']:.2f} |")
    return "\n".join(lines) + "\n"
