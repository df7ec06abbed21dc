"""The §5.2 scene's own settings on larger meshes: the full path and what it costs."""
import argparse
import tempfile
from pathlib import Path

import numpy as np

from ..harness import CYLINDER, Spread, alternate, run_or_record
from ..histories import time_split
from ..registry import option, section
from ._pinched import STATIONS, loads_at

__all__ = ["cylinder"]


@section("cylinder", "the §5.2 scene on larger meshes (default 48x48), 2 ranks: the full path's wall time, "
         "work and loads, default and modified Newton",
         options=(option("--cylinder-meshes", type=int, nargs="+", default=[48],
                         help="cylinder: pinched-cylinder meshes n x n of the full-path timing"),
                  option("--cylinder-repeats", type=int, default=3,
                         help="cylinder: runs of each policy, in turn (the wall time's median and range)")),
         tiny={"cylinder_meshes": [4], "cylinder_repeats": 1})
def cylinder(args: argparse.Namespace) -> str:
    """The §5.2 scene's own settings on larger meshes, 2 ranks: the full path to w = 299 and
    what it costs (issue 12: 48x48 in at most 5 minutes; before the plastic-increment bound
    and the fast-stepping work it took about 21)."""
    cyl = CYLINDER
    lines = ["## §5.2 on larger meshes (`scripts/bench cylinder`)", "",
             "runs/li2021_5_2_pinched_cylinder.toml as it is but the mesh, 2 ranks, to w = 299; work from run.json "
             "(failed attempts included). Goal (issue 12) for 48x48: ≤ 5 minutes; before: ~21 minutes "
             "(2026-12-13, 2 ranks, before the plastic-increment bound). Each mesh also with the modified Newton "
             "policy (not the arc length's default, see docs/theory/newton_policy.md); the two policies in turn, "
             f"{args.cylinder_repeats} times each: wall time median (least–largest), the other columns from the run "
             "of median wall time.", "",
             "| mesh | unknowns | reached | increments | Newton its | factorisations | wall [s] | wall / factorisation [s] | "
             "assembly / linear solve / other [s] | P at w = 50, 100, 150, 200, 250, 299 |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.cylinder_meshes:
            policies = ("default", "modified")

            def case(policy, n=n):
                extra = ['analysis.newton="modified"'] if policy == "modified" else []
                return lambda r: run_or_record(cyl, Path(tmp) / f"cyl{n}{policy}_{r}",
                                               [f"body.cyl.divisions=[{n},{n}]"] + extra)
            results = dict(zip(policies, alternate([case(p) for p in policies], args.cylinder_repeats)))
            base = None
            for policy, res in results.items():
                walls = Spread(tuple(i.get("wall_time_s", float("nan")) for _, i in res))
                h, info = sorted(res, key=lambda hi: hi[1].get("wall_time_s", float("inf")))[len(res) // 2]
                reached = h is not None and -h["wA"][-1] >= 299.0
                loads = loads_at(h, STATIONS) if reached else None
                if policy == "default":
                    base = loads
                diff = (f"; largest difference to the default: {np.abs(loads / base - 1).max():.1e}"
                        if policy != "default" and loads is not None and base is not None else "")
                P = (", ".join(f"{v:.0f}" for v in loads) + diff) if loads is not None else info.get("reason", "")[:160]
                w = info.get("work", {})
                label = f"{n}x{n}" + ("" if policy == "default" else ', `analysis.newton = "modified"`')
                lines.append(f"| {label} | {info.get('coordinates', 0)} | {'yes' if reached else 'no'} | "
                             f"{info.get('steps', 0)} | {w.get('newton_iterations', 0)} | "
                             f"{w.get('factorizations', 0)} | {walls.format('{:.0f}')} | "
                             f"{info.get('wall_time_s', float('nan')) / max(w.get('factorizations', 1), 1):.3f} | "
                             f"{time_split(info)} | {P} |")
    return "\n".join(lines) + "\n"
