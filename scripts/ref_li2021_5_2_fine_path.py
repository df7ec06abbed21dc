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
import tempfile
from pathlib import Path

import numpy as np

from ancf_petsc.bench.harness import CYLINDER, ROOT, run
from ancf_petsc.bench.sections._pinched import FINE_STEP, STATIONS, loads_at

TABLE = ROOT / "tests" / "data" / "refs" / "li2021_5_2_16x16_fine_path.csv"
# the sweep's fine step (bench/paths.md) with both accuracy bounds off
FINE = [*FINE_STEP, "analysis.max_plastic_increment=0", "analysis.max_dissipation_share=0"]
VARIANTS = {"default (both bounds)": [], "dissipation-share bound off": ["analysis.max_dissipation_share=0"],
            "plastic-strain bound off": ["analysis.max_plastic_increment=0"]}


def write_reference(tmp: Path) -> None:
    h, _ = run(CYLINDER, tmp / "fine", FINE)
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
    table = np.loadtxt(TABLE, delimiter=",", skiprows=2)
    P_ref = loads_at({"wA": -table[:, 0], "load_factor": table[:, 1]}, STATIONS)
    for label, sets in VARIANTS.items():
        h, _ = run(CYLINDER, tmp / label.split()[0], sets)
        e = loads_at(h, STATIONS) / P_ref - 1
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
