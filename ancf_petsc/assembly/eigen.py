"""The matrices of the eigenproblems (solvers/eigen.py) on the assembler's pattern.

Modal analysis: K φ = ω² M φ; linearized buckling: (K₀ + λ K_σ) φ = 0.  Held coordinates
are eliminated from both matrices, rows and columns: their rows read c·I in the stiffness
and 0 in the mass (or in K_σ), so each is an infinite eigenvalue that the spectral
transformations never reach.  Joint equations Φ(q) = 0 (the rigid bodies' normality
equations, joints between bodies) extend the stiffness to the saddle point
[K Φ_qᵀ; Φ_q 0] (scaled by c, the held rows' weight), the other matrix by zeros: the
multipliers are infinite eigenvalues too, and the eigenvectors satisfy Φ_q φ = 0.

K_σ, the stress (and load) stiffness of the scene's loads, is the derivative of the tangent
along the linear response u (K₀ u = F, held coordinates at their prescribed increments):
K_σ = [K_t(q + εu, λ + ε) - K_t(q - εu, λ - ε)] / 2ε, central differences (error O(ε²);
ε makes the largest displacement εu a 1e-5 of the model's size, far from round-off).
It holds the geometric stiffness of the prestress, the follower pressures' load stiffness,
and the initial-displacement terms linear in u, which for the thin shells here change a
buckling load by the order of the critical strain (1e-4 or less).
"""
from typing import Any, Optional, cast

import numpy as np
from mpi4py import MPI
from petsc4py import PETSc

from ..constraints.distributed import DistributedJoints

__all__ = ["EigenOperators", "element_frequency_bound"]

# the linear response's largest displacement in the central differences of K_σ, of the model's size
STRESS_STIFFNESS_STEP = 1e-5


