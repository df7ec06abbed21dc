"""§5.5: where the time of a step goes and how it falls with ranks, dt and mesh."""
import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from ..harness import ROOT, Spread, Table, alternate, run, warm_up
from ..histories import log_view_summary
from ..registry import option, section
from ..sweeps import DYN_HEADER, sweep

__all__ = ["multibody", "multibody_mesh"]


@section("multibody", "§5.5 cube with two arms: time per step on 1 and 2 ranks split into assembly, solve and "
         "output, -log_view stages, run time against error for dt, plastic against elastic cost",
         options=(option("--multibody-t-end", type=float, default=0.3,
                         help="multibody, multibody_mesh, integrators: simulated seconds of the §5.5 runs "
                              "(constant moments: first yield at 0.19 s)"),
                  option("--multibody-repeats", type=int, default=3,
                         help="multibody: runs of each cost case, in turn")),
         tiny={"multibody_t_end": 0.0005, "multibody_repeats": 1})
def multibody(args: argparse.Namespace) -> str:
    """§5.5: where the time goes and how it falls with ranks, dt and mesh.  The scene's ramped
    moments reach the first yield only at 1.15 s; the sweeps use constant moments (the roots
    yield at 0.19 s) over 0-T s so that they include plastic flow at a fraction of 7 s."""
    plastic = ROOT / "runs" / "li2021_5_5_multibody_plastic.toml"
    elastic = ROOT / "runs" / "li2021_5_5_multibody_elastic.toml"
    T = args.multibody_t_end
    base = ['load.0.time_function="constant"', 'load.1.time_function="constant"', f"analysis.t_end={T}",
            "output.every=1000"]
    lines = ["## Multibody benchmark (`scripts/bench multibody`)", ""]
    files = [(kind, ROOT / "results" / f"li2021_5_5_multibody_{kind}" / "run.json") for kind in ("plastic", "elastic")]
    full = [(kind, json.loads(f.read_text())) for kind, f in files if f.exists()]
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
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        log_file = tmp / "log_view.txt"
        # warm the Numba cache first: a first run would otherwise count its JIT compilation
        warm_up(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001", "output.every=1000"])
        cases = (("plastic, 2 ranks", plastic, 2), ("plastic, 1 rank", plastic, 1), ("elastic, 2 ranks", elastic, 2))

        def case(label, scene, ranks):
            def one(r):
                return run(scene, tmp / f"{label.replace(', ', '_').replace(' ', '')}_{r}", base, ranks)
            return one
        repeats = args.multibody_repeats
        results = dict(zip([c[0] for c in cases], alternate([case(*c) for c in cases], repeats)))
        stepping = lambda info: info["wall_time_s"] - info["timings_s"]["setup"]
        lines += [f"Cost per step, 20x4 arms, 5x5 in-plane points (plastic: 5 layers; elastic: closed-form "
                  f"resultants), dt = 1e-4, constant moments, 0-{T} s; the three cases in turn, {repeats} times: "
                  "the run of median stepping time of each, and the spread of its stepping time (wall less setup):",
                  ""]
        table = Table("run", "steps", "iterations", "stepping [s]: median (least–largest)", "assembly / step [ms]",
                      "linear solve / step [ms]", "output / step [ms]", "first yield")
        for label, res in results.items():
            h, info = sorted(res, key=lambda hr: stepping(hr[1]))[len(res) // 2]
            t, n = info["timings_s"], max(info["steps"], 1)
            yielded = f"{h['time'][np.argmax(h['eps_p'] > 0)]:.4f} s" if (h["eps_p"] > 0).any() else "no yield"
            table.add(label, info["steps"], info["iterations"],
                      Spread(tuple(stepping(i) for _, i in res)).format("{:.1f}"), f"{1e3 * t['assembly'] / n:.2f}",
                      f"{1e3 * t['linear_solve'] / n:.2f}", f"{1e3 * t['output'] / n:.2f}", yielded)
        lines += table.lines()
        ratio = lambda a, b, f: Spread(tuple(f(x[1]) / f(y[1]) for x, y in zip(results[a], results[b])))
        speedup = ratio("plastic, 1 rank", "plastic, 2 ranks", stepping)
        assembly = ratio("plastic, 1 rank", "plastic, 2 ranks", lambda i: i["timings_s"]["assembly"])
        solve = ratio("plastic, 1 rank", "plastic, 2 ranks", lambda i: i["timings_s"]["linear_solve"])
        cost = ratio("plastic, 2 ranks", "elastic, 2 ranks", stepping)
        two, el = results["plastic, 2 ranks"][0][1], results["elastic, 2 ranks"][0][1]
        lines += ["", f"From the repetitions (the ratio within each, median and range): speed-up of the stepping from 1 "
                  f"to 2 ranks {speedup.format()}× (assembly {assembly.format()}×, linear solve {solve.format()}×: the "
                  f"direct solve of {two['coordinates']} unknowns, redundant on every rank, gains nothing from a "
                  f"second rank); plastic / elastic on 2 ranks: {cost.format()}× the stepping time, "
                  f"{two['iterations'] / el['iterations']:.2f}× the Newton iterations.", "",
                  "`-log_view` of a 2-rank plastic run (one more, untimed: stages and the main events):", "", "```"]
        run(plastic, tmp / "log_view", base, 2, ["-log_view", f":{log_file}"])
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
def multibody_mesh(args: argparse.Namespace) -> str:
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
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        warm_up(plastic, tmp / "warm", base[:2] + ["analysis.t_end=0.001"])
        for kind, scene in [(k, {"plastic": plastic, "elastic": elastic}[k]) for k in args.multibody_kinds]:
            lines += sweep(scene, tmp, f"mesh{kind}", [(f"{kind} {nu}x{nv}", mesh(nu, nv))
                                                        for nu, nv in ((10, 2), (20, 4), (40, 8))], "uz", base)
    return "\n".join(lines) + "\n"
