"""The iteration matrix of constrained dynamics as one PETSc matrix (Li et al. Eq. 92).

    [ s K_q   c Φ_qᵀ ] [Δq]   [-s r ]
    [ c Φ_q     0    ] [Δμ] = [-c Φ ],     Δλ = (c/s) Δμ

K_q = K_t + β' M is the structural block on the assembler's COO pattern (its values are
combined here, no Mat axpy), Φ_q the constant joint Jacobian.  The row scaling s = βh²
(Bottasso, Dopico & Trainelli 2008, as in refs/generalized_alpha.md) removes the 1/h²
growth of the mass block, and c, the mean |diagonal| of s K_q, puts the constraint rows
on the same scale, so that the factorisation's pivoting sees a balanced matrix for any
h.  The multipliers are the last m unknowns, owned by the last rank; with no joints the
system is the structural one.  Solved by the KSP/PC in force (MUMPS LU by default, any
-ksp_/-pc_ option overrides).

With a preconditioner that is not a factorisation of the whole matrix (an iterative solver:
-pc_type bjacobi, gamg, jacobi, sor, asm ...; analysis.linear_solver = "iterative", or "auto"
past the memory of a factorisation, options.linear_solver_defaults) the KSP solves the
structural block A = s K_q alone and the few multipliers are eliminated by their Schur
complement (the range-space method):

    W = A⁻¹ Bᵀ (m solves, once per matrix),  S = B W (m × m, on every rank),
    y = A⁻¹ f,  Δμ = S⁻¹ (B y - g),  Δq = y - W Δμ,

with B = c Φ_q.  B Δq = g then holds to round-off whatever the Krylov tolerance (S is B W
of the same W), so the joints close as with a factorisation, and a Krylov method sees an
operator that is symmetric positive definite where K_q is (CG) instead of an indefinite one.
The matrix A carries the block size 9 of the shell nodes where it can, and the rigid-body
motions as its near null space (near_null_space.py: what -pc_type gamg needs).
"""
from typing import Any, Optional, Union, cast

import numpy as np
from petsc4py import PETSc

from .factor_failure import OutOfMemory, memory_failure
from .factor_memory import in_core_or_out_of_core
from .near_null_space import rigid_motion_space
from .options import SolverOptionError

from .problem import DynamicAssembly
from .reuse import Work

__all__ = ["SaddlePointSystem"]


# preconditioners that take the whole saddle-point matrix (a factorisation, our sequential LU,
# or a fieldsplit the user sets up); any other solves the structural block, the multipliers eliminated
WHOLE_MATRIX_PCS = ("lu", "cholesky", "python", "fieldsplit", "redundant", "svd", "qr")
# the multipliers eliminated cost one solve each per matrix: past this many, a factorisation
# (or a fieldsplit) is the way
MAX_ELIMINATED_MULTIPLIERS = 200


def eliminates_multipliers(pc_type: str) -> bool:
    """Whether a preconditioner of this type gets the structural block (the multipliers
    eliminated) rather than the whole saddle-point matrix."""
    return pc_type not in WHOLE_MATRIX_PCS