class EigenOperators:
    """The stiffness, mass and stress stiffness of an assembler's model as PETSc matrices of
    the (saddle-point) eigenproblem, and what the eigensolvers make of a vector of it: the
    state it draws, its translations."""

    def __init__(self, assembler: Any) -> None:
        self.asm = asm = assembler
        model, comm = asm.model, asm.comm
        self.comm = comm
        rows, cols, (nloc, N) = asm.coo_pattern()
        self.nloc = nloc
        self.joints = DistributedJoints(model.joints, asm.owned, comm, asm.rigid_local, asm.con_local)
        self.m = self.joints.count
        last = comm.getRank() == comm.getSize() - 1
        nloc_aug = nloc + (self.m if last else 0)
        is_held = np.zeros(N, bool)
        is_held[model.constrained] = True
        diag = asm.layout.diag_slice
        # entries of a held row or column (the held diagonal apart): zero in every matrix here
        self._held_entries = np.flatnonzero(is_held[rows[:diag.start]] | is_held[cols[:diag.start]])
        self._diag = diag
        jr, jc = self.joints.coo_entries(N)
        # joint entries in a held coordinate's row or column: zero too (symmetric elimination)
        self._held_joint = np.flatnonzero(np.where(jr < N, is_held[np.minimum(jr, N - 1)], False)
                                          | np.where(jc < N, is_held[np.minimum(jc, N - 1)], False))
        if self.m and last:       # the multipliers' zero diagonal, explicit (a factorisation's pattern)
            jr = np.concatenate([jr, np.arange(N, N + self.m)])
            jc = np.concatenate([jc, np.arange(N, N + self.m)])
        self._rows = np.concatenate([rows, jr]).astype(PETSc.IntType)
        self._cols = np.concatenate([cols, jc]).astype(PETSc.IntType)
        self._nq = rows.size
        self._sizes = ((nloc_aug, N + self.m), (nloc_aug, N + self.m))
        # symmetric matrices: no follower terms (pressures, moments) nor approximate returns
        self.symmetric = (all(lb.section.symmetric for lb in asm.blocks) and not model.moments
                          and not model.pressures)
        lo, hi = asm.owned
        self._translation_rows: list[np.ndarray] = []          # owned indices of the x, y, z positions
        extent = []
        for k in range(3):
            g = np.unique(np.concatenate([model.node_dof[:, k][model.node_dof[:, k] >= 0],
                                          np.array([rb.dofs[k] for rb in model.rigid_bodies], np.int64)]))
            extent.append(float(np.ptp(model.X0[g])) if g.size else 0.0)
            self._translation_rows.append(g[(g >= lo) & (g < hi)] - lo)
        self._positions = np.unique(np.concatenate(self._translation_rows))
        self._work = asm.x.duplicate()        # (a residual's output, unused: it sets the loads' histories)
        # the model's size: its bounding box's diagonal (1 for a single rigid body)
        self.size = float(np.linalg.norm(extent)) or 1.0

    # ------------------------------------------------------------------ matrices
    def matrix(self, structural: np.ndarray, held_diagonal: float, joints: bool = False,
               eliminate: bool = True, x: Optional[PETSc.Vec] = None) -> PETSc.Mat:
        """A matrix of the augmented size from structural COO values: held rows and columns
        zeroed (eliminate; else as the assembler left them), their diagonal held_diagonal,
        the c-scaled joint Jacobian at x where joints (else zeros there)."""
        values = np.zeros(self._rows.size)
        values[:self._nq] = structural
        if eliminate:
            values[self._held_entries] = 0.0
        values[self._diag] = held_diagonal
        if joints and self.m:
            xo = (x if x is not None else self.asm.X0).getArray(readonly=True)
            jv = self.joints.coo_values(self.asm.con_scale, xo)
            jv[self._held_joint] = 0.0
            values[self._nq:self._nq + jv.size] = jv
        A = PETSc.Mat().create(comm=self.comm)
        A.setSizes(self._sizes, bsize=1)
        A.setType(PETSc.Mat.Type.AIJ)
        A.setPreallocationCOO(self._rows.copy(), self._cols.copy())  # type: ignore[arg-type]  # (arrays)
        A.setValuesCOO(values, PETSc.InsertMode.INSERT_VALUES)  # type: ignore[arg-type]  # (an array)
        A.assemble()
        A.setOption(PETSc.Mat.Option.SYMMETRIC, self.symmetric)  # type: ignore[arg-type]  # (the stub's enum)
        return A

    def stiffness(self, x: PETSc.Vec, load_factor: float = 0.0) -> PETSc.Mat:
        """The tangent at (x, λ) with the joints' saddle point, held coordinates eliminated."""
        # (the rigid bodies' Σμ∂²Φ is zero: no multipliers act in the reference state)
        values = self._tangent(x, load_factor).copy()
        return self.matrix(values, self.asm.con_scale, joints=True, x=x)

    def _tangent(self, x: PETSc.Vec, load_factor: float) -> np.ndarray:
        """The tangent's values at (x, λ), the loads' histories at λ (a residual there first
        sets them: a sequence's earlier loads, held at their factors, io/sequence.py)."""
        if not self.asm.proportional:
            self.asm.residual(x, self._work, load_factor)
        return self.asm.tangent_values(x, load_factor)

    def load_pattern(self, x: PETSc.Vec) -> PETSc.Vec:
        """dF/dλ at x: the loads that the load factor scales (not those held), prescribed
        rows s ū (the static tangent load, assembler.load_vector)."""
        F = self.asm.x.duplicate()
        self.asm.load_vector(x, F)
        if not self.asm.proportional:               # F(1) - F(0): the held loads cancel
            G = F.duplicate()
            self.asm.load_vector(x, F, 1.0)
            self.asm.load_vector(x, G, 0.0)
            F.axpy(-1.0, G)
            fa = F.getArray()
            fa[self.asm.con_local] = self.asm.con_scale * self.asm.layout.con_disp
            del fa
        return F

    def mass(self) -> PETSc.Mat:
        """The constant consistent mass, held coordinates and multipliers zero."""
        return self.matrix(self.asm.mass_values(), 0.0)

    def linear_response(self, x: PETSc.Vec, options_prefix: str = "buckling_linear_") -> PETSc.Vec:
        """u with K_t(x) u = F (the scene's loads at λ = 1, held coordinates at their
        prescribed values): the loads' linear response, solved by MUMPS (-buckling_linear_ksp_*)."""
        A = self.matrix(self._tangent(x, 0.0).copy(), self.asm.con_scale, joints=True, eliminate=False, x=x)
        F = self.load_pattern(x)
        b = A.createVecRight()
        b.zeroEntries()
        b.getArray()[:self.nloc] = F.getArray(readonly=True)
        ksp = PETSc.KSP().create(comm=self.comm)
        ksp.setOptionsPrefix(options_prefix)
        ksp.setOperators(A)
        ksp.setType(PETSc.KSP.Type.PREONLY)
        ksp.getPC().setType(PETSc.PC.Type.LU)
        ksp.getPC().setFactorSolverType("mumps")
        ksp.setFromOptions()
        u_aug = b.duplicate()
        ksp.solve(b, u_aug)
        reason = cast(int, ksp.getConvergedReason())     # (an int; the stub names its class)
        if reason < 0:
            raise np.linalg.LinAlgError(f"the loads' linear response: the solve failed (KSP reason {reason})")
        u = self.asm.x.duplicate()
        u.setArray(u_aug.getArray(readonly=True)[:self.nloc].copy())
        ksp.destroy()
        A.destroy()
        return u

    def stress_stiffness(self, x: PETSc.Vec, u: PETSc.Vec, load_factor: float = 0.0) -> PETSc.Mat:
        """K_σ, the derivative of the tangent along (u, 1) at (x, λ), by central differences
        (module docstring); held coordinates and joints zero."""
        umax = self.position_max(u)
        if umax == 0.0:
            raise ValueError("the loads' linear response is zero: no load to buckle under")
        eps = STRESS_STIFFNESS_STEP * self.size / umax
        xs = x.duplicate()
        x.copy(xs)
        xs.axpy(eps, u)
        plus = self._tangent(xs, load_factor + eps).copy()
        x.copy(xs)
        xs.axpy(-eps, u)
        minus = self._tangent(xs, load_factor - eps)
        return self.matrix((plus - minus) / (2.0 * eps), 0.0)

    # ------------------------------------------------------------------ vectors
    def vector(self) -> PETSc.Vec:
        """A vector of the augmented size."""
        v = PETSc.Vec().createMPI((self._sizes[0][0], self._sizes[0][1]), comm=self.comm)
        return v

    def translation(self, axis: int) -> PETSc.Vec:
        """The rigid translation along axis (0, 1, 2): 1 on every position coordinate."""
        t = self.vector()
        t.zeroEntries()
        a = t.getArray()
        a[self._translation_rows[axis]] = 1.0
        del a
        return t

    def position_max(self, phi: PETSc.Vec) -> float:
        """The largest |component| of phi on the position coordinates (or on all, if none)."""
        a = np.abs(phi.getArray(readonly=True)[:self.nloc])
        mpi = self.comm.tompi4py()
        pos = mpi.allreduce(float(a[self._positions].max(initial=0.0)), op=MPI.MAX)
        return pos if pos > 0.0 else mpi.allreduce(float(a.max(initial=0.0)), op=MPI.MAX)

    def coordinates(self, phi: PETSc.Vec) -> np.ndarray:
        """This rank's owned coordinates of an eigenvector (the multipliers dropped)."""
        return phi.getArray(readonly=True)[:self.nloc].copy()

    def drawn_state(self, phi: PETSc.Vec, amplitude: float, base: Optional[PETSc.Vec] = None) -> PETSc.Vec:
        """base (the reference) + amplitude·φ, the coordinates' part: the state fields.h5 draws."""
        x = self.asm.x.duplicate()
        (base if base is not None else self.asm.X0).copy(x)
        xa = x.getArray()
        xa += amplitude * phi.getArray(readonly=True)[:self.nloc]
        del xa
        return x


