"""A whole-matrix sparse LU on every rank, for the small saddle-point systems of dynamics.

At the sizes of the paper's dynamics (10³ coordinates: §5.4's plate 1089, §5.5's arms and cube
1902) a modified-Newton step solves with a kept factorisation one to four times and factors
once every few steps, and MUMPS' fixed cost per solve dominates (§5.5 on 2 ranks: 0.82 ms per
MatSolve of MUMPS, 0.2-0.3 ms here; bench/saddle.md has the steps side by side).  This
preconditioner (PETSc's PCPYTHON, so that KSP, -ksp_view and -log_view see it; `-pc_type lu`
or any other -pc_ option replaces it) gathers the assembled matrix onto every rank in its
elimination order, factors it there by PETSc's own sparse LU, and solves redundantly: each
rank holds the same factor, so 1 and 2 ranks solve identically.  The pattern is gathered
once; a rebuild gathers only the values (one Allgatherv of the owned rows' nonzeros, in the
order of the pattern) into the permuted matrix's COO slots (the same pattern: one symbolic
factorisation per run).  PETSc's MatCreateSubMatrices did the same gather in 2.4 ms of a
§5.5 rebuild's 8.8 on 2 ranks (cProfile of 300 late steps), most of it index work that the
fixed pattern makes once.

PETSc's LU does not pivot, and a saddle point has a zero block.  Each row with a zero
diagonal (a multiplier) is therefore eliminated right after the last coordinate it couples
to: its pivot is then a Schur complement, -c²φᵀ(sK)⁻¹φ over the coordinates eliminated so
far, negative where the structural block is positive definite (the scaled mass makes it so
at the time steps of dynamics; Li et al. Eq. 92).  The coordinates follow reverse
Cuthill-McKee or nested dissection, of the coordinates' block or of the whole graph (where
the joints tie the bodies together), whichever factor has the fewest entries (a solve's
cost): RCM of the whole graph on §5.5's long arms (226 against 324 thousand for nested
dissection), nested dissection on §5.4's square plate (207 against 255).  If a factorisation
fails all the same (a zero pivot), the preconditioner falls back to MUMPS' pivoting LU on the
distributed matrix for the rest of the run.
"""
from typing import Any, Callable, Optional, cast

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from .reuse import Work

__all__ = ["GatheredMatrix", "ORDERINGS", "SEQUENTIAL_LU_UNKNOWNS", "SequentialLU", "ZeroPivot",
           "take_fallback_notice", "tell_fallback"]

# the default for dynamics up to this many coordinates: on square plates MUMPS' distributed LU
# catches up there (bench/saddle.md: §5.4's plate 10x10, 1089, and 12x12, 1521, faster by
# PETSc's LU, 14x14, 2025, even; the long arms of §5.5, 1902, gain the most)
SEQUENTIAL_LU_UNKNOWNS = 2000
ORDERINGS = ("rcm", "nd")


class ZeroPivot(ArithmeticError):
    pass


