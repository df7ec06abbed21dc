"""What the sections read off histories and run.json: crossings, errors against a reference,
differences of two runs, time per step, the -log_view summary."""
from pathlib import Path
from typing import Any, Sequence, Union

import numpy as np

__all__ = ["PLATE_PROBES", "CUBE_PROBES", "first_crossing", "time_split", "first_yield", "history_error",
           "log_view_summary", "per_step", "max_rel_diff", "path_rel_diff"]


# the probes whose histories the dynamics tables compare, relative to their range: §5.4's plate, and
# §5.5's cube and arms without ux, uz (1e-8 m: zero by symmetry) and the constraint residual (round-off)
PLATE_PROBES = ("tip_ux", "tip_uz", "joint_fz")
CUBE_PROBES = ("uy", "omega_y", "omega_z", "Ly", "Lz", "kinetic", "strain", "work")


def first_crossing(x: Any, y: Any, target: float) -> float:
    """y where x first reaches target, linear between the samples (nan if it never does)."""
    hit = np.flatnonzero(np.asarray(x) >= target)
    if hit.size == 0:
        return float("nan")
    k = int(hit[0])
    if k == 0:
        return float(y[0])
    return y[k - 1] + (y[k] - y[k - 1]) * (target - x[k - 1]) / (x[k] - x[k - 1])


def time_split(info: dict[str, Any]) -> str:
    """run.json's timings_s as 'assembly / linear solve / other' seconds (the floor of a
    factorisation per correction is the linear solve's share)."""
    t = info.get("timings_s", {})
    if not t:
        return ""
    other = t.get("other", 0.0) + t.get("output", 0.0)
    return f"{t.get('assembly', 0.0):.0f} / {t.get('linear_solve', 0.0):.0f} / {other:.0f}"


def first_yield(h: dict[str, Any]) -> str:
    """The first history time with a plastic strain probe > 0 ('-' if none yields, '' if
    the scene has no such probe)."""
    cols = [k for k in h if k.startswith("eps_p")]
    if not cols:
        return ""
    yielded = np.flatnonzero(np.any([h[k] > 0 for k in cols], axis=0))
    return f"{h['time'][yielded[0]]:.4f}" if yielded.size else "-"


def history_error(h: dict[str, Any], ref: dict[str, Any], probe: str) -> float:
    """max over h's times of |probe - probe_ref| / max |probe_ref| (reference interpolated)."""
    r = np.interp(h["time"], ref["time"], ref[probe])
    return float(np.abs(h[probe] - r).max() / np.abs(ref[probe]).max())


def log_view_summary(path: Union[str, Path]) -> list[str]:
    """The stage summary and our events from a -log_view file."""
    text = Path(path).read_text().splitlines()
    keep, on = [], False
    for line in text:
        if line.startswith("Summary of Stages:"):
            on = True
        elif on and line.startswith("----"):
            break
        if on:
            keep.append(line)
    for line in text:
        if line.split()[:1] and line.split()[0] in ("ANCFAssembly", "ANCFOutput", "KSPSolve", "PCSetUp",
                                                     "MatLUFactorNum", "MatSolve", "MatAssemblyEnd") \
                and line not in keep:
            keep.append(line)
    return keep


def per_step(info: dict[str, Any]) -> float:
    """Seconds per step of the solve (wall time less setup)."""
    return (info["wall_time_s"] - info["timings_s"]["setup"]) / max(info["steps"], 1)


def max_rel_diff(a: dict[str, Any], b: dict[str, Any], probes: Sequence[str]) -> float:
    """max over the probes of max_t |a - b| / max_t max(|a|, |b|) (the histories step by
    step); probes that are zero throughout both runs (no yield yet) are left out."""
    n = min(len(a["step"]), len(b["step"]))
    out = 0.0
    for k in probes:
        scale = max(np.abs(a[k][:n]).max(), np.abs(b[k][:n]).max())
        if scale > 0:
            out = max(out, float(np.abs(a[k][:n] - b[k][:n]).max() / scale))
    return out


def path_rel_diff(a: dict[str, Any], b: dict[str, Any], x: str, y: str, stations: Sequence[float]) -> float:
    """max over the stations of |y_b(x) - y_a(x)| / |y_a(x)| (paths with different increments)."""
    out = 0.0
    for xs in stations:
        ya = np.interp(xs, a[x], a[y]) if a[x][-1] > a[x][0] else np.interp(-xs, -a[x], a[y])
        yb = np.interp(xs, b[x], b[y]) if b[x][-1] > b[x][0] else np.interp(-xs, -b[x], b[y])
        out = max(out, abs(yb - ya) / abs(ya))
    return out
