"""The first frequencies of a pinned strip under growing axial tension, from Python: a
sequence (runs/strip_pretension_modes.toml: a static pretension, then the natural modes about
the stretched state) run for each tension, against the pre-stressed beam's formula
ω_n = (nπ/L)² √(EI/ρA) √(1 + T L²/(n²π² EI)).  From a string's regime (T ≫ π²EI/L²: ω ∝ √T)
to a beam's (T → 0), and the table of ω₁ as the tension goes (the pattern of a tuning curve).

    python examples/pretension_frequency_sweep.py [OUT_DIR] [--tensions T/T_E ...]
"""
import argparse
import math
from pathlib import Path

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ancf_petsc import Scene, run

ROOT = Path(__file__).resolve().parents[1]
L, B, H, E, RHO = 1.0, 0.05, 0.01, 2.1e11, 7800.0     # the scene's strip (nu = 0)
EI, RHO_A = E * B * H ** 3 / 12, RHO * B * H
T_EULER = math.pi ** 2 * EI / L ** 2


def prestressed_beam(T: float, n: int) -> float:
    return (n * math.pi / L) ** 2 * math.sqrt(EI / RHO_A) * math.sqrt(1 + T * L ** 2 / (n * n * math.pi ** 2 * EI))


p = argparse.ArgumentParser()
p.add_argument("out", nargs="?", default="results/pretension_frequency_sweep")
p.add_argument("--tensions", type=float, nargs="+", default=[0.1, 0.5, 1.0, 2.0, 5.0, 10.0],
               help="tensions as multiples of the Euler load pi^2 E I / L^2")
args = p.parse_args()

scene = Scene.from_toml(ROOT / "runs" / "strip_pretension_modes.toml")
ours, theirs = [], []
for ratio in args.tensions:
    T = ratio * T_EULER
    res = run(scene.with_overrides({"load.0.value": [T / B, 0.0, 0.0]}), out=Path(args.out) / f"T{ratio:g}")
    w = res.analysis("modes").table("modes.csv")["omega"][0]
    ours.append(w)
    theirs.append(prestressed_beam(T, 1))
    print(f"T = {ratio:g} T_E: omega_1 = {w:.5g} rad/s, pre-stressed beam {theirs[-1]:.5g}, "
          f"error {w / theirs[-1] - 1:+.2e}")
plt.plot(args.tensions, ours, "o", label="ancf_petsc (pretension, then modes)")
fine = np.linspace(0, max(args.tensions), 200)
plt.plot(fine, [prestressed_beam(r * T_EULER, 1) for r in fine], "-", label="pre-stressed beam")
plt.xlabel("tension T / (pi^2 E I / L^2)"), plt.ylabel("first frequency omega_1 (rad/s)"), plt.legend()
plt.savefig(Path(args.out) / "omega_T.png", dpi=120)