class SequentialLU:
    """PCPYTHON context: pc.setType("python"); pc.setPythonContext(SequentialLU())."""

    def __init__(self) -> None:
        self.whole: Optional[GatheredMatrix] = None   # the distributed matrix's pattern on every rank
        self.permuted: Optional[PETSc.Mat] = None     # the assembled matrix gathered onto this rank, in elimination order
        self.factor: Optional[PETSc.KSP] = None       # a sequential KSP holding its LU
        self.factor_matrix: Optional[PETSc.Mat] = None
        self.order: Optional[PETSc.IS] = None         # the elimination order
        self.permutation = np.zeros(0, dtype=PETSc.IntType)
        self.ordering = ""          # its name, for view()
        self.fill: dict[str, float] = {}              # factor entries per ordering tried
        self.fallback: Optional[PETSc.KSP] = None     # a MUMPS KSP once a factorisation failed
        self.fallback_reason: Optional[str] = None    # why (the run's log and run.json say it: take_fallback_notice)
        self.fallback_told = False
        self.to_all: Optional[PETSc.Scatter] = None   # the scatter of the whole right-hand side to every rank (ranks > 1)
        self.x_all: Optional[PETSc.Vec] = None
        self.b_perm: Optional[PETSc.Vec] = None       # work vectors (_buffers)
        self.y_perm: Optional[PETSc.Vec] = None
        self._x_all: np.ndarray = np.zeros(0)      # the arrays of those vectors
        self._b_perm: np.ndarray = np.zeros(0)
        self._y_perm: np.ndarray = np.zeros(0)
        self._y_all: np.ndarray = np.zeros(0)

    # ---------------------------------------------------------------- PCPYTHON interface
    def setUp(self, pc: PETSc.PC) -> None:
        A = pc.getOperators()[0]
        if self.fallback is not None:
            self.fallback.setOperators(A)
            return
        try:
            values = self.whole.gather(A) if self.whole is not None else None
            if values is None:
                # first call (or a pattern that changed): the pattern gathered, the orderings tried
                self.whole = GatheredMatrix(A)
                self.order, self.permuted, self.factor = self._best_order(self.whole)
                self.permutation = self.order.getIndices().copy()
            else:
                # a rebuild: the same pattern, the LU's symbolic phase kept
                assert self.permuted is not None and self.factor is not None      # (made at the first call)
                self.permuted.setValuesCOO(values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
                self.permuted.assemble()
                self.factor.setOperators(self.permuted)
                self._set_up(self.factor)
            self.factor_matrix = self.factor.getPC().getFactorMatrix()
        except (ZeroPivot, PETSc.Error) as err:
            # a zero pivot all the same: MUMPS' pivoting LU from here on
            message = str(err).strip()
            self.fallback_reason = message.splitlines()[0] if message else type(err).__name__
            self._fall_back(A)

    def apply(self, pc: PETSc.PC, x: PETSc.Vec, y: PETSc.Vec) -> None:
        if self.fallback is not None:
            self.fallback.solve(x, y)
            return
        if self.b_perm is None:
            self._buffers(x)
        if self.to_all is not None:
            assert self.x_all is not None
            self.to_all.scatter(x, self.x_all, addv=PETSc.InsertMode.INSERT_VALUES,
                                mode=PETSc.ScatterMode.FORWARD)
            x_all = self._x_all
        else:
            x_all = x.getArray(readonly=True)
        assert self.factor_matrix is not None and self.b_perm is not None and self.y_perm is not None
        np.take(x_all, self.permutation, out=self._b_perm)
        self.factor_matrix.solve(self.b_perm, self.y_perm)
        self._y_all[self.permutation] = self._y_perm
        lo, hi = y.getOwnershipRange()
        y.getArray()[:] = self._y_all[lo:hi]

    def _buffers(self, x: PETSc.Vec) -> None:
        """Work vectors of the whole system on this rank, made once (no allocation per solve)."""
        n = x.getSize()
        if x.getComm().getSize() > 1:
            self.to_all, self.x_all = PETSc.Scatter.toAll(x)
            self._x_all = self.x_all.getArray()
        self.b_perm, self.y_perm = (PETSc.Vec().createSeq(n, comm=PETSc.COMM_SELF) for _ in range(2))
        self._b_perm, self._y_perm = self.b_perm.getArray(), self.y_perm.getArray()
        self._y_all = np.empty(n)

    def view(self, pc: PETSc.PC, viewer: PETSc.Viewer) -> None:
        if self.fallback is not None:
            viewer.printfASCII(f"  SequentialLU: fell back to MUMPS LU ({self.fallback_reason})\n")
            return
        fill = ", ".join(f"{k} {v:.0f}" for k, v in self.fill.items())
        viewer.printfASCII(f"  SequentialLU: PETSc's LU of the whole matrix on every rank, in {self.ordering} "
                           f"order (factor entries: {fill})\n")

    # ---------------------------------------------------------------- helpers
    def _best_order(self, whole: "GatheredMatrix") -> tuple[PETSc.IS, PETSc.Mat, PETSc.KSP]:
        """(order, the matrix gathered in it, its LU) of the elimination order whose factor has
        the fewest entries (module docstring); every rank tries the same candidates."""
        S = whole.matrix(np.arange(whole.n, dtype=PETSc.IntType))
        is_coordinate = S.getDiagonal().getArray(readonly=True) != 0.0
        zero = np.flatnonzero(~is_coordinate).astype(PETSc.IntType)
        coords = np.flatnonzero(is_coordinate).astype(PETSc.IntType)
        block = PETSc.IS().createGeneral(coords, comm=PETSc.COMM_SELF)  # type: ignore[arg-type]  # (an array)
        sub = S.createSubMatrix(block, block)
        best: Optional[tuple[float, str, PETSc.IS, PETSc.Mat, Optional[PETSc.KSP]]] = None
        for name in ORDERINGS:
            # the ordering of the coordinates' block alone, or of the whole graph (where the
            # joints tie the bodies' blocks together) with the zero-diagonal rows taken out
            kind = cast(PETSc.Mat.OrderingType, name)      # (a name; the stub asks its class)
            whole_order = S.getOrdering(kind)[0].getIndices()
            for graph, ordered in (("coordinates", coords[sub.getOrdering(kind)[0].getIndices()]),
                                   ("whole matrix", whole_order[is_coordinate[whole_order]])):
                order = self._after_coordinates(S, ordered, zero).astype(PETSc.IntType)
                permuted = whole.matrix(order)
                try:
                    factor = self._lu(permuted)
                except ZeroPivot:
                    factor = None
                entries = float(factor.getPC().getFactorMatrix().getInfo()["nz_used"]) if factor else np.inf
                label = f"{name} of the {graph}"
                self.fill[label] = entries
                if best is None or entries < best[0]:
                    best = (entries, label, PETSc.IS().createGeneral(order, comm=PETSc.COMM_SELF),  # type: ignore[arg-type]
                            permuted, factor)
        if best is None or best[4] is None or not np.isfinite(best[0]):
            raise ZeroPivot("a zero pivot in every ordering")
        self.ordering = best[1]
        return best[2], best[3], best[4]

    @staticmethod
    def _after_coordinates(S: PETSc.Mat, ordered: np.ndarray, zero: np.ndarray) -> np.ndarray:
        """Each zero-diagonal row placed right after the last of the coordinates it couples
        to: its pivot is then the (negative) Schur complement of those coordinates' block,
        nonzero without pivoting, with less fill than all of them at the end."""
        position = np.full(S.getSize()[0], -1.0)
        position[ordered] = np.arange(ordered.size)
        keys = np.empty(zero.size)
        for k, row in enumerate(zero):
            cols, _ = S.getRow(int(row))
            coupled = position[cols]
            keys[k] = coupled.max() + 0.5 if coupled.size else ordered.size
        merged = np.concatenate([ordered, zero])
        return merged[np.argsort(np.concatenate([np.arange(ordered.size, dtype=float), keys]), kind="stable")]

    @classmethod
    def _lu(cls, permuted: PETSc.Mat) -> PETSc.KSP:
        """A sequential KSP holding PETSc's LU of the matrix as ordered (natural order)."""
        ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("petsc")
        pc.setFactorOrdering("natural")
        ksp.setOperators(permuted)
        cls._set_up(ksp)
        return ksp

    @staticmethod
    def _set_up(ksp: PETSc.KSP) -> None:
        pc = ksp.getPC()
        pc.setUp()
        if pc.getFailedReason() != 0:
            # PETSc records a zero pivot as the factorisation's failure (no exception)
            raise ZeroPivot(f"PETSc's LU failed (PC failed reason {pc.getFailedReason()})")

    def _fall_back(self, A: PETSc.Mat) -> None:
        ksp = PETSc.KSP().create(comm=A.getComm())
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.getPC().setFactorSolverType("mumps")
        ksp.setOperators(A)
        self.fallback = ksp
        self.factor = None


def take_fallback_notice(ksp: PETSc.KSP) -> Optional[str]:
    """Once per run, the reason a KSP's SequentialLU gave up its own factorisation for MUMPS'
    (a zero pivot); else None.  The dynamics drivers log it and count it in run.json's work:
    a run does not change its linear solver silently."""
    pc = ksp.getPC()
    if pc.getType() != PETSc.PC.Type.PYTHON:
        return None
    context = pc.getPythonContext()
    if not isinstance(context, SequentialLU) or context.fallback_reason is None or context.fallback_told:
        return None
    context.fallback_told = True
    return context.fallback_reason


def tell_fallback(ksp: PETSc.KSP, t: float, work: Work, log: Callable[..., None]) -> None:
    """The dynamics drivers' telling of take_fallback_notice: counted in work (a reuse.Work)
    and logged with the time t it happened at."""
    reason = take_fallback_notice(ksp)
    if reason is not None:
        work.solver_fallbacks += 1
        log(f"t = {t:.6g}: the dynamics' own LU (sequential_lu.py) failed ({reason}); MUMPS' pivoting LU from here on")


class GatheredMatrix:
    """A distributed AIJ matrix's nonzeros on every rank: the pattern (global rows and columns
    of the owned rows' entries, rank after rank) gathered once, the values at each gather()
    by one Allgatherv in the same order.  matrix(order) builds the sequential matrix
    P[i, j] = A[order[i], order[j]] on COO slots in that order, so that a rebuild is
    P.setValuesCOO(gather(A))."""

    def __init__(self, A: PETSc.Mat) -> None:
        indptr, cols, values = A.getValuesCSR()
        lo, hi = A.getOwnershipRange()
        rows = np.repeat(np.arange(lo, hi, dtype=PETSc.IntType), np.diff(indptr))
        self.n = A.getSize()[0]
        self.local = values.size
        comm = A.getComm()
        self.mpi: Optional[Any] = comm.tompi4py() if comm.getSize() > 1 else None
        if self.mpi is None:
            self.rows, self.cols, self.values = rows, cols.astype(PETSc.IntType), values.copy()
            return
        counts = np.array(self.mpi.allgather(values.size))
        self.layout = (counts, np.concatenate([[0], np.cumsum(counts[:-1])]))
        self.rows, self.cols = (np.empty(counts.sum(), dtype=PETSc.IntType) for _ in range(2))
        self.values = np.empty(counts.sum())
        self.mpi.Allgatherv(rows, [self.rows, self.layout])
        self.mpi.Allgatherv(cols.astype(PETSc.IntType), [self.cols, self.layout])
        self.mpi.Allgatherv(values, [self.values, self.layout])

    def gather(self, A: PETSc.Mat) -> Optional[np.ndarray]:
        """The values in the pattern's order, or None if A's pattern is not the one gathered
        (a matrix of another size or number of nonzeros: the caller starts afresh)."""
        _, _, values = A.getValuesCSR()
        same = A.getSize()[0] == self.n and values.size == self.local
        if self.mpi is None:
            if not same:
                return None
            self.values[:] = values
            return self.values
        # decided together: a rank that starts afresh alone would wait in another collective
        if not self.mpi.allreduce(same, op=MPI.LAND):
            return None
        self.mpi.Allgatherv(values, [self.values, self.layout])
        return self.values

    def matrix(self, order: np.ndarray) -> PETSc.Mat:
        """The sequential matrix in elimination order `order` (its rows and columns A's
        order[0], order[1], ...), filled with the last gathered values."""
        position = np.empty(self.n, dtype=PETSc.IntType)
        position[order] = np.arange(self.n, dtype=PETSc.IntType)
        P = PETSc.Mat().createAIJ((self.n, self.n), comm=PETSc.COMM_SELF)
        P.setPreallocationCOO(position[self.rows], position[self.cols])
        P.setValuesCOO(self.values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
        P.assemble()
        return P