# elements a chunk of the frequency bound (36 x 36 arrays: ~10 kB an element)
BOUND_CHUNK = 2048
# the coordinates of an element's nodes are r, r_u, r_v (3 each) in the order 9 n + (0..8): its positions
NODE_POSITIONS = np.array([9 * n + k for n in range(4) for k in range(3)])
# elements whose shapes agree to this fraction of the model's largest element are taken as one
SHAPE_QUANTUM = 1e-10


def _relative_coordinates(X0_local: np.ndarray, ldofs: np.ndarray) -> np.ndarray:
    """The elements' reference coordinates (ne, 36), their positions taken relative to the
    element's first node (the slopes as they are)."""
    x = X0_local[ldofs]
    x[:, NODE_POSITIONS] -= np.tile(x[:, 0:3], 4)
    return x


def distinct_shapes(relative: np.ndarray, extent: float) -> np.ndarray:
    """Indices of one element per distinct reference shape (ascending), from the elements'
    _relative_coordinates.  An element's tangent and consistent mass at the reference state
    depend on its coordinates' differences only (the shape functions reproduce a rigid
    translation, S (X + c) = S X + c, so strains, dA and the curvature of the reference do not
    see c): elements equal up to a translation have the same K_e and M_e.  The key is the
    relative positions and the slopes, rounded to SHAPE_QUANTUM of `extent` (lengths) and of 1
    (slopes), `extent` the same on every rank; a regular mesh of a flat plate has one shape."""
    key = relative.copy()
    key[:, NODE_POSITIONS] /= extent
    _, first = np.unique(np.round(key / SHAPE_QUANTUM), axis=0, return_index=True)
    return np.sort(first)


