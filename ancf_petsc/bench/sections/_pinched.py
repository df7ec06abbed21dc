"""What the §5.2 pinched-cylinder sections share: the deflection stations, the fine-step
reference's settings, the loads at the stations, a mesh row, the local-peak finder."""
from typing import Any, Optional, Sequence

import numpy as np

from ..histories import first_crossing

__all__ = ["STATIONS", "FINE_STEP", "loads_at", "mesh_row", "MESH_HEADER", "local_peak", "arc_length_cap"]


# the §5.2 deflection stations the path tables compare loads at, and the fine-step reference
# of the sweep (the default driver with Δl <= 1 on the same mesh)
STATIONS = (50.0, 100.0, 150.0, 200.0, 250.0, 299.0)
FINE_STEP = ["analysis.max_arc_length=1.0", "analysis.initial_load_factor=2.0", "analysis.max_steps=8000"]


def loads_at(h: dict[str, Any], stations: Sequence[float]) -> np.ndarray:
    """The pinched cylinder's load P at the first crossing of each deflection station."""
    return np.array([first_crossing(-h["wA"], h["load_factor"], t) for t in stations])


def mesh_row(n: int, info: dict[str, Any], P: np.ndarray, P_ref: Optional[np.ndarray], note: str = "") -> str:
    t = info["timings_s"]
    err = np.abs(P / P_ref - 1).max() if P_ref is not None else float("nan")
    return (f"| {n}x{n} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{t['assembly'] / info['steps']:.4f} | {t['linear_solve'] / info['steps']:.4f} | "
            f"{err:.4f}{note} | {P[1]:.0f}, {P[3]:.0f}, {P[5]:.0f} |")


MESH_HEADER = ["| mesh | increments | iterations | wall [s] | assembly / increment [s] | "
               "linear solve / increment [s] | error | P at w = 100, 200, 299 |", "|---|---|---|---|---|---|---|---|"]


def local_peak(h: dict[str, Any], lo: float, hi: float, drop: float = 0.01,
               span: float = 3.0) -> Optional[tuple[float, float]]:
    """(w, P) of the first local maximum of P with lo <= w <= hi after which P falls by more
    than `drop` of it within `span` mm of w (a local buckle, not a wiggle); None if none."""
    w, P = -np.asarray(h["wA"]), np.asarray(h["load_factor"])
    for j in range(1, len(w) - 1):
        if lo <= w[j] <= hi and P[j] >= P[j - 1] and P[j] > P[j + 1]:
            after = (w > w[j]) & (w <= w[j] + span) & (np.arange(len(w)) > j)
            if after.any() and P[after].min() < (1.0 - drop) * P[j]:
                return float(w[j]), float(P[j])
    return None


def arc_length_cap(text: str) -> Optional[float]:
    """A max_arc_length of a sweep's cells from the command line: a number, or 'none' (1e9)."""
    return None if text.lower() == "none" else float(text)
