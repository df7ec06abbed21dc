"""Run time against error (work–precision) of dynamics: fixed time steps, adaptive steps
(analysis.adaptive: solvers/step_control.py) and TSALPHA2 with TSAdapt, on the paper's §5.4
and §5.5 scenes, each against a named fixed-step reference; a log–log diagram per scene."""
import argparse
import os
import tempfile
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from ..harness import ROOT, tiny, tiny_subset, try_run, warm_up
from ..histories import history_error
from ..registry import option, section
from .peers import peer_script, peers_venv

__all__ = ["adaptive", "WORK_PRECISION_CASES"]

# scene, probe of the error, the fixed steps, the reference step
WORK_PRECISION_CASES: dict[str, tuple[str, str, tuple[float, ...], float]] = {
    "5.4-elastic": ("li2021_5_4_pendulum_elastic.toml", "tip_uz", (4e-4, 2e-4, 1e-4), 2.5e-5),
    "5.4-plastic": ("li2021_5_4_pendulum_plastic.toml", "tip_uz", (4e-4, 2e-4, 1e-4), 2.5e-5),
    "5.5-elastic": ("li2021_5_5_multibody_elastic.toml", "ux", (4e-4, 2e-4, 1e-4), 5e-5),
    "5.5-plastic": ("li2021_5_5_multibody_plastic.toml", "ux", (4e-4, 2e-4, 1e-4), 5e-5),
}
HEADER = ["| series | setting | steps | rejected | Newton iterations | factorisations | wall [s] | error | "
          "error / fixed 1e-4's | wall / fixed 1e-4's |", "|---|---|---|---|---|---|---|---|---|---|"]


@section("adaptive", "run time against error of dynamics: fixed dt, adaptive tolerance, TSALPHA2 with TSAdapt "
         "(§5.4, §5.5)",
         options=(option("--adaptive-cases", nargs="+", choices=list(WORK_PRECISION_CASES),
                         default=list(WORK_PRECISION_CASES), help="adaptive: the scenes"),
                  option("--adaptive-t-ends", type=float, nargs=2, default=[0.5, 7.0],
                         help="adaptive: simulated seconds of the §5.4 and of the §5.5 runs"),
                  option("--adaptive-tolerances", type=float, nargs="+", default=[1e-3, 1e-4, 1e-5, 1e-6],
                         help="adaptive: the tolerances of the adaptive series"),
                  option("--adaptive-exudyn", type=int, default=1,
                         help="adaptive: 1 adds Exudyn's same element on §5.4 elastic (the peers' venv), 0 not"),
                  option("--adaptive-max-steps", type=int, default=0,
                         help="adaptive: our adaptive runs stop after this many steps where they have not finished "
                              "(0: no limit; §5.5 plastic over 7 s asks ~80 000 steps at tolerance 1e-5: "
                              "bench/adaptive_7s.md)"),
                  option("--adaptive-alpha2-steps", type=int, default=2000,
                         help="adaptive: TSALPHA2 with TSAdapt stops after this many steps (its estimate is not "
                              "filtered: its steps can be 1e-6 s)")),
         tiny={"adaptive_cases": ["5.4-elastic"], "adaptive_t_ends": [0.002, 0.002], "adaptive_tolerances": [1e-4],
               "adaptive_alpha2_steps": 5})
