"""The §5.2 24x24 local buckle near w = 200: where its load peak lies against the plastic
strain allowed per increment and the arc length."""
import argparse
import tempfile
from pathlib import Path

import numpy as np

from ..harness import CYLINDER, run
from ..registry import option, section
from ._pinched import FINE_STEP, STATIONS, loads_at, local_peak

__all__ = ["onset"]


@section("onset", "the §5.2 24x24 local buckle near w = 200 against the plastic strain allowed per "
         "increment and the arc length",
         options=(option("--onset-mesh", type=int, default=24, help="onset: the pinched-cylinder mesh n x n"),
                  option("--onset-divisors", type=int, nargs="+", default=[1, 2, 4],
                         help="onset: the strain bound divided by each (1: the default bound alone)")),
         tiny={"onset_mesh": 4, "onset_divisors": [2]})
def onset(args: argparse.Namespace) -> str:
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
             "`analysis.max_dissipation_share`, the default 5e-3 (0: off, the strain bound alone).", "",
             "| run | max_plastic_increment | max_dissipation_share | max_arc_length | increments | wall [s] | "
             "peak w [mm] | peak P | error at w = 200 | largest error (station) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as tmp:
        ref, ref_info = run(cyl, Path(tmp) / "ref", [mesh, *FINE_STEP])
        P_ref = loads_at(ref, STATIONS)
        many = "analysis.max_steps=8000"         # a quarter of the bound takes ~4x the increments
        default, info = run(cyl, Path(tmp) / "default", [mesh, "analysis.max_arc_length=1e9", many])
        bound, share = info["path"]["plastic_increment_bound"], info["path"]["dissipation_share_bound"] or 0.0
        runs = [("reference", ref, ref_info, bound, share, "1"), ("default bounds", default, info, bound, share, "none")]
        off = "analysis.max_dissipation_share=0"
        for k in args.onset_divisors:
            h, i = run(cyl, Path(tmp) / f"b{k}", [mesh, "analysis.max_arc_length=1e9", many, off,
                                                   f"analysis.max_plastic_increment={bound / k}"])
            runs.append(("strain bound alone" if k == 1 else f"bound / {k}", h, i, bound / k, 0.0, "none"))
        h, i = run(cyl, Path(tmp) / "arc4", [mesh, "analysis.max_arc_length=4.0", "analysis.initial_load_factor=2.0",
                                              many, off])
        runs.append(("arc length 4", h, i, bound, 0.0, "4"))
        for label, h, i, b, sh, dl in runs:
            peak = local_peak(h, 190.0, 215.0)
            err = np.abs(loads_at(h, STATIONS) / P_ref - 1)
            k = int(np.argmax(err))
            where = f"{peak[0]:.2f} | {peak[1]:.0f}" if peak else "none | "
            lines.append(f"| {label} | {b:.3g} | {sh:g} | {dl} | {i['steps']} | {i['wall_time_s']:.1f} | {where} | "
                         f"{err[STATIONS.index(200.0)]:.4f} | {err[k]:.4f} (w = {STATIONS[k]:g}) |")
    return "\n".join(lines) + "\n"
