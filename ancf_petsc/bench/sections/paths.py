"""The §5.2 path-following sweep: meshes x initial_load_factor x max_arc_length with the default
driver against a fine-step reference per mesh; displacement control beside it."""
import argparse
import tempfile
from pathlib import Path

import numpy as np

from ..harness import CYLINDER, run_or_record
from ..registry import option, section
from ._pinched import FINE_STEP, STATIONS, arc_length_cap, loads_at

__all__ = ["paths"]


@section("paths", "the §5.2 sweep: meshes x initial_load_factor x max_arc_length with the default driver "
         "against a fine-step reference per mesh",
         options=(option("--path-meshes", type=int, nargs="+", default=[8, 12, 16, 24, 32],
                         help="paths: pinched-cylinder meshes of the sweep (48: the long variant)"),
                  option("--path-initial-load-factors", type=float, nargs="+", default=[2.0, 20.0, 100.0],
                         help="paths: the initial_load_factor values of the sweep"),
                  option("--path-arc-lengths", nargs="+", default=["4", "8", "16", "none"],
                         help="paths: the max_arc_length values of the sweep (none: 1e9)"),
                  option("--path-set", nargs="+", default=[], metavar="KEY=VALUE",
                         help="paths: --set values for the sweep's cells (not the references), e.g. "
                              "analysis.max_dissipation_share=6e-3; use with --tag"),
                  option("--paths-newton", choices=["full", "modified"], default=None,
                         help="paths: the cells' analysis.newton (default: the driver's own, full Newton)")),
         tiny={"path_meshes": [4], "path_initial_load_factors": [20.0], "path_arc_lengths": ["8"]})
def paths(args: argparse.Namespace) -> str:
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
            ref, ref_info = run_or_record(cyl, Path(tmp) / f"ref{n}", [mesh, *FINE_STEP])
            P_ref = loads_at(ref, STATIONS) if ref is not None else None
            ctl, ctl_info = run_or_record(cyl, Path(tmp) / f"ctl{n}", [mesh, 'analysis.control="wA"', *FINE_STEP])
            ctl_diff = (f"{np.abs(loads_at(ctl, STATIONS) / P_ref - 1).max():.4f}"
                        if ctl is not None and P_ref is not None else "")
            refs.append(f"| {n}x{n} | {ref_info.get('steps', 0)}{'' if ref is not None else ' (failed)'} | "
                        f"{ref_info.get('wall_time_s', float('nan')):.1f} | "
                        f"{'yes' if ctl is not None else 'no'}, {ctl_info.get('steps', 0)} | {ctl_diff} |")
            for lam0 in args.path_initial_load_factors:
                for dl in map(arc_length_cap, args.path_arc_lengths):
                    cells += 1
                    out = Path(tmp) / f"c{n}_{lam0:g}_{dl}"
                    h, info = run_or_record(cyl, out, [mesh, f"analysis.initial_load_factor={lam0}",
                                                    f"analysis.max_arc_length={dl or 1e9}", *policy])
                    path = info.get("path", {})
                    reached = h is not None and -h["wA"][-1] >= 299.0
                    err = float(np.abs(loads_at(h, STATIONS) / P_ref - 1).max()) if reached and h is not None \
                        and P_ref is not None \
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
