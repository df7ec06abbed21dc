"""The imperfection sensitivity of the Sze et al. §3.8 hinged roof (runs/sze_3_8_hinged_roof.toml),
from Python: for each amplitude a, one scene runs a sequence, the linear buckling analysis of
the roof's central load, then the arc length (no step settings) on the geometry perturbed by
its first buckling mode scaled to a, and the first limit load is read from run.json's path.
An imperfection along the mode (here a < 0: the sign is the mode's) lowers the limit load,
one against it raises it (Koiter's imperfection sensitivity of a shallow shell).

    python examples/roof_imperfection_sensitivity.py [OUT_DIR] [--amplitudes A ...]
"""
import argparse
import json
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ancf_petsc import Scene, run

ROOT = Path(__file__).resolve().parents[1]
H = 12.7                                    # the roof's thickness

p = argparse.ArgumentParser()
p.add_argument("out", nargs="?", default="results/roof_imperfection_sensitivity")
p.add_argument("--amplitudes", type=float, nargs="+", default=[-6.35, -2.54, -1.27, 0.0, 1.27, 2.54],
               help="the imperfection's largest displacement (the roof is 12.7 thick)")
args = p.parse_args()

roof = Scene.from_toml(ROOT / "runs" / "sze_3_8_hinged_roof.toml").raw
analysis = {k: v for k, v in roof["analysis"].items() if k not in ("initial_load_factor", "max_arc_length")}
analysis.update(name="roof", stop={"probe": "W_C", "below": -15.0})     # past the first limit point
load = roof["load"][0]
limits = []
for a in args.amplitudes:
    raw = dict(roof, load=[dict(load, analysis="buckle"), dict(load, analysis="roof")],
               analysis=[{"name": "buckle", "type": "buckling", "modes": 1}, analysis],
               imperfection=[{"analysis": "buckle", "mode": 1, "amplitude": a}])
    res = run(Scene(raw, name="roof_imperfect.toml"), out=Path(args.out) / f"a{a:g}")
    path = json.loads((res.path / "roof" / "run.json").read_text())["path"]
    maxima = [lp["load_factor"] for lp in path["limit_points"] if lp["kind"] == "maximum"]
    limit = maxima[0] if maxima else float("nan")
    buckling = res.analysis("buckle").table("buckling.csv")["load_factor"][0]
    limits.append(limit)
    print(f"a = {a:g} ({a / H:+.2f} h): first limit load {limit:.5g} (the linear buckling load {buckling:.5g})"
          + ("" if maxima else ": no limit point before W_C = -15"))
plt.plot([a / H for a in args.amplitudes], limits, "o-")
plt.xlabel("imperfection amplitude a / h (first buckling mode)"), plt.ylabel("first limit load factor")
plt.savefig(Path(args.out) / "limit_a.png", dpi=120)
