"""The OpenSees cross-check of the Li et al. (2021) §5.1 elasto-plastic strip,
tests/data/refs/plastic_cantilever_crosscheck.csv, computed by OpenSees (openseespy 3.7.1.2)
in the peers' virtual environment (`scripts/bench peers` makes .venv-peers; OpenSees is not a
project dependency):

    .venv-peers/bin/python scripts/ref_opensees_plastic_cantilever.py           # writes the table
    .venv-peers/bin/python scripts/ref_opensees_plastic_cantilever.py --check   # compares, writes nothing

The strip l = 10, w = 1, h = 0.1, E = 1.2e7, ν = 0.3, σ_Y = 2.4e4, linear isotropic hardening
K = 1.2e4 (tests/data/refs/plastic_cantilever.md), clamped at x = 0: 30 x 1 four-node shells,
either ASDShellQ4 (corotational) or ShellNLDKGQ (geometrically nonlinear DKGQ), each with a
LayeredShell section of N equal layers (the midpoint rule through the thickness, not Gauss)
of J2PlateFibre (OpenSees' plane-stress J2 plate fibre, isotropic hardening K, no kinematic).
The two tip corners are tied in z (equalDOF) and pulled by equal reference forces; the tip is
driven by DisplacementControl to w = 4 in 20 equal steps (test NormDispIncr 1e-8, Newton),
and F is the load factor: the total tip force of both corners.

Two spellings that fail in OpenSees 3.7.1.2 and are not used for that reason (measured): the
tip displacement imposed by `sp` in a load pattern (with `LoadControl`) diverges in the first
step with either plastic material (not with elastic layers): the reaction path is not
available that way; J2Plasticity wrapped in PlateFiber gives the same path as J2PlateFibre
within 1e-6 of the force under DisplacementControl.  Another discretisation: agreement with ours to a few
percent is expected (tests/test_plastic_strip.py), not equality.
"""
import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "tests" / "data" / "refs" / "plastic_cantilever_crosscheck.csv"
LENGTH, WIDTH, THICKNESS = 10.0, 1.0, 0.1
E, NU, YIELD_STRESS, HARDENING = 1.2e7, 0.3, 2.4e4, 1.2e4
ELEMENTS, STEPS, TIP = 30, 20, 4.0
COLUMNS = (("ASDShellQ4", 7), ("ASDShellQ4", 9), ("ASDShellQ4", 21), ("ShellNLDKGQ", 7))
SOURCE = ("# source: cross-check run of OpenSees 3.7.1.2 (openseespy) on the Li et al. 2021 Sec. 5.1 strip, "
          "made by scripts/ref_opensees_plastic_cantilever.py: 30x1 ASDShellQ4 corotational and ShellNLDKGQ "
          "elements, LayeredShell sections of N equal layers (midpoint rule, NOT Gauss) of J2PlateFibre; tip "
          "corners driven together in 20 displacement-controlled steps; F = total tip force (both corners). "
          "Another discretisation: agreement to a few percent is expected, not equality.")


def tip_forces(element: str, layers: int) -> list[float]:
    """The total tip force after each of the STEPS displacement steps."""
    import openseespy.opensees as ops

    def node(i: int, j: int) -> int:
        return j * (ELEMENTS + 1) + i + 1

    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    for j in range(2):
        for i in range(ELEMENTS + 1):
            ops.node(node(i, j), LENGTH * i / ELEMENTS, WIDTH * j, 0.0)
            if i == 0:
                ops.fix(node(i, j), 1, 1, 1, 1, 1, 1)
    ops.nDMaterial("J2PlateFibre", 1, E, NU, YIELD_STRESS, HARDENING, 0.0)
    ops.section("LayeredShell", 1, layers, *[v for _ in range(layers) for v in (1, THICKNESS / layers)])
    options = ["-corotational"] if element == "ASDShellQ4" else []
    for i in range(ELEMENTS):
        ops.element(element, i + 1, node(i, 0), node(i + 1, 0), node(i + 1, 1), node(i, 1), 1, *options)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    for j in range(2):
        ops.load(node(ELEMENTS, j), 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)     # F = the load factor
    ops.equalDOF(node(ELEMENTS, 0), node(ELEMENTS, 1), 3)
    ops.system("UmfPack")
    ops.numberer("RCM")
    ops.constraints("Transformation")
    ops.test("NormDispIncr", 1e-8, 100, 0)
    ops.algorithm("Newton")
    ops.integrator("DisplacementControl", node(ELEMENTS, 0), 3, TIP / STEPS)
    ops.analysis("Static")
    forces = []
    for step in range(STEPS):
        if ops.analyze(1) != 0:
            raise SystemExit(f"OpenSees did not converge: {element}, {layers} layers, step {step + 1}")
        forces.append(ops.getLoadFactor(1))
    ops.wipe()
    return forces


def rows() -> list[list[float]]:
    columns = [tip_forces(element, layers) for element, layers in COLUMNS]
    out = [[0.0] * (1 + len(COLUMNS))]
    for step in range(STEPS):
        out.append([TIP * (step + 1) / STEPS] + [c[step] for c in columns])
    return out


def committed() -> list[list[float]]:
    lines = [ln for ln in TABLE.read_text().splitlines() if ln and not ln.startswith("#")]
    return [[float(v) for v in ln.split(",")] for ln in lines[1:]]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare with the committed table, write nothing")
    args = parser.parse_args()
    computed = rows()
    if args.check:
        old = committed()
        worst = max(abs(a - b) for r, s in zip(computed, old) for a, b in zip(r[1:], s[1:]))
        print(f"largest difference from {TABLE.relative_to(ROOT)}: {worst:.3g} (of forces up to "
              f"{max(max(r[1:]) for r in old):.3g})")
        sys.exit(0 if worst < 1e-6 else 1)   # the table prints six decimals
    header = "w_tip," + ",".join(f"F_{element}_{layers}layers" for element, layers in COLUMNS)
    body = "\n".join(f"{r[0]:.4f}," + ",".join(f"{v:.6f}" for v in r[1:]) for r in computed)
    TABLE.write_text(f"{SOURCE}\n{header}\n{body}\n")
    print(f"wrote {TABLE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
