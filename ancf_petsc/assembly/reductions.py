"""MPI reductions of the assembly's quantities (mpi4py's operations, looked up when first
used: after PETSc's own initialisation of MPI)."""

from typing import Any

__all__ = ["mpi_lor", "mpi_max", "mpi_min"]


def mpi_max() -> Any:
    from mpi4py import MPI
    return MPI.MAX


def mpi_min() -> Any:
    from mpi4py import MPI
    return MPI.MIN


def mpi_lor() -> Any:
    from mpi4py import MPI
    return MPI.LOR