def _element_extent(relative: np.ndarray) -> float:
    """The largest coordinate difference between an element's nodes and its first (0 if none)."""
    return float(np.abs(relative[:, NODE_POSITIONS]).max(initial=0.0))


def element_frequency_bound(assembler: Any) -> float:
    """An upper bound of the model's highest natural frequency (rad/s): the largest of its
    elements' own, ω_max ≤ max_e ω_max(K_e, M_e) (Irons & Treharne 1971, for consistent mass
    matrices; K_e the elements' tangent at the reference state, M_e their consistent mass
    m ⊗ I3), evaluated on whole arrays of elements (batched Cholesky and eigvalsh, no Python
    per element), once per distinct element shape (distinct_shapes: a regular flat mesh has one;
    the bound agrees with the all-element one to ~SHAPE_QUANTUM), those elements evaluated
    alone, in a section of their own at the reference state (a restarted run's plastic history
    does not enter); the maximum over the ranks.  0 where no element has mass.  What a dynamic
    analysis' run.json notes of its time step (analyses.Dynamic)."""
    from ..elements.mass import mass_and_weight
    from .local import make_local_block
    asm = assembler
    layout = asm.layout
    X0_local = layout.X0_local
    best = 0.0
    eye3 = np.eye(3)
    mpi = asm.comm.tompi4py()
    for lb, block, (first, _) in zip(asm.blocks, asm.model.blocks, layout.element_ranges):
        rho_h = block.material["density"] * block.thickness
        relative = _relative_coordinates(X0_local, lb.ldofs)
        # (every rank takes part in the extent's reduction, elements or not)
        extent = mpi.allreduce(_element_extent(relative), op=MPI.MAX)
        if lb.num_elements == 0 or rho_h <= 0:
            continue
        shapes = distinct_shapes(relative, extent if extent > 0 else 1.0)
        for lo in range(0, shapes.size, BOUND_CHUNK):
            chunk = shapes[lo:lo + BOUND_CHUNK]
            # the chunk's elements alone, a section of their own at the reference state (the
            # block's history, if any, is not this bound's)
            sub = make_local_block(block, first + chunk, layout.local_index, X0_local)
            sub.evaluate(X0_local, tangent=True)
            m, _ = mass_and_weight(X0_local, sub.ldofs, block.scale, rho_h)
            # K̃ = L⁻¹ K L⁻ᵀ with M = L Lᵀ: the same eigenvalues, a symmetric standard problem
            T = np.einsum("ets,lk->etlsk", np.linalg.inv(np.linalg.cholesky(m)), eye3).reshape(chunk.size, 36, 36)
            K = sub.Ke
            K = 0.5 * (K + K.transpose(0, 2, 1))             # (an approximate return's unsymmetric tangent)
            Kt = T @ K @ T.transpose(0, 2, 1)
            best = max(best, float(np.linalg.eigvalsh(Kt)[:, -1].max()))
    best = mpi.allreduce(best, op=MPI.MAX)
    return float(np.sqrt(max(best, 0.0)))


