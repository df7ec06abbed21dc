"""The §5.2 pinched-cylinder octant with Kratos' MITC4 shell (ShellThickElementCorotational3D4N,
StructuralMechanicsApplication 10.4.4): run by `scripts/bench peers` in a venv of its own
(Kratos is not a project dependency), one thread (OMP_NUM_THREADS=1).

Geometry and mesh as runs/li2021_5_2_pinched_cylinder.toml: R = 300, the octant 0-90 deg from +x
towards +z, axial 0-300 along y, h = 3, E = 3000, nu = 0.3, 16 x 16 elements (17 x 17 nodes, six
dofs each).  Rigid diaphragm at y = 0 (u_x = u_z = θ_y = 0), symmetry at y = 300 (u_y = θ_x =
θ_z = 0), at z = 0 (u_z = θ_x = θ_y = 0) and at x = 0 (u_x = θ_y = θ_z = 0); P/4 at the crown
(x = 0, y = 300) towards -z.  Elastic: Kratos' shells take J2 plasticity only from the
ConstitutiveLawsApplication, which is not among the packages the issue names, so this is the
elastic resultant law the element takes (ReissnerMindlinShellElasticConstitutiveLaw, 8 strains:
membrane, bending, transverse shear).
Load control in STEPS equal steps to P_END, Newton-Raphson with a residual criterion (1e-6
relative), the direct solver SOLVER (Kratos' factory name: sparse_lu, Eigen's SparseLU from
the LinearSolversApplication, the default; skyline_lu_factorization, Kratos' own; the wheel
ships no Pardiso, Cholmod or UMFPACK).  The builder's echo level 1 prints one "Build time" and
one "System solve time" line per linear solve (a factorisation and its solve for a direct
solver): the bench counts and sums them.  Prints one JSON line: wall time of the solution loop,
of the set-up before it, steps, Newton iterations, the crown deflection after each step.

usage: OMP_NUM_THREADS=1 python peer_kratos_cylinder.py P_END STEPS [SOLVER]
"""
import json
import math
import sys
import time

import KratosMultiphysics as KM
import KratosMultiphysics.LinearSolversApplication  # noqa: F401  (registers sparse_lu)
import KratosMultiphysics.StructuralMechanicsApplication as SMA
from KratosMultiphysics.python_linear_solver_factory import ConstructSolver

setup_start = time.perf_counter()
p_end, steps = float(sys.argv[1]), int(sys.argv[2])
solver_type = sys.argv[3] if len(sys.argv) > 3 else "sparse_lu"
R, L, h, E, nu, n = 300.0, 300.0, 3.0, 3000.0, 0.3, 16

model = KM.Model()
mp = model.CreateModelPart("cylinder")
mp.SetBufferSize(2)
mp.ProcessInfo[KM.DOMAIN_SIZE] = 3
for var in (KM.DISPLACEMENT, KM.ROTATION, KM.REACTION, KM.REACTION_MOMENT, KM.VOLUME_ACCELERATION, SMA.POINT_LOAD):
    mp.AddNodalSolutionStepVariable(var)
props = mp.GetProperties()[1]
props.SetValue(KM.YOUNG_MODULUS, E)
props.SetValue(KM.POISSON_RATIO, nu)
props.SetValue(KM.THICKNESS, h)
props.SetValue(KM.DENSITY, 1.0)
props.SetValue(KM.CONSTITUTIVE_LAW, SMA.ReissnerMindlinShellElasticConstitutiveLaw())


def node_id(i, j):          # i along the angle (0 .. n), j along the axis (0 .. n)
    return 1 + i + (n + 1) * j


for j in range(n + 1):
    for i in range(n + 1):
        theta = 0.5 * math.pi * i / n
        mp.CreateNewNode(node_id(i, j), R * math.cos(theta), L * j / n, R * math.sin(theta))
for j in range(n):
    for i in range(n):
        mp.CreateNewElement("ShellThickElementCorotational3D4N", 1 + i + n * j,
                            [node_id(i, j), node_id(i + 1, j), node_id(i + 1, j + 1), node_id(i, j + 1)], props)
pairs = ((KM.DISPLACEMENT_X, KM.REACTION_X), (KM.DISPLACEMENT_Y, KM.REACTION_Y), (KM.DISPLACEMENT_Z, KM.REACTION_Z),
         (KM.ROTATION_X, KM.REACTION_MOMENT_X), (KM.ROTATION_Y, KM.REACTION_MOMENT_Y),
         (KM.ROTATION_Z, KM.REACTION_MOMENT_Z))
for var, reaction in pairs:
    KM.VariableUtils().AddDof(var, reaction, mp)
for node in mp.Nodes:
    i, j = (node.Id - 1) % (n + 1), (node.Id - 1) // (n + 1)
    held = []
    if j == 0:
        held += [KM.DISPLACEMENT_X, KM.DISPLACEMENT_Z, KM.ROTATION_Y]
    if j == n:
        held += [KM.DISPLACEMENT_Y, KM.ROTATION_X, KM.ROTATION_Z]
    if i == 0:
        held += [KM.DISPLACEMENT_Z, KM.ROTATION_X, KM.ROTATION_Y]
    if i == n:
        held += [KM.DISPLACEMENT_X, KM.ROTATION_Y, KM.ROTATION_Z]
    for var in held:
        node.Fix(var)
crown = mp.Nodes[node_id(n, n)]
mp.CreateNewCondition("PointLoadCondition3D1N", 1, [crown.Id], props)

linear_solver = ConstructSolver(KM.Parameters(json.dumps({"solver_type": solver_type})))
builder = KM.ResidualBasedBlockBuilderAndSolver(linear_solver)
scheme = KM.ResidualBasedIncrementalUpdateStaticScheme()
criterion = KM.ResidualCriteria(1e-6, 1e-12)
strategy = KM.ResidualBasedNewtonRaphsonStrategy(mp, scheme, criterion, builder, 30, True, False, True)
strategy.SetEchoLevel(0)
builder.SetEchoLevel(1)          # a "System solve time" line per linear solve (counted by the bench)
strategy.Initialize()
strategy.Check()

iterations, w = 0, []
start = time.perf_counter()
setup = start - setup_start
for step in range(1, steps + 1):
    mp.CloneTimeStep(float(step))
    mp.ProcessInfo[KM.STEP] = step
    crown.SetSolutionStepValue(SMA.POINT_LOAD, 0, [0.0, 0.0, -0.25 * p_end * step / steps])
    strategy.InitializeSolutionStep()
    strategy.Predict()
    converged = strategy.SolveSolutionStep()
    strategy.FinalizeSolutionStep()
    if not converged:
        raise SystemExit(f"Kratos: step {step} did not converge")
    iterations += mp.ProcessInfo[KM.NL_ITERATION_NUMBER]
    w.append(crown.GetSolutionStepValue(KM.DISPLACEMENT_Z))
wall = time.perf_counter() - start
sys.stdout.flush()
print(json.dumps({"wall_s": wall, "setup_s": setup, "solver": solver_type, "steps": steps, "newton_iterations": iterations, "w": w,
                  "unknowns": 6 * mp.NumberOfNodes()}))
