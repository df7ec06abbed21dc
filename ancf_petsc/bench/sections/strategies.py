"""The path-following strategies of the §5.2 cells side by side, from the paper's plain method
to the default, and displacement control beside them."""
import argparse
import tempfile
from pathlib import Path

import numpy as np

from ..harness import CYLINDER, run_or_record, tiny_subset
from ..registry import option, section
from ._pinched import FINE_STEP, STATIONS, arc_length_cap, loads_at

__all__ = ["strategies", "PATH_STRATEGIES"]


# the path-following strategies of issue 13 (item 1), from the paper's plain method to the default,
# as --set values on the §5.2 scene (label, sets); the bounds' 0 turns them off
NO_BOUNDS = ["analysis.max_plastic_increment=0", "analysis.max_dissipation_share=0"]
PATH_STRATEGIES = [
    ("plain cylindrical (the paper's: `step_control = \"plain\"`, `retrace = \"allow\"`, no bound)",
     ['analysis.step_control="plain"', 'analysis.retrace="allow"', *NO_BOUNDS]),
    ("the default step control (turn and cap), `retrace = \"allow\"`, no bound", ['analysis.retrace="allow"', *NO_BOUNDS]),
    ("retrace watch, `\"stop\"` (exit 3), no bound", ['analysis.retrace="stop"', *NO_BOUNDS]),
    ("retrace watch, `\"switch\"` (control and back), no bound", NO_BOUNDS),
    ("switch + plastic strain bound", ["analysis.max_dissipation_share=0"]),
    ("switch + strain and dissipation-share bounds (default)", []),
]


@section("strategies", "the §5.2 path-following strategies side by side on the same cells",
         options=(option("--strategy-meshes", type=int, nargs="+", default=[8, 16],
                         help="strategies: pinched-cylinder meshes n x n of the side-by-side table"),
                  option("--strategy-arc-lengths", nargs="+", default=["8", "none"],
                         help="strategies: the max_arc_length of the cells (none: 1e9)")),
         tiny={"strategy_meshes": [4], "strategy_arc_lengths": ["none"]})
def strategies(args: argparse.Namespace) -> str:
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
            ref, _ = run_or_record(cyl, Path(tmp) / f"ref{n}", [mesh, *FINE_STEP])
            P_ref = loads_at(ref, STATIONS) if ref is not None else None
            runs = [(dl, label, [f"analysis.max_arc_length={dl or 1e9}", *sets])
                    for dl in map(arc_length_cap, args.strategy_arc_lengths)
                    for label, sets in tiny_subset(PATH_STRATEGIES)]
            # under control max_arc_length is the step of w itself: the cells' 8 and the finer 2
            runs += [(dw, f"displacement control of w (`control = \"wA\"`, Δw ≤ {dw:g})",
                      ['analysis.control="wA"', f"analysis.max_arc_length={dw}"]) for dw in (8.0, 2.0)]
            for k, (dl, label, sets) in enumerate(runs):
                h, info = run_or_record(cyl, Path(tmp) / f"s{n}_{k}", [mesh, *sets])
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
                err = f"{np.abs(loads_at(h, STATIONS) / P_ref - 1).max():.4f}" if good and h is not None else ""
                lines.append(f"| {n}x{n} | {dl or 'none'} | {label} | {outcome} | "
                             f"{path.get('min_load_factor', float('nan')):.0f} | "
                             f"{path.get('largest_retrace', float('nan')):.2f} | "
                             f"{path.get('rejected_increments', 0)} / {len(path.get('switches', []))} | "
                             f"{info.get('steps', 0)} | {info.get('wall_time_s', float('nan')):.1f} | {err} |")
    return "\n".join(lines) + "\n"