class SaddlePointSystem:
    def __init__(self, assembler: DynamicAssembly, joints: Any, whole_matrix: bool = False,
                 work: Optional[Work] = None):
        """whole_matrix: the augmented matrix whatever the preconditioner (TSALPHA2's
        SNES takes it as its Jacobian); work: counts the Krylov solves and iterations."""
        self.asm = assembler
        self.work = work if work is not None else Work()
        self.joints = joints
        comm = assembler.comm
        size, rank = comm.getSize(), comm.getRank()
        rows, cols, (nloc, N) = assembler.coo_pattern()
        self.N, self.m = N, joints.count
        self.nloc = nloc
        self._last = rank == size - 1
        self._mpi = comm.tompi4py()
        self._memory_checked = False
        # the preconditioner the options ask for (PETSc's own default where none: ILU, block Jacobi)
        pc_type = PETSc.Options().getString("pc_type", "ilu" if size == 1 else "bjacobi")
        self.eliminated = not whole_matrix and eliminates_multipliers(pc_type)
        if self.eliminated and self.m > MAX_ELIMINATED_MULTIPLIERS:
            raise SolverOptionError(
                f"-pc_type {pc_type}: the iterative solver eliminates the joints' multipliers "
                f"(one solve each per matrix) and this model has {self.m}, more than {MAX_ELIMINATED_MULTIPLIERS}: "
                "a direct solver (analysis.linear_solver = \"direct\", -pc_type lu) or -pc_type fieldsplit")
        jr, jc = joints.coo_entries(N)
        self._nq = rows.size
        self.ksp = PETSc.KSP().create(comm=comm)
        if self.eliminated:
            self._init_structural(rows, cols, jr, jc)
            self.ksp.setFromOptions()
            return
        nloc_aug = nloc + (self.m if self._last else 0)
        if self.m and self._last:
            # the zero block's diagonal, as explicit zeros: a factorisation that does not
            # pivot (sequential_lu.py) needs every diagonal entry in the pattern
            jr = np.concatenate([jr, np.arange(N, N + self.m)])
            jc = np.concatenate([jc, np.arange(N, N + self.m)])
        # the index arrays are PETSc's after this (it may reorder them in place) and not kept:
        # PETSc holds the pattern (at 10⁶ unknowns each array is 0.6 GB on one rank)
        aug_rows = np.concatenate([rows, jr]).astype(PETSc.IntType, copy=False)
        aug_cols = np.concatenate([cols, jc]).astype(PETSc.IntType, copy=False)
        self.A = PETSc.Mat().create(comm=comm)
        self.A.setSizes(((nloc_aug, N + self.m), (nloc_aug, N + self.m)), bsize=1)
        self.A.setType(PETSc.Mat.Type.AIJ)
        # (petsc4py's stub says Sequence[int]; it takes index arrays, as PETSc does)
        self.A.setPreallocationCOO(aug_rows, aug_cols)  # type: ignore[arg-type]
        self.values = np.zeros(aug_rows.size)
        del aug_rows, aug_cols
        self.rhs = self.A.createVecRight()
        self.sol = self.rhs.duplicate()
        self.ksp.setOperators(self.A)
        self.ksp.setFromOptions()

    def _init_structural(self, rows: np.ndarray, cols: np.ndarray, jr: np.ndarray, jc: np.ndarray) -> None:
        """The structural block A (N x N) for the KSP, and B = c Φ_q (m x N, rows on the
        last rank) with its transpose for the elimination."""
        comm, nloc, N, m = self.asm.comm, self.nloc, self.N, self.m
        # every coordinate a shell node's nine: the block size 9 (GAMG's nodes).  Stored as AIJ:
        # BAIJ's block ILU(0) was 27 % faster on the 50 x 50 plate, but ILU(0) is not positive
        # definite in general (CG broke down on it at 200 x 200: KSP reason -8), and PETSc's
        # ICC, shifted to stay positive definite, takes AIJ (bench/scale.md)
        model = self.asm.model
        nine = not model.rigid_bodies and N == 9 * len(np.unique(model.master))
        self.A = PETSc.Mat().create(comm=comm)
        self.A.setSizes(((nloc, N), (nloc, N)), bsize=9 if nine else 1)
        self.A.setType(PETSc.Mat.Type.AIJ)
        self.A.setPreallocationCOO(rows.astype(PETSc.IntType), cols.astype(PETSc.IntType))  # type: ignore[arg-type]
        self.A.setNearNullSpace(rigid_motion_space(self.asm, self.A))
        self.values = np.zeros(self._nq)
        self.rhs = self.A.createVecRight()
        self.sol = self.rhs.duplicate()
        self.ksp.setOperators(self.A)
        if not m:
            return
        # coo_entries: Φ_q's entries (rows N + equation), then Φ_qᵀ's: the first half is B
        half = jr.size // 2
        self._nb = half
        mloc = m if self._last else 0
        self.B = PETSc.Mat().create(comm=comm)
        self.B.setSizes(((mloc, m), (nloc, N)))
        self.B.setType(PETSc.Mat.Type.AIJ)
        self.B.setPreallocationCOO((jr[:half] - N).astype(PETSc.IntType), jc[:half].astype(PETSc.IntType))  # type: ignore[arg-type]
        self.Bt = PETSc.Mat().create(comm=comm)
        self.Bt.setSizes(((nloc, N), (mloc, m)))
        self.Bt.setType(PETSc.Mat.Type.AIJ)
        self.Bt.setPreallocationCOO(jr[half:].astype(PETSc.IntType), (jc[half:] - N).astype(PETSc.IntType))  # type: ignore[arg-type]
        self._W = [self.rhs.duplicate() for _ in range(m)]
        self._column, self._Bx = self.Bt.createVecRight(), self.B.createVecLeft()
        self._S = np.eye(m)

    def set_matrix(self, structural_values: np.ndarray, s: float, c: Union[float, np.ndarray],
                   x_owned: Optional[np.ndarray] = None) -> None:
        """Write s * structural_values and the c-scaled constraint Jacobian at x, assemble
        (eliminated multipliers: and W = A⁻¹Bᵀ, S = B W)."""
        np.multiply(structural_values, s, out=self.values[:self._nq])
        joint_values = self.joints.coo_values(c, x_owned)
        if self.eliminated:
            self.A.setValuesCOO(self.values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
            self.A.assemble()
            self.ksp.setOperators(self.A)
            if self.m:
                self._factor_schur(joint_values)
            return
        self.values[self._nq:self._nq + joint_values.size] = joint_values    # then the diagonal's zeros
        self.A.setValuesCOO(self.values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
        self.A.assemble()
        self.ksp.setOperators(self.A)
        if not self._memory_checked:          # the first matrix: would its factorisation fit?
            self._memory_checked = True
            # in core, else out of core where that fits (why: run.json dynamic.out_of_core): the
            # set-up's check ("auto", single_run.py) saw the structural pattern, this is the
            # saddle-point matrix itself (a larger estimate: at 10⁶ unknowns on 4 ranks the set-up's
            # passed in core and this one did not, bench/scale_1e6_124.md)
            refusal, self.work.out_of_core = in_core_or_out_of_core(self.ksp)
            if refusal:
                raise OutOfMemory(refusal)

    def _factor_schur(self, joint_values: np.ndarray) -> None:
        """B, Bᵀ at the new values; W's m columns by the KSP; S = B W on every rank."""
        nb = self._nb
        self.B.setValuesCOO(joint_values[:nb], PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]
        self.B.assemble()
        self.Bt.setValuesCOO(joint_values[nb:], PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]
        self.Bt.assemble()
        S = np.zeros((self.m, self.m))
        for j, w in enumerate(self._W):
            self._column.zeroEntries()
            if self._last:
                self._column.setValue(j, 1.0)
            self._column.assemble()
            self.Bt.mult(self._column, self.rhs)
            self._krylov(self.rhs, w)
            self.B.mult(w, self._Bx)
            S[:, j] = self._multipliers_everywhere(self._Bx.getArray(readonly=True))
        self._S = S

    def _multipliers_everywhere(self, held: np.ndarray) -> np.ndarray:
        """The m values the last rank holds (`held` there), on every rank."""
        out = held.copy() if self._last else np.empty(self.m)
        if self.asm.comm.getSize() > 1:
            self._mpi.Bcast(out, root=self.asm.comm.getSize() - 1)
        return out

    def _krylov(self, b: PETSc.Vec, x: PETSc.Vec) -> None:
        self.ksp.solve(b, x)
        if self.eliminated:
            self.work.krylov_solves += 1
            self.work.krylov_iterations += int(self.ksp.getIterationNumber())
        reason = cast(int, self.ksp.getConvergedReason())     # (an int; the stub names its class)
        if reason < 0:
            memory = memory_failure(self.ksp)
            if memory is not None:             # a smaller step would factor the same matrix
                raise OutOfMemory(memory)
            detail = (f" after {self.ksp.getIterationNumber()} iterations (residual norm "
                      f"{self.ksp.getResidualNorm():.3e})" if self.eliminated else "")
            raise np.linalg.LinAlgError(f"linear solve failed (KSP reason {reason}{detail})")

    def solve(self, r_owned: np.ndarray, phi: np.ndarray, s: float,
              c: Union[float, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Solve for (Δq, Δλ) with right-hand side (-r, -Φ); returns (Δq owned array, Δλ)."""
        if self.eliminated:
            return self._solve_eliminated(r_owned, phi, s, c)
        b = self.rhs.getArray()
        b[:self.nloc] = -s * r_owned
        if self._last and self.m:
            b[self.nloc:] = -c * phi
        del b
        self._krylov(self.rhs, self.sol)
        z = self.sol.getArray(readonly=True)
        if not self.m:
            return z[:self.nloc].copy(), np.zeros(0)
        return z[:self.nloc].copy(), self._multipliers_everywhere(z[self.nloc:]) * (c / s)

    def _solve_eliminated(self, r_owned: np.ndarray, phi: np.ndarray, s: float,
                          c: Union[float, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """y = A⁻¹ f, Δμ = S⁻¹ (B y - g), Δq = y - W Δμ (the module's docstring)."""
        self.rhs.setArray(-s * r_owned)
        self._krylov(self.rhs, self.sol)
        if not self.m:
            return self.sol.getArray(readonly=True).copy(), np.zeros(0)
        self.B.mult(self.sol, self._Bx)
        dmu = np.linalg.solve(self._S, self._multipliers_everywhere(self._Bx.getArray(readonly=True))
                              + c * np.asarray(phi))
        self.sol.maxpy(list(-dmu), self._W)
        return self.sol.getArray(readonly=True).copy(), dmu * (c / s)
