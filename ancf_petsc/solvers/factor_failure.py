"""A direct solver's factorisation that failed for want of memory, read and said as such.

A failed factorisation reaches the solvers as a KSP that diverged (DIVERGED_PC_FAILED, or
PETSc's MatFactorError on the PC), which a step's cut-back cannot mend when the cause is
memory: a smaller step factors the same matrix.  MUMPS says what happened in INFOG(1)
(MUMPS 5 users' guide, "Error diagnostics"): −8 and −9 the integer and real workspaces it
reserved from its analysis' estimate were too small (for −9 INFOG(2) is what it lacked, in
entries, ×10⁶ when negative; the mend is more relaxation, ICNTL(14) percent), −13 an
allocation failed (INFOG(2): the entries asked for, ×10⁶ when negative: the memory is not
there), −19 the cap ICNTL(23) MB per process is below what it needs (INFOG(2) quoted as is).  INFOG(16) is its estimate of the
largest memory per process (MB) from the analysis, INFOG(17) the sum over them.
"""
from typing import Any, Optional

from petsc4py import PETSc

from .records import AnalysisFailure

__all__ = ["MEMORY_CODES", "OutOfMemory", "memory_failure"]

# INFOG(1) of MUMPS' failures for want of memory
MEMORY_CODES = {-8: "its integer workspace was too small", -9: "its real workspace was too small",
                -13: "an allocation of its workspace failed", -19: "the memory cap ICNTL(23) is below what it needs"}


class OutOfMemory(AnalysisFailure):
    """A factorisation that failed for want of memory: the run stops (exit 3), not cut back."""


def _entries(info2: int) -> int:
    """INFOG(2) of a memory failure as a count of entries (negative: millions)."""
    return -info2 * 1_000_000 if info2 < 0 else info2


def memory_failure(ksp: PETSc.KSP) -> Optional[str]:
    """What a diverged KSP's factorisation lacked, as the message of OutOfMemory, or None when
    its failure is not one of memory (or its PC is no MUMPS factorisation).  Collective."""
    pc = ksp.getPC()
    if pc.getType() not in (PETSc.PC.Type.LU, PETSc.PC.Type.CHOLESKY):
        return None
    try:
        if pc.getFactorSolverType() != "mumps":
            return None
        factor: Any = pc.getFactorMatrix()
        code, info2 = int(factor.getMumpsInfog(1)), int(factor.getMumpsInfog(2))
        estimate_mb, total_mb = int(factor.getMumpsInfog(16)), int(factor.getMumpsInfog(17))
    except PETSc.Error:
        return None
    if code not in MEMORY_CODES:
        return None
    ranks = ksp.getComm().getSize()
    lacked = _entries(info2)
    # −9: the real entries it lacked, −13: those it asked for (8 bytes each); otherwise INFOG(2) as given
    size = (f"{lacked * 8 / 2**20:.4g} MiB {'more' if code == -9 else 'asked for'}" if code in (-9, -13)
            else f"INFOG(2) = {info2}")
    return (f"the direct solver (MUMPS) ran out of memory factoring the {ksp.getOperators()[0].getSize()[0]}-row "
            f"matrix: INFOG(1) = {code}, {MEMORY_CODES[code]} ({size}; its estimate was {estimate_mb} MB on the "
            f"largest of {ranks} rank{'s' if ranks > 1 else ''}, {total_mb} MB in all): more ranks (each holds a "
            "share), more workspace where the estimate fell short (-mat_mumps_icntl_14 PERCENT, its relaxation of "
            "it), or a smaller model")
