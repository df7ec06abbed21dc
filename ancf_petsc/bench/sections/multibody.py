"""§5.5: where the time of a step goes and how it falls with ranks, dt and mesh."""
import json
import tempfile
from pathlib import Path

import numpy as np

from ..harness import ROOT, run, warm_up
from ..histories import log_view_summary
from ..registry import option, section
from ..sweeps import DYN_HEADER, dyn_row, sweep

__all__ = ["multibody", "multibody_mesh"]


@section("multibody", "§5.5 cube with two arms: time per step on 1 and 2 ranks split into assembly, solve and "
         "output, -log_view stages, run time against error for dt, plastic against elastic cost",
         options=(option("--multibody-t-end", type=float, default=0.3,
                         help="multibody, multibody_mesh, integrators: simulated seconds of the §5.5 runs "
                              "(constant moments: first yield at 0.19 s)"),), tiny={"multibody_t_end": 0.0005})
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
        warm_up(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001", "output.every=1000"])
        runs = {}
        for label, scene, ranks, extra in (("plastic, 2 ranks", plastic, 2, []), ("plastic, 1 rank", plastic, 1, []),
                                           ("elastic, 2 ranks", elastic, 2, [])):
            opts = ["-log_view", f":{log_file}"] if label == "plastic, 2 ranks" else []
            runs[label] = run(scene, tmp / label.replace(", ", "_").replace(" ", ""), base + extra, ranks, opts)
        lines += [f"Cost per step, 20x4 arms, 5x5 in-plane points (plastic: 5 layers; elastic: closed-form "
                  f"resultants), dt = 1e-4, constant moments, 0-{T} s:", ""]
        lines += DYN_HEADER
        for label, (h, info) in runs.items():
            lines.append(dyn_row(label, h, info, f"first yield at {h['time'][np.argmax(h['eps_p'] > 0)]:.4f} s"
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
        lines += log_view_summary(log_file) + ["```", ""]
        lines += [f"Run time against error, plastic, 2 ranks, 0-{T} s, constant moments; error = max over time of "
                  "|u_z - u_z,ref| / max |u_z,ref| at the midpoint of the free edge; time steps on 20x4 against "
                  "dt = 5e-5 (meshes: `scripts/bench multibody_mesh`):", ""]
        lines += DYN_HEADER
        lines += sweep(plastic, tmp, "dt", [(f"20x4, dt {dt:g}", [f"analysis.dt={dt}"])
                                             for dt in (4e-4, 2e-4, 1e-4, 5e-5)], "uz", base)
    return "\n".join(lines) + "\n"


@section("multibody_mesh", "§5.5 run time against error over the arms' mesh, elastic and plastic",
         options=(option("--multibody-t-end", type=float, default=0.3,
                         help="multibody, multibody_mesh, integrators: simulated seconds of the §5.5 runs "
                              "(constant moments: first yield at 0.19 s)"),
                  option("--multibody-kinds", nargs="+", choices=["plastic", "elastic"], default=["plastic", "elastic"],
                         help="multibody_mesh: the material models")),
         tiny={"multibody_t_end": 0.0005, "multibody_kinds": ["plastic"]})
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
        warm_up(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001"])
        for kind, scene in [(k, {"plastic": plastic, "elastic": elastic}[k]) for k in args.multibody_kinds]:
            lines += sweep(scene, tmp, f"mesh{kind}", [(f"{kind} {nu}x{nv}", mesh(nu, nv))
                                                        for nu, nv in ((10, 2), (20, 4), (40, 8))], "uz", base)
    return "\n".join(lines) + "\n"
