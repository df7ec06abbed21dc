"""The simply supported plate of runs/plate_modes_simply_supported.toml with OpenSees' thin
shell ShellDKGQ (openseespy 3.7.1.2): its first ten natural frequencies by `eigen`; run by
`scripts/bench eigen` in the peers' venv (OpenSees is not a project dependency), one thread.

The plate 1 × 0.8, h = 0.01, E = 2.1e11, ν = 0.3, ρ = 7800; N × N four-node elements (six
dofs per node); the edges held in x, y and z with the rotations free (as the scene holds its
edges' positions, the slopes across free); section ElasticMembranePlateSection (membrane
and Kirchhoff bending stiffness, mass ρh per area, lumped at the nodes: OpenSees' shells
have no rotational inertia, which the thin plate's frequencies do not need). The eigen
solver SOLVER (default -genBandArpack: ARPACK on OpenSees' banded factorisation, the solver
OpenSees' `eigen` takes by default). Prints one JSON line: ω of the ten, the times of the
import, the model's set-up and `eigen`, and the number of dofs.

usage: OMP_NUM_THREADS=1 python peer_opensees_plate_modes.py N [ELEMENT] [SOLVER]
"""
import json
import math
import sys
import time

start = time.perf_counter()
import openseespy.opensees as ops  # noqa: E402  (the import is timed)

n = int(sys.argv[1])
element = sys.argv[2] if len(sys.argv) > 2 else "ShellDKGQ"
solver = sys.argv[3] if len(sys.argv) > 3 else "-genBandArpack"
a, b, h, E, nu, rho = 1.0, 0.8, 0.01, 2.1e11, 0.3, 7800.0
imported = time.perf_counter()


def tag(i, j):
    return j * (n + 1) + i + 1


ops.wipe()
ops.model("basic", "-ndm", 3, "-ndf", 6)
for j in range(n + 1):
    for i in range(n + 1):
        ops.node(tag(i, j), a * i / n, b * j / n, 0.0)
        if i in (0, n) or j in (0, n):
            ops.fix(tag(i, j), 1, 1, 1, 0, 0, 0)
ops.section("ElasticMembranePlateSection", 1, E, nu, h, rho)
for j in range(n):
    for i in range(n):
        ops.element(element, j * n + i + 1, tag(i, j), tag(i + 1, j), tag(i + 1, j + 1), tag(i, j + 1), 1)
built = time.perf_counter()
eigenvalues = ops.eigen(solver, 10)
solved = time.perf_counter()
print(json.dumps({"omega": [math.sqrt(x) for x in eigenvalues], "import_s": imported - start,
                  "model_s": built - imported, "eigen_s": solved - built, "dofs": 6 * (n + 1) ** 2}))
