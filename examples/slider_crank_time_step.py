"""The slider-crank of runs/slider_crank.toml at several time steps, from Python
(ancf_petsc.Scene / run / Results): the time of the crank's first turn against the energy
integral T = ∫ √(M(θ) / (I_O ω0²)) dθ (M(θ) = I_O + m_s x'(θ)², the massless rod's
kinematics), and the order at which generalized-α's error falls with dt.

    python examples/slider_crank_time_step.py [OUT_DIR] [--dts DT ...]
"""
import argparse
import math
import tomllib
from pathlib import Path

import numpy as np

from ancf_petsc import Scene, run

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "runs" / "slider_crank.toml"
raw = tomllib.loads(SCENE.read_text())
crank, slider = raw["body"]
r = raw["joint"][2]["point"][0]                       # the rod's end on the crank
rod = raw["joint"][2]["to_point"][0] - r
omega0 = crank["angular_velocity"][2]
i_o = crank["inertia"][2][2] + crank["mass"] * (r / 2) ** 2


def turn_time() -> float:
    """The energy integral by the trapezoidal rule (spectral for a periodic integrand)."""
    theta = np.linspace(0.0, 2 * math.pi, 4096, endpoint=False)
    s = r * np.sin(theta)
    dx = -s - r * s * np.cos(theta) / np.sqrt(rod ** 2 - s * s)
    return float(np.mean(np.sqrt((i_o + slider["mass"] * dx * dx) / (i_o * omega0 ** 2)))) * 2 * math.pi


def first_turn(history: dict) -> float:
    """When the crank's centre has turned through 2π (linear between steps)."""
    turned = np.unwrap(np.arctan2(history["cy"], history["cx"]))
    k = int(np.argmax(turned >= 2 * math.pi))
    t = history["time"]
    return float(t[k - 1] + (t[k] - t[k - 1]) * (2 * math.pi - turned[k - 1]) / (turned[k] - turned[k - 1]))


p = argparse.ArgumentParser()
p.add_argument("out", nargs="?", default="results/slider_crank_time_step")
p.add_argument("--dts", type=float, nargs="+", default=[8e-3, 4e-3, 2e-3, 1e-3])
args = p.parse_args()
exact = turn_time()
errors = []
for dt in args.dts:
    res = run(Scene.from_toml(SCENE).with_overrides({"analysis.dt": dt, "analysis.t_end": 1.25 * exact}),
              out=Path(args.out) / f"dt{dt:g}")
    errors.append(first_turn(res.history) / exact - 1)
    previous = args.dts[len(errors) - 2] if len(errors) > 1 else None
    order = "" if previous is None else f", order {math.log(abs(errors[-2] / errors[-1])) / math.log(previous / dt):.2f}"
    print(f"dt = {dt:g}: first turn {first_turn(res.history):.8f} s against {exact:.8f} s, error {errors[-1]:+.2e}{order}")