def adaptive(args: argparse.Namespace) -> str:
    """Work–precision of the dynamic scenes (issue 35 item 2)."""
    t54, t55 = args.adaptive_t_ends
    lines = ["## Run time against error in dynamics (`scripts/bench adaptive`)", "",
             "Each scene over its window, 1 rank (the runs in turn, once each; wall = run.json wall time, set-up "
             "included). error = max over the run's steps of |probe - ref| / max |ref|, the reference the scene's "
             "fixed-step run at the reference dt named per scene (its own error is about (dt_ref/1e-4)² of the "
             "fixed 1e-4 row's, second order: 1/16 at 2.5e-5, 1/4 at 5e-5). Series: fixed dt (the scene's settings otherwise); adaptive "
             "(`analysis.adaptive.tolerance`, the first step the scene's dt = 1e-4; solvers/step_control.py: "
             "filtered local error estimate, max norm against tolerance × model size); TSALPHA2 with PETSc's "
             "TSAdapt basic on the same tolerance (its own, unfiltered estimate), stopped after "
             f"{args.adaptive_alpha2_steps} steps where it has not finished (the time it reached is given). "
             "Fields only at the end (output.every = 10⁶)."
             + (f" Our adaptive runs stopped after {args.adaptive_max_steps} steps where they had not finished."
                if args.adaptive_max_steps > 0 else ""), ""]
    figures = []
    # Exudyn's same element on §5.4 elastic (the peers' venv, where it is installed: scripts/bench peers
    # installs it; none in the tiny setting)
    exudyn = None if tiny() or not args.adaptive_exudyn else peers_venv(install=False)
    if args.adaptive_exudyn and not tiny():
        lines += ["Exudyn 1.13.6's ObjectANCFThinPlate (the same element, modified Newton, Eigen's SparseLU, 1 "
                  "thread; scripts/peer_exudyn_pendulum.py) joins §5.4 elastic at fixed steps, its error against "
                  "our reference: " + ("the peers' venv is missing (`scripts/bench peers` installs it)."
                                       if exudyn is None else "wall = its set-up and steps."), ""]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        warm_up(ROOT / "runs" / WORK_PRECISION_CASES["5.5-plastic"][0], tmp / "warm",
                ["analysis.t_end=0.001", "body.arm1.divisions=[2,2]", "body.arm2.divisions=[2,2]"])
        for case in args.adaptive_cases:
            scene_name, probe, dts, ref_dt = WORK_PRECISION_CASES[case]
            t_end = t54 if case.startswith("5.4") else t55
            rows, points = _case(tmp, ROOT / "runs" / scene_name, case, probe, dts, ref_dt, t_end,
                                 args.adaptive_tolerances, args.adaptive_alpha2_steps, exudyn, args.adaptive_max_steps)
            lines += [f"### §{case}: runs/{scene_name}, 0-{t_end:g} s, probe {probe}, reference fixed dt = {ref_dt:g}",
                      "", *HEADER, *rows, ""]
            figures.append((case, points))
    figure = _draw(figures, Path(args.figures), Path(args.out))
    if figure:
        lines += [figure, ""]
    return "\n".join(lines)


