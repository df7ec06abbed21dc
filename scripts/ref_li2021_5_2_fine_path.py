"""The reference path of the §5.2 test: the pinched cylinder (runs/li2021_5_2_pinched_cylinder.toml,
16x16, exact return, 2 ranks) stepped finely, independent of the default's accuracy bounds.

    .venv/bin/python scripts/ref_li2021_5_2_fine_path.py            # writes the reference table
    .venv/bin/python scripts/ref_li2021_5_2_fine_path.py --check    # the default and each bound off against it

The reference is the same scene with every increment at most Δl = 1 (the sweep's fine step,
bench/paths.md) and both accuracy bounds off (analysis.max_plastic_increment = 0,
analysis.max_dissipation_share = 0): its path does not depend on the bounds the test is about.
It is written to tests/data/refs/li2021_5_2_16x16_fine_path.csv: w (the load point's
deflection, mm) and P (the full pinching load, N) at every increment, with a source line.
`--check` runs the scene as it is, with the dissipation-share bound off and with the
plastic-strain bound off, and prints each path's largest relative load error at the deflection
stations against the reference: what tests/test_arclength_scenes.py's tolerance rests on
(the default must pass it, each bound off must not)."""
import argparse
import datetime
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "runs" / "li2021_5_2_pinched_cylinder.toml"
TABLE = ROOT / "tests" / "data" / "refs" / "li2021_5_2_16x16_fine_path.csv"
FINE = ["analysis.max_arc_length=1.0", "analysis.initial_load_factor=2.0", "analysis.max_steps=8000",
        "analysis.max_plastic_increment=0", "analysis.max_dissipation_share=0"]
STATIONS = (50.0, 100.0, 150.0, 200.0, 250.0, 299.0)
VARIANTS = {"default (both bounds)": [], "dissipation-share bound off": ["analysis.max_dissipation_share=0"],
            "plastic-strain bound off": ["analysis.max_plastic_increment=0"]}


def run(out: Path, sets: list[str]) -> dict[str, np.ndarray]:
    cmd = ["mpirun", "-n", "2", sys.executable, "-m", "ancf_petsc.cli", "run", str(SCENE), "--out", str(out),
           "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True, cwd=ROOT)
    data = np.genfromtxt(out / "history.csv", delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}


def first_crossing(x: np.ndarray, y: np.ndarray, target: float) -> float:
    """y where x first reaches target (linear between the increments around it)."""
    k = int(np.flatnonzero(x >= target)[0])
    if k == 0:
        return float(y[0] * target / x[0])
    return float(y[k - 1] + (y[k] - y[k - 1]) * (target - x[k - 1]) / (x[k] - x[k - 1]))


def station_errors(w: np.ndarray, P: np.ndarray, w_ref: np.ndarray, P_ref: np.ndarray) -> np.ndarray:
    """P / P_ref - 1 at each deflection station (P at the first crossing of each)."""
    ours = np.array([first_crossing(w, P, t) for t in STATIONS])
    ref = np.array([first_crossing(w_ref, P_ref, t) for t in STATIONS])
    return ours / ref - 1


def write_reference(tmp: Path) -> None:
    h = run(tmp / "fine", FINE)
    w, P = -h["wA"], h["load_factor"]
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    with open(TABLE, "w") as f:
        f.write(f"# source: this project, scripts/ref_li2021_5_2_fine_path.py at {commit}, "
                f"{datetime.date.today()}: runs/li2021_5_2_pinched_cylinder.toml 16x16 with "
                f"{' '.join(FINE)}, 2 ranks; {len(w)} increments\n")
        f.write("w_mm,P_N\n")
        for wi, Pi in zip(w, P):
            f.write(f"{wi:.10g},{Pi:.10g}\n")
    print(f"wrote {TABLE} ({len(w)} increments, w up to {w.max():.1f} mm)")


def check(tmp: Path) -> None:
    ref = np.genfromtxt(TABLE, delimiter=",", skip_header=1, names=True)
    for label, sets in VARIANTS.items():
        h = run(tmp / label.split()[0], sets)
        e = station_errors(-h["wA"], h["load_factor"], ref["w_mm"], ref["P_N"])
        print(f"{label}: {len(h['wA'])} increments; P / P_ref - 1 at w = {', '.join(f'{t:g}' for t in STATIONS)}: "
              f"{', '.join(f'{x:+.5f}' for x in e)}; largest {np.abs(e).max():.5f}")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="run the default and each bound off against the table")
    args = p.parse_args()
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    os.environ.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    with tempfile.TemporaryDirectory() as tmp:
        check(Path(tmp)) if args.check else write_reference(Path(tmp))
