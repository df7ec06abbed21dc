"""Mechanisms of a static model: the rigid motions its supports leave free.

A static model whose supports leave a body free to translate or turn has a singular
stiffness: Newton's first factorisation meets a null pivot (or a tiny one, and the
iteration wanders off to residuals of 1e19 and ends in cut-backs).  Before the first step
each shell body's six infinitesimal rigid motions at the reference state,

    δr = t + ω × (r - c),  δr_u = ω × r_u,  δr_v = ω × r_v       (c the body's centroid; rigid_modes.py),

are multiplied by the assembled tangent K(X0) (stress free at λ = 0, so K annihilates
them unless a held coordinate's row sees them): a motion with |K δq|_∞ below MECHANISM_RATIO
of |K|_∞ |δq|_∞ is free, and the run is refused naming it (analyses.Static).

A mechanism that is no rigid motion of one body (a plate hinged along one edge only turns
about it; a coordinate that nothing stiffens) passes that check and fails the first step.
Then, before any cut-back, `singular_start` factors the tangent at the start with MUMPS'
null-pivot detection (ICNTL(24) = 1; INFOG(28) counts them; ICNTL(13) = 1 so that the root
node is not ScaLAPACK's, which would not detect them), named by their largest coordinate
(MUMPS users' guide, "Null pivot row detection").  The null-space vectors: MUMPS factors
K + Δ, Δ of rank c (the null pivots set to a large value), so for any b the vector
b − (K + Δ)⁻¹K b = (K + Δ)⁻¹Δ b lies in the null space of K (which (K + Δ)⁻¹Δ maps onto:
K n = 0 gives n = (K + Δ)⁻¹Δ n); c such vectors of independent b span it.  (MUMPS' own
ICNTL(25) returns them too, but only with a centralised solution, which PETSc's parallel
solve does not use: INFOG(1) = -37.)
"""
from typing import Any, Optional

import numpy as np
from petsc4py import PETSc

from .reductions import mpi_lor, mpi_max, mpi_min
from .rigid_modes import MOTIONS, motion_of_vectors

__all__ = ["MECHANISM_RATIO", "NULL_MOTIONS_SHOWN", "free_rigid_motions", "null_motions", "singular_start"]

# |K δq|_∞ / (|K|_∞ |δq|_∞) below which a rigid motion counts as free: round-off is ~1e-14 of
# it for a free motion; a held coordinate's row (weight con_scale, the mean tangent diagonal)
# gives O(1) for one that is not
MECHANISM_RATIO = 1e-9
NULL_MOTIONS_SHOWN = 3           # the null-space vectors named in a message
_SLOTS = tuple(f"{v}.{c}" for v in ("r", "r_u", "r_v") for c in "xyz")


def free_rigid_motions(asm: Any) -> list[str]:
    """The rigid motions (by body) that the supports of the model leave free: 'body cyl:
    rotation about z' ...; empty for a supported model.  Collective (every rank calls)."""
    model = asm.model
    asm.jacobian(asm.X0, asm.J, 0.0)
    K = asm.J
    scale = K.norm(PETSc.NormType.NORM_INFINITY)      # (the largest row sum of |K_ij|)
    lo, hi = asm.owned
    free = []
    v, out = asm.x.duplicate(), asm.x.duplicate()
    for name, mesh in model.meshes.items():
        nodes = np.arange(mesh.node_offset, mesh.node_offset + mesh.num_nodes)
        nodes = np.unique(model.master[nodes])        # a seam's node once
        X = model.X0_full[nodes]
        c = X[:, :3].mean(axis=0)
        for k, motion in enumerate(MOTIONS):
            dq = np.zeros(model.ndofs)
            field = motion_of_vectors(X.reshape(len(nodes), 3, 3), k, c).reshape(len(nodes), 9)
            slots = model.node_dof[nodes]
            keep = slots >= 0
            dq[slots[keep]] = field[keep]
            size = float(np.abs(dq).max())
            if size == 0.0:
                continue
            v.setArray(dq[lo:hi])
            K.mult(v, out)
            if out.norm(PETSc.NormType.NORM_INFINITY) <= MECHANISM_RATIO * scale * size:
                free.append(f"body {name}: {motion}")
    return free


def _coordinate_name(model: Any, g: int) -> str:
    """'r_v.z of body plate at node (8, 4)' for the global coordinate g (node grid indices
    along u and v)."""
    found = np.argwhere(model.node_dof == g)
    if not len(found):
        return f"coordinate {g}"
    n, slot = (int(v) for v in found[0])
    for name, mesh in model.meshes.items():
        if mesh.node_offset <= n < mesh.node_offset + mesh.num_nodes:
            i, j = (n - mesh.node_offset) % mesh.grid_shape[0], (n - mesh.node_offset) // mesh.grid_shape[0]
            return f"{_SLOTS[slot]} of body {name} at node ({i}, {j})"
    return f"{_SLOTS[slot]} of node {n}"


