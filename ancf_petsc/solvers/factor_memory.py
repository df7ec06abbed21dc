"""A direct factorisation that would not fit, refused before it is attempted (issue 35 item 4).

Past the memory a machine has, MUMPS does not always fail with a code that a run can read
(solvers/factor_failure.py): the kernel's out-of-memory killer ends the process first, and
nothing is written.  So before the first numeric factorisation of a large system (from
CHECK_UNKNOWNS rows), MUMPS' analysis runs on its own (the symbolic factorisation, which the
numeric one repeats) and its estimate of each rank's memory for the in-core factorisation,
INFO(15) in MB, is compared with what the rank may use:

- the node's available memory (MemAvailable of /proc/meminfo, shared among the ranks on the
  node: the ranks of MPI's shared-memory split),
- the process' address-space limit (RLIMIT_AS, `ulimit -v`) less what it maps already,
- MUMPS' own cap ICNTL(23) (MB per process) where it is set (`-mat_mumps_icntl_23`).

A rank over the least of these stops the run (exit 3) with the estimate, the bound and what
to do, before any step.  The estimate is MUMPS' own (its relaxation ICNTL(14) included); the
numeric factorisation may still grow past it with delayed pivots, which factor_failure.py
then reports.
"""
import ctypes
import glob
import os
import resource
import shutil
from typing import Any, Optional

from petsc4py import PETSc

from ..machine import available_memory

__all__ = ["CHECK_UNKNOWNS", "available_mb", "factor_memory_refusal", "in_core_or_out_of_core", "memory_verdict",
           "ooc_directory", "pattern_memory_refusal"]

# below this many rows a factorisation's memory is far below any machine's (MUMPS' estimate
# for the §5.4 plate at 59 058 rows: about 200 MB on one rank): no check, no second analysis
# (measured 0.1 s at 59k rows, 0.2 s at 132k: a few per cent of one step's factorisations)
CHECK_UNKNOWNS = 20_000


