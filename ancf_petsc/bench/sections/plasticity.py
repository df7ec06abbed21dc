"""Layered plasticity: the assembly cost of the layers against the elastic resultants, and the
§5.1 strip's run time against error over meshes and thickness points."""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..harness import ROOT, cli_command
from ..registry import option, section

__all__ = ["plasticity"]


def _mesh(text):
    """'120x4' -> (120, 4)."""
    nu, nv = text.lower().split("x")
    return int(nu), int(nv)


def _bent_strip_state(model, curvature):
    """Nodal coordinates of the strip bent to a circular arc of the given curvature."""
    X = model.X0.reshape(-1, 9).copy()
    x = X[:, 0].copy()
    k = curvature
    X[:, 0], X[:, 2] = np.sin(k * x) / k, (1 - np.cos(k * x)) / k
    X[:, 3], X[:, 5] = np.cos(k * x), np.sin(k * x)
    return X.ravel()


def layered_assembly_cost(points_list: Sequence[int] = (0, 3, 5, 7, 9), divisions: tuple[int, int] = (120, 12),
                          repeats: int = 9) -> list[tuple[Any, ...]]:
    """Median seconds of one Newton iteration's assembly (residual + Jacobian into PETSc)
    on the §5.1 strip bent to 5x the yield strain at the surface.  The configurations
    are timed in interleaved rounds so that a change of machine load hits all alike."""
    import petsc4py
    petsc4py.init([])
    from petsc4py import PETSc
    from ...assembly.assembler import Assembler
    from ...runner import prepare
    configs: list[Any] = []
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


def strip_time_vs_error(meshes: Sequence[tuple[int, int]] = ((10, 1), (20, 1), (30, 1), (40, 2), (60, 2)),
                        points: Sequence[int] = (3, 5, 7, 9), reference: tuple[tuple[int, int], int] = ((120, 4), 9)
                        ) -> tuple[dict[tuple[tuple[int, int], int], tuple[float, float]], Any]:
    scene = ROOT / "runs" / "li2021_5_1_strip_plastic.toml"
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        def one(div, tp):
            out = Path(tmp) / f"{div[0]}x{div[1]}_{tp}"
            subprocess.run(cli_command(scene, out, [f"body.strip.divisions=[{div[0]},{div[1]}]",
                                                    f"body.strip.thickness_points={tp}"]), check=True, cwd=ROOT)
            from ...plot import read_history
            return read_history(out)["F"], json.loads((out / "run.json").read_text())["wall_time_s"]
        ref, _ = one(*reference)
        for div in meshes:
            for tp in points:
                F, wall = one(div, tp)
                results[(div, tp)] = (np.abs(F - ref).max() / np.abs(ref).max(), wall)
    return results, ref


@section("plasticity", "layered assembly cost against elastic resultants; the §5.1 strip's run time against "
         "error over meshes and thickness points",
         options=(option("--plasticity-divisions", type=int, nargs=2, default=[120, 12],
                         help="plasticity: the strip mesh of the assembly cost"),
                  option("--plasticity-repeats", type=int, default=9,
                         help="plasticity: interleaved rounds of the assembly cost (median)"),
                  option("--strip-meshes", nargs="+", default=["10x1", "20x1", "30x1", "40x2", "60x2"],
                         help="plasticity: the strip meshes of the time-against-error table"),
                  option("--strip-points", type=int, nargs="+", default=[3, 5, 7, 9],
                         help="plasticity: thickness points of the time-against-error table"),
                  option("--strip-reference", default="120x4", help="plasticity: the reference mesh (9 points)")),
         tiny={"plasticity_divisions": [4, 2], "plasticity_repeats": 1, "strip_meshes": ["2x1"], "strip_points": [3],
               "strip_reference": "4x1"})
def plasticity(args: argparse.Namespace) -> str:
    lines = ["## Layered plasticity benchmark (`scripts/bench plasticity`)", "",
             "Assembly of one Newton iteration (residual + Jacobian into PETSc, one rank) on the §5.1 strip, "
             f"{args.plasticity_divisions[0]}x{args.plasticity_divisions[1]} elements, bent to 5x the yield strain "
             f"at the surface (median of {args.plasticity_repeats}, interleaved):", "",
             "| thickness_points | elements | assembly [s] | ratio to elastic resultants | max eps_p |",
             "|---|---|---|---|---|"]
    rows = layered_assembly_cost(divisions=tuple(args.plasticity_divisions), repeats=args.plasticity_repeats)
    base = rows[0][2]
    for tp, ne, t, ep in rows:
        label = "0 (elastic resultants)" if tp == 0 else str(tp)
        lines.append(f"| {label} | {ne} | {t:.4f} | {t / base:.2f} | {ep:.4f} |")
    points = tuple(args.strip_points)
    reference = _mesh(args.strip_reference)
    res, ref = strip_time_vs_error(tuple(_mesh(m) for m in args.strip_meshes), points, (reference, 9))
    lines += ["", "§5.1 strip, run time against error (one rank; error = max over the 20 steps of "
              f"|F - F_ref| / max F_ref, reference {reference[0]}x{reference[1]} elements with 9 points):", "",
              "| mesh | " + " | ".join(f"{tp} points: error, time [s]" for tp in points) + " |",
              "|" + "---|" * (len(points) + 1)]
    meshes = sorted({m for m, _ in res})
    for m in meshes:
        lines.append(f"| {m[0]}x{m[1]} | " + " | ".join(f"{res[(m, tp)][0]:.4f}, {res[(m, tp)][1]:.2f}"
                                                      for tp in points) + " |")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for tp in points:
            e = [res[(m, tp)][0] for m in meshes]
            t = [res[(m, tp)][1] for m in meshes]
            ax.loglog(t, e, "o-", label=f"{tp} points")
            for m, ti, ei in zip(meshes, t, e):
                if tp == points[-1]:
                    ax.annotate(f"{m[0]}x{m[1]}", (ti, ei), fontsize=7)
        ax.set_xlabel("run time [s] (one rank)")
        ax.set_ylabel("max relative error of F")
        ax.set_title("Li et al. 2021 §5.1 strip: time against error")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
        fig.tight_layout()
        figures = Path(args.figures)
        figures.mkdir(parents=True, exist_ok=True)
        fig.savefig(figures / "strip_time_vs_error.png", dpi=110)
        link = os.path.relpath(figures / "strip_time_vs_error.png", Path(args.out).resolve())
        lines += ["", f"![time vs error]({link})"]
    except ImportError:
        pass
    return "\n".join(lines) + "\n"