def null_motions(asm: Any, x: PETSc.Vec, load_factor: float, shown: int = NULL_MOTIONS_SHOWN
                 ) -> tuple[int, list[str]]:
    """(MUMPS' null pivots of the tangent at x, a description of each of the first `shown`
    null-space vectors: its largest coordinate and how many take part); (0, []) for a
    regular tangent, or where MUMPS is not there.  Collective."""
    asm.jacobian(x, asm.J, load_factor)
    ksp = PETSc.KSP().create(comm=asm.comm)
    try:
        ksp.setOperators(asm.J)
        ksp.setType(PETSc.KSP.Type.PREONLY)
        pc = ksp.getPC()
        pc.setType(PETSc.PC.Type.LU)
        pc.setFactorSolverType("mumps")
        pc.setFactorSetUpSolverType()
        factor = pc.getFactorMatrix()
        factor.setMumpsIcntl(24, 1)                  # null pivots: detected, not a failure
        factor.setMumpsIcntl(13, 1)                  # (ScaLAPACK on the root node would not detect them)
        ksp.setUp()
        count = int(factor.getMumpsInfog(28))
        described: list[str] = []
        mpi = asm.comm.tompi4py()
        lo, hi = asm.owned
        positions = np.zeros(hi - lo, bool)            # the owned coordinates that are positions r
        slots = asm.model.node_dof[:, :3].ravel()
        slots = slots[(slots >= lo) & (slots < hi)]
        positions[slots - lo] = True
        b, Kb, z = asm.x.duplicate(), asm.x.duplicate(), asm.x.duplicate()
        found: list[np.ndarray] = []
        for k in range(min(count, shown)):
            # b: the same pseudo-random numbers of the global index on any rank count
            noise: Any = (np.sin(1.0 + 12.9898 * (k + 1) * np.arange(lo, hi)) * 43758.5453) % 1.0 - 0.5
            b.setArray(noise)
            asm.J.mult(b, Kb)
            ksp.solve(Kb, z)
            found.append(b.getArray(readonly=True) - z.getArray(readonly=True))     # (K + Δ)⁻¹Δ b
        for n in _separated(found, mpi, lo):
            za = np.abs(n)
            top = float(mpi.allreduce(za.max() if za.size else 0.0, op=mpi_max()))
            if top == 0.0:
                continue
            taking_part = int(mpi.allreduce(int((za > 1e-3 * top).sum())))
            # named by its largest position coordinate (users think in displacements), a slope
            # where no position moves
            moved = np.where(positions & (za > 1e-3 * top), za, 0.0)
            pick = moved if mpi.allreduce(bool(moved.any()), op=mpi_lor()) else za
            g = _first_largest(pick, mpi, lo, asm.x.getSize())
            described.append(f"a motion of {taking_part} coordinate{'s' if taking_part > 1 else ''}, the largest "
                             f"{_coordinate_name(asm.model, g)}")
        return count, described
    except PETSc.Error:
        return 0, []
    finally:
        ksp.destroy()


def _first_largest(values: np.ndarray, mpi: Any, lo: int, size: int) -> int:
    """The global index of the first of the largest of the ranks' values (ties to round-off:
    a symmetric motion), the same on any rank count."""
    best = float(mpi.allreduce(values.max() if values.size else 0.0, op=mpi_max()))
    tied = np.flatnonzero(values >= best * (1.0 - 1e-9))
    return int(mpi.allreduce(int(tied[0]) + lo if tied.size else size, op=mpi_min()))


def _separated(vectors: list[np.ndarray], mpi: Any, lo: int) -> list[np.ndarray]:
    """A basis of the vectors' span in which mechanisms that share no coordinate come apart:
    Gauss–Jordan on the vectors' entries with the largest pivot, so that each vector is zero
    at the others' pivots (for disjoint motions that leaves one motion in each)."""
    out = [v.copy() for v in vectors]
    for k in range(len(out)):
        if not float(mpi.allreduce(float(np.abs(out[k]).max()) if out[k].size else 0.0, op=mpi_max())):
            continue
        p = _first_largest(np.abs(out[k]), mpi, lo, 1 << 62)

        def at(v: np.ndarray) -> float:
            return float(mpi.allreduce(float(v[p - lo]) if 0 <= p - lo < v.size else 0.0))

        out[k] = out[k] / at(out[k])
        for j in range(len(out)):
            if j != k:
                out[j] = out[j] - at(out[j]) * out[k]
    return out




def singular_start(asm: Any, x: PETSc.Vec, load_factor: float) -> Optional[str]:
    """Why the first step from x failed when its tangent is singular (null_motions), or None."""
    count, motions = null_motions(asm, x, load_factor)
    if not count:
        return None
    more = f" (and {count - len(motions)} more)" if count > len(motions) else ""
    return (f"the stiffness at the start is singular: MUMPS finds {count} null pivot{'s' if count > 1 else ''}, "
            f"motions that no support and no stiffness resists: {'; '.join(motions)}{more}; hold them with a "
            "[[fix]], a [[symmetry]] plane or a joint")