def _mapped_mb() -> float:
    """The process' mapped address space (VmSize), MB."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmSize:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def _node_ranks(comm: Any) -> int:
    """How many of comm's ranks share this rank's node (MPI's shared-memory split).  Collective."""
    from mpi4py import MPI
    mpi = comm.tompi4py()
    return int(mpi.Split_type(MPI.COMM_TYPE_SHARED).Get_size()) if mpi.Get_size() > 1 else 1


def available_mb(comm: Any, cap_mb: int = 0, reserve_mb: float = 0.0) -> tuple[float, str]:
    """(the memory this rank may use, MB; what bounds it) from the node's available memory
    shared by its ranks, the address-space limit and MUMPS' cap (the module's docstring),
    the first two less reserve_mb (what the run will still allocate before the factorisation).
    Collective on comm (the node split)."""
    node_ranks = _node_ranks(comm)
    bounds: list[tuple[float, str]] = []
    free = available_memory()
    if free is not None:
        node = free / 2**20
        less = f" less the run's {reserve_mb:.0f} MB still to come" if reserve_mb > 0 else ""
        bounds.append((node / node_ranks - reserve_mb, f"the node's available memory {node:.0f} MB shared by "
                                                       f"{node_ranks} rank{'s' if node_ranks > 1 else ''}{less}"))
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        limit, mapped = soft / 2**20, _mapped_mb()
        bounds.append((limit - mapped - reserve_mb, f"the address-space limit {limit:.0f} MB (ulimit -v) less the "
                                                    f"{mapped:.0f} MB mapped"
                                                    + (f" and the {reserve_mb:.0f} MB still to come"
                                                       if reserve_mb > 0 else "")))
    if cap_mb > 0:
        bounds.append((float(cap_mb), f"MUMPS' cap ICNTL(23) = {cap_mb} MB"))
    return min(bounds) if bounds else (float("inf"), "nothing")


def memory_verdict(estimate_mb: float, available: float, bound: str, rows: int, rank: int, ranks: int,
                   out_of_core: bool = False) -> Optional[str]:
    """The refusal's message where the estimate exceeds what the rank may use, else None
    (out_of_core: the estimate is MUMPS' for its out-of-core factorisation, INFO(17))."""
    if estimate_mb <= available:
        return None
    kind, info, alternative = (("out of core", "INFO(17)", "") if out_of_core else
                               ("", "INFO(15)", ", the factors out of core, on disk (-mat_mumps_icntl_22 1; "
                                "dynamics: analysis.linear_solver = \"auto\" tries it)"))
    return (f"the direct solver (MUMPS{' ' + kind if kind else ''}) would need about {estimate_mb:.0f} MB on rank "
            f"{rank} of {ranks} to factor the {rows}-row matrix (its analysis' estimate, {info}), more than the "
            f"{max(available, 0.0):.0f} MB it may use ({bound}): refused before the factorisation; more ranks on "
            f"more nodes (each holds a share), a smaller model{alternative}, or an iterative solver (dynamics: "
            "analysis.linear_solver = \"iterative\"; -ksp_type / -pc_type)")


def ooc_directory() -> str:
    """Where MUMPS writes out-of-core factors: -mat_mumps_ooc_tmpdir, else the environment's
    MUMPS_OOC_TMPDIR, else /tmp (MUMPS' own order)."""
    given = PETSc.Options().getString("mat_mumps_ooc_tmpdir", "")
    return given or os.environ.get("MUMPS_OOC_TMPDIR", "") or "/tmp"


def _disk_verdict(factor: Any, comm: Any) -> Optional[str]:
    """Out of core: the refusal's message where the factors (INFOG(20) entries, 8 bytes each,
    over all ranks) would not fit the free space of the directory MUMPS writes them to,
    shared by the ranks of the node, else None."""
    entries = float(factor.getMumpsInfog(20))
    entries = -entries * 1e6 if entries < 0 else entries        # (negative: millions)
    node_ranks = _node_ranks(comm)
    need = 8.0 * entries / comm.getSize() / 2**20
    folder = ooc_directory()
    try:
        free = shutil.disk_usage(folder).free / 2**20 / node_ranks
    except OSError as err:
        return f"the direct solver (MUMPS out of core) writes its factors to {folder}, which cannot be used: {err}"
    if need <= free:
        return None
    return (f"the direct solver (MUMPS out of core) would write about {need:.0f} MB of factors per rank to {folder} "
            f"(its analysis' estimate, INFOG(20) entries), more than its {free:.0f} MB free per rank: refused before "
            "the factorisation; another folder (-mat_mumps_ooc_tmpdir DIR), more ranks on more nodes, or an "
            "iterative solver (dynamics: analysis.linear_solver = \"iterative\")")


def _libpetsc() -> Optional[ctypes.CDLL]:
    """PETSc's shared library (petsc4py's), or None where it cannot be loaded."""
    import petsc4py
    found = sorted(glob.glob(os.path.join(petsc4py.get_config()["PETSC_DIR"], "lib", "libpetsc.so.*")))
    try:
        return ctypes.CDLL(found[-1]) if found else None
    except OSError:
        return None


def _analyse(factor: Any, A: PETSc.Mat, cholesky: bool) -> bool:
    """MUMPS' analysis of A into its factor matrix (MatLUFactorSymbolic /
    MatCholeskyFactorSymbolic: petsc4py leaves both unimplemented, so through PETSc's C API);
    False where that cannot be done (the check is then skipped)."""
    lib = _libpetsc()
    if lib is None:
        return False
    info = (ctypes.c_double * 64)()          # MatFactorInfo: 11 reals; room to spare
    lib.MatFactorInfoInitialize.argtypes = [ctypes.c_void_p]
    row_order, col_order = A.getOrdering(PETSc.Mat.OrderingType.NATURAL)  # type: ignore[arg-type]  # (the stub: its enum class; PETSc takes the name)
    if lib.MatFactorInfoInitialize(info) != 0:
        return False
    if cholesky:
        lib.MatCholeskyFactorSymbolic.argtypes = [ctypes.c_void_p] * 4
        code = lib.MatCholeskyFactorSymbolic(factor.handle, A.handle, row_order.handle, info)
    else:
        lib.MatLUFactorSymbolic.argtypes = [ctypes.c_void_p] * 5
        code = lib.MatLUFactorSymbolic(factor.handle, A.handle, row_order.handle, col_order.handle, info)
    return bool(code == 0)


def factor_memory_refusal(ksp: PETSc.KSP, out_of_core: bool = False, reserve_mb: float = 0.0) -> Optional[str]:
    """For a KSP whose operator is assembled and whose PC is a MUMPS LU or Cholesky not set up
    yet: MUMPS' analysis and the verdict (None: it fits, or the system is small, or the PC is
    another).  With the factors out of core (ICNTL(22) = 1: out_of_core, or the options) the
    estimate is INFO(17), and the factors must fit the disk.  reserve_mb: memory the run will
    still allocate before its first factorisation (available_mb).  Collective."""
    A, _ = ksp.getOperators()
    rows = A.getSize()[0]
    if rows < CHECK_UNKNOWNS:
        return None
    pc = ksp.getPC()
    if pc.getType() not in (PETSc.PC.Type.LU, PETSc.PC.Type.CHOLESKY):
        return None
    pc.setFactorSetUpSolverType()
    if pc.getFactorSolverType() != "mumps":
        return None
    factor: Any = pc.getFactorMatrix()
    if out_of_core:
        factor.setMumpsIcntl(22, 1)
    if not _analyse(factor, A, cholesky=pc.getType() == PETSc.PC.Type.CHOLESKY):
        return None
    ooc = int(factor.getMumpsIcntl(22)) == 1
    estimate = float(factor.getMumpsInfo(17 if ooc else 15))
    comm = ksp.getComm()
    available, bound = available_mb(comm, int(factor.getMumpsIcntl(23)), reserve_mb)
    verdict = memory_verdict(estimate, available, bound, rows, comm.getRank(), comm.getSize(), ooc)
    if verdict is None and ooc:
        verdict = _disk_verdict(factor, comm)
    # every rank stops if one must: the first rank's words where it is over, else another's
    mpi = comm.tompi4py()
    messages = mpi.allgather(verdict)
    return next((m for m in messages if m), None)


def in_core_or_out_of_core(ksp: PETSc.KSP, reserve_mb: float = 0.0) -> tuple[Optional[str], Optional[str]]:
    """(refusal, out_of_core) of the factorisation factor_memory_refusal checks: (None, None)
    where it fits in core; (None, why not in core) where only its factors out of core fit
    (ICNTL(22) = 1 is then set on the factor matrix); (the refusal, None) where neither fits,
    the in-core reason then "; out of core: " the out-of-core refusal.  Out of core is not tried
    where -mat_mumps_icntl_22 is given (the first check already read it).  Collective."""
    refusal = factor_memory_refusal(ksp, reserve_mb=reserve_mb)
    if refusal is None or PETSc.Options().hasName("mat_mumps_icntl_22"):
        return refusal, None
    why = refusal.split(": refused")[0]
    out_of_core = factor_memory_refusal(ksp, out_of_core=True, reserve_mb=reserve_mb)
    return (None, why) if out_of_core is None else (f"{why}; out of core: {out_of_core}", None)


def pattern_memory_refusal(A: PETSc.Mat, cholesky: bool, reserve_mb: float = 0.0) -> tuple[Optional[str], Optional[str]]:
    """in_core_or_out_of_core for a MUMPS factorisation of A (LDLᵀ or LU) that no solver has
    asked for yet: analysis.linear_solver = "auto" asks it of dynamics' structural pattern
    (single_run.py) before choosing the solver.  -mat_mumps_* options apply.  Collective."""
    ksp = PETSc.KSP().create(comm=A.getComm())
    try:
        ksp.setOperators(A)
        ksp.setType(PETSc.KSP.Type.PREONLY)
        pc = ksp.getPC()
        pc.setType(PETSc.PC.Type.CHOLESKY if cholesky else PETSc.PC.Type.LU)
        pc.setFactorSolverType("mumps")
        return in_core_or_out_of_core(ksp, reserve_mb)
    finally:
        ksp.destroy()
