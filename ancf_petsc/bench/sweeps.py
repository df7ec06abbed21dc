"""Sweeps of one scene over variants (the last the reference) and their table rows."""
from pathlib import Path
from typing import Any, Callable, Sequence, Union

from .harness import run, tiny, tiny_subset
from .histories import history_error

__all__ = ["DYN_HEADER", "INTEG_HEADER", "dyn_row", "integ_row", "sweep", "integrator_variants", "integrator_sweep"]


def dyn_row(label: str, h: dict[str, Any], info: dict[str, Any], err: str) -> str:
    t, n = info["timings_s"], max(info["steps"], 1)
    return (f"| {label} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{1e3 * t['assembly'] / n:.2f} | {1e3 * t['linear_solve'] / n:.2f} | {1e3 * t['output'] / n:.2f} | "
            f"{err} |")


def integ_row(label: str, h: dict[str, Any], info: dict[str, Any], err: str) -> str:
    """dyn_row with the run's max constraint residual |Φ(q_{n+1})| in place of the output time."""
    t, n = info["timings_s"], max(info["steps"], 1)
    return (f"| {label} | {info['steps']} | {info['iterations']} | {info['wall_time_s']:.1f} | "
            f"{1e3 * t['assembly'] / n:.2f} | {1e3 * t['linear_solve'] / n:.2f} | {h['constraints'].max():.1e} | "
            f"{err} |")


DYN_HEADER = ["| run | steps | iterations | wall [s] | assembly / step [ms] | linear solve / step [ms] | "
              "output / step [ms] | error |", "|---|---|---|---|---|---|---|---|"]


def sweep(scene: Union[str, Path], tmp: Path, tag: str, variants: Sequence[tuple[str, Sequence[str]]], probe: str,
          extra: Sequence[str] = (), ranks: int = 2, row: Callable[..., str] = dyn_row,
          error_format: str = "{:.5f}") -> list[str]:
    """Run `scene` once per (label, [--set ...]) in variants; the last is the reference.
    Returns table rows (row(label, history, run.json, error)) with the error of `probe`
    against it."""
    variants = tiny_subset(variants)
    runs = [(label, *run(scene, tmp / f"{tag}{k}", list(sets) + list(extra), ranks=ranks))
            for k, (label, sets) in enumerate(variants)]
    ref = runs[-1][1]
    return [row(label, h, info, "reference" if k == len(runs) - 1
                else error_format.format(history_error(h, ref, probe)))
            for k, (label, h, info) in enumerate(runs)]


def integrator_variants(dts: Sequence[float], ref_dt: float) -> list[tuple[str, list[str]]]:
    """Both integrators at each dt, then our run at ref_dt (the reference), as sweep variants
    (in the tiny setting at the first dt only)."""
    dts = dts[:1] if tiny() else dts
    variants = [(f"{integ}, dt {dt:g}", [f"analysis.dt={dt}", f'analysis.integrator="{integ}"'])
                for integ in ("generalized-alpha", "alpha2") for dt in dts]
    return variants + [(f"generalized-alpha, dt {ref_dt:g}", [f"analysis.dt={ref_dt}"])]


INTEG_HEADER = ["| run | steps | iterations | wall [s] | assembly / step [ms] | linear solve / step [ms] | "
                "max constraint residual | error |", "|---|---|---|---|---|---|---|---|"]


def integrator_sweep(scene: Union[str, Path], tmp: Path, tag: str, dts: Sequence[float], ref_dt: float, probe: str,
                     extra: Sequence[str] = (), ranks: int = 2) -> list[str]:
    """Both integrators at each dt (same scene, ρ∞ of the scene), against our run at ref_dt,
    with the max constraint residual |Φ(q_{n+1})| of each run beside its error."""
    return sweep(scene, tmp, tag, integrator_variants(dts, ref_dt), probe, extra, ranks=ranks,
                  row=integ_row, error_format="{:.2e}")