def _case(tmp: Path, scene: Path, case: str, probe: str, dts: Sequence[float], ref_dt: float, t_end: float,
          tolerances: Sequence[float], alpha2_steps: int, exudyn: Optional[Path] = None,
          max_steps: int = 0) -> tuple[list[str], dict[str, list[tuple[float, float]]]]:
    base = [f"analysis.t_end={t_end}", "output.every=1000000"]
    variants: list[tuple[str, str, list[str]]] = [("fixed", f"dt {dt:g}", [f"analysis.dt={dt}"])
                                                  for dt in tiny_subset(dts)]
    variants += [("adaptive", f"tolerance {tol:g}", [f"analysis.adaptive.tolerance={tol}"])
                 for tol in tiny_subset(tolerances)]
    variants += [("TSALPHA2 + TSAdapt", f"tolerance {tol:g}", ['analysis.integrator="alpha2"',
                                                                f"analysis.adaptive.tolerance={tol}"])
                 for tol in tiny_subset(tolerances)[-2:]]
    ref = try_run(scene, tmp / f"{case}_ref", base + [f"analysis.dt={ref_dt}"], ranks=1)
    if isinstance(ref, str):
        return [f"| reference | dt {ref_dt:g} | stopped: {ref[:120]} | | | | | | | |"], {}
    href, _ = ref
    results: list[tuple[str, str, Any]] = []
    for k, (series, setting, sets) in enumerate(variants):
        extra = ([f"--max-steps={alpha2_steps}"] if series.startswith("TSALPHA2") else
                 [f"--max-steps={max_steps}"] if series == "adaptive" and max_steps > 0 else [])
        results.append((series, setting, try_run(scene, tmp / f"{case}_{k}", base + sets, ranks=1,
                                                 petsc_options=extra)))
    anchor = next((r for s, label, r in results if s == "fixed" and label == "dt 0.0001" and not isinstance(r, str)),
                  None)
    e0 = history_error(anchor[0], href, probe) if anchor is not None else None
    w0 = anchor[1]["wall_time_s"] if anchor is not None else None
    if case == "5.4-elastic" and exudyn is not None:
        results += [("Exudyn ObjectANCFThinPlate", f"dt {dt:g}", _exudyn(exudyn, t_end, dt)) for dt in tiny_subset(dts)]
    rows: list[str] = []
    points: dict[str, list[tuple[float, float]]] = {}
    for series, setting, r in results:
        if isinstance(r, str):
            rows.append(f"| {series} | {setting} | stopped: {r[:120]} | | | | | | | |")
            continue
        h, info = r
        reached = h["time"][-1]
        note = "" if reached >= t_end - 1e-9 * t_end else f" (stopped at t = {reached:.4g} s)"
        err = history_error(h, href, probe)
        adapt = info.get("dynamic", {}).get("adaptive", {})
        work = info["work"]
        # (a run stopped early is not on the same window: no ratios)
        rel_e = f"{err / e0:.3g}" if e0 and not note else ""
        rel_w = f"{info['wall_time_s'] / w0:.3g}" if w0 and not note else ""
        rows.append(f"| {series} | {setting}{note} | {info['steps']} | {adapt.get('steps_rejected', '')} | "
                    f"{work['newton_iterations']} | {work['factorizations']} | {info['wall_time_s']:.1f} | "
                    f"{err:.2e} | {rel_e} | {rel_w} |")
        if not note:
            points.setdefault(series, []).append((info["wall_time_s"], err))
    return rows, points


def _exudyn(py: Path, t_end: float, dt: float) -> Any:
    """Exudyn's §5.4 elastic pendulum (scripts/peer_exudyn_pendulum.py: the same element and
    data, modified Newton, its sparse LU) at dt, as (history, run.json-like record):
    its wall time is its set-up and steps (as ours, without the imports)."""
    d, _, _ = peer_script(py, "peer_exudyn_pendulum.py", t_end, "modified", "EigenSparse", dt)
    info = {"steps": int(d["steps"]), "wall_time_s": d["wall_s"] + d["setup_s"],
            "work": {"newton_iterations": d["newton_iterations"], "factorizations": d["jacobians"]}}
    return {"time": np.array(d["time"]), "tip_uz": np.array(d["tip_uz"])}, info


def _draw(figures: list[tuple[str, dict[str, list[tuple[float, float]]]]], folder: Path, out: Path) -> str:
    """One log–log panel per scene (wall time against error, a line per series); the
    Markdown link to the PNG, or '' without matplotlib or in the tiny setting."""
    if tiny() or not figures:
        return ""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return ""
    fig, axes = plt.subplots(1, len(figures), figsize=(4.2 * len(figures), 4.0), squeeze=False)
    for ax, (case, points) in zip(axes[0], figures):
        for series, pts in points.items():
            pts = sorted(pts)
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-", label=series)
        ax.set_title(f"§{case}")
        ax.set_xlabel("wall time [s] (1 rank)")
        ax.set_ylabel("max relative error of the probe")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    folder.mkdir(parents=True, exist_ok=True)
    fig.savefig(folder / "work_precision_dynamics.png", dpi=110)
    return f"![work-precision]({os.path.relpath(folder / 'work_precision_dynamics.png', out.resolve())})"
