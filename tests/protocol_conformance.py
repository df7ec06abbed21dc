"""Which classes implement which solver interface (ancf_petsc/solvers/problem.py), stated so
that mypy checks it (scripts/test runs mypy on this file with the package): an assignment
to a Protocol-typed name fails the check when the class lacks a member or has one of
another signature.  tests/test_architecture.py asserts the same members at run time."""
from ancf_petsc.assembly.assembler import Assembler
from ancf_petsc.assembly.measures import Measures
from ancf_petsc.solvers.problem import (ArcLengthProblem, DynamicAssembly, NoPathMeasures, PathMeasures,
                                        StaticProblem)
from test_arclength import SeriesModel


def the_assembler_implements_every_problem_interface(assembler: Assembler) -> None:
    static: StaticProblem = assembler
    arc: ArcLengthProblem = assembler
    dynamic: DynamicAssembly = assembler
    del static, arc, dynamic


def an_assemblers_measures_are_path_measures(measures: Measures) -> None:
    path: PathMeasures = measures
    del path


def the_analytic_models_are_arc_length_problems(model: SeriesModel) -> None:
    arc: ArcLengthProblem = model
    del arc


def no_measures_are_path_measures(none: NoPathMeasures) -> None:
    measures: PathMeasures = none
    del measures
