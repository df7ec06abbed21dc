"""Which classes implement which solver interface (ancf_petsc/solvers/problem.py), stated so
that mypy checks it (scripts/test runs mypy on this file with the package): an assignment
to a Protocol-typed name fails the check when the class lacks a member or has one of
another signature.  tests/test_architecture.py asserts the same members at run time."""
from ancf_petsc.assembly.assembler import Assembler
from ancf_petsc.assembly.measures import Measures
from ancf_petsc.io.restart import Checkpoint as CheckpointFile
from ancf_petsc.probes import ProbedProblem
from ancf_petsc.solvers.alpha2 import Alpha2
from ancf_petsc.solvers.arclength import CrisfieldArcLength
from ancf_petsc.solvers.dynamic import GeneralizedAlphaSolver
from ancf_petsc.solvers.newtonal import NewtonAL
from ancf_petsc.solvers.problem import (ArcLengthProblem, Checkpoint, DynamicAssembly, NoPathMeasures, PathMeasures,
                                        Solver, StaticProblem)
from ancf_petsc.solvers.static import StaticNewton
from test_arclength import SeriesModel


def the_assembler_implements_every_problem_interface(assembler: Assembler) -> None:
    static: StaticProblem = assembler
    arc: ArcLengthProblem = assembler
    dynamic: DynamicAssembly = assembler
    probed: ProbedProblem = assembler
    del static, arc, dynamic, probed


def an_assemblers_measures_are_path_measures(measures: Measures) -> None:
    path: PathMeasures = measures
    del path


def the_analytic_models_are_arc_length_problems(model: SeriesModel) -> None:
    arc: ArcLengthProblem = model
    del arc


def no_measures_are_path_measures(none: NoPathMeasures) -> None:
    measures: PathMeasures = none
    del measures


def every_analysis_solver_is_a_solver(static: StaticNewton, arc: CrisfieldArcLength, newtonal: NewtonAL,
                                      ga: GeneralizedAlphaSolver, alpha2: Alpha2) -> None:
    solvers: list[Solver] = [static, arc, newtonal, ga, alpha2]
    del solvers


def a_checkpoint_file_is_what_the_integrators_read(checkpoint: CheckpointFile) -> None:
    read: Checkpoint = checkpoint
    del read
